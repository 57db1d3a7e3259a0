"""
Views of the two busiest input messages read straight from their CDR bytes (no rclpy).

guidance_node takes ``obstacles`` (visualization_msgs/MarkerArray) and ``odom``
(nav_msgs/Odometry) as serialized bytes (``raw=True`` subscriptions) and reads here only the
fields the adapters use. rclpy's own deserialization builds every sub-message of every marker
as a Python object (texture, mesh file, colours, ...): measured here, 2.2 ms for a list of 50
markers and 66 us for an odometry message, against about a tenth of that for these views. That
is the largest single cost of the node under ``node_load`` (issue 11).

The views carry the ROS field names (``header.stamp.sec``, ``pose.position.x``, ...), so the
duck-typed converters of ``adapters`` validate them exactly as they validate rclpy messages:
there is one validation path, not two. Only little-endian plain CDR (XCDR1, what ROS 2 Jazzy's
RMWs send) is read. Anything else, and any structural fault (a length past the end, a string
the guidance reads without its terminating NUL or not UTF-8), raises ``WireError``; the node
then hands the bytes to rclpy's decoder, which either decodes them or has them rejected as
malformed. The fields the guidance does not use (points, colours, texture, text, mesh) are
skipped by their lengths, not decoded, so a marker whose ``text`` is not UTF-8 is used here
where rclpy's decoder would drop the whole list.

``rosbags`` has a general CDR deserializer; it builds every field too and measured 1.0 ms per
50-marker list, which is why these two fixed layouts are read by hand. The equivalence with
rclpy's own serializer is tested on random messages (test/test_wire.py).

The layouts (field order of the Jazzy message definitions; alignment of each primitive to its
size, counted from the start of the payload after the 4-byte encapsulation header):

* Marker: header (stamp int32 sec, uint32 nanosec; string frame_id), string ns, int32 id,
  int32 type, int32 action, Pose (7 float64), Vector3 scale, ColorRGBA (4 float32),
  Duration lifetime, bool frame_locked, Point[] points, ColorRGBA[] colors, string
  texture_resource, CompressedImage texture (header, string format, uint8[] data),
  UVCoordinate[] uv_coordinates (2 float32), string text, string mesh_resource, MeshFile
  mesh_file (string filename, uint8[] data), bool mesh_use_embedded_materials.
* Odometry: header, string child_frame_id, PoseWithCovariance (Pose, float64[36]),
  TwistWithCovariance (Twist of 6 float64, float64[36]).
"""

from __future__ import annotations

from collections import namedtuple
import struct
from typing import Any, List, Tuple

__all__ = ['WireError', 'marker_array_view', 'odometry_view']


class WireError(ValueError):
    """The bytes are not plain CDR of the expected message (the caller falls back)."""


CDR_LE = b'\x00\x01'
"""The representation identifier of little-endian plain CDR (the first two bytes of the payload).

Only this one is read here (rclpy's serializer writes it on every platform ROS 2 Jazzy runs on);
big-endian CDR and XCDR2 are left to rclpy's decoder."""


class _Formats:
    """Precompiled structs of one byte order."""

    def __init__(self, order: str = '<') -> None:
        self.u32 = struct.Struct(order + 'I').unpack_from
        self.stamp = struct.Struct(order + 'iI').unpack_from
        self.id_type_action = struct.Struct(order + 'iii').unpack_from
        self.pose_scale = struct.Struct(order + '10d').unpack_from
        self.pose = struct.Struct(order + '7d').unpack_from
        self.twist = struct.Struct(order + '6d').unpack_from


_LE = _Formats('<')


Stamp = namedtuple('Stamp', 'sec nanosec')
"""builtin_interfaces/Time or Duration."""

Header = namedtuple('Header', 'stamp frame_id')
"""std_msgs/Header."""

Vector3 = namedtuple('Vector3', 'x y z')
"""geometry_msgs/Point or Vector3."""

Quaternion = namedtuple('Quaternion', 'x y z w')
"""geometry_msgs/Quaternion."""

Pose = namedtuple('Pose', 'position orientation')
"""geometry_msgs/Pose."""

Twist = namedtuple('Twist', 'linear angular')
"""geometry_msgs/Twist."""

MarkerView = namedtuple('MarkerView', 'header ns id type action pose scale lifetime')
"""The fields of a visualization_msgs/Marker that ``adapters.marker_update_from_msg`` reads."""

PoseWithCovariance = namedtuple('PoseWithCovariance', 'pose')
"""geometry_msgs/PoseWithCovariance without its covariance."""

TwistWithCovariance = namedtuple('TwistWithCovariance', 'twist')
"""geometry_msgs/TwistWithCovariance without its covariance."""

OdometryView = namedtuple('OdometryView', 'header child_frame_id pose twist')
"""The fields of a nav_msgs/Odometry that ``adapters.odom_from_msg`` reads."""


class MarkerList:
    """
    The ``markers`` of a MarkerArray: ``len()`` is the message's count, the items are those read.

    Markers past ``max_markers`` are counted, not read (the adapters count each as
    ``too_many_markers`` without looking at it); indexing one raises ``IndexError``.
    """

    __slots__ = ('_read', '_count')

    def __init__(self, read: List[MarkerView], count: int) -> None:
        """Keep the markers read and the count in the message."""
        self._read = read
        self._count = count

    def __len__(self) -> int:
        """Return the number of markers in the message."""
        return self._count

    def __getitem__(self, index: int) -> MarkerView:
        """Return a marker that was read."""
        return self._read[index]


class MarkerArrayView:
    """visualization_msgs/MarkerArray: ``markers``, a ``MarkerList``."""

    __slots__ = ('markers',)

    def __init__(self, markers: MarkerList) -> None:
        """Keep the markers."""
        self.markers = markers


def _payload(raw: bytes) -> Tuple[memoryview, _Formats]:
    """Return the payload after the encapsulation header and the structs of its byte order."""
    if len(raw) < 4 or bytes(raw[:2]) != CDR_LE:
        raise WireError('not little-endian plain CDR')
    return memoryview(raw)[4:], _LE


def _string(buf: memoryview, o: int, u32: Any) -> Tuple[str, int]:
    """Read a CDR string at offset ``o`` (aligned here); return it and the offset after it."""
    o = (o + 3) & ~3
    (n,) = u32(buf, o)
    o += 4
    if n == 0:
        return '', o
    end = o + n
    if end > len(buf) or buf[end - 1] != 0:
        raise WireError('bad string')
    try:
        return str(buf[o:end - 1], 'utf-8'), end
    except UnicodeDecodeError:
        raise WireError('string is not UTF-8') from None


MIN_MARKER_BYTES = 180
"""Fewer bytes than any serialized Marker takes (189 with every string and sequence empty).

The markers past ``max_markers`` are counted, not read; a count that the bytes left cannot hold
is a fault, so that a few corrupt bytes cannot claim billions of markers."""

_TAIL_BEFORE_STAMP = ((24, 8), (16, 4), (1, 1))
"""(element size, alignment) of Marker.points, Marker.colors, Marker.texture_resource."""

_TAIL_AFTER_STAMP = ((1, 1), (1, 1), (1, 1), (8, 4), (1, 1), (1, 1), (1, 1), (1, 1))
"""texture.header.frame_id, texture.format, texture.data, uv_coordinates, text, mesh_resource,
mesh_file.filename, mesh_file.data: sequences (strings are sequences of bytes with their NUL).
These fields are skipped, not read or validated: the guidance does not use them."""


def _marker(buf: memoryview, o: int, f: _Formats) -> Tuple[MarkerView, int]:
    """Read one Marker at offset ``o``; return its view and the offset after it."""
    u32 = f.u32
    o = (o + 3) & ~3
    stamp = Stamp(*f.stamp(buf, o))
    frame_id, o = _string(buf, o + 8, u32)
    ns, o = _string(buf, o, u32)
    o = (o + 3) & ~3
    marker_id, marker_type, action = f.id_type_action(buf, o)
    o = (o + 12 + 7) & ~7
    px, py, pz, qx, qy, qz, qw, sx, sy, sz = f.pose_scale(buf, o)
    o += 80 + 16                                      # pose + scale, then ColorRGBA (4 float32)
    lifetime = Stamp(*f.stamp(buf, o))
    o += 8 + 1                                        # lifetime, then bool frame_locked
    for size, align in _TAIL_BEFORE_STAMP:            # points, colors, texture_resource
        o = (o + 3) & ~3
        (n,) = u32(buf, o)
        o += 4
        if n:
            o = ((o + 7) & ~7 if align == 8 else o) + n * size
    o = ((o + 3) & ~3) + 8                            # texture.header.stamp
    for size, _ in _TAIL_AFTER_STAMP:                 # the rest: all aligned to <= 4
        o = (o + 3) & ~3
        (n,) = u32(buf, o)
        o += 4 + n * size
    o += 1                                            # mesh_use_embedded_materials
    if o > len(buf):
        raise WireError('marker past the end')
    return MarkerView(Header(stamp, frame_id), ns, marker_id, marker_type, action,
                      Pose(Vector3(px, py, pz), Quaternion(qx, qy, qz, qw)),
                      Vector3(sx, sy, sz), lifetime), o


def marker_array_view(raw: bytes, max_markers: int) -> MarkerArrayView:
    """
    Read a serialized visualization_msgs/MarkerArray.

    Only the first ``max_markers`` markers are read; ``len(view.markers)`` is the count in the
    message, which the bytes left must be able to hold (``MIN_MARKER_BYTES`` each).

    :raises WireError: the bytes are not plain CDR of a MarkerArray.
    """
    try:
        buf, f = _payload(raw)
        (count,) = f.u32(buf, 0)
        o = 4
        read: List[MarkerView] = []
        for _ in range(min(count, max(0, int(max_markers)))):
            marker, o = _marker(buf, o, f)
            read.append(marker)
        if (count - len(read)) * MIN_MARKER_BYTES > len(buf) - o:
            raise WireError('more markers than bytes')
    except struct.error:
        raise WireError('message past the end') from None
    return MarkerArrayView(MarkerList(read, count))


def odometry_view(raw: bytes) -> OdometryView:
    """
    Read a serialized nav_msgs/Odometry.

    :raises WireError: the bytes are not plain CDR of an Odometry.
    """
    try:
        buf, f = _payload(raw)
        stamp = Stamp(*f.stamp(buf, 0))
        frame_id, o = _string(buf, 8, f.u32)
        child, o = _string(buf, o, f.u32)
        o = (o + 7) & ~7
        px, py, pz, qx, qy, qz, qw = f.pose(buf, o)
        o += 56 + 288                                 # pose, then covariance float64[36]
        lx, ly, lz, ax, ay, az = f.twist(buf, o)
        if o + 48 + 288 > len(buf):
            raise WireError('message past the end')
    except struct.error:
        raise WireError('message past the end') from None
    return OdometryView(
        Header(stamp, frame_id), child,
        PoseWithCovariance(Pose(Vector3(px, py, pz), Quaternion(qx, qy, qz, qw))),
        TwistWithCovariance(Twist(Vector3(lx, ly, lz), Vector3(ax, ay, az))))
