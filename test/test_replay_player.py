"""Tests of deepc_avoidance.replay.player and summary: setpoints, determinism, --out, truth."""

import json
import math
import shutil

import bag_helpers as H
from deepc_avoidance import bag as B
from deepc_avoidance import replay as R
from deepc_avoidance.session import SessionParams
import pytest
from replay_helpers import MS, OutReader, run_cli, straight_run, write_bag
from rosbags.rosbag2 import StoragePlugin, Writer


def test_free_space_course_points_at_the_goal_with_zero_turn_rate(tmp_path):
    goal = (300.0, 50.0)
    path = write_bag(tmp_path / 'free', straight_run(goal=goal))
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
    records = straight_run(goal=(300.0, 0.0), y0_m=4.0,
                           obstacles=[{'id': 1, 'x': cx_m, 'y': 0.0, 'radius': r_m}])
    bag = write_bag(tmp_path / 'circle', records)
    rc, out, err = run_cli(capsys, bag, '--method', 'geometric_2005', '--out', tmp_path / 'out')
    assert rc == 0, err
    rows = OutReader(tmp_path / 'out').rows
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
    records = straight_run(obstacles=[ellipse])
    mcap_dir = write_bag(tmp_path / 'mcap', records)
    sqlite_dir = write_bag(tmp_path / 'sqlite', records, StoragePlugin.SQLITE3)
    bare = tmp_path / 'bare.mcap'
    shutil.copy(next((tmp_path / 'mcap').glob('*.mcap')), bare)
    results = []
    for path in (mcap_dir, sqlite_dir, bare):
        with B.BagReader(path) as reader:
            results.append(R.replay(reader, SessionParams()).steps)
    assert results[0] and results[0] == results[1] == results[2]


def test_two_replays_are_identical_bit_for_bit(tmp_path, capsys):
    records = straight_run(goal=(300.0, 0.0), y0_m=3.0,
                           obstacles=[{'id': 1, 'x': 100.0, 'y': 0.0, 'radius': 8.0},
                                      {'id': 2, 'x': 130.0, 'y': 15.0, 'radius': 8.0}])
    bag = write_bag(tmp_path / 'in', records)
    for k in (1, 2):
        rc, _, err = run_cli(capsys, bag, '--out', tmp_path / f'out{k}', '--with-inputs',
                             '--summary', tmp_path / f's{k}.json', '--no-progress')
        assert rc == 0, err
    one, two = OutReader(tmp_path / 'out1').raw, OutReader(tmp_path / 'out2').raw
    assert len(one) > 200 and one == two
    one, two = (json.loads((tmp_path / f's{k}.json').read_text()) for k in (1, 2))  # noqa
    for doc in (one, two):
        doc.pop('wall_time_s'), doc.pop('speed_x')
    assert one == two
    assert one['setpoints'] > 40 and one['min_clearance'] is not None
    assert sum(one['sector_occupancy'].values()) == pytest.approx(1.0)


def test_out_with_inputs_holds_inputs_and_the_four_guidance_topics(tmp_path, capsys):
    bag = write_bag(tmp_path / 'in', straight_run(n=30))
    rc, _, err = run_cli(capsys, bag, '--out', tmp_path / 'out', '--with-inputs')
    assert rc == 0, err
    rows = OutReader(tmp_path / 'out').rows
    topics = {t for t, _, _ in rows}
    assert topics == {'/odom', '/goal_pose', '/guidance/course', '/guidance/turn_rate',
                      '/guidance/gradient', '/guidance/cmd_vel'}
    odom_x = {B.stamp_ns(m.header.stamp): m.pose.pose.position.x
              for t, _, m in rows if t == '/odom'}
    n_cmd = 0
    for topic, t_ns, m in rows:
        if topic == '/guidance/gradient':
            assert B.stamp_ns(m.header.stamp) in odom_x
            assert math.hypot(m.vector.x, m.vector.y) == pytest.approx(1.0)
        if topic == '/guidance/cmd_vel':
            assert m.header.frame_id == 'base_link' and m.twist.linear.x == 2.0
            # Free water, heading 0 along y = 0, goal (300, 50): the course is the goal ray
            # (r = 0 on it), so angular.z = clamp(0.5 * atan2(50, 300 - x), +-0.1): about
            # 0.083 rad/s here, below the clamp, so a wrong gain or feed-forward shows.
            x = odom_x[B.stamp_ns(m.header.stamp)]
            expected = 0.5 * math.atan2(50.0, 300.0 - x)
            assert expected < 0.1
            assert m.twist.angular.z == pytest.approx(expected, abs=1e-9)
            n_cmd += 1
    assert n_cmd >= 14                     # 30 odometry samples = 1.45 s at 10 Hz ticks
    # The bag opens in one piece for Foxglove: the output directory is a plain rosbag2 MCAP.
    assert sorted(p.name for p in (tmp_path / 'out').iterdir()) == ['metadata.yaml', 'out.mcap']


def test_inputs_of_an_older_distro_are_copied_with_their_own_definitions(tmp_path, capsys):
    """A Galactic bag: its Marker has fewer fields than Jazzy's; the copy must stay readable."""
    from rosbags.typesys import get_typestore, Stores
    older = get_typestore(Stores.ROS2_GALACTIC)
    assert 'texture' not in [n for n, _ in older.fielddefs['visualization_msgs/msg/Marker'][1]]
    jazzy_markers = H.marker_array_msg(0, 'map', [{'id': 4, 'x': 50.0, 'y': 3.0, 'radius': 6.0}])
    marker = jazzy_markers.markers[0]
    names = [n for n, _ in older.fielddefs['visualization_msgs/msg/Marker'][1]]
    fields = {n: getattr(marker, n) for n in names}
    old_marker = older.types['visualization_msgs/msg/Marker'](**fields)
    old_array = older.types['visualization_msgs/msg/MarkerArray'](markers=[old_marker])
    records = straight_run(n=20)
    conns = {}
    with Writer(tmp_path / 'old', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, msg, t_ns in records + [('/obstacles', old_array, 50)]:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=older)
            writer.write(conns[topic], t_ns, older.serialize_cdr(msg, msg.__msgtype__))
    rc, _, err = run_cli(capsys, tmp_path / 'old', '--out', tmp_path / 'out', '--with-inputs',
                         '--summary', tmp_path / 's.json')
    assert rc == 0, err
    assert json.loads((tmp_path / 's.json').read_text())['min_clearance'] is not None
    copied = [m for t, _, m in OutReader(tmp_path / 'out').rows if t == '/obstacles']
    assert len(copied) == 1 and copied[0].markers[0].pose.position.x == 50.0
    assert copied[0].markers[0].scale.x == 12.0


def test_replayed_topics_follow_the_namespace_of_the_odometry(tmp_path, capsys):
    records = [(f'/auv7{topic}', msg, t_ns) for topic, msg, t_ns in straight_run(n=20)]
    bag = write_bag(tmp_path / 'in', records)
    rc, _, err = run_cli(capsys, bag, '--out', tmp_path / 'out')
    assert rc == 0, err
    assert {t for t, _, _ in OutReader(tmp_path / 'out').rows} == {
        '/auv7/guidance/course', '/auv7/guidance/turn_rate', '/auv7/guidance/gradient',
        '/auv7/guidance/cmd_vel'}


def test_min_clearance_to_the_moving_ground_truth(tmp_path):
    """sim/truth at 1 Hz: a circle r = 5 m moving north at 1 m/s; the vehicle runs east, 2 m/s."""
    records = straight_run(goal=(300.0, 0.0), n=1200)
    for k in range(60):
        t_ns = k * 1000 * MS
        records.append(('/sim/truth', H.marker_array_msg(
            t_ns, 'map', [{'id': 1, 'x': 100.0, 'y': -20.0 + 1.0 * k, 'radius': 5.0}],
            ns='truth'), t_ns + 500))
    bag = write_bag(tmp_path / 'truth', records)
    with B.BagReader(bag) as reader:
        assert reader.topics['truth'] == '/sim/truth'
        result = R.replay(reader, SessionParams())
    doc = R.summary(result, SessionParams(), str(bag))
    expected = min(math.hypot(s.x_m - 100.0, 20.0 - s.odom_stamp_ns * 1e-9) - 5.0
                   for s in result.steps if s.odom_stamp_ns >= 1000 * MS)
    assert doc['min_clearance_truth'] == pytest.approx(expected, abs=1e-9)
    assert doc['min_clearance'] is None  # the sonar saw nothing: no obstacle as seen


def test_summary_and_plot(tmp_path, capsys):
    records = straight_run(goal=(300.0, 0.0), y0_m=2.0, n=600,
                           obstacles=[{'id': 1, 'x': 40.0, 'y': 0.0, 'radius': 10.0}])
    bag = write_bag(tmp_path / 'in', records)
    rc, _, err = run_cli(capsys, bag, '--summary', tmp_path / 'sub' / 's.json', '--plot',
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
