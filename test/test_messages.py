"""The message builders of the nodes (ros/messages.py): plain values in, messages out, no DDS."""

import math

from deepc_avoidance.ros import messages
from deepc_avoidance.types import GuidanceOutput, SafetyZone
import pytest
from visualization_msgs.msg import Marker


def test_setpoint_messages_never_carry_non_finite_values():
    stamp = messages.time_from_s(12.5)
    assert (stamp.sec, stamp.nanosec) == (12, 500_000_000)
    sp = messages.Setpoints()
    good = GuidanceOutput((0.0, 1.0), math.pi / 2, 0.02, 0.02, 2, False, False, None, 1.0)
    assert sp.fill(good, math.pi / 2 - 0.1, 12.5, 'map', 'base_link', 2.0, 0.5, 0.1)
    assert (sp.course.data, sp.turn_rate.data) == (math.pi / 2, 0.02)
    assert (sp.gradient.vector.x, sp.gradient.vector.y) == (0.0, 1.0)
    assert sp.cmd_vel.twist.angular.z == pytest.approx(0.5 * 0.1 + 0.02)
    assert sp.cmd_vel.twist.linear.x == 2.0
    for msg, frame in ((sp.gradient, 'map'), (sp.cmd_vel, 'base_link')):
        assert msg.header.frame_id == frame
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000_000)
    # A turn-rate command past the limit is clamped.
    assert sp.fill(good, 0.0, 13.0, 'map', 'base_link', 2.0, 0.5, 0.1)
    assert sp.cmd_vel.twist.angular.z == 0.1 and sp.cmd_vel.header.stamp.sec == 13
    # Anything non-finite: refused, and the messages keep the last finite step.
    for bad in (GuidanceOutput((math.nan, 0.0), 0.0, 0.0, 0.0, 0, False, False, None, 1.0),
                GuidanceOutput((1.0, 0.0), 0.0, math.inf, 0.0, 0, False, False, None, 1.0),
                GuidanceOutput((1.0, 0.0), math.nan, 0.0, 0.0, 0, False, False, None, 1.0)):
        assert not sp.fill(bad, 0.0, 14.0, 'map', 'base_link', 2.0, 0.5, 0.1)
    assert not sp.fill(good, 0.0, 14.0, 'map', 'base_link', math.nan, 0.5, 0.1)
    assert sp.cmd_vel.header.stamp.sec == 13 and sp.turn_rate.data == 0.02
    assert sp.gradient.vector.y == 1.0 and sp.course.data == math.pi / 2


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
