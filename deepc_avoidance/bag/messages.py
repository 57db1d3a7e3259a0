"""
Message objects of the ROS 2 Jazzy typestore (rosbags), for writing bags without rclpy.

``new_message`` builds any type with zero defaults; the builders below are those the replay
writes (setpoints, gradient, cmd_vel). Test-only builders (odometry, goal, markers) live in
``test/bag_helpers.py``.
"""

from __future__ import annotations

from typing import Any, Tuple

from deepc_avoidance.bag.errors import BagWriteError
import numpy as np
from rosbags.typesys import get_typestore, Stores

_TYPESTORE = None


def jazzy_typestore() -> Any:
    """Return the (cached) rosbags typestore of ROS 2 Jazzy."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


_NUMPY_DTYPES = {
    'bool': 'bool', 'byte': 'uint8', 'char': 'uint8', 'int8': 'int8', 'uint8': 'uint8',
    'int16': 'int16', 'uint16': 'uint16', 'int32': 'int32', 'uint32': 'uint32',
    'int64': 'int64', 'uint64': 'uint64', 'float32': 'float32', 'float64': 'float64',
}


def _default_value(node: Tuple[Any, Any]) -> Any:
    """Return the zero value of a rosbags field description (nodetype, details)."""
    kind, detail = int(node[0]), node[1]
    if kind == 1:  # BASE
        name = detail[0]
        if name == 'string' or name == 'wstring':
            return ''
        if name == 'bool':
            return False
        return 0.0 if name.startswith('float') else 0
    if kind == 2:  # NAME
        return new_message(detail)
    inner, length = detail
    if int(inner[0]) == 1 and inner[1][0] in _NUMPY_DTYPES:
        return np.zeros(length if kind == 3 else 0, dtype=_NUMPY_DTYPES[inner[1][0]])
    return [_default_value(inner) for _ in range(length)] if kind == 3 else []


def new_message(msgtype: str, **fields: Any) -> Any:
    """
    Build a ROS 2 Jazzy message object of ``msgtype`` with zero defaults and ``fields`` set.

    :param msgtype: e.g. ``'std_msgs/msg/Float64'``.
    :raises BagWriteError: unknown message type or field.
    """
    store = jazzy_typestore()
    if msgtype not in store.fielddefs:
        raise BagWriteError(f'unknown message type {msgtype!r}')
    _, defs = store.fielddefs[msgtype]
    names = [name for name, _ in defs]
    for name in fields:
        if name not in names:
            raise BagWriteError(f'{msgtype} has no field {name!r}')
    values = {name: fields[name] if name in fields else _default_value(node)
              for name, node in defs}
    return store.types[msgtype](**values)


def time_msg(t_ns: int) -> Any:
    """Return a ``builtin_interfaces/msg/Time`` for integer nanoseconds (>= 0)."""
    sec, nanosec = divmod(max(0, int(t_ns)), 1_000_000_000)
    return new_message('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec)


def header_msg(stamp_ns: int, frame_id: str) -> Any:
    """Return a ``std_msgs/msg/Header``."""
    return new_message('std_msgs/msg/Header', stamp=time_msg(stamp_ns), frame_id=frame_id)


def float64_msg(value: float) -> Any:
    """Return a ``std_msgs/msg/Float64``."""
    return new_message('std_msgs/msg/Float64', data=float(value))


def vector3_stamped_msg(stamp_ns: int, frame_id: str, x: float, y: float,
                        z: float = 0.0) -> Any:
    """Return a ``geometry_msgs/msg/Vector3Stamped``."""
    vector = new_message('geometry_msgs/msg/Vector3', x=float(x), y=float(y), z=float(z))
    return new_message('geometry_msgs/msg/Vector3Stamped', header=header_msg(stamp_ns, frame_id),
                       vector=vector)


def twist_stamped_msg(stamp_ns: int, frame_id: str, vx_mps: float = 0.0, vy_mps: float = 0.0,
                      wz_radps: float = 0.0) -> Any:
    """Return a ``geometry_msgs/msg/TwistStamped`` (linear x/y [m/s], angular z [rad/s])."""
    twist = new_message(
        'geometry_msgs/msg/Twist',
        linear=new_message('geometry_msgs/msg/Vector3', x=float(vx_mps), y=float(vy_mps), z=0.0),
        angular=new_message('geometry_msgs/msg/Vector3', x=0.0, y=0.0, z=float(wz_radps)))
    return new_message('geometry_msgs/msg/TwistStamped', header=header_msg(stamp_ns, frame_id),
                       twist=twist)
