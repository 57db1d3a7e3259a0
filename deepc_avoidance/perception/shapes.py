"""
A shape per cluster: a circle fitted to an arc, or an ellipse covering the unseen back side.

A sonar sees the near surface of an obstacle only. The shape must cover the part it does not
see, so that the guidance's safety zone (the obstacle enlarged by n L) is not built around a
thin crust. Two candidates:

* **Circle**: an algebraic (Kasa) circle fitted to the returns, refined by one Gauss-Newton
  step on the geometric distances. It is used when the returns lie on it (RMS residual at most
  ``CIRCLE_RMS_M``, about the range noise), its centre lies behind the arc as seen from the
  sonar, and R is at most ``CIRCLE_MAX_WIDTH_RATIO`` times the half-width h of the seen
  silhouette (the arc spans at least ~80 deg; a flatter arc fits a far too large circle). A
  circle needs no rule for its back side and also serves arcs cut short by the edge of the
  field of view or by a shadow.
* **Reflected ellipse** (the documented rule for the unseen back side): the returns are
  reflected through the estimated centre c and the ellipse enclosing the returns and their
  reflections is taken. Circles and ellipses are centrally symmetric, so the seen half and its
  reflection are the whole outline. c comes from the silhouette (``silhouette_centres``): the
  diameter through the sonar bisects the chord between the silhouette edges, and the chord
  lies d^2 / D in front of the centre (d the semi-diameter along the line of sight, D the
  distance to the centre), which with the arc's sagitta gives d and c exactly for any circle or
  ellipse at any distance and orientation (in the limit of dense beams; the discrete beams are
  allowed for by margins that err deep and wide). A body seen from one side only therefore
  gets the depth its visible curvature implies, and at least a quarter of its visible width:
  a flat face gets a quarter of its width, a round body its full diameter. Limitation: a long
  body seen exactly end-on whose curvature is hidden by the beam spacing gets less than its
  true depth; it converges as the view turns (the track keeps the largest of its recent
  shapes). The ellipse is the second-moment ellipse of the symmetric point set scaled to contain
  every point (closed form, vectorised over clusters); ``exact=True`` takes the smallest
  enclosing ellipse of ``geometry.ellipse_fit`` instead (0.5-0.8 ms per cluster, too slow for a
  256-beam scan with 20 obstacles in 1 ms).

Extents are semi-axes a >= b [m], never below ``min_obstacle_radius``; a circle gets its RMS
residual added (noise on the arc).
"""

from __future__ import annotations

import math
from typing import List, NamedTuple, Optional, Tuple

from deepc_avoidance.geometry.ellipse_fit import min_enclosing_ellipse
import numpy as np

CIRCLE_MIN_POINTS = 5
CIRCLE_RMS_M = 0.35
CIRCLE_RMS_FRACTION = 0.0
CIRCLE_MAX_WIDTH_RATIO = 1.5
MAX_DEPTH_RATIO = 4.0
MIN_DEPTH_RATIO = 0.25
EDGE_MARGIN_FACTOR = 2.5


class Shape(NamedTuple):
    """
    The shape of one cluster, world frame.

    :ivar x_m, y_m: centre [m].
    :ivar a_m, b_m: semi-axes along the shape's own x / y axes, a >= b [m].
    :ivar yaw_rad: orientation of the a axis [rad].
    :ivar kind: ``'circle'`` or ``'ellipse'``.
    :ivar points: number of returns.
    """

    x_m: float
    y_m: float
    a_m: float
    b_m: float
    yaw_rad: float
    kind: str
    points: int


def _segments(values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Per-cluster sums of ``values`` (clusters are consecutive runs starting at ``starts``)."""
    return np.add.reduceat(values, starts, axis=0)


def fit_circles(xy: np.ndarray, starts: np.ndarray, counts: np.ndarray
                ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Fit a circle to each cluster: Kasa's algebraic fit, then one Gauss-Newton step.

    :param xy: (n, 2) points [m], the clusters as consecutive runs.
    :param starts, counts: (k,) first index and size of each run.
    :return: (cx, cy, radius, rms, ok) arrays (k,) [m]; ok False where the fit is impossible
        (fewer than 3 points, collinear points).
    """
    mean = _segments(xy, starts) / counts[:, None]
    p = xy - np.repeat(mean, counts, axis=0)
    x, y = p[:, 0], p[:, 1]
    z = x * x + y * y
    sxx, syy, sxy = _segments(x * x, starts), _segments(y * y, starts), _segments(x * y, starts)
    sxz, syz, sz = _segments(x * z, starts), _segments(y * z, starts), _segments(z, starts)
    det = sxx * syy - sxy * sxy
    scale = np.maximum(sxx + syy, 1e-300)
    ok = (counts >= 3) & (det > 1e-9 * scale * scale)
    safe = np.where(ok, det, 1.0)
    cx = 0.5 * (syy * sxz - sxy * syz) / safe
    cy = 0.5 * (sxx * syz - sxy * sxz) / safe
    r2 = sz / counts + cx * cx + cy * cy
    ok &= r2 > 0.0
    r = np.sqrt(np.where(ok, r2, 1.0))
    # one Gauss-Newton step on d_i = |p_i - c| - r (normal equations, 3 x 3 per cluster)
    dx, dy = x - np.repeat(cx, counts), y - np.repeat(cy, counts)
    dist = np.maximum(np.hypot(dx, dy), 1e-12)
    jx, jy = -dx / dist, -dy / dist
    res = dist - np.repeat(r, counts)
    jtj = np.empty((len(starts), 3, 3))
    jtj[:, 0, 0] = _segments(jx * jx, starts)
    jtj[:, 0, 1] = jtj[:, 1, 0] = _segments(jx * jy, starts)
    jtj[:, 0, 2] = jtj[:, 2, 0] = -_segments(jx, starts)
    jtj[:, 1, 1] = _segments(jy * jy, starts)
    jtj[:, 1, 2] = jtj[:, 2, 1] = -_segments(jy, starts)
    jtj[:, 2, 2] = counts
    jtr = np.column_stack([_segments(jx * res, starts), _segments(jy * res, starts),
                           -_segments(res, starts)])
    good = ok & (np.abs(np.linalg.det(jtj)) > 1e-12)
    jtj[~good] = np.eye(3)
    step = -np.linalg.solve(jtj, jtr[:, :, None])[:, :, 0]
    step[~good] = 0.0
    cx, cy, r = cx + step[:, 0], cy + step[:, 1], r + step[:, 2]
    res = np.hypot(x - np.repeat(cx, counts), y - np.repeat(cy, counts)) - np.repeat(r, counts)
    rms = np.sqrt(_segments(res * res, starts) / counts)
    ok &= (r > 0.0) & np.isfinite(r) & np.isfinite(rms)
    return cx + mean[:, 0], cy + mean[:, 1], r, rms, ok


def fit_circle(xy: np.ndarray) -> Optional[Tuple[float, float, float, float]]:
    """
    Fit a circle to points (see :func:`fit_circles`).

    :param xy: (n, 2) points [m].
    :return: (cx, cy, radius, rms residual) [m], or None when the points are (near) collinear.
    """
    if len(xy) < 3:
        return None
    cx, cy, r, rms, ok = fit_circles(np.asarray(xy, float), np.array([0]), np.array([len(xy)]))
    return (float(cx[0]), float(cy[0]), float(r[0]), float(rms[0])) if ok[0] else None


def silhouette_centres(xy: np.ndarray, origin: np.ndarray, starts: np.ndarray,
                       counts: np.ndarray, ordered: bool = False,
                       ) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (c (k, 2), h (k,)): each cluster's centre by the reflection rule and half-width.

    ``ordered``: each run is already in bearing order (the beams of a fan).

    m = midpoint of the returns of extreme bearing (the silhouette edges, the chord of contact
    of a convex body), u = unit vector from the sonar to m, D_m = |m - sonar|. The diameter
    through the sonar bisects the chord of contact, so the centre lies on the ray through m;
    the arc crosses that ray at range n (the return nearest in bearing to m, projected on u).
    For an ellipse whose semi-diameter along the ray is d, seen from distance D of its centre,
    the chord lies d^2 / D in front of the centre (the polar of the sonar) and the arc d in
    front: with s = D_m - n (the arc's sagitta), d = n s / (n - s) and c = m + (d - s) u.
    Exact for circles and ellipses at any distance and orientation in the limit of dense
    beams; d is capped at ``MAX_DEPTH_RATIO`` times max(h, s) (a sonar very close to a large
    round body) and at least ``MIN_DEPTH_RATIO`` times h (a face that looks flat is still
    given a quarter of its width of depth). With real beam spacing the outermost returns lie
    inside the true edges, so c is pushed back by a margin (see the code): the estimate errs
    deep, not short.

    :param xy: (n, 2) returns [m], clusters as consecutive runs.
    :param origin: (k, 2) sonar position per cluster [m].
    """
    return _silhouette(xy, origin, starts, counts, ordered)[:2]


def _silhouette(xy: np.ndarray, origin: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                ordered: bool) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (centre, half-width, edge gap) of every cluster (see silhouette_centres)."""
    k = len(starts)
    labels = np.repeat(np.arange(k), counts)
    d = xy - origin[labels]
    if ordered:
        order = np.arange(len(xy))
    else:
        bearing = np.arctan2(d[:, 1], d[:, 0])
        rel = (bearing - bearing[starts][labels] + np.pi) % (2.0 * np.pi) - np.pi
        order = np.lexsort((rel, labels))
    ends = starts + counts - 1
    lo = xy[order[starts]]
    hi = xy[order[ends]]
    m = 0.5 * (lo + hi)
    h = 0.5 * np.hypot(*(hi - lo).T)
    to_m = m - origin
    dist_m = np.hypot(*to_m.T)
    u = to_m / np.maximum(dist_m, 1e-9)[:, None]
    # the return nearest in bearing to m, its range along u
    off = np.abs(d[:, 0] * u[labels, 1] - d[:, 1] * u[labels, 0])      # distance from the ray
    nearest = np.lexsort((off, labels))[starts]
    n = np.maximum(d[nearest, 0] * u[:, 0] + d[nearest, 1] * u[:, 1], 1e-9)
    sag = np.clip(dist_m - n, 0.0, None)
    cap = MAX_DEPTH_RATIO * np.maximum(h, sag)
    ok = n - sag > 1e-9
    depth = np.where(ok, n * sag / np.where(ok, n - sag, 1.0), cap)
    depth = np.clip(depth, MIN_DEPTH_RATIO * h, cap)
    push = np.maximum(depth - sag, 0.0)
    # beam spacing: the outermost returns lie up to a beam inside the true silhouette edges,
    # where the range changes fastest (sqrt-like), so the chord seems nearer than it is; push
    # the centre back by EDGE_MARGIN_FACTOR times the depth step between the two outermost
    # returns of each edge (a conservative bound of the missed part of that step)
    two = counts >= 2
    inner_lo = order[np.where(two, starts + 1, starts)]
    inner_hi = order[np.where(two, ends - 1, ends)]
    depth_of = d[:, 0] * u[labels, 0] + d[:, 1] * u[labels, 1]
    step = 0.5 * (np.abs(depth_of[order[starts]] - depth_of[inner_lo])
                  + np.abs(depth_of[order[ends]] - depth_of[inner_hi]))
    push += np.minimum(EDGE_MARGIN_FACTOR * np.where(counts >= 4, step, 0.0),
                       np.maximum(h, sag))
    # the true outline continues up to about one return spacing beyond the outermost returns
    gap = 0.5 * (np.hypot(*(lo - xy[inner_lo]).T) + np.hypot(*(hi - xy[inner_hi]).T))
    return m + u * push[:, None], h, gap


def enclosing_ellipses(xy: np.ndarray, centre: np.ndarray, starts: np.ndarray,
                       counts: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (a, b, yaw) (k,) of each cluster's reflected point set's moment ellipse.

    The set of the returns and their reflections through ``centre`` is symmetric about it, so
    its second moments are those of the returns about the centre; the ellipse is scaled so the
    largest Mahalanobis distance is 1 (every return and reflection inside).
    """
    t = xy - np.repeat(centre, counts, axis=0)
    sxx = _segments(t[:, 0] * t[:, 0], starts) / counts
    syy = _segments(t[:, 1] * t[:, 1], starts) / counts
    sxy = _segments(t[:, 0] * t[:, 1], starts) / counts
    yaw = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    c, s = np.repeat(np.cos(yaw), counts), np.repeat(np.sin(yaw), counts)
    u = c * t[:, 0] + s * t[:, 1]
    v = -s * t[:, 0] + c * t[:, 1]
    var_u = np.maximum(_segments(u * u, starts) / counts, 1e-12)
    var_v = np.maximum(_segments(v * v, starts) / counts, 1e-12)
    mahal = u * u / np.repeat(var_u, counts) + v * v / np.repeat(var_v, counts)
    scale = np.maximum.reduceat(mahal, starts) * (1.0 + 1e-9) ** 2
    a, b = np.sqrt(var_u * scale), np.sqrt(var_v * scale)
    flat = var_v <= 1e-12                      # collinear: the segment itself
    if flat.any():
        a = np.where(flat, np.sqrt(np.maximum.reduceat(u * u, starts)), a)
        b = np.where(flat, 0.0, b)
    swap = b > a
    a, b = np.where(swap, b, a), np.where(swap, a, b)
    yaw = np.where(swap, yaw + 0.5 * np.pi, yaw)
    return a, b, np.arctan2(np.sin(yaw), np.cos(yaw))


def cluster_shapes(xy: np.ndarray, origin: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                   *, min_radius_m: float, exact: bool = False,
                   ordered: bool = False) -> List[Shape]:
    """
    Return the shape of every cluster (see the module docstring for the rule), vectorised.

    :param xy: (n, 2) returns [m], the clusters as consecutive runs.
    :param origin: (k, 2) sonar position when each cluster was measured (mean) [m].
    :param starts, counts: (k,) first index and size of each run (counts >= 1).
    :param min_radius_m: smallest semi-axis [m] (> 0).
    :param exact: use the smallest enclosing ellipse instead of the moment ellipse.
    :param ordered: each run is in bearing order already (the beams of a fan).
    """
    k = len(starts)
    if k == 0:
        return []
    centre, half_width, grow = _silhouette(xy, origin, starts, counts, ordered)
    cx, cy, r, rms, ok = fit_circles(xy, starts, counts)
    mean = _segments(xy, starts) / counts[:, None]
    view = mean - origin
    behind = (cx - mean[:, 0]) * view[:, 0] + (cy - mean[:, 1]) * view[:, 1] > 0.0
    circle = (ok & behind & (counts >= CIRCLE_MIN_POINTS)
              & (rms <= CIRCLE_RMS_M + CIRCLE_RMS_FRACTION * r)
              & (r <= CIRCLE_MAX_WIDTH_RATIO * half_width))
    a, b, yaw = enclosing_ellipses(xy, centre, starts, counts)
    a, b = a + grow, b + grow
    out = []
    radius = np.maximum(r + rms, min_radius_m).tolist()
    values = zip(circle.tolist(), counts.tolist(), cx.tolist(), cy.tolist(), radius, a.tolist(),
                 b.tolist(), yaw.tolist(), centre.tolist())
    for i, (is_circle, n, x, y, rad, ca, cb, cyaw, cc) in enumerate(values):
        if is_circle:
            out.append(Shape(x, y, rad, rad, 0.0, 'circle', n))
            continue
        if exact and n >= 2:
            pts = xy[starts[i]:starts[i] + n]
            e = min_enclosing_ellipse(np.vstack([pts, 2.0 * np.asarray(cc) - pts]))[0]
            ca, cb, cyaw, cc = e.a, e.b, e.theta, [e.cx, e.cy]
        ca, cb = max(ca, min_radius_m), max(cb, min_radius_m)
        if cb > ca:
            ca, cb, cyaw = cb, ca, cyaw + 0.5 * math.pi
        cyaw = math.atan2(math.sin(cyaw), math.cos(cyaw))
        out.append(Shape(float(cc[0]), float(cc[1]), ca, cb, cyaw,
                         'circle' if ca == cb else 'ellipse', n))
    return out


def cluster_shape(xy: np.ndarray, origin: np.ndarray, *, min_radius_m: float,
                  exact: bool = False) -> Shape:
    """
    Return the shape of one cluster (see :func:`cluster_shapes`).

    :param xy: (n, 2) returns [m], n >= 1.
    :param origin: (2,) sonar position when the returns were measured (mean) [m].
    """
    xy = np.asarray(xy, float).reshape(-1, 2)
    return cluster_shapes(xy, np.asarray(origin, float).reshape(1, 2), np.array([0]),
                          np.array([len(xy)]), min_radius_m=min_radius_m, exact=exact)[0]
