"""
wire: the CDR views of MarkerArray and Odometry read what rclpy's own decoder reads.

Random messages (every field filled, empty and non-empty sequences, unicode strings, values the
adapters reject) are serialized by rclpy; the adapters must give the same updates, samples and
rejections from ``wire``'s view as from rclpy's decoding, and every truncation or corruption of
the bytes must give either that same result or ``WireError``, never another exception.
"""

import math
import struct

from builtin_interfaces.msg import Duration, Time
from deepc_avoidance import adapters, wire
from deepc_avoidance.adapters import Rejected
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray, UVCoordinate

FRAMES = ['map', '/map', 'base_link', '', 'odom', 'kärta', 'map\u00e9']
NAMES = ['', 'sonar', 'load', 'rock/1', 'ß∂ƒ', 'x' * 70]
TYPES = [Marker.CYLINDER, Marker.SPHERE, Marker.CUBE, Marker.ARROW, 42]
ACTIONS = [Marker.ADD, Marker.ADD, Marker.MODIFY, Marker.DELETE, Marker.DELETEALL, 7]


def _float(rng):
    """Draw a float the adapters may take or reject (NaN, inf, huge, negative, zero)."""
    pick = rng.random()
    if pick < 0.03:
        return math.nan
    if pick < 0.05:
        return math.inf
    if pick < 0.07:
        return 2.0e7
    if pick < 0.10:
        return 0.0
    return float(rng.normal(0.0, 50.0))


def _text(rng, options=NAMES):
    return options[int(rng.integers(len(options)))]


def _marker(rng):
    m = Marker()
    m.header.stamp = Time(sec=int(rng.integers(0, 2_000_000_000)),
                          nanosec=int(rng.integers(0, 1_000_000_000)))
    m.header.frame_id = _text(rng, FRAMES)
    m.ns = _text(rng)
    m.id = int(rng.integers(-2**31, 2**31))
    m.type = TYPES[int(rng.integers(len(TYPES)))]
    m.action = ACTIONS[int(rng.integers(len(ACTIONS)))]
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (_float(rng) for _ in range(3))
    q = rng.normal(size=4) if rng.random() > 0.05 else np.zeros(4)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = (
        float(v) for v in q)
    m.scale.x, m.scale.y, m.scale.z = (abs(_float(rng)) * (1 if rng.random() > 0.05 else -1)
                                       for _ in range(3))
    m.color = ColorRGBA(r=float(rng.random()), g=0.5, b=0.25, a=1.0)
    m.lifetime = Duration(sec=int(rng.integers(0, 3)) if rng.random() > 0.05 else -1,
                          nanosec=int(rng.integers(0, 1_000_000_000)))
    m.frame_locked = bool(rng.random() < 0.5)
    m.points = [Point(x=_float(rng), y=1.0, z=2.0) for _ in range(int(rng.integers(0, 4)))]
    m.colors = [ColorRGBA(r=1.0, g=0.0, b=0.0, a=1.0) for _ in range(int(rng.integers(0, 3)))]
    m.texture_resource = _text(rng)
    m.texture.header.stamp = Time(sec=int(rng.integers(0, 100)), nanosec=5)
    m.texture.header.frame_id = _text(rng, FRAMES)
    m.texture.format = _text(rng)
    m.texture.data = [int(v) for v in rng.integers(0, 256, size=int(rng.integers(0, 9)))]
    m.uv_coordinates = [UVCoordinate(u=0.5, v=0.25) for _ in range(int(rng.integers(0, 4)))]
    m.text = _text(rng)
    m.mesh_resource = _text(rng)
    m.mesh_file.filename = _text(rng)
    m.mesh_file.data = [int(v) for v in rng.integers(0, 256, size=int(rng.integers(0, 7)))]
    m.mesh_use_embedded_materials = bool(rng.random() < 0.5)
    return m


def _odometry(rng):
    o = Odometry()
    o.header.stamp = Time(sec=int(rng.integers(0, 2_000_000_000)),
                          nanosec=int(rng.integers(0, 1_000_000_000)))
    o.header.frame_id = _text(rng, FRAMES)
    o.child_frame_id = _text(rng, FRAMES)
    p = o.pose.pose
    p.position.x, p.position.y, p.position.z = (_float(rng) for _ in range(3))
    q = rng.normal(size=4) if rng.random() > 0.05 else np.zeros(4)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in q)
    o.pose.covariance = rng.normal(size=36)
    t = o.twist.twist
    t.linear.x, t.linear.y, t.linear.z = (_float(rng) * 0.05 for _ in range(3))
    t.angular.x, t.angular.y, t.angular.z = (_float(rng) for _ in range(3))
    o.twist.covariance = rng.normal(size=36)
    return o


def _outcome(convert):
    """Return the adapters' result, or the reason of their rejection."""
    try:
        return convert()
    except Rejected as exc:
        return ('rejected', exc.reason)


def _markers_outcome(msg, limit):
    return _outcome(lambda: adapters.marker_updates_from_msg(msg, 'map', 'base_link', limit))


def _odom_outcome(msg):
    return _outcome(lambda: adapters.odom_from_msg(msg, 'map', 'base_link'))


def _bits(value):
    return struct.pack('<d', value)


@pytest.mark.parametrize('seed', range(6))
def test_marker_view_gives_the_updates_and_rejections_of_rclpy_decoding(seed):
    rng = np.random.default_rng(seed)
    for _ in range(40):
        msg = MarkerArray(markers=[_marker(rng) for _ in range(int(rng.integers(0, 12)))])
        raw = serialize_message(msg)
        decoded = deserialize_message(raw, MarkerArray)
        for limit in (0, 3, 5000):
            view = wire.marker_array_view(raw, limit)
            assert len(view.markers) == len(msg.markers)
            assert _markers_outcome(view, limit) == _markers_outcome(decoded, limit)
        view = wire.marker_array_view(raw, 5000)
        for got, want in zip(view.markers._read, msg.markers):
            assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id,
                    got.ns, got.id, got.type, got.action) == (
                want.header.stamp.sec, want.header.stamp.nanosec, want.header.frame_id,
                want.ns, want.id, want.type, want.action)
            for a, b in ((got.pose.position, want.pose.position), (got.scale, want.scale)):
                assert [_bits(a.x), _bits(a.y), _bits(a.z)] == [_bits(b.x), _bits(b.y),
                                                                _bits(b.z)]
            qa, qb = got.pose.orientation, want.pose.orientation
            assert [_bits(v) for v in (qa.x, qa.y, qa.z, qa.w)] == [
                _bits(v) for v in (qb.x, qb.y, qb.z, qb.w)]
            assert (got.lifetime.sec, got.lifetime.nanosec) == (want.lifetime.sec,
                                                                want.lifetime.nanosec)


@pytest.mark.parametrize('seed', range(4))
def test_odometry_view_gives_the_sample_or_rejection_of_rclpy_decoding(seed):
    rng = np.random.default_rng(100 + seed)
    taken = 0
    for _ in range(300):
        raw = serialize_message(_odometry(rng))
        got = _odom_outcome(wire.odometry_view(raw))
        assert got == _odom_outcome(deserialize_message(raw, Odometry))
        taken += not isinstance(got, tuple)
    assert taken > 0            # the random messages include good ones, not only rejections


def test_a_load_like_list_is_read_whole():
    msg = MarkerArray()
    for i in range(50):
        m = Marker(type=Marker.CYLINDER, action=Marker.ADD, ns='load', id=i)
        m.header.frame_id = 'map'
        m.pose.position.x, m.pose.orientation.w = 10.0 * i, 1.0
        m.scale.x = m.scale.y = 12.0
        msg.markers.append(m)
    updates, reasons = adapters.marker_updates_from_msg(
        wire.marker_array_view(serialize_message(msg), 5000))
    assert reasons == [] and [u.key for u in updates] == [f'load/{i}' for i in range(50)]
    assert [u.x_m for u in updates] == [10.0 * i for i in range(50)]
    assert all(u.a_m == u.b_m == 6.0 for u in updates)


def _cut_and_corrupt(raw, rng):
    """Every truncation of ``raw`` and a few hundred single-byte corruptions."""
    for end in range(len(raw)):
        yield raw[:end]
    for _ in range(300):
        b = bytearray(raw)
        b[int(rng.integers(len(b)))] = int(rng.integers(256))
        yield bytes(b)


def test_cut_or_corrupt_marker_bytes_give_a_view_or_wire_error_only():
    rng = np.random.default_rng(7)
    msg = MarkerArray(markers=[_marker(rng) for _ in range(3)])
    raw = serialize_message(msg)
    errors = 0
    for bad in _cut_and_corrupt(raw, rng):
        try:
            view = wire.marker_array_view(bad, 5000)
        except wire.WireError:
            errors += 1
            continue
        _markers_outcome(view, 5000)      # whatever it reads, the adapters take or reject it
    assert errors >= len(raw) - 4         # every cut of the array's own bytes is an error


def test_cut_or_corrupt_odometry_bytes_give_a_view_or_wire_error_only():
    rng = np.random.default_rng(8)
    raw = serialize_message(_odometry(rng))
    errors = 0
    for bad in _cut_and_corrupt(raw, rng):
        try:
            view = wire.odometry_view(bad)
        except wire.WireError:
            errors += 1
            continue
        _odom_outcome(view)
    assert errors >= len(raw)


@pytest.mark.parametrize('header', [b'\x00\x00\x00\x00', b'\x00\x07\x00\x00', b'\x01\x00',
                                    b''])
def test_other_encodings_are_left_to_rclpy(header):
    rng = np.random.default_rng(9)
    for read in (lambda b: wire.marker_array_view(b, 10), wire.odometry_view):
        body = serialize_message(_odometry(rng))[4:]
        with pytest.raises(wire.WireError):
            read(header + body)


def test_markers_past_the_limit_are_counted_not_read():
    rng = np.random.default_rng(10)
    msg = MarkerArray(markers=[_marker(rng) for _ in range(20)])
    raw = serialize_message(msg)
    view = wire.marker_array_view(raw, 5)
    assert len(view.markers) == 20 and len(view.markers._read) == 5
    _, reasons = adapters.marker_updates_from_msg(view, 'map', 'base_link', 5)
    assert reasons.count('too_many_markers') == 15


def test_a_count_the_bytes_cannot_hold_is_a_fault():
    # Eight bytes that say they hold 2**32 - 1 markers must not make the adapters count
    # billions of markers (a list of that many reasons): the bytes cannot hold them.
    raw = wire.CDR_LE + b'\x00\x00' + struct.pack('<I', 2**32 - 1)
    for limit in (0, 5):
        with pytest.raises(wire.WireError):
            wire.marker_array_view(raw, limit)
    # the smallest marker rclpy writes is not smaller than MIN_MARKER_BYTES
    one = serialize_message(MarkerArray(markers=[Marker()]))
    assert len(one) - 8 >= wire.MIN_MARKER_BYTES
