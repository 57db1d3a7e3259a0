"""Tests of the replay CLI: analytic setpoints, determinism, --compare, errors, shipped bags."""

import json
import math
from pathlib import Path
import shutil

from deepc_avoidance import bag as B
from deepc_avoidance import replay as R
from deepc_avoidance.cli import replay as C
from deepc_avoidance.session import cmd_vel_turn_rate, GuidanceSession, SessionParams
from deepc_avoidance.types import GuidanceParams, wrap_angle
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

REPO = Path(__file__).resolve().parents[1]
BAGS = REPO / 'bags'
MS = 1_000_000


def _write(path, records, storage=None):
    """Write (topic, message, log_time_ns) records as MCAP (BagWriter) or with rosbags."""
    if storage is None:
        with B.BagWriter(path) as writer:
            for topic, msg, t_ns in sorted(records, key=lambda r: r[2]):
                writer.write(topic, msg, t_ns)
        return path
    store = B.jazzy_typestore()
    conns = {}
    with Writer(path, version=9, storage_plugin=storage) as writer:
        for topic, msg, t_ns in sorted(records, key=lambda r: r[2]):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=store)
            writer.write(conns[topic], t_ns, store.serialize_cdr(msg, msg.__msgtype__))
    return path


def _straight_run(goal=(300.0, 50.0), obstacles=(), y0_m=0.0, speed_mps=2.0, n=100,
                  period_ns=50 * MS):
    """Odometry of a vehicle running east at ``speed_mps`` along y = y0, plus goal/obstacles."""
    records = [('/goal_pose', B.pose_stamped_msg(0, 'map', *goal), 0)]
    if obstacles:
        records.append(('/obstacles', B.marker_array_msg(0, 'map', list(obstacles)), 10))
    for k in range(n):
        t_ns = k * period_ns
        x_m = speed_mps * t_ns * 1e-9
        records.append(('/odom', B.odometry_msg(t_ns, x_m, y0_m, 0.0, speed_mps, 0.0),
                        t_ns + 100_000))
    return records


def _bag_messages(path):
    with B.BagReader(path) as reader:
        return [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]


class _OutReader:
    """Read an --out bag (no odometry inside, so not through BagReader's role check)."""

    def __init__(self, path):
        from rosbags.highlevel import AnyReader
        self.rows = []
        self.raw = []
        with AnyReader([Path(path)], default_typestore=B.jazzy_typestore()) as reader:
            for conn, t_ns, raw in reader.messages():
                self.rows.append((conn.topic, t_ns, reader.deserialize(raw, conn.msgtype)))
                self.raw.append((conn.topic, t_ns, bytes(raw)))

    def __enter__(self):
        return self.rows

    def __exit__(self, *exc):
        return False


def _run(capsys, *argv):
    rc = C.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


# -- analytic setpoints ------------------------------------------------------------------------

def test_free_space_course_points_at_the_goal_with_zero_turn_rate(tmp_path):
    goal = (300.0, 50.0)
    path = _write(tmp_path / 'free', _straight_run(goal=goal))
    with B.BagReader(path) as reader:
        result = R.replay(reader, SessionParams())
    assert len(result.steps) >= 45
    for step in result.steps:
        dx, dy = goal[0] - step.x_m, goal[1] - step.y_m
        assert step.output.course_rad == pytest.approx(math.atan2(dy, dx), abs=1e-12)
        assert step.output.sector == 0 and not step.output.inside_zone
        # The gradient line through the vehicle is the straight ray to the goal: r = |v| dpsi/ds
        # along it is zero, whatever the vehicle's own heading.
        assert step.output.turn_rate_radps == pytest.approx(0.0, abs=1e-9)
    # Ticks at the first input + k / rate_hz: the odometry sample used is the latest one.
    assert all(s.t_ns % (100 * MS) == 0 for s in result.steps)
    assert all(0 <= s.t_ns - s.odom_stamp_ns < 50 * MS + 100_000 for s in result.steps)


def test_behind_a_circle_the_course_is_the_tangent_of_radius_r_plus_n_l(tmp_path, capsys):
    """geometric_2005, sector 1 (eq. 3): the tangent to the safety circle R = r + n * L."""
    cx_m, r_m = 150.0, 10.0
    records = _straight_run(goal=(300.0, 0.0), y0_m=4.0,
                            obstacles=[{'id': 1, 'x': cx_m, 'y': 0.0, 'radius': r_m}])
    bag = _write(tmp_path / 'circle', records)
    rc, out, err = _run(capsys, bag, '--method', 'geometric_2005', '--out', tmp_path / 'out')
    assert rc == 0, err
    rows = _OutReader(tmp_path / 'out').rows
    course = [m.data for topic, _, m in rows if topic == '/guidance/course']
    gradients = [m for topic, _, m in rows if topic == '/guidance/gradient']
    assert len(course) == len(gradients) >= 45
    big_r = r_m + 2.0 * 5.8
    for value, grad in zip(course, gradients):
        t_s = B.stamp_ns(grad.header.stamp) * 1e-9  # the odometry stamp: x = 2 m/s * t
        x_m, y_m = 2.0 * t_s, 4.0
        d_m = math.hypot(cx_m - x_m, y_m)
        assert d_m > big_r + 5.8  # outside the blending ring R_slid = R + ring_width
        tangent = math.atan2(-y_m, cx_m - x_m) + math.asin(big_r / d_m)  # left side (y > 0)
        assert value == pytest.approx(tangent, abs=1e-9)
        assert math.atan2(grad.vector.y, grad.vector.x) == pytest.approx(tangent, abs=1e-9)
        assert grad.header.frame_id == 'map'
    # Along the tangent (a straight gradient line) the reference turning rate is zero.
    turn = [m.data for topic, _, m in rows if topic == '/guidance/turn_rate']
    assert max(abs(v) for v in turn) == pytest.approx(0.0, abs=1e-6)
    info_line = out.splitlines()[0]
    assert info_line.startswith('replay: ') and 'geometric_2005' in info_line


def test_all_storage_kinds_replay_to_the_same_setpoints(tmp_path):
    ellipse = {'id': 1, 'x': 120.0, 'y': 10.0, 'a': 20.0, 'b': 8.0, 'yaw': 0.4}
    records = _straight_run(obstacles=[ellipse])
    mcap_dir = _write(tmp_path / 'mcap', records)
    sqlite_dir = _write(tmp_path / 'sqlite', records, StoragePlugin.SQLITE3)
    bare = tmp_path / 'bare.mcap'
    shutil.copy(next((tmp_path / 'mcap').glob('*.mcap')), bare)
    results = []
    for path in (mcap_dir, sqlite_dir, bare):
        with B.BagReader(path) as reader:
            results.append(R.replay(reader, SessionParams()).steps)
    assert results[0] and results[0] == results[1] == results[2]


# -- determinism and outputs -------------------------------------------------------------------

def test_two_replays_are_identical_bit_for_bit(tmp_path, capsys):
    records = _straight_run(goal=(300.0, 0.0), y0_m=3.0,
                            obstacles=[{'id': 1, 'x': 100.0, 'y': 0.0, 'radius': 8.0},
                                       {'id': 2, 'x': 130.0, 'y': 15.0, 'radius': 8.0}])
    bag = _write(tmp_path / 'in', records)
    for k in (1, 2):
        rc, _, err = _run(capsys, bag, '--out', tmp_path / f'out{k}', '--with-inputs',
                          '--summary', tmp_path / f's{k}.json', '--no-progress')
        assert rc == 0, err
    one, two = _OutReader(tmp_path / 'out1').raw, _OutReader(tmp_path / 'out2').raw
    assert len(one) > 200 and one == two
    one, two = (json.loads((tmp_path / f's{k}.json').read_text()) for k in (1, 2))  # noqa
    for doc in (one, two):
        doc.pop('wall_time_s'), doc.pop('speed_x')
    assert one == two
    assert one['setpoints'] > 40 and one['min_clearance'] is not None
    assert sum(one['sector_occupancy'].values()) == pytest.approx(1.0)


def test_out_with_inputs_holds_inputs_and_the_four_guidance_topics(tmp_path, capsys):
    bag = _write(tmp_path / 'in', _straight_run(n=30))
    rc, _, err = _run(capsys, bag, '--out', tmp_path / 'out', '--with-inputs')
    assert rc == 0, err
    rows = _OutReader(tmp_path / 'out').rows
    topics = {t for t, _, _ in rows}
    assert topics == {'/odom', '/goal_pose', '/guidance/course', '/guidance/turn_rate',
                      '/guidance/gradient', '/guidance/cmd_vel'}
    odom_stamps = {B.stamp_ns(m.header.stamp) for t, _, m in rows if t == '/odom'}
    for topic, t_ns, m in rows:
        if topic == '/guidance/gradient':
            assert B.stamp_ns(m.header.stamp) in odom_stamps
            assert math.hypot(m.vector.x, m.vector.y) == pytest.approx(1.0)
        if topic == '/guidance/cmd_vel':
            assert m.header.frame_id == 'base_link' and m.twist.linear.x == 2.0
            assert abs(m.twist.angular.z) <= 0.1
    # The bag opens in one piece for Foxglove: the output directory is a plain rosbag2 MCAP.
    assert sorted(p.name for p in (tmp_path / 'out').iterdir()) == ['metadata.yaml', 'out.mcap']


def test_inputs_of_an_older_distro_are_copied_with_their_own_definitions(tmp_path, capsys):
    """A Galactic bag: its Marker has fewer fields than Jazzy's; the copy must stay readable."""
    from rosbags.typesys import get_typestore, Stores
    older = get_typestore(Stores.ROS2_GALACTIC)
    assert 'texture' not in [n for n, _ in older.fielddefs['visualization_msgs/msg/Marker'][1]]
    jazzy_markers = B.marker_array_msg(0, 'map', [{'id': 4, 'x': 50.0, 'y': 3.0, 'radius': 6.0}])
    marker = jazzy_markers.markers[0]
    names = [n for n, _ in older.fielddefs['visualization_msgs/msg/Marker'][1]]
    fields = {n: getattr(marker, n) for n in names}
    old_marker = older.types['visualization_msgs/msg/Marker'](**fields)
    old_array = older.types['visualization_msgs/msg/MarkerArray'](markers=[old_marker])
    records = _straight_run(n=20)
    conns = {}
    with Writer(tmp_path / 'old', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, msg, t_ns in records + [('/obstacles', old_array, 50)]:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=older)
            writer.write(conns[topic], t_ns, older.serialize_cdr(msg, msg.__msgtype__))
    rc, _, err = _run(capsys, tmp_path / 'old', '--out', tmp_path / 'out', '--with-inputs',
                      '--summary', tmp_path / 's.json')
    assert rc == 0, err
    assert json.loads((tmp_path / 's.json').read_text())['min_clearance'] is not None
    copied = [m for t, _, m in _OutReader(tmp_path / 'out').rows if t == '/obstacles']
    assert len(copied) == 1 and copied[0].markers[0].pose.position.x == 50.0
    assert copied[0].markers[0].scale.x == 12.0


def test_replayed_topics_follow_the_namespace_of_the_odometry(tmp_path, capsys):
    records = [(f'/auv7{topic}', msg, t_ns) for topic, msg, t_ns in _straight_run(n=20)]
    bag = _write(tmp_path / 'in', records)
    rc, _, err = _run(capsys, bag, '--out', tmp_path / 'out')
    assert rc == 0, err
    assert {t for t, _, _ in _OutReader(tmp_path / 'out').rows} == {
        '/auv7/guidance/course', '/auv7/guidance/turn_rate', '/auv7/guidance/gradient',
        '/auv7/guidance/cmd_vel'}


def test_min_clearance_to_the_moving_ground_truth(tmp_path):
    """sim/truth at 1 Hz: a circle r = 5 m moving north at 1 m/s; the vehicle runs east, 2 m/s."""
    records = _straight_run(goal=(300.0, 0.0), n=1200)
    for k in range(60):
        t_ns = k * 1000 * MS
        records.append(('/sim/truth', B.marker_array_msg(
            t_ns, 'map', [{'id': 1, 'x': 100.0, 'y': -20.0 + 1.0 * k, 'radius': 5.0}],
            ns='truth'), t_ns + 500))
    bag = _write(tmp_path / 'truth', records)
    with B.BagReader(bag) as reader:
        assert reader.topics['truth'] == '/sim/truth'
        result = R.replay(reader, SessionParams())
    doc = R.summary(result, SessionParams(), str(bag))
    expected = min(math.hypot(s.x_m - 100.0, 20.0 - s.odom_stamp_ns * 1e-9) - 5.0
                   for s in result.steps if s.odom_stamp_ns >= 1000 * MS)
    assert doc['min_clearance_truth'] == pytest.approx(expected, abs=1e-9)
    assert doc['min_clearance'] is None  # the sonar saw nothing: no obstacle as seen


def test_summary_and_plot(tmp_path, capsys):
    records = _straight_run(goal=(300.0, 0.0), y0_m=2.0, n=600,
                            obstacles=[{'id': 1, 'x': 40.0, 'y': 0.0, 'radius': 10.0}])
    bag = _write(tmp_path / 'in', records)
    rc, _, err = _run(capsys, bag, '--summary', tmp_path / 'sub' / 's.json', '--plot',
                      tmp_path / 'p.png', '--method', 'geometric_2005')
    assert rc == 0, err
    doc = json.loads((tmp_path / 'sub' / 's.json').read_text())
    # The run starts 40 m before a circle r = 10 m: R = 21.6 m, so the vehicle is in sector 1
    # and then crosses the zone (it does not steer in a bag): time inside > 0.
    assert doc['method'] == 'geometric_2005'
    assert doc['sector_occupancy']['1'] > 0.0 and doc['time_inside_safety_zone_s'] > 0.0
    # It runs along y = 2 m through the circle: the smallest clearance is 2 - 10 = -8 m (the
    # ticks sample x every 0.2 m, so at worst hypot(0.1, 2) - 10).
    assert -8.0 <= doc['min_clearance'] <= math.hypot(0.1, 2.0) - 10.0 + 1e-12
    assert 0.0 < doc['max_abs_turn_rate'] <= 0.1
    assert doc['min_clearance_truth'] is None  # no sim/truth in this bag
    assert (tmp_path / 'p.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


# -- --compare against a node-like recording ---------------------------------------------------

def _node_like_recording(params, *, phase_ns=49_900_000, duration_s=30.0, t0_ns=0):
    """
    Simulate the node and the recorder with their own timing and write what a recorder logs.

    Odometry at 20 Hz (published at t, logged at t + 0.1 ms, received by the node at
    t + 0.2 ms; from 20 s to 24 s the recorder logs it 2 s late), sonar obstacles at 2 Hz (one
    moving), a current; the node ticks at ``phase_ns`` + k / rate_hz on the GuidanceSession and
    its outputs are logged 0.3 ms later. With a phase just before an odometry publication, a
    newer odometry sample is logged before the gradient computed on the older one. All times
    start at ``t0_ns`` (0: sim time; ~1.7e18: wall-clock stamps of a vehicle).
    """
    events = []  # (node receive time ns, kind, message, recorder log time ns, topic)
    events.append((t0_ns, 'goal', B.pose_stamped_msg(t0_ns, 'map', 250.0, 0.0), t0_ns + 100_000,
                   '/goal_pose'))
    events.append((t0_ns + 300_000, 'current', B.twist_stamped_msg(t0_ns, 'map', 0.1, -0.2),
                   t0_ns + 250_000, '/current'))
    end_ns = int(duration_s * 1e9)
    for t_ns in range(0, end_ns, 50 * MS):
        t_s = t_ns * 1e-9
        odom = B.odometry_msg(t0_ns + t_ns, 2.0 * t_s, 1.0 + 0.05 * t_s, 0.02, 2.0, 0.1)
        backlog_ns = 2_000 * MS if 20.0 <= t_s < 24.0 else 0  # the recorder falls behind
        events.append((t0_ns + t_ns + 200_000, 'odom', odom,
                       t0_ns + t_ns + 100_000 + backlog_ns, '/odom'))
    # Sonar scans 10 ms before an odometry sample: the node ticks on the older sample with the
    # newer scan already received (stamped after the sample it uses).
    for t_ns in range(240 * MS, end_ns, 500 * MS):
        t_s = t_ns * 1e-9
        obs = [{'id': 1, 'x': 60.0, 'y': -2.0, 'radius': 6.0},
               {'id': 2, 'x': 95.0 - 0.5 * t_s, 'y': 12.0, 'a': 9.0, 'b': 5.0, 'yaw': 0.3}]
        events.append((t0_ns + t_ns + 400_000, 'obstacles',
                       B.marker_array_msg(t0_ns + t_ns, 'map', obs), t0_ns + t_ns + 350_000,
                       '/obstacles'))
    events.sort(key=lambda e: e[0])
    session = GuidanceSession(params)
    period_ns = int(round(1e9 / params.rate_hz))
    records = [(e[4], e[2], e[3]) for e in events]
    i = 0
    for tick_ns in range(t0_ns + phase_ns, t0_ns + end_ns, period_ns):
        while i < len(events) and events[i][0] <= tick_ns:
            _, kind, msg, _, _ = events[i]
            getattr(session, f'on_{kind}')(msg, events[i][0] * 1e-9)
            i += 1
        res = session.tick(tick_ns * 1e-9)
        if res.output is None:
            continue
        out, odom = res.output, session.odom
        stamp = int(round(res.odom_stamp_s * 1e9))  # the node's float round trip
        wz = cmd_vel_turn_rate(out.course_rad, odom.yaw_rad, out.turn_rate_radps,
                               params.heading_gain_per_s, params.guidance.max_turn_rate_radps)
        log_ns = tick_ns + 300_000
        records += [
            ('/guidance/course', B.float64_msg(out.course_rad), log_ns),
            ('/guidance/turn_rate', B.float64_msg(out.turn_rate_radps), log_ns + 10_000),
            ('/guidance/gradient', B.vector3_stamped_msg(stamp, 'map', *out.gradient_xy),
             log_ns + 20_000),
            ('/guidance/cmd_vel', B.twist_stamped_msg(
                stamp, 'base_link', params.guidance.cruise_speed_mps, 0.0, wz), log_ns + 30_000),
        ]
    return records


def _params_file(path, section, **values):
    lines = [f'{section}:', '  ros__parameters:']
    lines += [f'    {k}: {v!r}' if isinstance(v, str) else f'    {k}: {v}'
              for k, v in values.items()]
    path.write_text('\n'.join(lines) + '\n')
    return path


def test_compare_passes_on_a_node_like_recording_and_a_perturbed_parameter_fails(
        tmp_path, capsys):
    params = SessionParams(guidance=GuidanceParams(method='geometric_2005', vehicle_length_m=4.0,
                                                   max_turn_rate_radps=0.15))
    bag = _write(tmp_path / 'rec', _node_like_recording(params))
    good = _params_file(tmp_path / 'good.yaml', '/**', method='geometric_2005',
                        vehicle_length=4.0, max_turn_rate=0.15)
    rc, out, err = _run(capsys, bag, '--params', good, '--compare', '--tolerance', '1e-12')
    assert rc == C.EXIT_OK, out + err
    assert 'compare PASSED' in out and '0 without' not in out
    assert 'BEYOND' not in out
    # The replay is the node's step for the same odometry sample: equal to the last bit.
    with B.BagReader(bag) as reader:
        cmp_params = R.session_params(R.parameters_from_yaml(str(good)))
        cmp = R.compare(reader, cmp_params)
    assert cmp.recorded == cmp.matched > 250 and cmp.unmatched == 0 and not cmp.missing
    assert cmp.reordered > 0  # scans stamped after the sample the node used were needed
    with B.BagReader(bag) as reader:  # without that window the same bag does not compare
        assert not R.compare(reader, cmp_params, window_s=0.0).passed
    assert all(d.value == 0.0 for d in cmp.worst.values())
    assert set(cmp.worst) == {'course', 'turn_rate', 'gradient', 'cmd_vel'}

    bad = _params_file(tmp_path / 'bad.yaml', 'guidance_node', method='geometric_2005',
                       vehicle_length=4.0, max_turn_rate=0.15, safety_factor=3.0)
    rc, out, err = _run(capsys, bag, '--params', bad, '--compare')
    assert rc == C.EXIT_COMPARE_FAILED
    assert 'compare FAILED' in out and 'BEYOND TOLERANCE' in out
    # --method overrides the file: a different method fails too.
    rc, out, _ = _run(capsys, bag, '--params', good, '--method', 'geometric', '--compare')
    assert rc == C.EXIT_COMPARE_FAILED


def test_compare_on_wall_clock_stamps_of_a_vehicle(tmp_path):
    """Epoch stamps (~1.7e9 s): float seconds in the node lose nanoseconds, alignment holds."""
    params = SessionParams()
    bag = _write(tmp_path / 'rec', _node_like_recording(params, duration_s=8.0,
                                                        t0_ns=1_765_432_101_234_567_891))
    with B.BagReader(bag) as reader:
        cmp = R.compare(reader, params)
        result = R.replay(reader, params)
    assert cmp.passed and cmp.matched == cmp.recorded > 70 and cmp.unmatched == 0
    assert len(result.steps) > 70 and result.states == {'ok': result.ticks}


def test_compare_without_recorded_outputs_is_an_error(tmp_path, capsys):
    bag = _write(tmp_path / 'in', _straight_run(n=10))
    rc, out, err = _run(capsys, bag, '--compare')
    assert rc == C.EXIT_ERROR and 'no recorded guidance/gradient' in err
    assert len(err.strip().splitlines()) == 1


# -- parameters files --------------------------------------------------------------------------

def test_params_file_forms_and_errors(tmp_path, capsys):
    ns_file = _params_file(tmp_path / 'ns.yaml', '/auv1/guidance_node', safety_factor=1.5,
                           rate_hz=5, world_frame='map', use_sim_time=True)
    values = R.parameters_from_yaml(str(ns_file))
    assert values == {'safety_factor': 1.5, 'rate_hz': 5, 'world_frame': 'map'}
    params = R.session_params(values)
    assert params.rate_hz == 5.0 and params.guidance.safety_factor == 1.5
    both = tmp_path / 'both.yaml'
    both.write_text('/**:\n  ros__parameters:\n    safety_factor: 1.0\n    rate_hz: 4.0\n'
                    'guidance_node:\n  ros__parameters:\n    safety_factor: 3.0\n')
    assert R.parameters_from_yaml(str(both)) == {'safety_factor': 3.0, 'rate_hz': 4.0}
    bag = _write(tmp_path / 'in', _straight_run(n=10))
    cases = [
        (_params_file(tmp_path / 'u.yaml', 'guidance_node', safty_factor=1.0),
         "unknown guidance_node parameter 'safty_factor'"),
        (_params_file(tmp_path / 'v.yaml', 'guidance_node', rate_hz=-1.0), 'rate_hz'),
        (_params_file(tmp_path / 't.yaml', 'guidance_node', method=3), 'method must be str'),
        (_params_file(tmp_path / 'o.yaml', 'other_node', rate_hz=1.0), 'no "guidance_node:"'),
        (tmp_path / 'missing.yaml', 'no such file'),
    ]
    (tmp_path / 'bad.yaml').write_text('guidance_node: [\n')
    cases.append((tmp_path / 'bad.yaml', 'invalid YAML'))
    for path, reason in cases:
        rc, out, err = _run(capsys, bag, '--params', path)
        assert rc == C.EXIT_ERROR and reason in err, err
        assert len(err.strip().splitlines()) == 1


def test_the_nodes_own_params_file_is_understood_completely():
    """config/guidance.yaml lists every node parameter: replay must know each one (no drift)."""
    values = R.parameters_from_yaml(str(REPO / 'config' / 'guidance.yaml'))
    assert set(values) == set(R.NODE_PARAMETERS)
    assert R.session_params(values) == SessionParams()  # the file holds the node's defaults


# -- errors ------------------------------------------------------------------------------------

def _chunk_middle(path):
    """Return the file offset of the middle of the first MCAP chunk."""
    from mcap.reader import make_reader
    with open(path, 'rb') as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[0]
    return chunk.chunk_start_offset + chunk.chunk_length // 2


def _error_cases(tmp_path):
    good = _write(tmp_path / 'good', _straight_run(n=40))
    data = next(good.glob('*.mcap')).read_bytes()
    truncated = tmp_path / 'truncated'
    shutil.copytree(good, truncated)
    next(truncated.glob('*.mcap')).write_bytes(data[:len(data) * 2 // 3])
    corrupt = tmp_path / 'corrupt.mcap'
    damaged = bytearray(data)
    middle = _chunk_middle(next(good.glob('*.mcap')))  # inside the compressed message data
    damaged[middle:middle + 40] = b'\x00' * 40
    corrupt.write_bytes(bytes(damaged))
    no_odom = _write(tmp_path / 'no_odom', [r for r in _straight_run(n=5) if r[0] != '/odom'])
    wrong = _write(tmp_path / 'wrong', [('/odom', B.float64_msg(1.0), 1)])
    return [
        (tmp_path / 'does_not_exist', 'no such file or directory'),
        (truncated, 'cannot read bag'),
        (corrupt, 'corrupt.mcap'),
        (no_odom, 'no odometry topic'),
        (wrong, 'expected nav_msgs/msg/Odometry'),
    ]


def test_bad_bags_give_one_clear_line_and_leave_no_output(tmp_path, capsys):
    work = tmp_path / 'bags'
    work.mkdir()
    outdir = tmp_path / 'results'
    outdir.mkdir()
    for bag, reason in _error_cases(work):
        rc, out, err = _run(capsys, bag, '--out', outdir / 'bag', '--summary',
                            outdir / 's.json', '--plot', outdir / 'p.png', '--compare')
        assert rc == C.EXIT_ERROR, (bag, out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('replay: error: ') and reason in lines[0]
        assert list(outdir.iterdir()) == [], bag  # nothing half-written, no temporary files


def test_existing_out_dir_and_bad_flags_are_refused(tmp_path, capsys):
    bag = _write(tmp_path / 'in', _straight_run(n=10))
    (tmp_path / 'taken').mkdir()
    rc, _, err = _run(capsys, bag, '--out', tmp_path / 'taken')
    assert rc == C.EXIT_ERROR and 'exists already' in err
    rc, _, err = _run(capsys, bag, '--tolerance', 'nan')
    assert rc == C.EXIT_ERROR and '--tolerance' in err
    rc, _, err = _run(capsys, bag, '--with-inputs')
    assert rc == C.EXIT_ERROR and 'needs --out' in err
    rc, _, err = _run(capsys, bag, '--method', 'magic')
    assert rc == C.EXIT_ERROR and len(err.strip().splitlines()) == 1
    rc, out, _ = _run(capsys, '--help')
    assert rc == 0 and '--compare' in out and '--odom-topic' in out


# -- the shipped bags --------------------------------------------------------------------------

def _shipped_bags():
    return sorted(p.parent for p in BAGS.glob('*/metadata.yaml'))


def test_at_least_three_bags_are_shipped_and_small():
    bags = _shipped_bags()
    assert len(bags) >= 3, f'bags/ holds {len(bags)} bags'
    size = sum(f.stat().st_size for b in bags for f in b.rglob('*') if f.is_file())
    assert size < 10 * 1024 * 1024


@pytest.mark.parametrize('bag', _shipped_bags(), ids=lambda p: p.name)
def test_shipped_bag_replays_within_tolerance_with_compare(bag, capsys):
    params = bag.parent / f'{bag.name}.params.yaml'
    argv = [bag, '--compare', '--no-progress'] + (['--params', params] if params.is_file()
                                                  else [])
    rc, out, err = _run(capsys, *argv)
    assert rc == C.EXIT_OK, out + err
    assert 'compare PASSED' in out


@pytest.mark.parametrize('bag', _shipped_bags()[:1], ids=lambda p: p.name)
def test_shipped_bag_fails_compare_with_a_perturbed_safety_factor(bag, tmp_path, capsys):
    params = bag.parent / f'{bag.name}.params.yaml'
    values = R.parameters_from_yaml(str(params)) if params.is_file() else {}
    values['safety_factor'] = float(values.get('safety_factor', 2.0)) + 1.0
    perturbed = _params_file(tmp_path / 'p.yaml', 'guidance_node', **values)
    rc, out, err = _run(capsys, bag, '--params', perturbed, '--compare', '--no-progress')
    assert rc == C.EXIT_COMPARE_FAILED, out + err
    assert 'BEYOND TOLERANCE' in out


def test_angle_helpers_are_wrapped():
    assert wrap_angle(3.0 * math.pi) == pytest.approx(math.pi)
