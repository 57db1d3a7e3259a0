"""The message builders of the nodes (ros/messages.py): plain values in, messages out, no DDS."""

import math

from deepc_avoidance.ros import messages
from deepc_avoidance.types import GuidanceOutput, SafetyZone
import pytest
from visualization_msgs.msg import Marker


def test_message_builders_never_carry_non_finite_values():
    out = GuidanceOutput((math.nan, 0.0), math.nan, 0.0, 0.0, 0, False, False, None, 1.0)
    stamp = messages.time_from_s(12.5)
    assert (stamp.sec, stamp.nanosec) == (12, 500_000_000)
    assert messages.gradient_msg(out, stamp, 'map') is None
    assert messages.float64(math.inf) is None
    # A NaN course is not a command: cmd_vel_turn_rate gives 0, the message stays finite.
    cmd = messages.cmd_vel_msg(out, 0.0, stamp, 'base_link', 2.0, 0.5, 0.1)
    assert cmd.twist.angular.z == 0.0 and cmd.header.frame_id == 'base_link'
    good = GuidanceOutput((0.0, 1.0), math.pi / 2, 0.02, 0.02, 2, False, False, None, 1.0)
    cmd = messages.cmd_vel_msg(good, math.pi / 2 - 0.1, stamp, 'base_link', 2.0, 0.5, 0.1)
    assert cmd.twist.angular.z == pytest.approx(0.5 * 0.1 + 0.02)
    assert cmd.twist.linear.x == 2.0


def test_zone_markers_draw_ellipses_rings_and_the_nearest_zones_only():
    zone = SafetyZone('s/1', 10.0, 20.0, 30.0, 10.0, 0.5)
    for p in messages.ellipse_points(zone.cx_m, zone.cy_m, zone.a_m, zone.b_m, zone.theta_rad):
        # On the ellipse: ((x', y') in the zone frame) (x'/a)^2 + (y'/b)^2 = 1.
        dx, dy = p.x - 10.0, p.y - 20.0
        u = math.cos(0.5) * dx + math.sin(0.5) * dy
        v = -math.sin(0.5) * dx + math.cos(0.5) * dy
        assert (u / 30.0) ** 2 + (v / 10.0) ** 2 == pytest.approx(1.0)
    # The geometric_2005 ring edge is R_slid = R + width in display space: b + width.
    assert messages.ring_scale('geometric_2005', zone, 5.0) * zone.b_m == pytest.approx(15.0)
    assert messages.ring_scale('geometric', zone, 5.0) * zone.b_m == pytest.approx(5.0)
    assert messages.ring_scale('dipole', zone, 5.0) is None
    many = [SafetyZone(f's/{i}', 100.0 * i, 0.0, 5.0, 5.0, 0.0) for i in range(200)]
    arr = messages.zone_markers(many, method='dipole', ring_width_m=5.0,
                                stamp=messages.time_from_s(1.0), world_frame='map',
                                vehicle_xy=(30_000.0, 0.0), gradient_xy=(1.0, 0.0),
                                goal_xy=(0.0, 0.0), goal_tolerance_m=5.0)
    assert arr.markers[0].action == Marker.DELETEALL
    zones = [m for m in arr.markers if m.ns == 'safety_zones']
    assert len(zones) == messages.MAX_DRAWN_ZONES
    # The nearest to the vehicle at x = 30 km: the last ones of the row.
    assert min(min(p.x for p in m.points) for m in zones) > 100.0 * (200 - 51)
    assert len({m.id for m in zones}) == len(zones)
    goal = [m for m in arr.markers if m.ns == 'goal'][0]
    assert goal.scale.x == 10.0


def test_the_loiter_circle_is_drawn_and_removed_once():
    stamp = messages.time_from_s(1.0)
    arr = messages.vehicle_markers(stamp=stamp, world_frame='map', goal_xy=(205.0, 0.0),
                                   loiter=(247.4, 0.0, 20.0))
    circle = [m for m in arr.markers if m.ns == 'goal_loiter'][0]
    assert circle.type == Marker.LINE_STRIP and circle.action == Marker.ADD
    assert all(math.hypot(p.x - 247.4, p.y) == pytest.approx(20.0) for p in circle.points)
    gone = messages.vehicle_markers(stamp=stamp, world_frame='map', delete_loiter=True)
    assert [(m.ns, m.id, m.action) for m in gone.markers] == [('goal_loiter', 0, Marker.DELETE)]
    assert not messages.vehicle_markers(stamp=stamp, world_frame='map').markers
