"""
Validation and conversion of input messages into plain values (no rclpy).

The functions here are duck-typed: they read the field names of the ROS 2 messages
(``header.stamp.sec``, ``pose.pose.position.x``, ...), so they accept rclpy message objects,
rosbags message objects and any test double with the same attributes. They return frozen
dataclasses whose fields are SI values in the frames of REP-103/REP-105:

* ``OdomSample``: pose in the world frame, velocity over ground rotated into the WORLD frame (the
  odometry twist is expressed in ``child_frame_id``, the body frame, REP-105).
* ``MarkerUpdate``: one obstacle marker, still in its own frame (``'world'`` or ``'body'``); the
  tracker places body-frame markers with the odometry pose nearest their stamp.
* ``CurrentSample``, ``GoalSample``: world frame.

Anything malformed raises ``Rejected`` with a short machine-readable ``reason``; the session counts
rejections by reason and reports them in the diagnostics. Nothing non-finite ever leaves here.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, List, Optional, Sequence, Tuple

from .types import wrap_angle

MAX_SIZE_M = 10000.0
"""Largest accepted obstacle extent (full diameter, ``scale.x``/``scale.y``) [m]."""

MAX_COORDINATE_M = 1.0e7
"""Largest accepted absolute coordinate [m] (covers UTM northings)."""

MAX_SPEED_MPS = 100.0
"""Largest accepted speed of the vehicle or of the sea current [m/s]."""

MAX_LIFETIME_S = 1.0e6
"""Largest accepted marker lifetime [s]."""

DEFAULT_MAX_MARKERS = 5000
"""Markers used per MarkerArray by default; the rest are counted as ``too_many_markers``."""

# visualization_msgs/Marker constants (RViz semantics).
MARKER_SPHERE = 2
MARKER_CYLINDER = 3
MARKER_ADD = 0
MARKER_MODIFY = 1
MARKER_DELETE = 2
MARKER_DELETEALL = 3
OBSTACLE_MARKER_TYPES = (MARKER_SPHERE, MARKER_CYLINDER)

ACTIONS = ('add', 'delete', 'deleteall')
FRAMES = ('world', 'body')


class Rejected(ValueError):
    """
    An input message (or one marker of it) that cannot be used.

    :ivar reason: short machine-readable reason, e.g. ``'nan'``, ``'bad_size'``,
        ``'bad_quaternion'``, ``'unknown_frame'``, ``'unsupported_type'``, ``'too_many_markers'``,
        ``'stamp_in_future'``, ``'malformed'``.
    """

    def __init__(self, reason: str, detail: str = '') -> None:
        """Create a rejection with a machine-readable reason and an optional human detail."""
        super().__init__(f'{reason}: {detail}' if detail else reason)
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class OdomSample:
    """
    Vehicle odometry in the world frame.

    :ivar stamp_s: ``header.stamp`` [s].
    :ivar x_m, y_m: position in the world frame [m].
    :ivar yaw_rad: heading, ENU yaw [rad], wrapped to (-pi, pi].
    :ivar vx_mps, vy_mps: velocity over ground in the WORLD frame [m/s].
    """

    stamp_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float


@dataclass(frozen=True)
class MarkerUpdate:
    """
    One obstacle marker (RViz semantics), in its own frame.

    :ivar key: identity ``f'{ns}/{id}'`` (empty for ``deleteall``).
    :ivar action: ``'add'`` (ADD or MODIFY), ``'delete'`` or ``'deleteall'``.
    :ivar stamp_s: ``header.stamp`` [s]; 0 means "now" (RViz: latest available transform).
    :ivar frame: ``'world'`` or ``'body'``.
    :ivar x_m, y_m: centre in ``frame`` [m].
    :ivar yaw_rad: orientation of the obstacle's x axis in ``frame`` [rad].
    :ivar a_m, b_m: semi-axes along the obstacle's own x / y axes (``scale / 2``) [m], as given
        (``b_m > a_m`` is allowed; the core normalises the orientation).
    :ivar lifetime_s: marker lifetime [s]; 0 = until deleted or forgotten.
    """

    key: str
    action: str
    stamp_s: float
    frame: str
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    a_m: float = 0.0
    b_m: float = 0.0
    lifetime_s: float = 0.0


@dataclass(frozen=True)
class CurrentSample:
    """Sea-current estimate: the velocity the water flows toward, world frame [m/s]."""

    stamp_s: float
    vx_mps: float
    vy_mps: float


@dataclass(frozen=True)
class GoalSample:
    """Goal position in the world frame [m] (orientation ignored)."""

    stamp_s: float
    x_m: float
    y_m: float


BodyPose = Tuple[float, float, float]
"""(x_m, y_m, yaw_rad) of the body frame in the world frame."""


def finite(value: Any, name: str = 'value') -> float:
    """
    Return ``value`` as a finite float.

    :param value: a number (int, float, numpy scalar).
    :param name: field name for the rejection detail.

    :raises Rejected: ``'nan'`` for NaN/inf, ``'malformed'`` for anything that is not a number.
    """
    try:
        result = float(value)
    except (TypeError, ValueError, OverflowError):
        raise Rejected('malformed', f'{name} is not a number') from None
    if not math.isfinite(result):
        raise Rejected('nan', f'{name} is not finite')
    return result


def coordinate(value: Any, name: str) -> float:
    """
    Return a finite coordinate within +-``MAX_COORDINATE_M`` [m].

    :raises Rejected: ``'nan'``, ``'malformed'`` or ``'absurd_position'``.
    """
    result = finite(value, name)
    if abs(result) > MAX_COORDINATE_M:
        raise Rejected('absurd_position', f'{name} = {result:g} m')
    return result


def stamp_to_s(stamp: Any) -> float:
    """
    Convert a builtin_interfaces/Time (``sec``, ``nanosec``) to seconds.

    :raises Rejected: ``'malformed'`` for a missing field, ``'bad_stamp'`` for negative values.
    """
    try:
        sec = int(stamp.sec)
        nanosec = int(stamp.nanosec)
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise Rejected('malformed', 'header.stamp') from None
    if sec < 0 or not 0 <= nanosec < 1_000_000_000:
        raise Rejected('bad_stamp', f'{sec} s {nanosec} ns')
    return sec + nanosec * 1e-9


def duration_to_s(duration: Any) -> float:
    """
    Convert a builtin_interfaces/Duration (``sec``, ``nanosec``) to seconds.

    :raises Rejected: ``'malformed'`` or ``'bad_lifetime'`` (negative or absurd).
    """
    try:
        sec = int(duration.sec)
        nanosec = int(duration.nanosec)
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise Rejected('malformed', 'lifetime') from None
    value = sec + nanosec * 1e-9
    if value < 0.0 or value > MAX_LIFETIME_S or not 0 <= nanosec < 1_000_000_000:
        raise Rejected('bad_lifetime', f'{value:g} s')
    return value


def yaw_from_quaternion(q: Any) -> float:
    """
    Return the ENU yaw [rad] of a quaternion (``x, y, z, w``), normalising it first.

    :raises Rejected: ``'nan'`` for non-finite components, ``'bad_quaternion'`` for a (near) zero
        quaternion.
    """
    x = finite(q.x, 'orientation.x')
    y = finite(q.y, 'orientation.y')
    z = finite(q.z, 'orientation.z')
    w = finite(q.w, 'orientation.w')
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 1e-6:
        raise Rejected('bad_quaternion', 'zero quaternion')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return wrap_angle(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def classify_frame(frame_id: Any, world_frame: str, base_frame: str) -> str:
    """
    Return ``'world'`` or ``'body'`` for a ``frame_id`` (a leading ``/`` is ignored).

    :raises Rejected: ``'unknown_frame'`` for any other frame (including an empty one).
    """
    if not isinstance(frame_id, str):
        raise Rejected('malformed', 'frame_id')
    name = frame_id.lstrip('/')
    if name and name == world_frame.lstrip('/'):
        return 'world'
    if name and name == base_frame.lstrip('/'):
        return 'body'
    raise Rejected('unknown_frame', repr(frame_id))


def body_to_world(pose: BodyPose, x_m: float, y_m: float) -> Tuple[float, float]:
    """Transform a point from the body frame to the world frame [m]."""
    ox, oy, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return ox + c * x_m - s * y_m, oy + s * x_m + c * y_m


def odom_from_msg(msg: Any, world_frame: str = 'map',
                  base_frame: str = 'base_link') -> OdomSample:
    """
    Convert a nav_msgs/Odometry into an ``OdomSample``.

    The pose must be in ``world_frame``; the twist is in ``child_frame_id`` (which must be
    ``base_frame`` or empty) and is rotated by the yaw into the world frame (REP-105).

    :raises Rejected: on any invalid field.
    """
    try:
        header = msg.header
        child = msg.child_frame_id
        pose = msg.pose.pose
        twist = msg.twist.twist
    except AttributeError:
        raise Rejected('malformed', 'not an Odometry') from None
    stamp_s = stamp_to_s(header.stamp)
    if classify_frame(header.frame_id, world_frame, base_frame) != 'world':
        raise Rejected('unknown_frame', f'odometry pose in {header.frame_id!r}')
    if not isinstance(child, str):
        raise Rejected('malformed', 'child_frame_id')
    if child and classify_frame(child, world_frame, base_frame) != 'body':
        raise Rejected('unknown_frame', f'odometry child_frame_id {child!r}')
    x_m = coordinate(pose.position.x, 'position.x')
    y_m = coordinate(pose.position.y, 'position.y')
    finite(pose.position.z, 'position.z')
    yaw = yaw_from_quaternion(pose.orientation)
    u = finite(twist.linear.x, 'twist.linear.x')   # surge, body frame [m/s]
    v = finite(twist.linear.y, 'twist.linear.y')   # sway, body frame [m/s]
    finite(twist.linear.z, 'twist.linear.z')
    for name in ('x', 'y', 'z'):
        finite(getattr(twist.angular, name), f'twist.angular.{name}')
    if math.hypot(u, v) > MAX_SPEED_MPS:
        raise Rejected('absurd_speed', f'{math.hypot(u, v):g} m/s')
    c, s = math.cos(yaw), math.sin(yaw)
    return OdomSample(stamp_s, x_m, y_m, yaw, c * u - s * v, s * u + c * v)


def current_from_msg(msg: Any, world_frame: str = 'map', base_frame: str = 'base_link',
                     body_pose: Optional[BodyPose] = None) -> CurrentSample:
    """
    Convert a geometry_msgs/TwistStamped sea-current estimate into a ``CurrentSample``.

    A current given in the body frame is rotated into the world frame with ``body_pose``.

    :raises Rejected: on any invalid field; ``'no_odom'`` for a body-frame current without a pose.
    """
    try:
        header = msg.header
        linear = msg.twist.linear
    except AttributeError:
        raise Rejected('malformed', 'not a TwistStamped') from None
    stamp_s = stamp_to_s(header.stamp)
    frame = classify_frame(header.frame_id, world_frame, base_frame)
    vx = finite(linear.x, 'twist.linear.x')
    vy = finite(linear.y, 'twist.linear.y')
    finite(linear.z, 'twist.linear.z')
    if math.hypot(vx, vy) > MAX_SPEED_MPS:
        raise Rejected('absurd_speed', f'{math.hypot(vx, vy):g} m/s')
    if frame == 'body':
        if body_pose is None:
            raise Rejected('no_odom', 'body-frame current before any odometry')
        c, s = math.cos(body_pose[2]), math.sin(body_pose[2])
        vx, vy = c * vx - s * vy, s * vx + c * vy
    return CurrentSample(stamp_s, vx, vy)


def goal_from_msg(msg: Any, world_frame: str = 'map', base_frame: str = 'base_link',
                  body_pose: Optional[BodyPose] = None) -> GoalSample:
    """
    Convert a geometry_msgs/PoseStamped goal into a ``GoalSample`` (orientation ignored).

    A goal given in the body frame is placed in the world with ``body_pose``.

    :raises Rejected: on any invalid field; ``'no_odom'`` for a body-frame goal without a pose.
    """
    try:
        header = msg.header
        position = msg.pose.position
    except AttributeError:
        raise Rejected('malformed', 'not a PoseStamped') from None
    stamp_s = stamp_to_s(header.stamp)
    frame = classify_frame(header.frame_id, world_frame, base_frame)
    x_m = coordinate(position.x, 'position.x')
    y_m = coordinate(position.y, 'position.y')
    finite(position.z, 'position.z')
    if frame == 'body':
        if body_pose is None:
            raise Rejected('no_odom', 'body-frame goal before any odometry')
        x_m, y_m = body_to_world(body_pose, x_m, y_m)
    return GoalSample(stamp_s, x_m, y_m)


def marker_update_from_msg(marker: Any, world_frame: str = 'map',
                           base_frame: str = 'base_link') -> MarkerUpdate:
    """
    Convert one visualization_msgs/Marker into a ``MarkerUpdate``.

    :raises Rejected: ``'unsupported_type'`` for marker types other than SPHERE/CYLINDER,
        ``'bad_action'``, ``'bad_size'`` (<= 0 or > ``MAX_SIZE_M``), ``'nan'``,
        ``'bad_quaternion'``, ``'unknown_frame'``, ``'bad_lifetime'``, ``'malformed'``.
    """
    try:
        action = int(marker.action)
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise Rejected('malformed', 'action') from None
    if action == MARKER_DELETEALL:
        stamp_s = _marker_stamp(marker)
        return MarkerUpdate('', 'deleteall', stamp_s, 'world')
    try:
        ns = marker.ns
        marker_id = int(marker.id)
        header = marker.header
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise Rejected('malformed', 'ns/id/header') from None
    if not isinstance(ns, str):
        raise Rejected('malformed', 'ns')
    key = f'{ns}/{marker_id}'
    stamp_s = stamp_to_s(header.stamp)
    if action == MARKER_DELETE:
        return MarkerUpdate(key, 'delete', stamp_s, 'world')
    if action not in (MARKER_ADD, MARKER_MODIFY):
        raise Rejected('bad_action', str(action))
    try:
        marker_type = int(marker.type)
        pose = marker.pose
        scale = marker.scale
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise Rejected('malformed', 'type/pose/scale') from None
    if marker_type not in OBSTACLE_MARKER_TYPES:
        raise Rejected('unsupported_type', str(marker_type))
    frame = classify_frame(header.frame_id, world_frame, base_frame)
    x_m = coordinate(pose.position.x, 'position.x')
    y_m = coordinate(pose.position.y, 'position.y')
    finite(pose.position.z, 'position.z')
    yaw = yaw_from_quaternion(pose.orientation)
    size_x = finite(scale.x, 'scale.x')
    size_y = finite(scale.y, 'scale.y')
    finite(scale.z, 'scale.z')
    for name, size in (('scale.x', size_x), ('scale.y', size_y)):
        if not 0.0 < size <= MAX_SIZE_M:
            raise Rejected('bad_size', f'{name} = {size:g} m')
    lifetime_s = duration_to_s(marker.lifetime)
    return MarkerUpdate(key, 'add', stamp_s, frame, x_m, y_m, yaw,
                        0.5 * size_x, 0.5 * size_y, lifetime_s)


def _marker_stamp(marker: Any) -> float:
    """Return the stamp of a marker, 0.0 when the header is missing or malformed."""
    try:
        return stamp_to_s(marker.header.stamp)
    except (AttributeError, Rejected):
        return 0.0


def marker_updates_from_msg(msg: Any, world_frame: str = 'map', base_frame: str = 'base_link',
                            max_markers: int = DEFAULT_MAX_MARKERS,
                            ) -> Tuple[List[MarkerUpdate], List[str]]:
    """
    Convert a visualization_msgs/MarkerArray into marker updates, keeping the good ones.

    Only the first ``max_markers`` markers are used; each further marker adds one
    ``'too_many_markers'`` reason. A bad marker adds its reason and is skipped, the rest of the
    message is used.

    :return: (updates in message order, rejection reasons of the skipped markers).

    :raises Rejected: ``'malformed'`` when ``msg`` has no iterable ``markers``.
    """
    try:
        markers: Sequence[Any] = msg.markers
        count = len(markers)
    except (AttributeError, TypeError):
        raise Rejected('malformed', 'not a MarkerArray') from None
    limit = max(0, int(max_markers))
    updates: List[MarkerUpdate] = []
    reasons: List[str] = ['too_many_markers'] * max(0, count - limit)
    for index in range(min(count, limit)):
        try:
            updates.append(marker_update_from_msg(markers[index], world_frame, base_frame))
        except Rejected as exc:
            reasons.append(exc.reason)
    return updates, reasons
