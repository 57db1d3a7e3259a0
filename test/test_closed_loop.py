"""
Closed loop over DDS: guidance_node and sim_vehicle as two processes (closed_loop command).

Each run gets its own ROS_DOMAIN_ID (dds_domain.claim_domain) and localhost-only discovery,
runs at a high real-time factor and must reach the goal without collision. The library runs
fly a vehicle (and guidance saturation) of 0.5 rad/s, so the check that every published
turn-rate setpoint stays within the design rate 0.1 rad/s tests the guidance, not its clamp;
the recorded bag must be readable by rosbags and mcap.
"""

import json
import os
import signal
import subprocess
import sys

import pytest

pytest.importorskip('rclpy')

from dds_domain import claim_domain, release_domain  # noqa: E402, I100
from deepc_avoidance.cli.closed_loop import DEFAULT_RTF  # noqa: E402, I100
from deepc_avoidance.ros.supervisor import worst_case_wall_s  # noqa: E402
from deepc_avoidance.sim.scenario import load_scenario  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SCENARIOS = os.path.join(ROOT, 'config', 'scenarios')
RTF = 40.0
SATURATION_RADPS = 0.5      # vehicle and guidance limit of the library runs [rad/s]
DESIGN_RATE_RADPS = 0.1     # design_turn_rate of geometric (config/guidance.yaml) [rad/s]


def _env(domain_id):
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return env


def _closed_loop(args, timeout_s=None):
    """
    Run closed_loop in its own process group; kill the whole group if it overruns.

    The default timeout is closed_loop's own worst case for the scenario of ``--scenario``
    and the ``--real-time-factor`` given (start-up wait, run timeout, stops) plus 60 s for
    Python start-up and the pictures: closed_loop gives up first, with its own error line.
    """
    if timeout_s is None:
        scenario = load_scenario(args[args.index('--scenario') + 1])
        rtf = (float(args[args.index('--real-time-factor') + 1])
               if '--real-time-factor' in args else DEFAULT_RTF)
        timeout_s = worst_case_wall_s(scenario.max_time, rtf) + 60.0
    domain_id = claim_domain()
    try:
        return _run_group(args, domain_id, timeout_s)
    finally:
        release_domain(domain_id)


def _run_group(args, domain_id, timeout_s):
    proc = subprocess.Popen([sys.executable, '-m', 'deepc_avoidance.cli.closed_loop'] + args,
                            cwd=ROOT, env=_env(domain_id), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        # closed_loop, guidance_node, sim_vehicle (and sonar_obstacles) share the group
        for sig, wait_s in ((signal.SIGINT, 10.0), (signal.SIGKILL, 10.0)):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=wait_s)
                break
            except subprocess.TimeoutExpired:
                continue
        out, err = proc.communicate()
        pytest.fail(f'closed_loop still running after {timeout_s:.0f} s (process group '
                    f'killed): {(out + err)[-2000:]}')
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _bag_turn_rates(bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    from pathlib import Path
    values, topics = [], set()
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        topics = {c.topic for c in reader.connections}
        conns = [c for c in reader.connections if c.topic == '/guidance/turn_rate']
        for conn, _, raw in reader.messages(connections=conns):
            values.append(reader.deserialize(raw, conn.msgtype).data)
    return values, topics


def _check_odom_and_sonar(bag, scenario):
    """REP-105 twist (body frame) matches the motion; sonar markers are true detections."""
    import math
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    from deepc_avoidance.sim.sonar import Sonar
    odom, markers = [], []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic == '/odom':
                m = reader.deserialize(raw, conn.msgtype)
                q = m.pose.pose.orientation
                odom.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                             m.pose.pose.position.x, m.pose.pose.position.y,
                             2.0 * math.atan2(q.z, q.w), m.twist.twist.linear.x,
                             m.twist.twist.linear.y, m.header.frame_id, m.child_frame_id))
            elif conn.topic == '/obstacles':
                m = reader.deserialize(raw, conn.msgtype)
                markers.extend(m.markers)
    odom.sort()
    checked = 0
    for a, b in zip(odom, odom[1:]):
        dt = b[0] - a[0]
        if not 0.0 < dt < 0.2:
            continue
        vx, vy = (b[1] - a[1]) / dt, (b[2] - a[2]) / dt
        c, s = math.cos(b[3]), math.sin(b[3])
        assert abs(c * b[4] - s * b[5] - vx) < 0.05 and abs(s * b[4] + c * b[5] - vy) < 0.05
        checked += 1
    assert checked > 100 and odom[0][6:] == ('map', 'base_link')
    assert odom[0][0] < 0.5, 'the recording missed the start of the run'
    assert markers, 'the sonar saw nothing'
    sonar = Sonar(scenario.sonar)
    by_time = {round(o[0], 3): o for o in odom}
    for mk in markers:
        assert (mk.ns, mk.type, mk.header.frame_id) == ('sonar', 3, 'map')
        (spec,) = [o for o in scenario.obstacles if o.obstacle_id == mk.id]
        assert mk.scale.x == pytest.approx(2.0 * spec.a)
        pose = by_time.get(round(mk.header.stamp.sec + mk.header.stamp.nanosec * 1e-9, 3))
        if pose is not None:   # seen from the pose of its ping: within range and view
            assert sonar.visible(spec.at(pose[0]), pose[1], pose[2], pose[3])


def _mcap_count(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    (name,) = [n for n in os.listdir(bag) if n.endswith('.mcap')]
    with open(os.path.join(bag, name), 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return sum(1 for _ in reader.iter_decoded_messages(topics=['/odom']))


@pytest.mark.integration
@pytest.mark.parametrize('name', [
    'single_circle', 'crossing_mover', 'two_overlapping', 'strong_cross_current'])
def test_closed_loop_over_dds_reaches_goal_without_collision(tmp_path, name):
    import yaml
    raw = yaml.safe_load(open(os.path.join(SCENARIOS, name + '.yaml')))
    raw['vehicle']['max_turn_rate'] = SATURATION_RADPS
    path = tmp_path / (name + '.yaml')
    path.write_text(yaml.safe_dump(raw))
    scenario = load_scenario(str(path))
    bag = tmp_path / 'bag'
    summary = tmp_path / 'summary.json'
    proc = _closed_loop(['--scenario', str(path),
                         '--record', str(bag), '--summary', str(summary),
                         '--real-time-factor', str(RTF)])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert name in proc.stdout and 'reached=True' in proc.stdout
    row = json.loads(summary.read_text())
    for key in ('scenario', 'method', 'reached', 'collision', 'min_clearance', 'path_length',
                'max_abs_turn_rate', 'mean_abs_turn_rate', 'time_to_goal', 'steps',
                'mean_step_us', 'p99_step_us'):
        assert key in row
    assert row['scenario'] == name and row['method'] == 'geometric'
    assert row['reached'] and not row['collision']
    assert row['min_clearance'] > scenario.vehicle.length / 2.0
    assert row['time_to_goal'] <= scenario.max_time
    # geometric is flyable by construction outside the zones (zones shaped for the design
    # rate v / rho_min = 0.1 rad/s): saturation at 0.5 rad/s would let anything up to 0.5 by
    assert 0.0 <= row['max_abs_turn_rate'] <= DESIGN_RATE_RADPS + 1e-9, row
    # the bag: every contract topic, every published turn rate within the design rate
    rates, topics = _bag_turn_rates(str(bag))
    assert len(rates) > 50
    assert max(abs(r) for r in rates) <= DESIGN_RATE_RADPS + 1e-9
    assert {'/odom', '/obstacles', '/current', '/goal_pose', '/clock', '/sim/truth',
            '/guidance/course', '/guidance/turn_rate', '/guidance/gradient',
            '/guidance/cmd_vel', '/diagnostics'} <= topics
    assert _mcap_count(str(bag)) > 100
    if name == 'single_circle':
        _check_odom_and_sonar(str(bag), scenario)
    for suffix in ('_paths.png', '_turn_rate.png'):
        png = tmp_path / ('summary' + suffix)
        assert png.read_bytes()[:4] == b'\x89PNG'


@pytest.mark.integration
def test_closed_loop_argument_errors_are_one_line(tmp_path):
    proc = _closed_loop(['--scenario', str(tmp_path / 'missing.yaml')], timeout_s=30.0)
    assert proc.returncode == 2
    assert proc.stderr.strip().count('\n') == 0 and 'missing.yaml' in proc.stderr
    existing = tmp_path / 'bag'
    existing.mkdir()
    proc = _closed_loop(['--scenario', os.path.join(SCENARIOS, 'single_circle.yaml'),
                         '--record', str(existing)], timeout_s=30.0)
    assert proc.returncode == 2 and 'exists' in proc.stderr
    proc = _closed_loop(['--scenario', os.path.join(SCENARIOS, 'single_circle.yaml'),
                         '--real-time-factor', 'fast'], timeout_s=30.0)
    assert proc.returncode == 2 and 'real-time-factor' in proc.stderr
    proc = _closed_loop(['--help'], timeout_s=30.0)
    assert proc.returncode == 0 and '--scenario' in proc.stdout


def _short_course(tmp_path, max_time_s):
    """Write a rock-free course 60 m long (30 s at 2 m/s) with the given max_time."""
    import yaml
    raw = {'name': 'short_course', 'vehicle': {'x': 0.0, 'y': 0.0, 'yaw': 0.0},
           'goal': {'x': 60.0, 'y': 0.0}, 'max_time': max_time_s}
    path = tmp_path / 'short_course.yaml'
    path.write_text(yaml.safe_dump(raw))
    return str(path)


@pytest.mark.integration
def test_closed_loop_exit_3_when_the_run_misses_the_scenario_expect(tmp_path):
    # 60 m at 2 m/s minus the 5 m goal tolerance takes 27.5 s: in 10 s the goal is not reached
    summary = tmp_path / 'summary.json'
    proc = _closed_loop(['--scenario', _short_course(tmp_path, 10.0), '--summary',
                         str(summary), '--real-time-factor', '10'])
    assert proc.returncode == 3, proc.stdout + proc.stderr
    # the progress lines ('t = ...') on stderr, then the one line naming the problem
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines[-1] == 'closed_loop: short_course: goal not reached within 10 s', proc.stderr
    assert sum('not reached' in ln for ln in lines) == 1
    row = json.loads(summary.read_text())             # a completed run: the summary is written
    assert row['reached'] is False and row['collision'] is False


@pytest.mark.integration
def test_closed_loop_exit_1_when_an_output_cannot_be_written_and_nothing_is_left(tmp_path):
    blocker = tmp_path / 'not_a_dir'
    blocker.write_text('a file where the directory of the summary should be\n')
    bag = tmp_path / 'bag'
    proc = _closed_loop(['--scenario', _short_course(tmp_path, 40.0), '--record', str(bag),
                         '--summary', str(blocker / 'summary.json'),
                         '--real-time-factor', '10'])
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines[-1].startswith('closed_loop: cannot write output'), proc.stderr
    # The bag was closed complete before the summary failed: kept, readable; no picture.
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag', 'not_a_dir',
                                                          'short_course.yaml']
    assert _mcap_count(str(bag)) > 10


@pytest.mark.integration
def test_sim_vehicle_refuses_a_bad_scenario_with_one_line(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('vehicle: {x: 0.0, speed: 2.0}\ngoal: {x: 1.0, y: 0.0}\n')
    proc = subprocess.run([sys.executable, '-m', 'deepc_avoidance.ros.sim_vehicle_node',
                           '--ros-args', '-p', f'scenario:={bad}'], cwd=ROOT,
                          env=_env(claim_domain()),
                          capture_output=True, text=True, timeout=30.0)
    assert proc.returncode == 2
    assert 'vehicle.speed' in proc.stderr


def _with_list_style(tmp_path, name, vy_mps, list_style):
    """Write the library crossing mover at vy_mps, its sonar publishing in list_style."""
    import yaml
    raw = yaml.safe_load(open(os.path.join(SCENARIOS, 'crossing_mover.yaml')))
    raw['name'] = name
    raw['obstacles'][0]['vy'] = vy_mps
    raw['sonar']['list_style'] = list_style
    path = tmp_path / (name + '.yaml')
    path.write_text(yaml.safe_dump(raw))
    return str(path)


@pytest.mark.integration
@pytest.mark.parametrize('vy_mps', [1.0, 1.2])
def test_deleteall_publisher_flies_like_an_add_only_one_over_dds(tmp_path, vy_mps):
    """Issue 15: DELETEALL + complete list must not turn movers into static rocks."""
    rows = {}
    for style in ('add', 'deleteall'):
        scenario = _with_list_style(tmp_path, f'crossing_{style}', vy_mps, style)
        summary = tmp_path / f'{style}.json'
        # at a quarter of the usual real-time factor: DDS timing under load moves the
        # clearance of one run by up to 0.7 m at 40x and 0.4 m at 20x (measured at load 5),
        # 0.02 m at 10x, but 0.74 m at 10x with two test suites at once (offline, identical
        # detections: 0.000 m)
        proc = _closed_loop(['--scenario', scenario, '--summary', str(summary),
                             '--real-time-factor', str(RTF / 4.0)])
        assert proc.returncode == 0, proc.stdout + proc.stderr
        rows[style] = json.loads(summary.read_text())
    for row in rows.values():
        assert row['reached'] and not row['collision'], row
    # Over DDS the two runs are not bit-identical (message timing), but the same encounter:
    # with the velocities lost (the defect) the clearance fell from 12.5 to 7.0 m at 1.0 m/s
    # and from 7.4 to 3.3 m at 1.2 m/s offline. The bound is half the smaller of those two
    # drops (4.1 m), so the defect fails it and timing alone does not: two test suites at once
    # on 2 cores moved one run by 0.74 m at 10x (.ci/stress, session 16), past the 0.5 m this
    # bound was before.
    assert abs(rows['add']['min_clearance'] - rows['deleteall']['min_clearance']) <= 2.0, rows


@pytest.mark.integration
def test_closed_loop_with_raw_scans_runs_three_processes_and_reaches_the_goal(tmp_path):
    """--sensor scan: sim_vehicle publishes LaserScans, sonar_obstacles makes the list."""
    path = os.path.join(SCENARIOS, 'scan_crossing_mover.yaml')
    scenario = load_scenario(path)
    summary = tmp_path / 'summary.json'
    bag = tmp_path / 'bag'
    proc = _closed_loop(['--scenario', path, '--sensor', 'scan', '--summary', str(summary),
                         '--record', str(bag), '--real-time-factor', '20'])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    row = json.loads(summary.read_text())
    assert row['reached'] and not row['collision'], row
    assert row['min_clearance'] > scenario.vehicle.length / 2.0
    _, topics = _bag_turn_rates(str(bag))
    assert {'/sonar/scan', '/obstacles', '/guidance/turn_rate'} <= topics


@pytest.mark.integration
def test_faults_act_on_the_wire_and_the_loop_still_reaches_the_goal(tmp_path):
    """Issue 13: sim_vehicle applies the scenario's faults to what it publishes over DDS.

    crossing_mover_faults loses 30 % of the odometry and sonar messages, delays them by up to
    200 ms and duplicates / reorders 5 %: the recorded odometry must show the losses (count) and
    the reordering (stamps going back), and the guidance must still reach the goal clear of the
    mover.
    """
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    path = os.path.join(SCENARIOS, 'crossing_mover_faults.yaml')
    scenario = load_scenario(path)
    summary = tmp_path / 'summary.json'
    bag = tmp_path / 'bag'
    proc = _closed_loop(['--scenario', path, '--summary', str(summary), '--record', str(bag),
                         '--real-time-factor', str(RTF / 2.0)], 66)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    row = json.loads(summary.read_text())
    assert row['reached'] and not row['collision'], row
    assert row['min_clearance'] > scenario.vehicle.length / 2.0
    counts = row['fault_counts']
    for link in ('odom', 'sonar'):
        sent = counts[f'{link}_sent']
        assert sent > 0
        assert 0.25 < counts[f'{link}_dropped'] / sent < 0.35, counts
        assert counts[f'{link}_duplicated'] > 0 and counts[f'{link}_reordered'] > 0, counts
    stamps = []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == '/odom']
        for conn, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
    delivered = counts['odom_sent'] - counts['odom_dropped'] + counts['odom_duplicated']
    assert abs(len(stamps) - delivered) <= 0.02 * delivered, (len(stamps), counts)
    assert any(b < a for a, b in zip(stamps, stamps[1:])), 'no odometry arrived out of order'
