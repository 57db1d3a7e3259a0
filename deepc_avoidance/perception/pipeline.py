"""
The sonar perception pipeline: scans in, tracked obstacles out (no rclpy).

``SonarPerception`` is the pure core of ``sonar_obstacles``; the node, the simulator's offline
runner and the tests drive it the same way::

    perception = SonarPerception(PerceptionParams())
    perception.on_odom(odom_sample)                       # adapters.OdomSample
    result = perception.on_scan_msg(laser_scan, now_s)    # or process_scan(Scan)
    updates = perception.marker_updates()                 # adapters.MarkerUpdate, ns 'sonar'

Each scan: validate (``returns``) -> gate -> world points (pose at each beam's time) ->
clusters -> shapes -> tracks. Rejections are counted by reason in ``rejected``; nothing raises
out of the ``on_*`` methods for a bad message.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field
import math
import time
from typing import Any, Callable, Deque, Dict, Iterable, List, Optional, Sequence, Tuple

from deepc_avoidance.adapters import MarkerUpdate, OdomSample, Rejected
from deepc_avoidance.perception.clusters import cluster_returns, MAX_BEAM_GAP
from deepc_avoidance.perception.returns import (gate_returns, Mount, points_from_cloud_msg,
                                                points_to_world, PointSet, PoseHistory, Scan,
                                                scan_from_msg, scan_geometry, scan_to_world,
                                                select, WorldReturns)
from deepc_avoidance.perception.shapes import cluster_shapes, Shape
from deepc_avoidance.perception.sweeps import concat, cut_coverage, shift_beams, Tail
from deepc_avoidance.perception.tracks import (Coverage, Detection, OCCLUSION_MARGIN_M,
                                               SonarTracker, TrackReport)
import numpy as np

SONAR_NS = 'sonar'
"""Marker namespace of the published tracks."""


SHADOW_BEAMS = 1
"""A cluster's edge is in a nearer cluster's shadow when that one has a return this many beams
beyond it or fewer: the next beam. Two beams (which would bridge one lost beam) also took a
rock one empty beam beside a nearer one as shadowed, and the extraction benchmark's 20 rocks
were then 19 confirmed tracks after 12 scans."""


def shadowed_edges(ranges: np.ndarray, beams: np.ndarray, starts: np.ndarray,
                   counts: np.ndarray) -> np.ndarray:
    """
    Tell which clusters of a fan end at the shadow of a nearer cluster (k,) bool.

    ``ranges`` / ``beams`` are the clusters' returns concatenated (each cluster in beam order,
    starting at ``starts``). A cluster whose first or last beam has, within ``SHADOW_BEAMS``
    beams beyond it, a return of another cluster ``OCCLUSION_MARGIN_M`` nearer than its own
    edge return is cut there by that cluster's shadow: its end is not a silhouette edge, so
    the back-side rule of ``shapes`` (which takes the silhouette for the outline) does not
    hold, like a view cut by the fan's edge (Monte Carlo ``--sensor scan`` seed 38: a rock
    half hidden behind a nearer one was given a 64 m ellipse for its 15 m radius).
    """
    pad = SHADOW_BEAMS
    nearest = np.full(int(beams.max()) + 1 + 2 * pad, np.inf)   # nearest range per beam
    np.minimum.at(nearest, beams + pad, ranges)
    first, last = starts, starts + counts - 1
    lo, hi = beams[first] + pad, beams[last] + pad
    before = np.min([nearest[lo - g] for g in range(1, SHADOW_BEAMS + 1)], axis=0)
    after = np.min([nearest[hi + g] for g in range(1, SHADOW_BEAMS + 1)], axis=0)
    return ((before < ranges[first] - OCCLUSION_MARGIN_M)
            | (after < ranges[last] - OCCLUSION_MARGIN_M))


@dataclass(frozen=True)
class PerceptionParams:
    """Parameters of the pipeline (the node's parameters; units in the names)."""

    min_range_m: float = 1.0
    max_range_m: float = 200.0
    min_intensity: float = 0.0
    cluster_distance_m: float = 2.0
    min_cluster_points: int = 3
    confirm_hits: int = 3
    confirm_window: int = 5
    track_memory_s: float = 60.0
    max_obstacle_speed_mps: float = 15.0
    min_obstacle_radius_m: float = 0.5
    mount: Mount = field(default_factory=lambda: Mount(2.5, 0.0, 0.0))
    world_frame: str = 'map'
    base_frame: str = 'base_link'
    sonar_frame: str = 'sonar_link'
    odom_timeout_s: float = 1.0
    max_beams: int = 20000
    max_points: int = 100000
    exact_ellipse: bool = False

    def problems(self) -> List[str]:
        """Return the rules the parameters break (empty = valid)."""
        out = []
        numbers = {name: getattr(self, name) for name in (
            'min_range_m', 'max_range_m', 'min_intensity', 'cluster_distance_m',
            'track_memory_s', 'max_obstacle_speed_mps', 'min_obstacle_radius_m',
            'odom_timeout_s')}
        numbers.update(mount_x=self.mount.x_m, mount_y=self.mount.y_m,
                       mount_yaw=self.mount.yaw_rad)
        for name, value in numbers.items():
            if not math.isfinite(float(value)):
                out.append(f'{name} must be finite')
        if not 0.0 <= self.min_range_m < self.max_range_m:
            out.append('min_range must be >= 0 and < max_range')
        if not self.cluster_distance_m > 0.0:
            out.append('cluster_distance must be > 0')
        if not 1 <= self.confirm_hits <= self.confirm_window:
            out.append('confirm_hits must be in [1, confirm_window]')
        if self.min_cluster_points < 1:
            out.append('min_cluster_points must be >= 1')
        if not self.track_memory_s > 0.0 or not self.odom_timeout_s > 0.0:
            out.append('track_memory and odom_timeout must be > 0')
        if not self.max_obstacle_speed_mps > 0.0 or not self.min_obstacle_radius_m > 0.0:
            out.append('max_obstacle_speed and min_obstacle_radius must be > 0')
        frames = [self.world_frame, self.base_frame, self.sonar_frame]
        if any(not f.strip('/') for f in frames):
            out.append('frame names must not be empty')
        elif len({f.strip('/') for f in frames}) != 3:
            out.append('world_frame, base_frame and sonar_frame must differ')
        return out


@dataclass
class CycleResult:
    """What one scan produced (for the node's debug markers and the diagnostics)."""

    stamp_s: float
    returns: Optional[WorldReturns]
    clusters: List[Shape]
    extraction_us: float


class SonarPerception:
    """Scans -> tracked obstacles (see the module docstring)."""

    def __init__(self, params: PerceptionParams, *,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        """
        Create the pipeline.

        :raises ValueError: when ``params`` break a rule (``PerceptionParams.problems``).
        """
        problems = params.problems()
        if problems:
            raise ValueError('; '.join(problems))
        self.params = params
        self.clock = clock
        self.poses = PoseHistory(max_gap_s=params.odom_timeout_s)
        self.tracker = self._make_tracker(params)
        self.rejected: Counter = Counter()
        self.counters: Counter = Counter()
        self.last: Optional[CycleResult] = None
        self._extraction_us: Deque[float] = deque(maxlen=100)   # returns -> shapes [us]
        self._tracking_us: Deque[float] = deque(maxlen=100)     # shapes -> tracks [us]
        self._published_ids: set = set()
        self._latest_scan_s: Optional[float] = None
        self._tail: Optional[Tail] = None
        self._pending: Optional[WorldReturns] = None

    @staticmethod
    def _make_tracker(params: PerceptionParams) -> SonarTracker:
        return SonarTracker(confirm_hits=params.confirm_hits,
                            confirm_window=params.confirm_window,
                            track_memory_s=params.track_memory_s,
                            max_obstacle_speed_mps=params.max_obstacle_speed_mps,
                            min_radius_m=params.min_obstacle_radius_m)

    def set_params(self, params: PerceptionParams) -> None:
        """
        Use new parameters from the next scan on (tracks are kept, their rules change).

        :raises ValueError: when ``params`` break a rule (the old ones are kept).
        """
        problems = params.problems()
        if problems:
            raise ValueError('; '.join(problems))
        self.params = params
        self.poses.max_gap_s = params.odom_timeout_s
        t = self.tracker
        t.confirm_hits, t.confirm_window = params.confirm_hits, params.confirm_window
        t.track_memory_s = params.track_memory_s
        t.max_obstacle_speed_mps = params.max_obstacle_speed_mps
        t.min_radius_m = params.min_obstacle_radius_m

    def reset(self) -> None:
        """Forget tracks, odometry and the published set (lifecycle cleanup, time jump)."""
        self.tracker.clear()
        self.poses.clear()
        self._published_ids.clear()
        self._latest_scan_s = None
        self._tail = None
        self.last = None

    # -- inputs -----------------------------------------------------------------------------

    def reject(self, reason: str) -> None:
        """Count a rejected input."""
        self.rejected[reason] += 1

    def on_odom(self, sample: OdomSample) -> None:
        """Record a vehicle pose (world frame)."""
        latest = self.poses.latest_s
        if latest is not None and sample.stamp_s < latest - 5.0:   # time jumped backwards
            self.counters['time_jumps'] += 1
            self.reset()
        self.poses.push(sample.stamp_s, sample.x_m, sample.y_m, sample.yaw_rad)

    def on_scan_msg(self, msg: Any) -> Optional[CycleResult]:
        """Validate and process a LaserScan; None (counted) when it is rejected."""
        p = self.params
        try:
            scan = scan_from_msg(msg, world_frame=p.world_frame, base_frame=p.base_frame,
                                 sonar_frame=p.sonar_frame, max_beams=p.max_beams)
        except Rejected as exc:
            self.reject(exc.reason)
            return None
        return self.process_scan(scan)

    def on_cloud_msg(self, msg: Any) -> Optional[CycleResult]:
        """Validate and process a PointCloud2; None (counted) when it is rejected."""
        p = self.params
        try:
            points = points_from_cloud_msg(msg, world_frame=p.world_frame,
                                           base_frame=p.base_frame, sonar_frame=p.sonar_frame,
                                           max_points=p.max_points)
        except Rejected as exc:
            self.reject(exc.reason)
            return None
        return self.process_points(points)

    # -- processing -------------------------------------------------------------------------

    def process_scan(self, scan: Scan) -> Optional[CycleResult]:
        """
        Process a validated scan; None (counted ``no_odom_at_stamp``) without a pose.

        A mechanically scanning sonar (``time_increment`` > 0) publishes its sweep in pieces:
        a scan that continues the previous one (next beam angle and time) is joined to it, and
        the clusters that reach the last beam of a piece wait for the next piece (an obstacle
        on the boundary is one cluster, not two halves).
        """
        start = self.clock()
        p = self.params
        beams = gate_returns(scan, min_range_m=p.min_range_m, max_range_m=p.max_range_m,
                             min_intensity=p.min_intensity)
        geometry = scan_geometry(scan, self.poses, p.mount)
        if geometry is None:
            self.reject('no_odom_at_stamp')
            return None
        returns = scan_to_world(scan, beams, self.poses, p.mount, geometry)
        self.counters['scans'] += 1
        n = len(scan.ranges)
        tail = self._tail
        self._tail = None
        offset = 0
        if tail is not None and tail.continued_by(scan):
            offset = tail.next_beam
            returns = concat(tail.returns, shift_beams(returns, offset))
        elif tail is not None and len(tail.returns.xy):
            # the sweep ended (fly-back, gap): its waiting clusters touch the last beam
            self._extract(tail.returns, None, tail.beam_width, tail.range_limit, tail.stamp_s,
                          self.clock(), first_beam=tail.first_beam,
                          last_beam=tail.next_beam - 1)
        first_beam = tail.first_beam if offset else 0
        last_beam = offset + n - 1
        # what the scan looked at: its fan from the (mean) sonar position, with its shadows
        origin, bearing = geometry
        full = abs(scan.angle_increment) * n >= 2.0 * math.pi - 1e-9
        shadow = np.where(np.isfinite(scan.ranges) & (scan.ranges >= scan.range_min)
                          & (scan.ranges >= p.min_range_m), scan.ranges, np.inf)
        coverage = None
        if n:
            coverage = Coverage(origin.mean(axis=0), float(bearing[0]),
                                float(bearing[-1] - bearing[0]),
                                max(scan.range_min, p.min_range_m),
                                min(scan.range_max, p.max_range_m), bearing, shadow,
                                all_bearings=full)
        range_limit = min(scan.range_max, p.max_range_m)
        stream = scan.time_increment > 0.0 and not full
        result = self._extract(returns, coverage, abs(scan.angle_increment), range_limit,
                               scan.stamp_s, start, first_beam=-1 if full else first_beam,
                               last_beam=-1 if full else last_beam, stream=stream)
        if stream:
            self._tail = Tail(self._pending, scan, offset + n, first_beam, range_limit)
        return result

    def process_points(self, points: PointSet) -> Optional[CycleResult]:
        """Process a validated point set; None (counted ``no_odom_at_stamp``) without a pose."""
        start = self.clock()
        p = self.params
        world = points_to_world(points, self.poses, p.mount)
        if world is None:
            self.reject('no_odom_at_stamp')
            return None
        self.counters['scans'] += 1
        keep = np.flatnonzero((world.ranges >= p.min_range_m) & (world.ranges <= p.max_range_m)
                              & (True if points.intensities is None
                                 else points.intensities >= p.min_intensity))
        returns = select(world, keep)
        coverage = None
        if len(returns.xy) >= 2:
            rel = np.angle(np.exp(1j * (returns.bearing - returns.bearing[0])))
            coverage = Coverage(returns.origin[0], float(returns.bearing[0] + rel.min()),
                                float(rel.max() - rel.min()), p.min_range_m,
                                float(returns.ranges.max()))
        return self._extract(returns, coverage, 0.0, p.max_range_m, points.stamp_s, start)

    def _extract(self, returns: WorldReturns, coverage: Optional[Coverage],
                 beam_width_rad: float, range_limit_m: float, stamp_s: float, start: float, *,
                 first_beam: int = -1, last_beam: int = -1, stream: bool = False,
                 ) -> CycleResult:
        p = self.params
        if self._latest_scan_s is not None and stamp_s < self._latest_scan_s - 1.0:
            self.counters['time_jumps'] += 1          # bag loop, simulator restart
            self.tracker.clear(report_deleted=True)   # the published ids get a DELETE
        self._latest_scan_s = stamp_s
        groups = cluster_returns(returns.xy, returns.ranges, returns.beam, beam_width_rad,
                                 cluster_distance_m=p.cluster_distance_m,
                                 min_points=p.min_cluster_points)
        self._pending = select(returns, np.zeros(0, int))
        if stream and groups:
            # clusters reaching the last beam of a sweep piece wait for the next piece
            open_end = [g for g in groups if int(returns.beam[g].max()) >= last_beam -
                        MAX_BEAM_GAP]
            if open_end:
                waiting = np.concatenate(open_end)
                low = int(returns.beam[waiting].min())
                tail = np.flatnonzero(returns.beam >= low)
                self._pending = select(returns, tail)
                groups = [g for g in groups if int(returns.beam[g].min()) < low]
                if coverage is not None:
                    coverage = cut_coverage(coverage, returns.bearing[tail].min(),
                                            returns.bearing[tail].max())
        if groups:
            order = np.concatenate(groups)
            counts = np.array([len(g) for g in groups])
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            origin = np.add.reduceat(returns.origin[order], starts, axis=0) / counts[:, None]
            times = np.add.reduceat(returns.times[order], starts) / counts
            fan = bool(returns.beam[0] >= 0)       # beam order (a fan), not a point cloud
            shapes = cluster_shapes(returns.xy[order], origin, starts, counts,
                                    min_radius_m=p.min_obstacle_radius_m, exact=p.exact_ellipse,
                                    ordered=fan)
            far = np.maximum.reduceat(returns.ranges[order], starts)
            beams = returns.beam[order]
            lo, hi = np.minimum.reduceat(beams, starts), np.maximum.reduceat(beams, starts)
            cut = ((far >= range_limit_m - p.cluster_distance_m)
                   | ((first_beam >= 0) & (lo <= first_beam + MAX_BEAM_GAP))
                   | ((last_beam >= 0) & (hi >= last_beam - MAX_BEAM_GAP)))
            if fan:
                cut |= shadowed_edges(returns.ranges[order], beams, starts, counts)
            cut = cut.tolist()
        else:
            shapes, times, cut = [], np.zeros(0), []
        extraction_us = (self.clock() - start) * 1e6
        detections = []
        if groups:
            xy_sorted = returns.xy[order]
            detections = [Detection(shape, float(t), c, xy_sorted[b:b + k], o)
                          for shape, t, c, b, k, o in zip(shapes, times, cut, starts.tolist(),
                                                          counts.tolist(), origin)]
        t_scan = float(returns.times.mean()) if len(returns.times) else stamp_s
        self.tracker.update(detections, coverage, max(t_scan, stamp_s))
        self._tracking_us.append((self.clock() - start) * 1e6 - extraction_us)
        self._extraction_us.append(extraction_us)
        self.counters['returns'] += len(returns.xy)
        self.counters['clusters'] += len(groups)
        self.last = CycleResult(stamp_s, returns, shapes, extraction_us)
        return self.last

    # -- outputs ----------------------------------------------------------------------------

    def expire(self, now_s: float) -> None:
        """Drop tracks whose memory ran out at ``now_s`` (sensor-stamp clock) [s]."""
        self.tracker.expire(now_s)

    def confirmed(self) -> List[TrackReport]:
        """Return the confirmed tracks (live, also out of view), by id."""
        return self.tracker.reports(confirmed=True)

    def tentative(self) -> List[TrackReport]:
        """Return the tentative tracks, by id."""
        return self.tracker.reports(confirmed=False)

    def marker_updates(self) -> List[MarkerUpdate]:
        """
        Return this cycle's obstacle list as marker updates (world frame, ns ``sonar``).

        Every confirmed track is an ADD (stamped with its latest hit, lifetime 0); every
        published track dropped since the last call is a DELETE (stamped with the time it was
        dropped at: the scan that missed it, or the expiry).
        """
        frame = 'world'
        out = []
        dropped_s = self.tracker.pruned_s or 0.0
        for tid in self.tracker.take_deleted():
            if tid in self._published_ids:
                self._published_ids.discard(tid)
                out.append(MarkerUpdate(f'{SONAR_NS}/{tid}', 'delete', dropped_s, frame))
        for r in self.confirmed():
            self._published_ids.add(r.track_id)
            out.append(MarkerUpdate(f'{SONAR_NS}/{r.track_id}', 'add', r.stamp_s, frame,
                                    r.x_m, r.y_m, r.yaw_rad, r.a_m, r.b_m, 0.0))
        return out

    def diagnostics(self) -> Dict[str, str]:
        """Return the diagnostics key/values (counts, extraction time)."""
        times = list(self._extraction_us)
        values = {
            'scans': str(self.counters['scans']),
            'scans rejected': str(sum(self.rejected.values())),
            'returns': str(self.counters['returns']),
            'clusters': str(self.counters['clusters']),
            'tentative tracks': str(len(self.tentative())),
            'confirmed tracks': str(len(self.confirmed())),
            'extraction mean us': f'{np.mean(times):.0f}' if times else '-',
            'extraction max us': f'{np.max(times):.0f}' if times else '-',
            'tracking mean us': (f'{np.mean(self._tracking_us):.0f}' if self._tracking_us
                                 else '-'),
        }
        for reason, count in sorted(self.rejected.items()):
            values[f'rejected {reason}'] = str(count)
        return values


def scan_from_fields(fields: Any, frame: str = 'sonar') -> Scan:
    """Build a :class:`Scan` from ``sim.beams.ScanFields`` (or anything with those fields)."""
    intensities = getattr(fields, 'intensities', None)
    return Scan(float(fields.stamp_s), frame, float(fields.angle_min),
                float(fields.angle_increment), float(fields.time_increment),
                float(fields.range_min), float(fields.range_max),
                np.asarray(fields.ranges, dtype=np.float64),
                None if intensities is None or len(intensities) == 0
                else np.asarray(intensities, dtype=np.float64))


def perceive(perception: SonarPerception, scans: Iterable[Any],
             poses: Sequence[Tuple[float, float, float, float]] = ()) -> List[MarkerUpdate]:
    """
    Offline loop step: feed poses and scans, return the obstacle list for the guidance.

    The entry point for the offline runner (``benchmark --sensor scan``): the simulator's raw
    scans (``sim.beams.ScanFields``, sonar frame) and the vehicle poses since the previous call
    (t, x, y, yaw) go in, the ``MarkerUpdate`` list for ``GuidanceSession`` / the guidance's
    ``ObstacleTracker`` comes out (ADD of every confirmed track, DELETE of dropped ones).
    """
    for t, x, y, yaw in poses:
        perception.poses.push(float(t), float(x), float(y), float(yaw))
    latest = None
    for fields in scans:
        perception.process_scan(scan_from_fields(fields))
        latest = float(fields.stamp_s)
    if latest is not None:
        perception.expire(latest)
    return perception.marker_updates()
