"""Perception stage 1: LaserScan / PointCloud2 validation, gating, placement in the world."""

import math
import struct

from deepc_avoidance.adapters import Rejected
from deepc_avoidance.perception.returns import (gate_returns, Mount, points_from_cloud_msg,
                                                points_to_world, PoseHistory, scan_from_msg,
                                                scan_to_world)
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from ros_helpers import stamp
from sensor_msgs.msg import LaserScan, PointCloud2, PointField


def laser(ranges, *, frame='sonar_link', t_s=10.0, angle_min=-0.5, inc=0.01, time_inc=0.0,
          range_min=0.5, range_max=150.0, intensities=()) -> LaserScan:
    """Build a LaserScan."""
    msg = LaserScan()
    msg.header.stamp = stamp(t_s)
    msg.header.frame_id = frame
    msg.angle_min = float(angle_min)
    msg.angle_max = float(angle_min + inc * (len(ranges) - 1))
    msg.angle_increment = float(inc)
    msg.time_increment = float(time_inc)
    msg.range_min = float(range_min)
    msg.range_max = float(range_max)
    msg.ranges = [float(r) for r in ranges]
    msg.intensities = [float(i) for i in intensities]
    return msg


def cloud(points, *, frame='sonar_link', t_s=10.0, fields=('x', 'y', 'z', 'intensity'),
          datatype=PointField.FLOAT32, point_step=None, big_endian=False) -> PointCloud2:
    """Build a PointCloud2 with the given float fields packed in order (+4 pad bytes)."""
    size = 4 if datatype == PointField.FLOAT32 else 8
    step = point_step or size * len(fields) + 4
    msg = PointCloud2()
    msg.header.stamp = stamp(t_s)
    msg.header.frame_id = frame
    msg.height, msg.width = 1, len(points)
    msg.fields = [PointField(name=n, offset=i * size, datatype=datatype, count=1)
                  for i, n in enumerate(fields)]
    msg.is_bigendian = big_endian
    msg.point_step = step
    msg.row_step = step * len(points)
    fmt = ('>' if big_endian else '<') + ('f' if size == 4 else 'd') * len(fields)
    data = b''.join(struct.pack(fmt, *p[:len(fields)]) + b'\0' * (step - size * len(fields))
                    for p in points)
    msg.data = data
    return msg


def frames():
    return {'world_frame': 'map', 'base_frame': 'base_link', 'sonar_frame': 'sonar_link'}


def test_valid_scan_is_converted_with_its_fields():
    scan = scan_from_msg(laser([10.0, math.inf, 20.0], intensities=[1, 0, 2], time_inc=0.1),
                         **frames())
    assert scan.frame == 'sonar' and scan.stamp_s == pytest.approx(10.0)
    assert scan.angles == pytest.approx([-0.5, -0.49, -0.48])
    assert scan.times == pytest.approx([10.0, 10.1, 10.2])
    assert list(scan.intensities) == [1.0, 0.0, 2.0]
    assert scan_from_msg(laser([1.0], frame='/base_link'), **frames()).frame == 'body'
    assert scan_from_msg(laser([1.0], frame='map'), **frames()).frame == 'world'


@pytest.mark.parametrize('kwargs, reason', [
    ({'frame': 'camera'}, 'unknown_frame'),
    ({'frame': ''}, 'unknown_frame'),
    ({'inc': 0.0}, 'bad_angle_increment'),
    ({'inc': math.nan}, 'bad_angle_increment'),
    ({'inc': math.inf}, 'bad_angle_increment'),
    ({'angle_min': math.nan}, 'bad_angle'),
    ({'range_max': 0.0}, 'bad_range_limits'),
    ({'range_max': -5.0}, 'bad_range_limits'),
    ({'range_min': 20.0, 'range_max': 10.0}, 'bad_range_limits'),
    ({'range_max': math.nan}, 'bad_range_limits'),
    ({'intensities': [1.0, 2.0]}, 'bad_lengths'),
    ({'time_inc': -0.1}, 'bad_time_increment'),
    ({'time_inc': math.nan}, 'bad_time_increment'),
    ({'time_inc': 100.0}, 'bad_time_increment'),
])
def test_every_bad_scan_is_rejected_with_its_reason(kwargs, reason):
    with pytest.raises(Rejected) as info:
        scan_from_msg(laser([10.0, 11.0, 12.0], **kwargs), **frames())
    assert info.value.reason == reason


def test_huge_and_malformed_scans_are_rejected():
    with pytest.raises(Rejected) as info:
        scan_from_msg(laser([1.0] * 50), max_beams=10, **frames())
    assert info.value.reason == 'too_many_beams'
    with pytest.raises(Rejected) as info:
        scan_from_msg(object(), **frames())
    assert info.value.reason == 'malformed'


def test_gating_follows_rep117_and_the_limits():
    ranges = [math.inf, -math.inf, math.nan, 0.2, 0.8, 5.0, 149.0, 151.0, 60.0]
    scan = scan_from_msg(laser(ranges, intensities=[1, 1, 1, 1, 1, 1, 1, 1, 0.1]), **frames())
    assert list(gate_returns(scan)) == [4, 5, 6, 8]          # within [range_min, range_max]
    assert list(gate_returns(scan, min_range_m=1.0, max_range_m=100.0)) == [5, 8]
    assert list(gate_returns(scan, min_intensity=0.5)) == [4, 5, 6]


def test_pose_history_interpolates_position_and_yaw_the_short_way_round():
    poses = PoseHistory(max_gap_s=0.5)
    poses.push(0.0, 0.0, 0.0, math.pi - 0.1)
    poses.push(1.0, 10.0, 0.0, -math.pi + 0.1)             # crossed +-pi: 0.2 rad CCW
    x, y, yaw = poses.interpolate(np.array([0.5, 0.25]))
    assert x == pytest.approx([5.0, 2.5])
    assert math.cos(yaw[0]) == pytest.approx(-1.0)
    assert math.sin(yaw[0]) == pytest.approx(0.0, abs=1e-9)
    assert poses.interpolate(np.array([1.4])) is not None   # within max_gap of the last
    assert poses.interpolate(np.array([1.6])) is None
    assert poses.interpolate(np.array([-0.6])) is None
    assert PoseHistory().interpolate(np.array([0.0])) is None


def test_each_beam_is_placed_with_the_pose_at_its_own_time_and_the_mount():
    # vehicle heading north at 2 m/s; sonar 2.5 m ahead, turned 90 deg to port (looks west)
    poses = PoseHistory()
    poses.push(0.0, 0.0, 0.0, math.pi / 2)
    poses.push(10.0, 0.0, 20.0, math.pi / 2)
    scan = scan_from_msg(laser([10.0, 10.0, 10.0], t_s=1.0, angle_min=0.0, inc=0.001,
                               time_inc=1.0), **frames())
    mount = Mount(2.5, 0.0, math.pi / 2)
    ret = scan_to_world(scan, np.array([0, 2]), poses, mount)
    # beam 0 at t = 1: vehicle at (0, 2), sonar at (0, 4.5), looking west -> (-10, 4.5)
    assert ret.xy[0] == pytest.approx([-10.0, 4.5], abs=1e-9)
    # beam 2 at t = 3: vehicle at (0, 6) -> (-10, 8.5) (bearing 0.002 rad more)
    assert ret.xy[1] == pytest.approx([-10.0 * math.cos(0.002), 8.5 - 10 * math.sin(0.002)],
                                      abs=1e-9)
    assert ret.times == pytest.approx([1.0, 3.0])
    assert ret.origin[1] == pytest.approx([0.0, 8.5])
    # a body-frame scan ignores the mount, a world-frame scan needs no odometry
    body = scan_from_msg(laser([10.0], t_s=1.0, angle_min=0.0, frame='base_link'), **frames())
    assert scan_to_world(body, np.array([0]), poses, mount).xy[0] == pytest.approx([0.0, 12.0])
    world = scan_from_msg(laser([10.0], angle_min=0.0, frame='map'), **frames())
    assert scan_to_world(world, np.array([0]), None, mount).xy[0] == pytest.approx([10.0, 0.0])
    # no odometry at the beam times: None (the pipeline counts no_odom_at_stamp)
    late = scan_from_msg(laser([10.0], t_s=50.0), **frames())
    assert scan_to_world(late, np.array([0]), poses, mount) is None


def test_point_cloud_with_any_layout_is_read():
    pts = [(10.0, 1.0, 0.0, 5.0), (20.0, -2.0, 0.0, 7.0), (math.nan, 0.0, 0.0, 1.0)]
    for kwargs in ({}, {'big_endian': True}, {'datatype': PointField.FLOAT64},
                   {'fields': ('y', 'x'), 'point_step': 16}):
        msg = cloud([p if kwargs.get('fields') is None else (p[1], p[0]) for p in pts],
                    **kwargs)
        points = points_from_cloud_msg(msg, **frames())
        assert points.xy.tolist() == [[10.0, 1.0], [20.0, -2.0]]    # NaN point dropped
        if kwargs.get('fields') is None:
            assert points.intensities.tolist() == [5.0, 7.0]
        else:
            assert points.intensities is None
    poses = PoseHistory()
    poses.push(10.0, 100.0, 0.0, math.pi / 2)
    world = points_to_world(points_from_cloud_msg(cloud(pts), **frames()), poses,
                            Mount(2.5, 0.0, 0.0))
    assert world.xy[0] == pytest.approx([99.0, 12.5])     # sonar at (100, 2.5) looking north
    assert world.ranges[0] == pytest.approx(math.hypot(10.0, 1.0))


@pytest.mark.parametrize('mutate, reason', [
    (lambda m: setattr(m, 'fields', [f for f in m.fields if f.name != 'y']), 'no_xy_fields'),
    (lambda m: setattr(m, 'fields', []), 'no_xy_fields'),
    (lambda m: setattr(m.fields[0], 'datatype', PointField.UINT8), 'bad_field_type'),
    (lambda m: setattr(m, 'point_step', 8), 'bad_point_step'),
    (lambda m: setattr(m, 'point_step', 0), 'bad_point_step'),
    (lambda m: setattr(m, 'row_step', m.row_step + 1), 'bad_row_step'),
    (lambda m: setattr(m, 'data', bytes(m.data)[:-3]), 'bad_data_size'),
    (lambda m: setattr(m, 'width', m.width + 1), 'bad_row_step'),
    (lambda m: setattr(m.header, 'frame_id', 'camera'), 'unknown_frame'),
])
def test_every_bad_point_cloud_is_rejected_with_its_reason(mutate, reason):
    msg = cloud([(1.0, 2.0, 0.0, 1.0), (3.0, 4.0, 0.0, 1.0)])
    mutate(msg)
    with pytest.raises(Rejected) as info:
        points_from_cloud_msg(msg, **frames())
    assert info.value.reason == reason


def test_huge_point_cloud_is_rejected():
    msg = cloud([(1.0, 2.0, 0.0, 1.0)] * 20)
    with pytest.raises(Rejected) as info:
        points_from_cloud_msg(msg, max_points=10, **frames())
    assert info.value.reason == 'too_many_points'


@settings(max_examples=80, deadline=None, derandomize=True)
@given(st.binary(max_size=200), st.integers(-2, 40), st.integers(-2, 12), st.integers(-50, 500),
       st.integers(0, 12), st.integers(0, 12), st.booleans())
def test_any_point_cloud_is_read_or_rejected_never_crashes(data, width, step, row_step,
                                                           x_off, y_off, big_endian):
    msg = cloud([])
    msg.fields = [PointField(name='x', offset=x_off, datatype=PointField.FLOAT32, count=1),
                  PointField(name='y', offset=y_off, datatype=PointField.FLOAT32, count=1)]
    msg.height, msg.is_bigendian = 1, big_endian
    try:
        msg.width, msg.point_step, msg.row_step = width, step, row_step
    except (AssertionError, ValueError):
        return                                   # the message type itself refuses it
    msg.data = data
    try:
        points = points_from_cloud_msg(msg, **frames())
    except Rejected:
        return
    assert np.all(np.isfinite(points.xy)) and points.xy.shape[1] == 2


def test_point_clouds_of_a_rock_become_a_confirmed_track():
    from deepc_avoidance.perception.pipeline import PerceptionParams, SonarPerception
    perception = SonarPerception(PerceptionParams(mount=Mount(2.5, 0.0, 0.0)))
    perception.poses.push(0.0, 10.0, 0.0, 0.0)
    perception.poses.push(20.0, 10.0, 0.0, 0.0)
    phi = np.linspace(math.pi - 1.2, math.pi + 1.2, 15)   # the near arc of a 5 m rock
    arc = [(40.0 + 5.0 * math.cos(a), 5.0 * math.sin(a), 0.0, 1.0) for a in phi]
    for k in range(4):
        result = perception.on_cloud_msg(cloud(arc, t_s=1.0 + 0.5 * k))
        assert result is not None and len(result.clusters) == 1
    (track,) = perception.confirmed()
    # sonar frame: sonar at (12.5, 0) in the world
    assert (track.x_m, track.y_m) == (pytest.approx(52.5, abs=0.6), pytest.approx(0.0, abs=0.6))
    assert perception.on_cloud_msg(cloud(arc, frame='camera')) is None
    assert perception.rejected['unknown_frame'] == 1
