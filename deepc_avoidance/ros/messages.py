"""
Message builders of the nodes (guidance_node and sim_vehicle).

guidance_node: setpoints, cmd_vel, RViz/Foxglove markers, diagnostics; sim_vehicle: odometry,
current, goal, sonar and ground-truth markers. Pure functions from plain values
(``GuidanceOutput``, ``SafetyZone``, vehicle states) to ROS message objects. Every guidance
builder refuses to put a non-finite number into a message: the setpoint builders return None
instead, the marker builders skip the offending marker.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from std_msgs.msg import ColorRGBA, Float64
from visualization_msgs.msg import Marker, MarkerArray

from ..session import cmd_vel_turn_rate
from ..types import GuidanceOutput, SafetyZone

ELLIPSE_POINTS = 36
"""Vertices of a drawn ellipse (LINE_STRIP, closed)."""

MAX_DRAWN_ZONES = 50
"""Zones drawn per MarkerArray (the nearest to the vehicle): building and serialising a Point
costs microseconds in Python, and 300 zones with rings cost ~0.7 s per MarkerArray."""

ARROW_LENGTH_M = 20.0
"""Length of the drawn gradient arrow [m]."""


def _sec_nanosec(t_s: float) -> Tuple[int, int]:
    """Return (sec, nanosec) of ``t_s`` seconds (clamped at 0)."""
    if not math.isfinite(t_s) or t_s <= 0.0:
        return 0, 0
    sec = int(math.floor(t_s))
    return sec, min(999_999_999, int(round((t_s - sec) * 1e9)))


def time_from_s(t_s: float) -> Time:
    """Return a builtin_interfaces/Time for ``t_s`` seconds (clamped at 0)."""
    sec, nanosec = _sec_nanosec(t_s)
    return Time(sec=sec, nanosec=nanosec)


class Setpoints:
    """
    guidance_node's four setpoint messages, built once and refilled at every step.

    ``guidance/course`` and ``guidance/turn_rate`` (std_msgs/Float64), ``guidance/gradient``
    (Vector3Stamped: the unit gradient G in the world frame) and ``guidance/cmd_vel``
    (TwistStamped in the body frame: ``linear.x`` = cruise speed, ``angular.z`` =
    ``clamp(heading_gain * wrap(course - yaw) + turn_rate, +-max_turn_rate)``), the stamped
    ones carrying the stamp of the odometry sample the step was computed for. No non-finite
    number is ever put into them. Building four messages with their headers and stamps cost
    more per step than the guidance step on an open sea; refilling the same objects does not
    (rclpy serialises a message when it is published, so the next fill does not touch what
    was sent).
    """

    def __init__(self) -> None:
        """Create the four messages (filled by :meth:`fill`)."""
        self.course = Float64()
        self.turn_rate = Float64()
        self.gradient = Vector3Stamped()
        self.cmd_vel = TwistStamped()

    def fill(self, out: GuidanceOutput, yaw_rad: float, stamp_s: float, world_frame: str,
             base_frame: str, cruise_speed_mps: float, heading_gain_per_s: float,
             max_turn_rate_radps: float) -> bool:
        """
        Put one step's output into the messages; stamp: the odometry stamp [s] it is for.

        :return: False (the messages are left as they were) when a value is not finite.
        """
        gx, gy = out.gradient_xy
        rate = cmd_vel_turn_rate(out.course_rad, yaw_rad, out.turn_rate_radps,
                                 heading_gain_per_s, max_turn_rate_radps)
        values = (out.course_rad, out.turn_rate_radps, gx, gy, rate, cruise_speed_mps)
        if not all(math.isfinite(v) for v in values):
            return False
        sec, nanosec = _sec_nanosec(stamp_s)
        self.course.data = float(out.course_rad)
        self.turn_rate.data = float(out.turn_rate_radps)
        for msg, frame in ((self.gradient, world_frame), (self.cmd_vel, base_frame)):
            msg.header.stamp.sec = sec
            msg.header.stamp.nanosec = nanosec
            msg.header.frame_id = frame
        self.gradient.vector.x = float(gx)
        self.gradient.vector.y = float(gy)
        self.cmd_vel.twist.linear.x = float(cruise_speed_mps)
        self.cmd_vel.twist.angular.z = float(rate)
        return True


def ellipse_points(cx_m: float, cy_m: float, a_m: float, b_m: float, theta_rad: float,
                   n: int = ELLIPSE_POINTS) -> List[Point]:
    """Return the closed outline of an ellipse (n + 1 points, first == last), world frame."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    points = []
    for k in range(n + 1):
        t = 2.0 * math.pi * k / n
        ex, ey = a_m * math.cos(t), b_m * math.sin(t)
        points.append(Point(x=cx_m + c * ex - s * ey, y=cy_m + s * ex + c * ey, z=0.0))
    return points


def ring_scale(method: str, zone: SafetyZone, ring_width_m: float) -> Optional[float]:
    """
    Return the factor that maps a zone's outline onto the far edge of its blending ring.

    The ring is a circle in the zone's display space (§2.4: the zone is the unit circle with
    semi-axis b mapped to 1), so its edge is the zone scaled by 1 +- ring_width / b:
    ``geometric_2005`` outside (R_slid = R + width, eq. 5), ``geometric`` inside (R - width, at
    least 20 % of R). None for ``dipole`` (no ring) or a degenerate zone.
    """
    if zone.b_m <= 0.0 or not math.isfinite(zone.b_m):
        return None
    if method == 'geometric_2005':
        return 1.0 + ring_width_m / zone.b_m
    if method == 'geometric':
        return max(1.0 - ring_width_m / zone.b_m, 0.2)
    return None


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _line_strip(ns: str, marker_id: int, stamp: Time, frame: str, points: List[Point],
                width_m: float, color: ColorRGBA) -> Optional[Marker]:
    if not all(math.isfinite(p.x) and math.isfinite(p.y) for p in points):
        return None
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame
    m.ns = ns
    m.id = marker_id
    m.type = Marker.LINE_STRIP
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = width_m
    m.color = color
    m.points = points
    m.lifetime = Duration(sec=0, nanosec=0)
    return m


def zone_markers(zones: Sequence[SafetyZone], *, method: str, ring_width_m: float, stamp: Time,
                 world_frame: str, vehicle_xy: Optional[Tuple[float, float]] = None,
                 gradient_xy: Optional[Tuple[float, float]] = None,
                 goal_xy: Optional[Tuple[float, float]] = None,
                 goal_tolerance_m: float = 0.0,
                 loiter: Optional[Tuple[float, float, float]] = None) -> MarkerArray:
    """
    Build the MarkerArray of ``guidance/markers`` (replaces everything previously drawn).

    Namespaces: ``safety_zones`` (single zones, after deformation and shaping), ``merged_zones``
    (common zones of overlapping groups, §2.6) and ``member_zones`` (their members, thin),
    ``blending_rings`` (far edge of each zone's blending ring), ``gradient`` (arrow of G at the
    vehicle), ``goal`` (disc of radius goal_tolerance), ``goal_loiter`` (the loiter circle beside
    a zone that contains the goal, when there is one).
    """
    out = MarkerArray()
    clear = Marker()
    clear.header.stamp = stamp
    clear.header.frame_id = world_frame
    clear.action = Marker.DELETEALL
    out.markers.append(clear)
    drawn: Iterable[SafetyZone] = zones
    if len(zones) > MAX_DRAWN_ZONES:
        vx, vy = vehicle_xy if vehicle_xy is not None else (0.0, 0.0)
        drawn = sorted(zones, key=lambda z: math.hypot(z.cx_m - vx, z.cy_m - vy))
        drawn = drawn[:MAX_DRAWN_ZONES]
    ids: Dict[str, int] = {}

    def add(marker: Optional[Marker]) -> None:
        if marker is not None:
            marker.id = ids.get(marker.ns, 0)
            ids[marker.ns] = marker.id + 1
            out.markers.append(marker)

    for zone in drawn:
        ns = 'merged_zones' if zone.merged else 'safety_zones'
        color = _color(1.0, 0.1, 0.1) if zone.merged else _color(1.0, 0.55, 0.0)
        add(_line_strip(ns, 0, stamp, world_frame, ellipse_points(
            zone.cx_m, zone.cy_m, zone.a_m, zone.b_m, zone.theta_rad), 0.5, color))
        for member in zone.member_zones:
            add(_line_strip('member_zones', 0, stamp, world_frame, ellipse_points(
                member.cx_m, member.cy_m, member.a_m, member.b_m, member.theta_rad), 0.2,
                _color(1.0, 0.55, 0.0, 0.5)))
        k = ring_scale(method, zone, ring_width_m)
        if k is not None:
            add(_line_strip('blending_rings', 0, stamp, world_frame, ellipse_points(
                zone.cx_m, zone.cy_m, k * zone.a_m, k * zone.b_m, zone.theta_rad), 0.2,
                _color(1.0, 0.9, 0.2, 0.6)))
    for m in vehicle_markers(stamp=stamp, world_frame=world_frame, vehicle_xy=vehicle_xy,
                             gradient_xy=gradient_xy, goal_xy=goal_xy,
                             goal_tolerance_m=goal_tolerance_m, loiter=loiter).markers:
        out.markers.append(m)
    return out


def vehicle_markers(*, stamp: Time, world_frame: str,
                    vehicle_xy: Optional[Tuple[float, float]] = None,
                    gradient_xy: Optional[Tuple[float, float]] = None,
                    goal_xy: Optional[Tuple[float, float]] = None,
                    goal_tolerance_m: float = 0.0,
                    loiter: Optional[Tuple[float, float, float]] = None,
                    delete_loiter: bool = False) -> MarkerArray:
    """
    Build the markers that change every step: the gradient arrow, the goal disc and the loiter.

    They replace (same ns/id) the ones of the last ``zone_markers`` without redrawing the zones.
    ``loiter`` = (centre x, centre y, radius) [m] of the circle the vehicle loiters on beside a
    goal zone (ns ``goal_loiter``); ``delete_loiter`` removes a circle drawn before.
    """
    out = MarkerArray()
    if loiter is not None:
        circle = _line_strip('goal_loiter', 0, stamp, world_frame, ellipse_points(
            loiter[0], loiter[1], loiter[2], loiter[2], 0.0), 0.3, _color(0.1, 0.9, 0.2, 0.8))
        if circle is not None:
            out.markers.append(circle)
    elif delete_loiter:
        gone = Marker()
        gone.header.stamp = stamp
        gone.header.frame_id = world_frame
        gone.ns, gone.id, gone.action = 'goal_loiter', 0, Marker.DELETE
        out.markers.append(gone)
    if vehicle_xy is not None and gradient_xy is not None:
        x0, y0 = vehicle_xy
        x1, y1 = x0 + ARROW_LENGTH_M * gradient_xy[0], y0 + ARROW_LENGTH_M * gradient_xy[1]
        if all(math.isfinite(v) for v in (x0, y0, x1, y1)):
            arrow = Marker()
            arrow.header.stamp = stamp
            arrow.header.frame_id = world_frame
            arrow.ns = 'gradient'
            arrow.type = Marker.ARROW
            arrow.action = Marker.ADD
            arrow.pose.orientation.w = 1.0
            arrow.points = [Point(x=x0, y=y0, z=0.0), Point(x=x1, y=y1, z=0.0)]
            arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.8, 1.6, 3.0
            arrow.color = _color(0.1, 0.6, 1.0)
            out.markers.append(arrow)
    if goal_xy is not None and all(math.isfinite(v) for v in goal_xy):
        goal = Marker()
        goal.header.stamp = stamp
        goal.header.frame_id = world_frame
        goal.ns = 'goal'
        goal.type = Marker.CYLINDER
        goal.action = Marker.ADD
        goal.pose.position.x, goal.pose.position.y = float(goal_xy[0]), float(goal_xy[1])
        goal.pose.orientation.w = 1.0
        diameter = 2.0 * goal_tolerance_m if goal_tolerance_m > 0.0 else 1.0
        goal.scale.x = goal.scale.y = diameter
        goal.scale.z = 0.5
        goal.color = _color(0.1, 0.9, 0.2, 0.5)
        out.markers.append(goal)
    return out


def diagnostic_array(level: int, message: str, values: Dict[str, str], stamp: Time,
                     name: str, hardware_id: str) -> DiagnosticArray:
    """Build the DiagnosticArray of ``/diagnostics`` with one status."""
    status = DiagnosticStatus()
    status.level = bytes([max(0, min(3, int(level)))])
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    out = DiagnosticArray()
    out.header.stamp = stamp
    out.status = [status]
    return out


# -- sim_vehicle ----------------------------------------------------------------------------------

def duration_from_s(t_s: float) -> Duration:
    """Return a builtin_interfaces/Duration for ``t_s`` seconds (clamped at 0)."""
    sec = int(math.floor(max(0.0, t_s)))
    return Duration(sec=sec, nanosec=int((max(0.0, t_s) - sec) * 1e9))


def marker_from_fields(fields: Mapping[str, Any]) -> Marker:
    """Return a Marker from the plain fields of ``sim.sonar.marker_fields`` / ``truth_...``."""
    m = Marker()
    m.header.frame_id = fields['frame_id']
    m.header.stamp = time_from_s(fields['stamp_s'])
    m.ns = fields['ns']
    m.id = int(fields['id'])
    m.type = int(fields['type'])
    m.action = int(fields['action'])
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in
                                                               fields['position'])
    q = fields['orientation']
    m.pose.orientation.x, m.pose.orientation.y = float(q[0]), float(q[1])
    m.pose.orientation.z, m.pose.orientation.w = float(q[2]), float(q[3])
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in fields['scale'])
    c = fields['color']
    m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in c)
    m.lifetime = duration_from_s(fields['lifetime_s'])
    return m


def _stamped(msg: Any, t_s: float, frame_id: str) -> Any:
    """Set the header of ``msg`` (stamp ``t_s``, ``frame_id``); return it."""
    msg.header.frame_id = frame_id
    msg.header.stamp = time_from_s(t_s)
    return msg


def odometry_msg(state: Any, t_s: float, world_frame: str, base_frame: str) -> Odometry:
    """Return the Odometry of a vehicle state: pose in the world frame, twist in the body frame."""
    msg = _stamped(Odometry(), t_s, world_frame)
    msg.child_frame_id = base_frame
    msg.pose.pose.position.x, msg.pose.pose.position.y = state.x_m, state.y_m
    msg.pose.pose.orientation.z = math.sin(0.5 * state.yaw_rad)
    msg.pose.pose.orientation.w = math.cos(0.5 * state.yaw_rad)
    u, w = state.body_velocity()
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = u, w
    msg.twist.twist.angular.z = state.turn_rate_radps
    return msg


def current_msg(current_xy: Tuple[float, float], t_s: float, world_frame: str) -> TwistStamped:
    """Return the sea current as a TwistStamped in the world frame [m/s]."""
    msg = _stamped(TwistStamped(), t_s, world_frame)
    msg.twist.linear.x, msg.twist.linear.y = current_xy
    return msg


def goal_msg(goal_xy: Tuple[float, float], t_s: float, world_frame: str) -> PoseStamped:
    """Return the goal as a PoseStamped in the world frame."""
    msg = _stamped(PoseStamped(), t_s, world_frame)
    msg.pose.position.x, msg.pose.position.y = goal_xy
    msg.pose.orientation.w = 1.0
    return msg
