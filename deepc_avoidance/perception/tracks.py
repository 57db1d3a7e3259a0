"""
Tracks of sonar clusters: association, M-of-N confirmation, velocity, memory (no rclpy).

* **Association**: each track is predicted to the scan's time with its velocity; detections
  and tracks are paired by ``scipy.optimize.linear_sum_assignment`` on the centre distances,
  pairs farther apart than the track's gate being forbidden. The gate is ``GATE_M`` plus the
  larger of the two sizes plus the distance the obstacle may have moved unseen:
  ``max_obstacle_speed`` times the time since its last hit for a track of one detection,
  ``MANOEUVRE_MPS`` times it for a track with a velocity (two detections: their difference;
  more: the fit), capped at ``MAX_GATE_TIME_S``. Random clutter rarely lands three times on a
  straight line, which is what confirmation then asks of it.
  Confirmed tracks are preferred over tentative ones by ``TENTATIVE_PENALTY_M``.
* **Coverage**: a scan *covers* a track when the track's predicted position lies within the
  scan's fan (bearing span and ranges) and is not shadowed by a nearer return on its beam.
  Only covering scans count for confirmation and misses, so an obstacle outside a scanning
  sonar's current sector, or behind another, is neither confirmed nor dropped by them.
* **Confirmation (M of N)**: a tentative track becomes confirmed after ``confirm_hits`` hits in
  the last ``confirm_window`` scans that covered it; it is dropped as soon as that can no
  longer happen, or when not hit for ``TENTATIVE_MEMORY_S``. Isolated clutter (one return, a
  different place in the next scan) therefore never becomes a confirmed track.
* **Bodies that are not round**: the returns of the last ``ACCUMULATED_HITS`` hits are kept
  and the extent is the shape of all of them together (moved with the track's velocity); a
  still one is placed at that shape's centre. Views cut by the fan's edge or the range limit
  count as hits but give no position (their centre slides along a long body as the vehicle
  passes and would look like motion).
* **Velocity and position**: ``deepc_avoidance.tracking.fit_velocity`` over the track's
  detections, the estimator of the guidance's obstacle memory (one track model): least-squares
  line fits over the short, long and recent windows, shrunk by their significance. A fit
  faster than ``max_obstacle_speed`` restarts the history (a wrong association).
* **Extent**: the largest (by area) shape among the last ``EXTENT_WINDOW`` hits (among their
  circles only when at least half of them are circles: a round body whose circle fit failed
  once on noise or clutter does not take the reflected ellipse of that scan, nor its centre
  as a position): a shape seen
  from one side is covered by the back-side rule of ``shapes``; as more is seen (or when the
  one-sided views leave the window) it converges to the shape of the recent views. An
  ellipse of a cluster cut by the range limit or the edge of the fan is not used (it may miss
  the cut-off part) while the track has one that is not cut. A track seen in cut views only
  (a large body close beside the vehicle, at the edge of the fan) is confirmed by M of N like
  any other, held at the median of its recent cut views' centres, with the median (by area)
  of its recent cut shapes grown by ``CUT_ONLY_GROWTH`` (a cut view misses the cut-off
  part): it was never confirmed before, and scan Monte Carlo seed 187's 27 x 17 m mover,
  seen cut for 24 s as it closed in from the side, reached the guidance only when the vehicle
  was inside its zone.
* **Memory**: a confirmed track is kept (and re-published) while out of view until it has not
  been hit for ``track_memory`` seconds; it is dropped earlier when ``confirm_window``
  successive covering scans missed it (in view and not there). Ids are stable integers from 1,
  never reused; a dropped confirmed track is reported once for a DELETE.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math
from typing import Deque, Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.geometry import equations as eq
from deepc_avoidance.perception.association import (  # noqa: F401 (re-exported)
    associate, Coverage, Detection, FIXED_RADIUS_STEPS, OCCLUSION_MARGIN_M, refine_round_centres)
from deepc_avoidance.perception.shapes import cluster_shapes, Shape
from deepc_avoidance.tracking import fit_velocity
import numpy as np

GATE_M = 3.0
"""Gate radius at zero time and size [m] (noise of a centre estimate)."""

MANOEUVRE_MPS = 3.0
"""Speed error assumed for a track that has a velocity [m/s]."""

MAX_GATE_TIME_S = 2.0
"""The gate grows with the time since the last hit up to this long [s]."""

TENTATIVE_PENALTY_M = 1.0
"""Added to the cost of pairing a detection with a tentative track [m]."""

TENTATIVE_MEMORY_S = 10.0
"""A tentative track not hit for this long is dropped [s]."""

EXTENT_WINDOW = 8
"""Hits whose shapes are kept for the extent."""

HISTORY = 64
"""Most detections kept per track for the velocity fit."""

LONG_WINDOW_S = 16.0
"""Detections older than this (before the latest) are dropped: the long fit of
``tracking.fit_velocity`` spans the kept history [s]."""

STILL_MPS = 0.3
"""A body that is not round and moves slower than this is placed at the centre of all that was
seen of it (its accumulated returns) [m/s]."""

MOVER_POINTS = 10
"""A round body moving at least ``STILL_MPS`` with at least this many positions keeps its
velocity through hits that give no position (see ``SonarTracker._hit``)."""

ACCUMULATED_HITS = 40
"""Hits whose returns are kept per track for the shape of a body that is not round."""

ACCUMULATED_POINTS = 200
"""At most this many accumulated returns enter that shape (evenly thinned)."""

UNION_EVERY = 4
"""That shape is recomputed every this many hits (it changes slowly)."""

CUT_ONLY_GROWTH = 1.5
"""A track seen in cut views only takes the median of them (by area) grown by this factor: a view
cut by the fan's edge misses the cut-off part (measured on the library's scan scenarios: 8.6-10.6 m
for a 12 m rock, 7.9 m for an 8 m one; the extent must not be below the body's)."""

OUTLIER_AREA_RATIO = 4.0
"""A shape of a track's window more than this many times the area of all the others (three or
more) is an outlier and not the extent (``_largest``)."""

PARTIAL_VIEW_RATIO = 0.5
"""A view whose semi-major axis is below this fraction of the smallest semi-minor axis of the
track's recent shapes is a patch of the body, not the body: a hit but no position (scan Monte
Carlo seed 64: the vehicle 0.6 m from a 19 m rock saw 3 m of its face, fitted a 0.7 m circle
there, and the track's centre jumped 18 m onto the vehicle; escaping from it led into the
rock)."""

MAX_COVER_GROWTH = 1.5
"""A hit's returns outside the extent grow it (``cover_factor``) by at most this factor; returns
farther out are not this body's (a wrong association, or a track whose centre is off) and leave
it as it is. The growth is not kept: the next hit starts from the window's shapes again (kept,
it fed the gate, which grows with the size, and a track of two rocks and a mover grew to 2 km
in scan Monte Carlo seed 15 and 38)."""


@dataclass
class Track:
    """State of one track (see the module docstring)."""

    track_id: int
    history: Deque[Tuple[float, float, float]]
    shapes: Deque[Shape]
    window: Deque[bool]
    last_hit_s: float
    confirmed: bool = False
    misses_in_view: int = 0
    x_m: float = 0.0
    y_m: float = 0.0
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    a_m: float = 0.0
    b_m: float = 0.0
    yaw_rad: float = 0.0
    cloud: Deque[Tuple[float, np.ndarray, np.ndarray]] = field(
        default_factory=lambda: deque(maxlen=ACCUMULATED_HITS))   # (t, points, sonar origin)
    union: Optional[Shape] = None      # the latest shape of the accumulated returns
    hits: int = 0
    placed: bool = True     # False: history holds only the centre of a cut view (no position)
    cut_shapes: Deque[Shape] = field(default_factory=lambda: deque(maxlen=EXTENT_WINDOW))

    def predict(self, t_s: float, max_speed_mps: float = math.inf) -> Tuple[float, float]:
        """
        Return the position predicted at ``t_s`` [m].

        With the track's velocity, or, for a track of two detections (no fitted velocity
        yet), with their difference (capped at ``max_speed_mps``) -- a young track's, not a
        history aged down to two old positions (scan Monte Carlo seed 345: a rock's last two,
        1 s apart 16 s ago, moved its prediction 34 m off; its views went to a new track,
        which the guidance took for a second rock moving at 2.5 m/s).
        """
        dt = max(0.0, t_s - self.history[-1][0])
        vx, vy = self.vx_mps, self.vy_mps
        if len(self.history) == 2 and dt <= MAX_GATE_TIME_S:
            (t0, x0, y0), (t1, x1, y1) = self.history
            if t1 - t0 > 1e-6:
                vx, vy = (x1 - x0) / (t1 - t0), (y1 - y0) / (t1 - t0)
                speed = math.hypot(vx, vy)
                if speed > max_speed_mps:
                    vx, vy = vx * max_speed_mps / speed, vy * max_speed_mps / speed
        return self.x_m + vx * dt, self.y_m + vy * dt

    def restart(self, t_s: float, x_m: float, y_m: float) -> None:
        """Start the position history again from one position (the older ones are no use)."""
        self.history.clear()
        self.history.append((t_s, x_m, y_m))


@dataclass(frozen=True)
class TrackReport:
    """A track as published: world frame, position at its latest hit ``stamp_s``."""

    track_id: int
    stamp_s: float
    x_m: float
    y_m: float
    a_m: float
    b_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float
    confirmed: bool


def cover_factor(points: np.ndarray, track: 'Track', t_s: float) -> float:
    """
    Return how much the track's extent must be scaled to contain a hit's returns (>= 1 grows).

    The extent (the largest recent circle, or shape, of the window) is placed at the track's
    position moved on to the hit's time; the factor is the largest normalised radius
    sqrt((u / a)^2 + (v / b)^2) of the returns in its axes. A hit whose returns lie outside the
    extent (a view cut by the fan's edge or a shadow is not used for the extent itself, nor a
    round body's failed circle fit) would otherwise leave part of what the sonar sees outside
    the track: scan Monte Carlo seed 165, a 35 x 27 m rock tracked as a 27.6 m circle from its
    first side, returns up to 10.7 m outside it for 60 s, the vehicle flew round the circle's
    zone into it (clearance 0.07 m).
    """
    dt = max(0.0, t_s - track.history[-1][0])
    d = points - (track.x_m + track.vx_mps * dt, track.y_m + track.vy_mps * dt)
    c, s = math.cos(track.yaw_rad), math.sin(track.yaw_rad)
    u = (c * d[:, 0] + s * d[:, 1]) / max(track.a_m, 1e-9)
    v = (-s * d[:, 0] + c * d[:, 1]) / max(track.b_m, 1e-9)
    return float(np.sqrt(np.max(u * u + v * v)))


def _largest(shapes: Sequence[Shape]) -> Shape:
    """
    Return the largest of ``shapes`` by area, unless it is a lone outlier.

    A shape more than ``OUTLIER_AREA_RATIO`` times the area of every other one of three or
    more is one bad view, not more of the body seen (scan Monte Carlo seed 753: one view of a
    21 x 6 m rock was 104 x 22 m, the other seven 16-27 x 10 m; as the largest it stayed the
    extent for the window, and its zone swallowed the vehicle, whose escape led into the next
    rock). A body that does show more (a long side coming into view) is taken from its second
    such view on.
    """
    ordered = sorted(shapes, key=lambda sh: sh.a_m * sh.b_m)
    if len(ordered) >= 3 and ordered[-1].a_m * ordered[-1].b_m > \
            OUTLIER_AREA_RATIO * ordered[-2].a_m * ordered[-2].b_m:
        return ordered[-2]
    return ordered[-1]


def _cut_only_extent(cut_shapes: Sequence[Shape]) -> List[Shape]:
    """
    Return the extent of a track seen in cut views only: the median of them by area, grown.

    (The track is placed at the median of their centres, see ``_hit``.)

    A cut view misses the cut-off part (the library's scan scenarios: 8.6-10.6 m for a 12 m
    rock), so it is grown by ``CUT_ONLY_GROWTH``. The median, not the largest: the shape of a
    view cut by a shadow has a centre off the body's and can be far larger than the body (scan
    Monte Carlo seed 775: views of 28-72 m for a 32 x 19 m rock; the largest, grown, gave a
    108 m track whose zone swallowed the vehicle, and its escape led into the next rock).
    """
    if not cut_shapes:
        return []
    ordered = sorted(cut_shapes, key=lambda sh: sh.a_m * sh.b_m)
    mid = ordered[(len(ordered) - 1) // 2]
    return [mid._replace(a_m=CUT_ONLY_GROWTH * mid.a_m, b_m=CUT_ONLY_GROWTH * mid.b_m)]


def radius_along(axes: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """
    Return each ellipse's radius along the given directions [m].

    A direction d reaches the boundary at |d| / |d~|, with d~ its image in the ellipse's unit
    circle space (eqs. 10-12, ``to_display_space`` about the centre).

    :param axes: (m, 3) semi-axes a, b [m] and yaw [rad] of m ellipses.
    :param offsets: (m, n, 2) n direction vectors per ellipse (any length; zero gives a).
    :return: (m, n) distance from each centre to its boundary along each direction [m].
    """
    a, b, yaw = (axes[:, k:k + 1] for k in range(3))
    rho = np.linalg.norm(eq.to_display_space(offsets, 0.0, yaw, a, b), axis=-1)
    length = np.linalg.norm(offsets, axis=-1)
    return np.where(rho > 0.0, length / np.where(rho > 0.0, rho, 1.0), a)


def _round(shapes: Sequence[Shape]) -> bool:
    """Tell whether at least half of ``shapes`` (and at least one) are circles."""
    circles = sum(1 for sh in shapes if sh.kind == 'circle')
    return circles > 0 and 2 * circles >= len(shapes)


class SonarTracker:
    """Tracks of sonar clusters (see the module docstring)."""

    def __init__(self, *, confirm_hits: int = 3, confirm_window: int = 5,
                 track_memory_s: float = 60.0, max_obstacle_speed_mps: float = 15.0,
                 velocity_window_s: float = 5.0, recent_window_s: float = 2.0,
                 min_velocity_span_s: float = 0.9, min_radius_m: float = 0.5) -> None:
        """Create an empty tracker (``confirm_hits`` <= ``confirm_window``)."""
        self.min_radius_m = float(min_radius_m)
        self._union_due: List[Track] = []
        self.confirm_hits = int(confirm_hits)
        self.confirm_window = int(confirm_window)
        self.track_memory_s = float(track_memory_s)
        self.max_obstacle_speed_mps = float(max_obstacle_speed_mps)
        self.velocity_window_s = float(velocity_window_s)
        self.recent_window_s = float(recent_window_s)
        self.min_velocity_span_s = float(min_velocity_span_s)
        self.tracks: Dict[int, Track] = {}
        self._next_id = 1
        self._deleted: List[int] = []
        self.pruned_s: Optional[float] = None   # latest time tracks were dropped at [s]
        self.counters: Dict[str, int] = {'confirmed': 0, 'dropped': 0, 'velocity_jump': 0,
                                         'created': 0, 'extent_grown': 0}

    # -- one scan ---------------------------------------------------------------------------

    def update(self, detections: Sequence[Detection], coverage: Optional[Coverage],
               t_s: float) -> None:
        """
        Take the detections of one scan.

        :param detections: the clusters' shapes and times.
        :param coverage: what the scan looked at (None: nothing is counted as a miss).
        :param t_s: the scan's (mean) time [s].
        """
        ids = list(self.tracks)
        tracks = [self.tracks[i] for i in ids]
        det_xy = np.array([[d.shape.x_m, d.shape.y_m] for d in detections]).reshape(-1, 2)
        pairs: List[Tuple[int, int]] = []
        if tracks and len(detections):
            predicted = np.array([tr.predict(t_s, self.max_obstacle_speed_mps)
                                  for tr in tracks])
            # each ellipse's radius along the line between the centres: a long body reaches
            # its semi-major axis only along it (with the semi-major axis for every bearing,
            # a cut-only track 67 x 14 m took a rock 82 m across its short axis, and the
            # union of the two grew to 209 m; scan Monte Carlo seed 64)
            off = det_xy[None, :, :] - predicted[:, None, :]
            sizes = radius_along(np.array([[tr.a_m, tr.b_m, tr.yaw_rad] for tr in tracks]),
                                 off)
            det_sizes = radius_along(np.array([[d.shape.a_m, d.shape.b_m, d.shape.yaw_rad]
                                               for d in detections]),
                                     np.swapaxes(off, 0, 1)).T
            unseen = np.array([min(MAX_GATE_TIME_S, max(0.0, t_s - tr.last_hit_s))
                               for tr in tracks])
            speed = np.array([MANOEUVRE_MPS if len(tr.history) >= 2
                              else self.max_obstacle_speed_mps for tr in tracks])
            gates = (GATE_M + np.maximum(sizes, det_sizes)
                     + (speed * np.maximum(unseen, 0.5))[:, None])
            penalties = np.array([0.0 if tr.confirmed else TENTATIVE_PENALTY_M
                                  for tr in tracks])
            pairs = associate(predicted, gates, penalties, det_xy)
        hit_tracks = set()
        used = set()
        refined = refine_round_centres([(tracks[ti], detections[di]) for ti, di in pairs])
        for (ti, di), det in zip(pairs, refined):
            self._hit(tracks[ti], det)
            hit_tracks.add(ti)
            used.add(di)
        for ti, tr in enumerate(tracks):
            if ti in hit_tracks:
                continue
            x, y = tr.predict(t_s)
            if coverage is not None and coverage.covers(x, y, tr.b_m):
                tr.window.append(False)
                tr.misses_in_view += 1
        self._accumulated_shapes()
        for di, det in enumerate(detections):
            if di not in used:
                self._create(det)
        self._prune(t_s)

    def _create(self, det: Detection) -> None:
        s = det.shape
        track = Track(self._next_id, deque([(det.t_s, s.x_m, s.y_m)], maxlen=HISTORY),
                      deque([s] if det.trusted else [], maxlen=EXTENT_WINDOW),
                      deque([True], maxlen=self.confirm_window),
                      det.t_s, x_m=s.x_m, y_m=s.y_m, a_m=s.a_m, b_m=s.b_m, yaw_rad=s.yaw_rad,
                      placed=det.trusted)
        if not det.trusted:
            track.cut_shapes.append(s)
        if det.points is not None and det.origin is not None:
            track.cloud.append((det.t_s, det.points, det.origin))
        self._next_id += 1
        self.counters['created'] += 1
        self.tracks[track.track_id] = track
        self._check_confirmed(track)

    def _hit(self, track: Track, det: Detection) -> None:
        s = det.shape
        round_body = _round(track.shapes)
        positioned = True
        if not det.trusted and not track.shapes:      # read only while there are no others
            track.cut_shapes.append(s)
        partial = bool(track.shapes) and \
            s.a_m < PARTIAL_VIEW_RATIO * max(sh.b_m for sh in track.shapes)
        if partial or (s.kind != 'circle' and (round_body or det.cut)):
            # a round body's failed circle fit, a view cut by the fan's edge or the range
            # limit (its centre slides along a long body as the vehicle passes), or a view
            # far smaller than the body (a patch seen from close by): a hit, but not a
            # position -- except for a track seen in cut views only, which is placed by them
            # (no velocity from them)
            positioned = False
            if not track.placed:
                # at the median of its recent cut views' centres, and moved only when that
                # is more than GATE_M off: it has no velocity, and the guidance estimates one
                # from the published positions (scan Monte Carlo seed 345: placed at each
                # latest view, a static rock's track jumped 4-7 m a scan; smoothed by the
                # median, it still stepped 1.2 m a scan, and the guidance's fit of three such
                # positions, 2.5 m/s, stretched its zone 60 m onto the vehicle)
                x = float(np.median([sh.x_m for sh in track.cut_shapes]))
                y = float(np.median([sh.y_m for sh in track.cut_shapes]))
                if math.hypot(x - track.x_m, y - track.y_m) <= GATE_M:
                    x, y = track.x_m, track.y_m
                track.restart(det.t_s, x, y)
        elif not track.placed:
            # the first position of a track created from a cut view: that view's centre was
            # kept only to predict it, and is no position for the velocity (scan Monte Carlo
            # seed 280: a rock first seen cut 17 m off its centre got 1.5 m/s, and its zone
            # was stretched 90 m toward the vehicle)
            track.restart(det.t_s, s.x_m, s.y_m)
            track.placed = True
        elif det.t_s <= track.history[-1][0] + 1e-6:      # same time: replace
            track.history[-1] = (track.history[-1][0], s.x_m, s.y_m)
        else:
            track.history.append((det.t_s, s.x_m, s.y_m))
        # A round body's history is aged against its newest position, not this hit: hits
        # that give no position (views cut by the fan's edge or a shadow, failed circle fits)
        # leave its velocity as it was, and the report moves the track on with it (scan Monte
        # Carlo seed 78: a rock crossing at 0.67 m/s, hit for 38 s by cut views only, kept its
        # place and lost its velocity as the history aged out; it was 25 m further on, in the
        # vehicle's way). A circle's centre is a position; the centres of a long body's views
        # slide along it as the vehicle passes, and a velocity from them must age out. So must
        # a round body's below STILL_MPS or from fewer than MOVER_POINTS positions: kept, the
        # jitter of a rock's fit moved it on for good (scan_cluttered_field, dipole: its zones
        # stretched along the drift and the goal was not reached in 400 s).
        moving = (math.hypot(track.vx_mps, track.vy_mps) >= STILL_MPS
                  and len(track.history) >= MOVER_POINTS)
        newest = track.history[-1][0] if round_body and moving else det.t_s
        while len(track.history) > 2 and track.history[0][0] < newest - LONG_WINDOW_S:
            track.history.popleft()
        if det.trusted:
            track.shapes.append(s)
        track.window.append(True)
        track.misses_in_view = 0
        track.last_hit_s = max(track.last_hit_s, det.t_s)
        vx, vy, raw, x, y = fit_velocity(track.history, velocity_window_s=self.velocity_window_s,
                                         recent_window_s=self.recent_window_s,
                                         min_span_s=self.min_velocity_span_s)
        if raw > self.max_obstacle_speed_mps:
            self.counters['velocity_jump'] += 1
            track.restart(det.t_s, s.x_m, s.y_m)
            vx = vy = 0.0
            x, y = s.x_m, s.y_m
        if positioned or not track.placed or \
                math.hypot(vx, vy) <= math.hypot(track.vx_mps, track.vy_mps):
            # A hit that gives no position adds nothing to the fit but the ageing of the
            # history: it may let a velocity age out, never make one faster (scan Monte Carlo
            # seed 345: a rock's positions of t = 1.5-6 s, jittering by 9 m, aged out one by
            # one under 14 s of cut views; the fit of the last few gave it 2.6 m/s, the report
            # moved it 35 m on, and the union of its moved returns grew to 109 m)
            track.x_m, track.y_m, track.vx_mps, track.vy_mps = x, y, vx, vy
        shapes = list(track.shapes) or _cut_only_extent(track.cut_shapes) or [s]
        if det.points is not None and det.origin is not None:
            track.cloud.append((det.t_s, det.points, det.origin))
        if _round(shapes):                          # a circle most of the time: a round body
            shapes = [sh for sh in shapes if sh.kind == 'circle']
            biggest = _largest(shapes)
        else:
            biggest = _largest(shapes)
            track.hits += 1
            if len(track.cloud) >= 2 and track.shapes and track.hits % UNION_EVERY == 0:
                self._union_due.append(track)      # see _accumulated_shapes
            elif track.union is not None and track.union.a_m * track.union.b_m > \
                    biggest.a_m * biggest.b_m:
                biggest = track.union
        track.a_m, track.b_m, track.yaw_rad = biggest.a_m, biggest.b_m, biggest.yaw_rad
        if det.points is not None and len(det.points):
            grow = cover_factor(det.points, track, det.t_s)
            if 1.0 < grow <= MAX_COVER_GROWTH:
                track.a_m, track.b_m = track.a_m * grow, track.b_m * grow
                self.counters['extent_grown'] += 1
        self._check_confirmed(track)

    def _accumulated_shapes(self) -> None:
        """
        Give the bodies hit in this scan that are not round the shape of all they showed.

        A long body seen piece by piece (end-on first, then along its side as the vehicle
        passes, the fan's edge cutting it) is covered by the union of what was seen: the
        returns of its last ``ACCUMULATED_HITS`` hits, moved with the track's velocity to the
        latest hit. The union's shape is used when it is at least as large (by area) as the
        largest single shape in the window; a still body is also placed at its centre. One
        vectorised ``cluster_shapes`` call serves every such track of the scan.
        """
        tracks, self._union_due = self._union_due, []
        if not tracks:
            return
        clouds, origins = [], []
        for track in tracks:
            t_last = track.cloud[-1][0]
            pts = np.vstack([p + (track.vx_mps * (t_last - t), track.vy_mps * (t_last - t))
                             for t, p, _ in track.cloud])
            if len(pts) > ACCUMULATED_POINTS:
                pts = pts[np.linspace(0, len(pts) - 1, ACCUMULATED_POINTS).astype(int)]
            clouds.append(pts)
            origins.append(track.cloud[-1][2])
        counts = np.array([len(c) for c in clouds])
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        unions = cluster_shapes(np.vstack(clouds), np.array(origins), starts, counts,
                                min_radius_m=self.min_radius_m)
        for track, union in zip(tracks, unions):
            track.union = union
            if union.a_m * union.b_m < track.a_m * track.b_m:
                continue
            track.a_m, track.b_m, track.yaw_rad = union.a_m, union.b_m, union.yaw_rad
            if math.hypot(track.vx_mps, track.vy_mps) < STILL_MPS:
                track.x_m, track.y_m = union.x_m, union.y_m   # a still body: all it showed

    def _check_confirmed(self, track: Track) -> None:
        if not track.confirmed and (track.shapes or track.cut_shapes) and \
                sum(track.window) >= self.confirm_hits:
            track.confirmed = True
            self.counters['confirmed'] += 1

    def _prune(self, now_s: float) -> None:
        self.pruned_s = now_s if self.pruned_s is None else max(self.pruned_s, now_s)
        drop = []
        for tid, tr in self.tracks.items():
            age = now_s - tr.last_hit_s
            if tr.confirmed:
                if age > self.track_memory_s or tr.misses_in_view >= self.confirm_window:
                    drop.append(tid)
            else:
                hits = sum(tr.window)
                if hits + (self.confirm_window - len(tr.window)) < self.confirm_hits or \
                        age > min(TENTATIVE_MEMORY_S, self.track_memory_s):
                    drop.append(tid)
        for tid in drop:
            tr = self.tracks.pop(tid)
            if tr.confirmed:
                self._deleted.append(tid)
                self.counters['dropped'] += 1

    # -- output -----------------------------------------------------------------------------

    def expire(self, now_s: float) -> None:
        """Drop the tracks whose memory ran out at ``now_s`` (the caller's clock)."""
        self._prune(now_s)

    def take_deleted(self) -> List[int]:
        """Return (and forget) the ids of the confirmed tracks dropped since the last call."""
        out, self._deleted = self._deleted, []
        return out

    def reports(self, *, confirmed: bool = True) -> List[TrackReport]:
        """Return the confirmed (or the tentative) tracks, by id."""
        return [self._report(t) for tid, t in sorted(self.tracks.items())
                if t.confirmed == confirmed]

    @staticmethod
    def _report(t: Track) -> TrackReport:
        """
        Return a track as published: stamped with its latest hit, placed at that time.

        A hit that gives no position (a view cut by the fan's edge) still changes the track
        (its extent, the trimmed fit): the report is then stamped with that hit too, the fitted
        position moved on with the fitted velocity. So a report that differs from the previous
        one always has a newer stamp (the guidance's obstacle memory replaces a sample of the
        same stamp, and a replay orders the lists by stamp), and the stamp never advances
        without a hit (a track out of view is re-sent as it was).
        """
        dt = max(0.0, t.last_hit_s - t.history[-1][0])
        return TrackReport(t.track_id, max(t.last_hit_s, t.history[-1][0]),
                           t.x_m + t.vx_mps * dt, t.y_m + t.vy_mps * dt, t.a_m, t.b_m,
                           t.yaw_rad, t.vx_mps, t.vy_mps, t.confirmed)

    def clear(self, *, report_deleted: bool = False) -> None:
        """
        Forget every track (ids keep counting up, so an old id is never reused).

        :param report_deleted: report the confirmed tracks as dropped (DELETE) instead of
            forgetting that they were published.
        """
        dropped = sorted(t for t, tr in self.tracks.items() if tr.confirmed)
        self.tracks.clear()
        self.pruned_s = None      # a time jump: the next drop time is on the new clock
        self._deleted = self._deleted + dropped if report_deleted else []
