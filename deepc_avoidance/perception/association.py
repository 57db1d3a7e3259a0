"""Detections, what a scan covered, and their association with tracks (no rclpy).

Split out of ``tracks``: ``Detection`` (a cluster's shape at its time), ``Coverage`` (the
region a scan looked at, with beam shadows), ``associate`` (gated optimal assignment with
scipy's ``linear_sum_assignment``) and ``refine_round_centres`` (a round track's detections
refit at the track's radius).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, List, Optional, Sequence, Tuple

from deepc_avoidance.perception.shapes import Shape
import numpy as np
from scipy.optimize import linear_sum_assignment

FIXED_RADIUS_STEPS = 3
"""Gauss-Newton steps of the centre refit of a round track's detection."""

OCCLUSION_MARGIN_M = 2.0
"""A return this much nearer than a track's near edge on its beam shadows it [m]."""


@dataclass(frozen=True)
class Detection:
    """
    One cluster's shape at its mean measurement time ``t_s`` [s].

    ``cut``: the cluster touches the edge of what the scan looked at (the range limit or the
    first/last beam) or ends at the shadow of a nearer cluster (``pipeline.shadowed_edges``),
    so an ellipse from it may miss the cut-off part (a circle fitted to the arc does not: the
    cut arc is still an arc of the circle).
    """

    shape: Shape
    t_s: float
    cut: bool = False
    points: Optional[np.ndarray] = None        # (n, 2) the cluster's returns [m]
    origin: Optional[np.ndarray] = None        # (2,) the sonar position [m]

    @property
    def trusted(self) -> bool:
        """Tell whether the shape may be used for the extent."""
        return not self.cut or self.shape.kind == 'circle'


@dataclass(frozen=True)
class Coverage:
    """
    The region a scan looked at, world frame.

    :ivar origin: (2,) sonar position [m] (mean over the scan).
    :ivar bearing_lo, span: world bearing of the first beam and the (signed) angle swept to the
        last one [rad]; span 0 with ``all_bearings`` = everything.
    :ivar min_range, max_range: ranges looked at [m].
    :ivar beam_bearing: (n,) world bearings of the beams, or empty (no shadow test).
    :ivar beam_range: (n,) returned range of each beam (+inf none) [m].
    """

    origin: np.ndarray
    bearing_lo: float
    span: float
    min_range: float
    max_range: float
    beam_bearing: np.ndarray = field(default_factory=lambda: np.zeros(0))
    beam_range: np.ndarray = field(default_factory=lambda: np.zeros(0))
    all_bearings: bool = False

    def covers(self, x_m: float, y_m: float, radius_m: float) -> bool:
        """Tell whether the scan looked at a disc (centre, radius) and it was not shadowed.

        A disc around the sonar itself is not looked at: its body is beside, behind or under
        the sonar (below ``min_range``), where a scan sees nothing of it, and a track the
        vehicle is passing close by must not be dropped for the returns it cannot give
        (Monte Carlo ``--sensor scan`` seed 11: a thin rock 7 m abeam, its track 12 m wide,
        dropped after five such misses; the vehicle then turned into it, -2.5 m).
        """
        dx, dy = x_m - float(self.origin[0]), y_m - float(self.origin[1])
        dist = math.hypot(dx, dy)
        if dist - radius_m > self.max_range or dist + radius_m < self.min_range:
            return False
        if dist <= radius_m:
            return False
        bearing = math.atan2(dy, dx)
        if not self.all_bearings:
            rel = (bearing - self.bearing_lo) if self.span >= 0.0 else (self.bearing_lo - bearing)
            rel = (rel + math.pi) % (2.0 * math.pi) - math.pi
            width = abs(self.span)
            if rel < 0.0 or rel > width:
                return False
        if len(self.beam_bearing):
            diff = np.abs(np.angle(np.exp(1j * (self.beam_bearing - bearing))))
            nearest = int(np.argmin(diff))
            if self.beam_range[nearest] < dist - radius_m - OCCLUSION_MARGIN_M:
                return False
        return True


def refine_round_centres(hits: Sequence[Tuple[Any, Detection]]) -> List[Detection]:
    """
    Return the detections, those of round tracks with their centre refit at the track's radius.

    A circle fitted to a one-sided arc places its centre along the line of sight with the
    uncertainty of its radius (the arc's curvature): several times the range noise. A round
    track knows its radius (the median of its circles' radii), and a circle of known radius
    through the arc is placed within about the noise: ``FIXED_RADIUS_STEPS`` Gauss-Newton steps
    on the two centre coordinates, all hits of the scan at once. The extents are unchanged.
    """
    out = [det for _, det in hits]
    todo, radii = [], []
    for i, (track, det) in enumerate(hits):
        if det.points is None or det.shape.kind != 'circle' or len(det.points) < 3:
            continue
        circles = sorted(sh.a_m for sh in track.shapes if sh.kind == 'circle')
        if len(circles) >= 3 and 2 * len(circles) >= len(track.shapes):
            todo.append(i)
            radii.append(circles[len(circles) // 2])          # the (upper) median radius
    if not todo:
        return out
    counts = np.array([len(hits[i][1].points) for i in todo])
    labels = np.repeat(np.arange(len(todo)), counts)
    pts = np.vstack([hits[i][1].points for i in todo])
    radius = np.array(radii)
    centre = np.array([[hits[i][1].shape.x_m, hits[i][1].shape.y_m] for i in todo])
    k = len(todo)
    for _ in range(FIXED_RADIUS_STEPS):
        d = pts - centre[labels]
        dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
        ux, uy = d[:, 0] / dist, d[:, 1] / dist
        res = dist - radius[labels]
        sxx = np.bincount(labels, ux * ux, k)
        sxy = np.bincount(labels, ux * uy, k)
        syy = np.bincount(labels, uy * uy, k)
        bx = np.bincount(labels, ux * res, k)       # J = -u: J^T J = sum u u^T, J^T r = -sum u r
        by = np.bincount(labels, uy * res, k)
        det = sxx * syy - sxy * sxy
        ok = det > 1e-9
        safe = np.where(ok, det, 1.0)
        centre[:, 0] += np.where(ok, (syy * bx - sxy * by) / safe, 0.0)
        centre[:, 1] += np.where(ok, (sxx * by - sxy * bx) / safe, 0.0)
    for j, i in enumerate(todo):
        x, y = float(centre[j, 0]), float(centre[j, 1])
        old = out[i].shape
        if math.isfinite(x) and math.isfinite(y) and math.hypot(x - old.x_m, y - old.y_m) \
                <= old.a_m:
            out[i] = Detection(old._replace(x_m=x, y_m=y), out[i].t_s, out[i].cut,
                               out[i].points, out[i].origin)
    return out


def associate(predicted: np.ndarray, gates: np.ndarray, penalties: np.ndarray,
              detections: np.ndarray) -> List[Tuple[int, int]]:
    """
    Pair tracks with detections (optimal assignment, gated).

    :param predicted: (m, 2) predicted track positions [m].
    :param gates: (m,) largest allowed distance per track [m] (may be per pair: (m, n)).
    :param penalties: (m,) cost added for each track [m].
    :param detections: (n, 2) detection centres [m].
    :return: (track index, detection index) pairs, each within its gate.
    """
    if len(predicted) == 0 or len(detections) == 0:
        return []
    d = np.hypot(predicted[:, None, 0] - detections[None, :, 0],
                 predicted[:, None, 1] - detections[None, :, 1])
    gate = gates if np.ndim(gates) == 2 else np.asarray(gates)[:, None]
    allowed = d <= gate
    if not allowed.any():
        return []
    big = 1e9
    cost = np.where(allowed, d + np.asarray(penalties)[:, None], big)
    rows, cols = linear_sum_assignment(cost)
    return [(int(i), int(j)) for i, j in zip(rows, cols) if allowed[i, j]]
