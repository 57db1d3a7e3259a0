"""Tests of the message adapters: conversion, frames, and every kind of bad input."""

import math

from deepc_avoidance.adapters import (current_from_msg, goal_from_msg, marker_update_from_msg,
                                      marker_updates_from_msg, MAX_COORDINATE_M, MAX_SIZE_M,
                                      MAX_SPEED_MPS, odom_from_msg, Rejected,
                                      yaw_from_quaternion)
from hypothesis import given, settings, strategies as st
import pytest
from ros_helpers import current_msg, goal_msg, marker, marker_array, odom_msg, to_rosbags
from visualization_msgs.msg import Marker


def reason_of(fn, *args, **kwargs) -> str:
    """Return the rejection reason of a call that must be rejected."""
    with pytest.raises(Rejected) as info:
        fn(*args, **kwargs)
    return info.value.reason


def test_odom_twist_is_rotated_from_body_to_world():
    # Heading north (yaw = pi/2), surge 2 m/s, sway 0.5 m/s (to port = west).
    sample = odom_from_msg(odom_msg(12.5, 3.0, 4.0, math.pi / 2, 2.0, 0.5))
    assert sample.stamp_s == pytest.approx(12.5)
    assert (sample.x_m, sample.y_m) == (3.0, 4.0)
    assert sample.yaw_rad == pytest.approx(math.pi / 2)
    assert sample.vx_mps == pytest.approx(-0.5)
    assert sample.vy_mps == pytest.approx(2.0)


def test_odom_non_unit_quaternion_is_normalised_and_zero_rejected():
    assert odom_from_msg(odom_msg(1.0, yaw_rad=2.5, q_scale=7.0)).yaw_rad == pytest.approx(2.5)
    msg = odom_msg(1.0, yaw_rad=0.3)
    msg.pose.pose.orientation.z = 0.0
    msg.pose.pose.orientation.w = 0.0
    assert reason_of(odom_from_msg, msg) == 'bad_quaternion'


def test_yaw_is_wrapped_to_half_open_interval():
    q = type('Q', (), {'x': 0.0, 'y': 0.0, 'z': 1.0, 'w': 0.0})()
    assert yaw_from_quaternion(q) == pytest.approx(math.pi)


@pytest.mark.parametrize('field', ['x', 'y'])
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_odom_non_finite_is_rejected(field, value):
    msg = odom_msg(1.0)
    setattr(msg.pose.pose.position, field, value)
    assert reason_of(odom_from_msg, msg) == 'nan'
    msg = odom_msg(1.0)
    setattr(msg.twist.twist.linear, field, value)
    assert reason_of(odom_from_msg, msg) == 'nan'


def test_odom_frames():
    assert odom_from_msg(odom_msg(1.0, frame='/map')).x_m == 0.0   # leading slash tolerated
    assert odom_from_msg(odom_msg(1.0, child='')).x_m == 0.0       # empty child = body frame
    assert reason_of(odom_from_msg, odom_msg(1.0, frame='odom')) == 'unknown_frame'
    assert reason_of(odom_from_msg, odom_msg(1.0, frame='')) == 'unknown_frame'
    assert reason_of(odom_from_msg, odom_msg(1.0, child='sonar_link')) == 'unknown_frame'
    custom = odom_from_msg(odom_msg(1.0, frame='world', child='auv'), 'world', 'auv')
    assert custom.stamp_s == 1.0


def test_odom_absurd_values_and_malformed_objects():
    assert reason_of(odom_from_msg, odom_msg(1.0, x_m=1e9)) == 'absurd_position'
    assert reason_of(odom_from_msg, odom_msg(1.0, u_mps=500.0)) == 'absurd_speed'
    assert reason_of(odom_from_msg, object()) == 'malformed'


def test_rosbags_messages_convert_like_rclpy_messages():
    typesys = pytest.importorskip('rosbags.typesys')
    typestore = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    msg = odom_msg(7.25, 1.0, -2.0, 0.7, 1.5, -0.2)
    bag_msg = to_rosbags(msg, typestore)
    assert type(bag_msg).__module__.startswith('rosbags')
    assert odom_from_msg(bag_msg) == odom_from_msg(msg)
    arr = marker_array(marker(3.0, 'sonar', 4, 5.0, 6.0, 8.0, 4.0, yaw_rad=0.4),
                       marker(3.0, 'sonar', 5, size_x_m=0.0))
    assert marker_updates_from_msg(to_rosbags(arr, typestore)) == marker_updates_from_msg(arr)
    goal = goal_msg(1.0, 3.0, 4.0)
    assert goal_from_msg(to_rosbags(goal, typestore)) == goal_from_msg(goal)
    current = current_msg(1.0, 0.1, 0.2)
    assert current_from_msg(to_rosbags(current, typestore)) == current_from_msg(current)


def test_marker_fields():
    update = marker_update_from_msg(marker(2.0, 'sonar', 7, 10.0, -5.0, 8.0, 20.0, yaw_rad=0.5,
                                           lifetime_s=1.5))
    assert update.key == 'sonar/7'
    assert update.action == 'add'
    assert update.frame == 'world'
    assert (update.x_m, update.y_m) == (10.0, -5.0)
    assert update.yaw_rad == pytest.approx(0.5)
    # Semi-axes are half the full extents, kept as given even when scale.y > scale.x.
    assert (update.a_m, update.b_m) == (4.0, 10.0)
    assert update.lifetime_s == pytest.approx(1.5)
    assert marker_update_from_msg(marker(2.0, marker_type=Marker.SPHERE)).action == 'add'
    assert marker_update_from_msg(marker(2.0, frame='base_link')).frame == 'body'
    assert marker_update_from_msg(marker(2.0, action=Marker.MODIFY)).action == 'add'
    assert marker_update_from_msg(marker(2.0, 'a', 3, action=Marker.DELETE)).key == 'a/3'
    assert marker_update_from_msg(marker(2.0, action=Marker.DELETEALL)).action == 'deleteall'


@pytest.mark.parametrize('size_x, size_y, reason', [
    (0.0, 5.0, 'bad_size'), (-3.0, 5.0, 'bad_size'), (5.0, 0.0, 'bad_size'),
    (2.0 * MAX_SIZE_M, 5.0, 'bad_size'), (math.nan, 5.0, 'nan'), (5.0, math.inf, 'nan'),
])
def test_marker_bad_sizes(size_x, size_y, reason):
    assert reason_of(marker_update_from_msg, marker(1.0, size_x_m=size_x,
                                                    size_y_m=size_y)) == reason


def test_marker_other_bad_fields():
    assert reason_of(marker_update_from_msg,
                     marker(1.0, marker_type=Marker.CUBE)) == 'unsupported_type'
    assert reason_of(marker_update_from_msg, marker(1.0, frame='sonar')) == 'unknown_frame'
    m = marker(1.0)
    m.pose.orientation.w = 0.0
    assert reason_of(marker_update_from_msg, m) == 'bad_quaternion'
    m = marker(1.0)
    m.pose.position.x = math.nan
    assert reason_of(marker_update_from_msg, m) == 'nan'
    m = marker(1.0)
    m.lifetime.sec = -5
    assert reason_of(marker_update_from_msg, m) == 'bad_lifetime'
    m = marker(1.0)
    m.action = 7
    assert reason_of(marker_update_from_msg, m) == 'bad_action'


def test_marker_array_keeps_good_markers_and_counts_the_rest():
    msg = marker_array(marker(1.0, marker_id=1), marker(1.0, marker_id=2, size_x_m=-1.0),
                       marker(1.0, marker_id=3, marker_type=Marker.TEXT_VIEW_FACING),
                       marker(1.0, marker_id=4))
    updates, reasons = marker_updates_from_msg(msg)
    assert [u.key for u in updates] == ['sonar/1', 'sonar/4']
    assert sorted(reasons) == ['bad_size', 'unsupported_type']


def test_thousands_of_markers_keep_the_first_n():
    msg = marker_array(*[marker(1.0, marker_id=i, x_m=float(i)) for i in range(6000)])
    updates, reasons = marker_updates_from_msg(msg, max_markers=5000)
    assert len(updates) == 5000
    assert updates[-1].key == 'sonar/4999'
    assert reasons == ['too_many_markers'] * 1000
    assert reason_of(marker_updates_from_msg, object()) == 'malformed'


def test_current_and_goal_frames():
    current = current_from_msg(current_msg(4.0, 0.2, -0.3))
    assert (current.vx_mps, current.vy_mps) == (0.2, -0.3)
    # Body frame: rotate the velocity by the vehicle yaw (pi/2: body x = world y).
    body = current_from_msg(current_msg(4.0, 0.5, 0.0, 'base_link'), body_pose=(1, 2, math.pi / 2))
    assert body.vx_mps == pytest.approx(0.0, abs=1e-12)
    assert body.vy_mps == pytest.approx(0.5)
    assert reason_of(current_from_msg, current_msg(4.0, 0.5, 0.0, 'base_link')) == 'no_odom'
    assert reason_of(current_from_msg, current_msg(4.0, math.nan, 0.0)) == 'nan'
    assert reason_of(current_from_msg, current_msg(4.0, 0.0, 0.0, 'utm')) == 'unknown_frame'
    goal = goal_from_msg(goal_msg(5.0, 600.0, -20.0))
    assert (goal.x_m, goal.y_m, goal.stamp_s) == (600.0, -20.0, 5.0)
    # Body frame: 10 m ahead of a vehicle at (100, 50) heading north.
    ahead = goal_from_msg(goal_msg(5.0, 10.0, 0.0, 'base_link'), body_pose=(100, 50, math.pi / 2))
    assert (ahead.x_m, ahead.y_m) == (pytest.approx(100.0), pytest.approx(60.0))
    assert reason_of(goal_from_msg, goal_msg(5.0, math.inf, 0.0)) == 'nan'
    assert reason_of(goal_from_msg, goal_msg(5.0, 0.0, 0.0, 'odom')) == 'unknown_frame'


_any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
# Half ordinary values, so that the accepted branch is exercised as much as the rejected one.
_mixed_float = st.one_of(st.floats(-1e3, 1e3), _any_float)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(_mixed_float, _mixed_float, _mixed_float, _mixed_float, _mixed_float, _mixed_float,
       _mixed_float)
def test_odom_conversion_is_finite_or_rejected(x, y, qz, qw, u, v, z):
    msg = odom_msg(1.0)
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = qz, qw
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = u, v
    msg.twist.twist.angular.z = z
    try:
        sample = odom_from_msg(msg)
    except Rejected as exc:
        assert exc.reason in ('nan', 'bad_quaternion', 'absurd_position', 'absurd_speed')
        # ... and only with a reason: a good message is never rejected. Each reason is
        # justified by its own fields, whatever the others hold (the checks run in order, so a
        # message with two faults is rejected for the first one found).
        justified = {
            'nan': not all(math.isfinite(f) for f in (x, y, qz, qw, u, v, z)),
            'bad_quaternion': math.hypot(qz, qw) <= 1e-6,
            'absurd_position': any(math.isfinite(f) and abs(f) > MAX_COORDINATE_M
                                   for f in (x, y)),
            'absurd_speed': not math.hypot(u, v) <= MAX_SPEED_MPS,
        }
        assert justified[exc.reason], (exc.reason, x, y, qz, qw, u, v)
        return
    values = (sample.x_m, sample.y_m, sample.yaw_rad, sample.vx_mps, sample.vy_mps)
    assert all(math.isfinite(value) for value in values)
    assert -math.pi < sample.yaw_rad <= math.pi
    # accepted: the values are the message's (yaw of the normalised z-w quaternion)
    assert (sample.x_m, sample.y_m) == (x, y)
    assert math.cos(sample.yaw_rad - 2.0 * math.atan2(qz, qw)) == pytest.approx(1.0)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(_mixed_float, _mixed_float, _mixed_float, _mixed_float, _mixed_float)
def test_marker_conversion_is_finite_or_rejected(x, y, sx, sy, qz):
    m = marker(1.0)
    m.pose.position.x, m.pose.position.y = x, y
    m.scale.x, m.scale.y = sx, sy
    m.pose.orientation.z = qz
    updates, reasons = marker_updates_from_msg(marker_array(m))
    assert len(updates) + len(reasons) == 1
    finite = all(math.isfinite(f) for f in (x, y, sx, sy, qz))
    if finite and max(abs(x), abs(y)) < MAX_COORDINATE_M and 0.0 < min(sx, sy) and \
            max(sx, sy) <= MAX_SIZE_M:
        assert updates, reasons            # a good marker is never rejected
    for u in updates:
        assert all(math.isfinite(value) for value in (u.x_m, u.y_m, u.yaw_rad, u.a_m, u.b_m))
        assert 0.0 < u.a_m <= MAX_SIZE_M / 2 and 0.0 < u.b_m <= MAX_SIZE_M / 2
