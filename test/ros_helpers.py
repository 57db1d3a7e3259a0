"""
Message builders shared by the adapter, session and node tests.

Only message packages are imported here (no rclpy), so the pure tests stay pure.
"""

import math

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from visualization_msgs.msg import Marker, MarkerArray


def stamp(t_s: float) -> Time:
    """Build a builtin_interfaces/Time from seconds (t_s >= 0)."""
    sec = int(math.floor(t_s))
    return Time(sec=sec, nanosec=min(999_999_999, int(round((t_s - sec) * 1e9))))


def quaternion_xyzw(yaw_rad: float, scale: float = 1.0):
    """Return a yaw quaternion (x, y, z, w), optionally scaled (non-unit)."""
    return (0.0, 0.0, scale * math.sin(0.5 * yaw_rad), scale * math.cos(0.5 * yaw_rad))


def odom_msg(t_s: float, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0,
             u_mps: float = 0.0, v_mps: float = 0.0, frame: str = 'map',
             child: str = 'base_link', q_scale: float = 1.0) -> Odometry:
    """Build a nav_msgs/Odometry; (u, v) is the body-frame twist (REP-105)."""
    msg = Odometry()
    msg.header.stamp = stamp(t_s)
    msg.header.frame_id = frame
    msg.child_frame_id = child
    msg.pose.pose.position.x = float(x_m)
    msg.pose.pose.position.y = float(y_m)
    q = quaternion_xyzw(yaw_rad, q_scale)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = q
    msg.twist.twist.linear.x = float(u_mps)
    msg.twist.twist.linear.y = float(v_mps)
    return msg


def marker(t_s: float, ns: str = 'sonar', marker_id: int = 0, x_m: float = 0.0,
           y_m: float = 0.0, size_x_m: float = 10.0, size_y_m: float = None,
           yaw_rad: float = 0.0, frame: str = 'map', action: int = Marker.ADD,
           marker_type: int = Marker.CYLINDER, lifetime_s: float = 0.0) -> Marker:
    """Build one obstacle Marker (scale = full extent, i.e. diameter)."""
    m = Marker()
    m.header.stamp = stamp(t_s)
    m.header.frame_id = frame
    m.ns = ns
    m.id = int(marker_id)
    m.type = int(marker_type)
    m.action = int(action)
    m.pose.position.x = float(x_m)
    m.pose.position.y = float(y_m)
    q = quaternion_xyzw(yaw_rad)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = q
    m.scale.x = float(size_x_m)
    m.scale.y = float(size_x_m if size_y_m is None else size_y_m)
    m.scale.z = 1.0
    sec = int(math.floor(lifetime_s))
    m.lifetime = Duration(sec=sec, nanosec=int(round((lifetime_s - sec) * 1e9)))
    return m


def marker_array(*markers: Marker) -> MarkerArray:
    """Build a MarkerArray."""
    return MarkerArray(markers=list(markers))


def current_msg(t_s: float, vx_mps: float, vy_mps: float, frame: str = 'map') -> TwistStamped:
    """Build a geometry_msgs/TwistStamped sea-current estimate."""
    msg = TwistStamped()
    msg.header.stamp = stamp(t_s)
    msg.header.frame_id = frame
    msg.twist.linear.x = float(vx_mps)
    msg.twist.linear.y = float(vy_mps)
    return msg


def goal_msg(t_s: float, x_m: float, y_m: float, frame: str = 'map') -> PoseStamped:
    """Build a geometry_msgs/PoseStamped goal."""
    msg = PoseStamped()
    msg.header.stamp = stamp(t_s)
    msg.header.frame_id = frame
    msg.pose.position.x = float(x_m)
    msg.pose.position.y = float(y_m)
    msg.pose.orientation.w = 1.0
    return msg


def to_rosbags(msg, typestore):
    """Convert an rclpy message into the equivalent rosbags message object (field by field)."""
    import array

    import numpy as np

    def convert(value):
        if hasattr(value, 'get_fields_and_field_types'):
            return to_rosbags(value, typestore)
        if isinstance(value, (list, tuple)):
            return [convert(item) for item in value]
        if isinstance(value, (array.array, np.ndarray)):
            return np.array(value)
        return value

    module = type(msg).__module__.split('.')
    msgtype = f'{module[0]}/{module[1]}/{type(msg).__name__}'
    kwargs = {name: convert(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    return typestore.types[msgtype](**kwargs)
