"""
Sonar returns: message validation, gating and placement in the world frame (no rclpy).

Like ``adapters``, the message readers are duck-typed (rclpy or rosbags messages, test
doubles) and raise :class:`deepc_avoidance.adapters.Rejected` with a machine-readable reason:

``malformed``, ``bad_stamp``, ``unknown_frame``, ``bad_angle_increment`` (zero or non-finite),
``bad_angle`` (non-finite angle_min), ``bad_time_increment``, ``bad_range_limits``
(range_max <= 0, range_min > range_max, non-finite), ``bad_lengths`` (intensities neither empty
nor as long as ranges), ``too_many_beams``, ``no_xy_fields``, ``bad_field_type``,
``bad_point_step``, ``bad_row_step``, ``bad_data_size``, ``too_many_points``.

Frames: the sonar frame (``sonar_frame``, mounted on the body at ``Mount``), the body frame
(``base_frame``) or the world frame (``world_frame``). REP-103: x forward, y left, angles CCW.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math
from typing import Any, List, Optional, Tuple

from deepc_avoidance.adapters import Rejected, stamp_to_s
import numpy as np

MAX_BEAMS = 20000
"""Largest accepted LaserScan (beams per message)."""

MAX_POINTS = 100000
"""Largest accepted PointCloud2 (points per message)."""

MAX_SCAN_DURATION_S = 60.0
"""Largest accepted ``time_increment * (beams - 1)`` [s] (a slow mechanical sweep)."""

FLOAT32 = 7
FLOAT64 = 8
"""sensor_msgs/PointField datatypes accepted for x, y, intensity."""


@dataclass(frozen=True)
class Mount:
    """Pose of the sonar frame in the body frame: x, y [m], yaw [rad]."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Scan:
    """
    A validated LaserScan (sensor_msgs field names and units).

    :ivar stamp_s: time of beam 0 [s].
    :ivar frame: ``'sonar'``, ``'body'`` or ``'world'``.
    :ivar angle_min, angle_increment: beam i at angle_min + i * angle_increment [rad].
    :ivar time_increment: beam i measured at stamp_s + i * time_increment [s] (>= 0).
    :ivar range_min, range_max: valid returns lie in [range_min, range_max] [m].
    :ivar ranges: (n,) float64 [m]; +inf no return, -inf too close, NaN invalid (REP-117).
    :ivar intensities: (n,) float64 or None.
    """

    stamp_s: float
    frame: str
    angle_min: float
    angle_increment: float
    time_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray
    intensities: Optional[np.ndarray] = None

    @property
    def angles(self) -> np.ndarray:
        """Beam angles in the scan frame [rad]."""
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))

    @property
    def times(self) -> np.ndarray:
        """Beam times [s]."""
        return self.stamp_s + self.time_increment * np.arange(len(self.ranges))


@dataclass(frozen=True)
class PointSet:
    """
    Validated detections of a PointCloud2: ``xy`` (n, 2) [m] in ``frame``, at ``stamp_s``.

    :ivar intensities: (n,) or None.
    """

    stamp_s: float
    frame: str
    xy: np.ndarray
    intensities: Optional[np.ndarray] = None


def classify_sensor_frame(frame_id: Any, *, world_frame: str, base_frame: str,
                          sonar_frame: str) -> str:
    """
    Return ``'sonar'``, ``'body'`` or ``'world'`` for a header frame id (leading ``/`` ignored).

    :raises Rejected: ``'unknown_frame'`` (also for an empty frame), ``'malformed'``.
    """
    if not isinstance(frame_id, str):
        raise Rejected('malformed', 'frame_id')
    name = frame_id.lstrip('/')
    for frame, kind in ((sonar_frame, 'sonar'), (base_frame, 'body'), (world_frame, 'world')):
        if name and name == frame.lstrip('/'):
            return kind
    raise Rejected('unknown_frame', repr(frame_id))


def _float(value: Any, name: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise Rejected('malformed', f'{name} is not a number') from None


def _array(values: Any, name: str, limit: int) -> np.ndarray:
    try:
        count = len(values)
    except TypeError:
        raise Rejected('malformed', f'{name} is not a sequence') from None
    if count > limit:
        raise Rejected('too_many_beams', f'{count} {name} > {limit}')
    try:
        return np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise Rejected('malformed', f'{name} are not numbers') from None


def scan_from_msg(msg: Any, *, world_frame: str = 'map', base_frame: str = 'base_link',
                  sonar_frame: str = 'sonar_link', max_beams: int = MAX_BEAMS) -> Scan:
    """
    Validate a sensor_msgs/LaserScan and return a :class:`Scan`.

    :raises Rejected: see the module docstring for the reasons.
    """
    try:
        header = msg.header
        raw_ranges = msg.ranges
        raw_intensities = msg.intensities
        fields = (msg.angle_min, msg.angle_increment, msg.time_increment,
                  msg.range_min, msg.range_max)
    except AttributeError:
        raise Rejected('malformed', 'not a LaserScan') from None
    stamp_s = stamp_to_s(header.stamp)
    frame = classify_sensor_frame(header.frame_id, world_frame=world_frame,
                                  base_frame=base_frame, sonar_frame=sonar_frame)
    angle_min, angle_increment, time_increment, range_min, range_max = (
        _float(v, n) for v, n in zip(fields, ('angle_min', 'angle_increment', 'time_increment',
                                              'range_min', 'range_max')))
    if not math.isfinite(angle_min) or abs(angle_min) > 100.0:
        raise Rejected('bad_angle', f'angle_min = {angle_min!r}')
    if not math.isfinite(angle_increment) or angle_increment == 0.0 or \
            abs(angle_increment) > math.pi:
        raise Rejected('bad_angle_increment', f'{angle_increment!r}')
    if not (math.isfinite(range_max) and range_max > 0.0 and math.isfinite(range_min)
            and 0.0 <= range_min <= range_max):
        raise Rejected('bad_range_limits', f'range_min {range_min!r}, range_max {range_max!r}')
    ranges = _array(raw_ranges, 'ranges', max_beams)
    intensities = _array(raw_intensities, 'intensities', max_beams)
    if len(intensities) not in (0, len(ranges)):
        raise Rejected('bad_lengths', f'{len(intensities)} intensities for {len(ranges)} '
                       'ranges')
    if not math.isfinite(time_increment) or time_increment < 0.0 or \
            time_increment * max(0, len(ranges) - 1) > MAX_SCAN_DURATION_S:
        raise Rejected('bad_time_increment', f'{time_increment!r}')
    return Scan(stamp_s, frame, angle_min, angle_increment, time_increment, range_min,
                range_max, ranges, intensities if len(intensities) else None)


def points_from_cloud_msg(msg: Any, *, world_frame: str = 'map', base_frame: str = 'base_link',
                          sonar_frame: str = 'sonar_link',
                          max_points: int = MAX_POINTS) -> PointSet:
    """
    Validate a sensor_msgs/PointCloud2 and return its x, y (and intensity) as a PointSet.

    Fields ``x`` and ``y`` (FLOAT32 or FLOAT64) are required, ``intensity`` is optional; any
    offsets and ``point_step`` the message declares are honoured (``is_bigendian`` too).
    Points with a non-finite x or y are dropped here (an organised cloud marks holes so).

    :raises Rejected: see the module docstring for the reasons.
    """
    try:
        header = msg.header
        fields = list(msg.fields)
        point_step = int(msg.point_step)
        row_step = int(msg.row_step)
        width = int(msg.width)
        height = int(msg.height)
        big_endian = bool(msg.is_bigendian)
        data = msg.data
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise Rejected('malformed', 'not a PointCloud2') from None
    stamp_s = stamp_to_s(header.stamp)
    frame = classify_sensor_frame(header.frame_id, world_frame=world_frame,
                                  base_frame=base_frame, sonar_frame=sonar_frame)
    layout = {}
    for field in fields:
        try:
            name, offset, datatype, count = (str(field.name), int(field.offset),
                                             int(field.datatype), int(field.count))
        except (AttributeError, TypeError, ValueError, OverflowError):
            raise Rejected('malformed', 'PointField') from None
        if name in ('x', 'y', 'intensity'):
            if datatype not in (FLOAT32, FLOAT64) or count < 1:
                raise Rejected('bad_field_type', f'{name}: datatype {datatype}, count {count}')
            layout[name] = (offset, datatype)
    if 'x' not in layout or 'y' not in layout:
        raise Rejected('no_xy_fields', ', '.join(sorted(layout)) or 'no fields')
    if width < 0 or height < 0:
        raise Rejected('malformed', 'negative width/height')
    n = width * height
    if n > max_points:
        raise Rejected('too_many_points', f'{n} > {max_points}')
    ends = [off + (4 if dt == FLOAT32 else 8) for off, dt in layout.values()]
    if point_step <= 0 or any(off < 0 for off, _ in layout.values()) or max(ends) > point_step:
        raise Rejected('bad_point_step', f'point_step {point_step}, fields end at {max(ends)}')
    if row_step != point_step * width:
        raise Rejected('bad_row_step', f'row_step {row_step} != point_step {point_step} x '
                       f'width {width}')
    try:
        buffer = bytes(data) if not isinstance(data, (bytes, bytearray)) else data
    except (TypeError, ValueError):
        raise Rejected('malformed', 'data') from None
    if len(buffer) != row_step * height:
        raise Rejected('bad_data_size', f'{len(buffer)} bytes != row_step {row_step} x height '
                       f'{height}')
    raw = np.frombuffer(buffer, dtype=np.uint8).reshape(n, point_step) if n else \
        np.zeros((0, point_step), np.uint8)
    order = '>' if big_endian else '<'

    def column(name: str) -> np.ndarray:
        offset, datatype = layout[name]
        size = 4 if datatype == FLOAT32 else 8
        kind = np.dtype(f'{order}f{size}')
        return np.ascontiguousarray(raw[:, offset:offset + size]).view(kind).reshape(-1) \
            .astype(np.float64)

    xy = np.column_stack([column('x'), column('y')]) if n else np.zeros((0, 2))
    intensities = column('intensity') if 'intensity' in layout and n else None
    keep = np.all(np.isfinite(xy), axis=1) & (np.abs(xy) < 1e6).all(axis=1)
    if intensities is not None:
        keep &= np.isfinite(intensities)
        intensities = intensities[keep]
    return PointSet(stamp_s, frame, xy[keep], intensities)


def gate_returns(scan: Scan, *, min_range_m: float = 0.0, max_range_m: float = math.inf,
                 min_intensity: float = -math.inf) -> np.ndarray:
    """
    Return the indices of the beams that carry a usable return.

    A return is usable when its range is finite (REP-117: +inf = no return, -inf = too close,
    NaN = invalid) and within [max(range_min, min_range), min(range_max, max_range)], and its
    intensity (when the scan has intensities) is finite and >= ``min_intensity``.
    """
    r = scan.ranges
    low = max(scan.range_min, min_range_m)
    high = min(scan.range_max, max_range_m)
    with np.errstate(invalid='ignore'):
        ok = np.isfinite(r) & (r >= low) & (r <= high)
        if scan.intensities is not None:
            ok &= np.isfinite(scan.intensities) & (scan.intensities >= min_intensity)
    return np.flatnonzero(ok)


class PoseHistory:
    """
    Odometry poses (t, x, y, yaw) sorted by stamp; linear interpolation at any time.

    Yaw is interpolated along the shorter way round. A time before the first pose or after the
    last one by more than ``max_gap_s`` has no pose; within it the nearest end pose is used.
    """

    def __init__(self, *, history_s: float = 120.0, max_gap_s: float = 1.0) -> None:
        """Create an empty history keeping ``history_s`` of poses."""
        self.history_s = float(history_s)
        self.max_gap_s = float(max_gap_s)
        self._t: List[float] = []
        self._pose: List[Tuple[float, float, float]] = []

    def push(self, t_s: float, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Add a pose (any order; a pose at an existing stamp replaces it)."""
        index = bisect.bisect_left(self._t, t_s)
        if index < len(self._t) and self._t[index] == t_s:
            self._pose[index] = (x_m, y_m, yaw_rad)
        else:
            self._t.insert(index, t_s)
            self._pose.insert(index, (x_m, y_m, yaw_rad))
        drop = bisect.bisect_left(self._t, self._t[-1] - self.history_s)
        if drop > 0:
            del self._t[:drop]
            del self._pose[:drop]

    def clear(self) -> None:
        """Forget every pose."""
        self._t.clear()
        self._pose.clear()

    def __len__(self) -> int:
        """Return the number of poses kept."""
        return len(self._t)

    @property
    def latest_s(self) -> Optional[float]:
        """Stamp of the newest pose [s], None when empty."""
        return self._t[-1] if self._t else None

    def interpolate(self, times_s: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]]:
        """
        Return (x, y, yaw) arrays at ``times_s``, or None if any time has no pose.

        :param times_s: (n,) times [s].
        """
        if not self._t:
            return None
        times = np.asarray(times_s, dtype=np.float64)
        if times.size and (times.min() < self._t[0] - self.max_gap_s
                           or times.max() > self._t[-1] + self.max_gap_s):
            return None
        lo = max(0, bisect.bisect_left(self._t, float(times.min())) - 1) if times.size else 0
        hi = min(len(self._t), bisect.bisect_right(self._t, float(times.max())) + 1) \
            if times.size else 1
        t = np.asarray(self._t[lo:hi])
        pose = np.asarray(self._pose[lo:hi])
        x, y, yaw = pose[:, 0], pose[:, 1], np.unwrap(pose[:, 2])
        if len(t) == 1:
            ones = np.ones_like(times)
            return x[0] * ones, y[0] * ones, yaw[0] * ones
        return np.interp(times, t, x), np.interp(times, t, y), np.interp(times, t, yaw)


@dataclass(frozen=True)
class WorldReturns:
    """
    Usable returns placed in the world frame.

    :ivar xy: (n, 2) world positions [m].
    :ivar origin: (n, 2) world position of the sonar at each return's time [m].
    :ivar ranges: (n,) range from the sonar [m].
    :ivar times: (n,) measurement times [s].
    :ivar beam: (n,) beam index (order of the fan), -1 for point clouds.
    :ivar bearing: (n,) world bearing of each beam [rad].
    """

    xy: np.ndarray
    origin: np.ndarray
    ranges: np.ndarray
    times: np.ndarray
    beam: np.ndarray
    bearing: np.ndarray


def sensor_poses(frame: str, times_s: np.ndarray, poses: Optional[PoseHistory], mount: Mount,
                 ) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """
    Return the world pose (x, y, yaw) of the scan frame's origin at each time, or None.

    ``'world'``: the identity (no odometry needed); ``'body'``: the vehicle pose;
    ``'sonar'``: the vehicle pose composed with the mount.
    """
    if frame == 'world':
        zeros = np.zeros(len(times_s))
        return zeros, zeros.copy(), zeros.copy()
    if poses is None:
        return None
    pose = poses.interpolate(times_s)
    if pose is None:
        return None
    x, y, yaw = pose
    if frame == 'body':
        return x, y, yaw
    c, s = np.cos(yaw), np.sin(yaw)
    return (x + c * mount.x_m - s * mount.y_m, y + s * mount.x_m + c * mount.y_m,
            yaw + mount.yaw_rad)


def scan_geometry(scan: Scan, poses: Optional[PoseHistory], mount: Mount,
                  ) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """
    Return (origin (n, 2), bearing (n,)) of the beams, or None without odometry.

    origin is the sonar's world position and bearing each beam's world bearing, both at the
    beam's own time; None when the odometry does not cover the beam times.
    """
    pose = sensor_poses(scan.frame, scan.times, poses, mount)
    if pose is None:
        return None
    ox, oy, oyaw = pose
    return np.column_stack([ox, oy]), oyaw + scan.angles


def scan_to_world(scan: Scan, beams: np.ndarray, poses: Optional[PoseHistory],
                  mount: Mount, geometry: Optional[Tuple[np.ndarray, np.ndarray]] = None,
                  ) -> Optional[WorldReturns]:
    """
    Place the returns of ``beams`` in the world frame, each with the pose at its own time.

    :param geometry: the scan's :func:`scan_geometry` if already computed.
    :return: The returns, or None when the odometry does not cover the beam times.
    """
    if geometry is None:
        geometry = scan_geometry(scan, poses, mount)
        if geometry is None:
            return None
    origin, bearing = geometry[0][beams], geometry[1][beams]
    r = scan.ranges[beams]
    xy = origin + np.column_stack([r * np.cos(bearing), r * np.sin(bearing)])
    times = scan.stamp_s + scan.time_increment * beams.astype(np.float64)
    return WorldReturns(xy, origin, r, times, beams, bearing)


def points_to_world(points: PointSet, poses: Optional[PoseHistory], mount: Mount,
                    ) -> Optional[WorldReturns]:
    """
    Place the points of a PointSet in the world frame (all at the cloud's stamp).

    The ranges and bearings are taken from the sonar's world position (odometry and mount) when
    the odometry covers the stamp, else from the cloud frame's origin; a sonar- or body-frame
    cloud needs the odometry (None without it).
    """
    xy = points.xy
    stamp = np.array([points.stamp_s])
    pose = sensor_poses(points.frame, stamp, poses, mount)
    if pose is None:
        return None
    fx, fy, fyaw = (float(v[0]) for v in pose)
    c, s = math.cos(fyaw), math.sin(fyaw)
    world = np.column_stack([fx + c * xy[:, 0] - s * xy[:, 1], fy + s * xy[:, 0] + c * xy[:, 1]])
    sonar = sensor_poses('sonar', stamp, poses, mount) if points.frame != 'sonar' else pose
    ox, oy = (fx, fy) if sonar is None else (float(sonar[0][0]), float(sonar[1][0]))
    d = world - (ox, oy)
    origin = np.tile([ox, oy], (len(xy), 1))
    return WorldReturns(world, origin, np.hypot(d[:, 0], d[:, 1]),
                        np.full(len(xy), points.stamp_s),
                        np.full(len(xy), -1), np.arctan2(d[:, 1], d[:, 0]))


def select(returns: WorldReturns, index: np.ndarray) -> WorldReturns:
    """Return the subset ``index`` of ``returns``."""
    return WorldReturns(returns.xy[index], returns.origin[index], returns.ranges[index],
                        returns.times[index], returns.beam[index], returns.bearing[index])
