"""
rosbags message builders of the tests (odometry, goal, markers), for bags built in ``tmp_path``.

The package keeps only the builders the replay writes (``deepc_avoidance.bag.messages``).
"""

import math
from pathlib import Path
import shutil
from typing import Any, Mapping, Sequence

from deepc_avoidance import bag as B
from deepc_avoidance.bag import header_msg, new_message
from rosbags.rosbag2 import Writer

ODOM = 'nav_msgs/msg/Odometry'


def _quaternion_yaw(yaw_rad: float) -> Any:
    """Return a yaw-only ``geometry_msgs/msg/Quaternion``."""
    return new_message('geometry_msgs/msg/Quaternion', x=0.0, y=0.0,
                       z=math.sin(0.5 * yaw_rad), w=math.cos(0.5 * yaw_rad))


def pose_stamped_msg(stamp_ns: int, frame_id: str, x_m: float, y_m: float,
                     yaw_rad: float = 0.0) -> Any:
    """Return a ``geometry_msgs/msg/PoseStamped``."""
    pose = new_message('geometry_msgs/msg/Pose',
                       position=new_message('geometry_msgs/msg/Point', x=float(x_m),
                                            y=float(y_m), z=0.0),
                       orientation=_quaternion_yaw(yaw_rad))
    return new_message('geometry_msgs/msg/PoseStamped', header=header_msg(stamp_ns, frame_id),
                       pose=pose)


def odometry_msg(stamp_ns: int, x_m: float, y_m: float, yaw_rad: float,
                 vx_mps: float = 0.0, vy_mps: float = 0.0, world_frame: str = 'map',
                 base_frame: str = 'base_link') -> Any:
    """
    Return a ``nav_msgs/msg/Odometry``; the velocity is given over ground in the WORLD frame.

    The twist is stored in the body frame (``child_frame_id``, REP-105): the world velocity is
    rotated by ``-yaw``.
    """
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    pose = new_message('geometry_msgs/msg/PoseWithCovariance', pose=new_message(
        'geometry_msgs/msg/Pose',
        position=new_message('geometry_msgs/msg/Point', x=float(x_m), y=float(y_m), z=0.0),
        orientation=_quaternion_yaw(yaw_rad)))
    twist = new_message('geometry_msgs/msg/TwistWithCovariance', twist=new_message(
        'geometry_msgs/msg/Twist',
        linear=new_message('geometry_msgs/msg/Vector3', x=c * vx_mps + s * vy_mps,
                           y=-s * vx_mps + c * vy_mps, z=0.0),
        angular=new_message('geometry_msgs/msg/Vector3', x=0.0, y=0.0, z=0.0)))
    return new_message('nav_msgs/msg/Odometry', header=header_msg(stamp_ns, world_frame),
                       child_frame_id=base_frame, pose=pose, twist=twist)


def marker_array_msg(stamp_ns: int, frame_id: str, obstacles: Sequence[Mapping[str, Any]],
                     ns: str = 'sonar') -> Any:
    """
    Return a ``visualization_msgs/msg/MarkerArray`` of CYLINDER obstacles (INTERFACE.md).

    :param obstacles: dicts with ``id``, ``x``, ``y`` and ``radius`` or ``a``/``b`` (semi-axes
        [m]) and optional ``yaw`` [rad], ``action`` (0 add, 2 delete, 3 delete all),
        ``lifetime_s``.
    """
    markers = []
    for ob in obstacles:
        a_m = float(ob.get('a', ob.get('radius', 0.0)))
        b_m = float(ob.get('b', ob.get('radius', a_m)))
        lifetime_ns = int(round(float(ob.get('lifetime_s', 0.0)) * 1e9))
        pose = new_message('geometry_msgs/msg/Pose',
                           position=new_message('geometry_msgs/msg/Point', x=float(ob['x']),
                                                y=float(ob['y']), z=0.0),
                           orientation=_quaternion_yaw(float(ob.get('yaw', 0.0))))
        dur = divmod(lifetime_ns, 1_000_000_000)
        markers.append(new_message(
            'visualization_msgs/msg/Marker', header=header_msg(stamp_ns, frame_id),
            ns=str(ob.get('ns', ns)), id=int(ob['id']), type=3, action=int(ob.get('action', 0)),
            pose=pose,
            scale=new_message('geometry_msgs/msg/Vector3', x=2.0 * a_m, y=2.0 * b_m, z=1.0),
            color=new_message('std_msgs/msg/ColorRGBA', r=1.0, g=0.5, b=0.0, a=0.8),
            lifetime=new_message('builtin_interfaces/msg/Duration', sec=dur[0],
                                 nanosec=dur[1])))
    return new_message('visualization_msgs/msg/MarkerArray', markers=markers)


def input_records(n_odom=20, ns='/auv1'):
    """Return (topic, message, log_time_ns) of a small input recording, in writing order."""
    out = [(f'{ns}/goal_pose', pose_stamped_msg(0, 'map', 300.0, 0.0), 5)]
    for k in range(n_odom):
        t_ns = k * 100_000_000
        out.append((f'{ns}/odom', odometry_msg(t_ns, 2.0 * 0.1 * k, 1.0, 0.0, 2.0, 0.0),
                    t_ns + 1000))
        if k % 5 == 0:
            out.append((f'{ns}/obstacles', marker_array_msg(
                t_ns, 'map', [{'id': 1, 'x': 100.0, 'y': 0.0, 'radius': 10.0}]), t_ns + 2000))
    out.append((f'{ns}/current', B.twist_stamped_msg(0, 'map', 0.0, -0.3), 7))
    return out


def write_mcap_dir(path, records):
    """Write records (topic, message, log time) with BagWriter; return the path."""
    with B.BagWriter(path) as writer:
        for topic, msg, t_ns in records:
            writer.write(topic, msg, t_ns)
    return path


def write_rosbags(path, records, storage):
    """Write records with the rosbags Writer in ``storage``; return the path."""
    store = B.jazzy_typestore()
    conns = {}
    with Writer(path, version=9, storage_plugin=storage) as writer:
        for topic, msg, t_ns in records:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=store)
            writer.write(conns[topic], t_ns, store.serialize_cdr(msg, msg.__msgtype__))
    return path


def bare_mcap(bag_dir, dest):
    """Copy the MCAP file of a bag directory to ``dest``; return it."""
    (src,) = list(Path(bag_dir).glob('*.mcap'))
    shutil.copy(src, dest)
    return dest


def read_all(path, **kwargs):
    """Return (roles -> topics, all messages) of a bag."""
    with B.BagReader(path, **kwargs) as reader:
        return reader.topics, list(reader.messages())
