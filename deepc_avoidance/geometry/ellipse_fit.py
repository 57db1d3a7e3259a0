"""Smallest enclosing ellipse of a point set (§2.6; the paper used CGAL's Min_ellipse_2).

No maintained Python library offers the minimum-area enclosing ellipse (CGAL's Python bindings
on PyPI have no Min_ellipse_2), so this is a small implementation written for this package:

1. reduce the points to their convex hull (Andrew's monotone chain): the enclosing ellipse of
   a set is the enclosing ellipse of its hull, and merged zones give many interior vertices;
2. Khachiyan's algorithm with Todd-Yildirim away steps (the "WA-TY" variant) on the lifted
   points, to relative tolerance ``tol`` in the optimality condition max_i M_i <= (1+tol) (d+1);
   at that tolerance the ellipse's area is within a factor (1 + tol)^(3/2) of the optimum;
3. scale the ellipse so that every point is strictly inside (by sqrt(max Mahalanobis^2) times
   (1 + 1e-9)), so containment does not depend on the tolerance.

The iteration starts from Kumar and Yildirim's core set (the extreme points along the axes) and
updates X^-1 and all Mahalanobis distances by Sherman-Morrison rank-one updates, so an iteration
costs O(n) and a merge of five zones (80 vertices, about 18 on the hull) about 1-2 ms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class Ellipse:
    """An ellipse: centre [m], semi-axes a >= b [m], orientation of a [rad]."""

    cx: float
    cy: float
    a: float
    b: float
    theta: float

    @property
    def area(self) -> float:
        """Area pi a b [m^2]."""
        return float(np.pi * self.a * self.b)

    def contains(self, points: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Return True for points (n, 2) inside the ellipse scaled by ``scale``."""
        c, s = np.cos(self.theta), np.sin(self.theta)
        t = np.asarray(points, float) - (self.cx, self.cy)
        u = (c * t[:, 0] + s * t[:, 1]) / (self.a * scale)
        v = (-s * t[:, 0] + c * t[:, 1]) / (self.b * scale)
        return u * u + v * v <= 1.0


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Return the convex hull vertices (counter-clockwise) of points (n, 2)."""
    # Python floats: the same arithmetic as on numpy scalars, without their per-element cost.
    pts = sorted(set(map(tuple, np.asarray(points, float).tolist())))   # by x, then y
    if len(pts) <= 2:
        return np.array(pts, float).reshape(-1, 2)

    def _half(seq):
        hull = []
        for p in seq:
            while len(hull) >= 2:
                o, a = hull[-2], hull[-1]
                if (a[0] - o[0]) * (p[1] - o[1]) - (a[1] - o[1]) * (p[0] - o[0]) > 0.0:
                    break
                hull.pop()
            hull.append(p)
        return hull

    lower = _half(pts)
    upper = _half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _from_shape(centre: np.ndarray, shape: np.ndarray) -> Ellipse:
    """Build an Ellipse from {x: (x-c)^T shape (x-c) <= 1}."""
    w, v = np.linalg.eigh(shape)
    w = np.maximum(w, 1e-18)
    axes = 1.0 / np.sqrt(w)        # eigenvalue order ascending -> axes descending
    a, b = float(axes[0]), float(axes[1])
    theta = float(np.arctan2(v[1, 0], v[0, 0]))
    return Ellipse(float(centre[0]), float(centre[1]), a, b, theta)


def _khachiyan(q: np.ndarray, u: np.ndarray, d: int, tol: float, max_iter: int) -> np.ndarray:
    """Khachiyan's iteration with away steps from the weights ``u`` of the lifted points ``q``.

    The updates run on Python floats (an iteration on ~18 points is a few dozen flops, which
    numpy spends on per-call overhead), with the arithmetic of the numpy formulation operation
    for operation, so the weights are bit for bit those of that formulation (test_geometry
    checks it against the numpy code of before). The two matrix-vector products stay in
    numpy, on the same arrays: X^-1 q_i and q^T (X^-1 q_i), whose BLAS kernels round with fused
    multiply-adds (and by memory layout) in a way Python 3.11 floats cannot reproduce.
    """
    x_inv = np.linalg.inv((q * u) @ q.T)
    m = np.einsum('in,ij,jn->n', q, x_inv, q).tolist()       # M_l = q_l^T X^-1 q_l
    w = u.tolist()
    q_t = q.T
    columns = [q[:, i] for i in range(len(w))]
    bound = (1.0 + tol) * (d + 1)
    for _ in range(max_iter):
        m_max = max(m)
        if m_max <= bound:
            break
        j = m.index(m_max)                                   # first maximum, as np.argmax
        # Away step on the support point with the smallest M, when it is the better step.
        m_min, k = min([(m_p, p) for p, (m_p, w_p) in enumerate(zip(m, w)) if w_p > 0.0])
        if (d + 1) - m_min > m_max - (d + 1) and w[k] < 1.0:
            beta = -min((d + 1 - m_min) / ((d + 1) * (m_min - 1.0)) if m_min > 1.0 else 1.0,
                        w[k] / (1.0 - w[k]))
            i = k
        else:
            beta = (m_max - d - 1) / ((d + 1) * (m_max - 1.0))
            i = j
        # u <- (1 - beta) u + beta e_i (clipped at 0); Sherman-Morrison update of X^-1, all M.
        keep = 1.0 - beta
        w = [w_p * keep for w_p in w]
        w_i = w[i] + beta
        w[i] = w_i if w_i >= 0.0 else 0.0
        xq = x_inv @ columns[i]                               # X^-1 q_i (numpy: see above)
        cross_m = (q_t @ xq).tolist()                        # q_l^T X^-1 q_i
        x0, x1, x2 = xq.tolist()
        denom = keep + beta * m[i]
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = x_inv.tolist()
        x_inv = np.array((
            ((a00 - beta * (x0 * x0) / denom) / keep, (a01 - beta * (x0 * x1) / denom) / keep,
             (a02 - beta * (x0 * x2) / denom) / keep),
            ((a10 - beta * (x1 * x0) / denom) / keep, (a11 - beta * (x1 * x1) / denom) / keep,
             (a12 - beta * (x1 * x2) / denom) / keep),
            ((a20 - beta * (x2 * x0) / denom) / keep, (a21 - beta * (x2 * x1) / denom) / keep,
             (a22 - beta * (x2 * x2) / denom) / keep)))
        m = [(m_p - beta * c_p * c_p / denom) / keep for m_p, c_p in zip(m, cross_m)]
    return np.array(w)


def _scaled_ellipse(pts: np.ndarray, hull: np.ndarray, u: np.ndarray, d: int) -> Ellipse:
    """Return the ellipse of the weights ``u``, scaled so every point is strictly inside."""
    centre = hull.T @ u
    cov = (hull.T * u) @ hull - np.outer(centre, centre)
    shape = np.linalg.inv(cov) / d
    # Scale so every point (hull and interior) is strictly inside.
    t = pts - centre
    mahal = np.einsum('ni,ij,nj->n', t, shape, t)
    scale = float(np.max(mahal)) * (1.0 + 1e-9) ** 2
    shape = shape / max(scale, 1e-300)
    return _from_shape(centre, shape)


def min_enclosing_ellipse(points: np.ndarray, tol: float = 1e-2, max_iter: int = 2000,
                          u0: Optional[np.ndarray] = None):
    """Compute the (near-)smallest ellipse strictly containing all points.

    Args:
        points: (n, 2) [m], n >= 1.
        tol: relative optimality tolerance of Khachiyan's algorithm (see module docstring).
        max_iter: iteration cap (the result is scaled to contain all points in any case).
        u0: optional start weights for the hull points (default: Kumar-Yildirim core set).

    Returns:
        (Ellipse, weights, hull).

    Raises:
        ValueError: for an empty or non-finite point set.
    """
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise ValueError('min_enclosing_ellipse needs a finite (n, 2) point set, n >= 1')
    hull = convex_hull(pts)
    if len(hull) < 3 or _degenerate(hull):
        # Collinear (or single) points: a thin ellipse around the segment.
        return _segment_ellipse(hull), None, hull
    n, d = len(hull), 2
    q = np.vstack([hull.T, np.ones(n)])          # lifted points (3, n)
    if u0 is not None and len(u0) == n:
        u = np.array(u0, float)
    else:
        u = _kumar_yildirim_start(hull)
    u = _khachiyan(q, u, d, tol, max_iter)
    return _scaled_ellipse(pts, hull, u, d), u, hull


def _kumar_yildirim_start(hull: np.ndarray) -> np.ndarray:
    """Return start weights on the extreme points along the axes (Kumar and Yildirim, 2005)."""
    chosen = {int(f(hull[:, k])) for k in (0, 1) for f in (np.argmax, np.argmin)}
    u = np.zeros(len(hull))
    u[list(chosen)] = 1.0
    if len(chosen) < 3:
        u[:] = 1.0
    return u / u.sum()


def _degenerate(hull: np.ndarray) -> bool:
    """Return True when the hull has (numerically) no area."""
    x, y = hull[:, 0], hull[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    span = np.ptp(hull, axis=0).max()
    return area <= 1e-12 * max(span * span, 1e-300)


def _segment_ellipse(pts: np.ndarray) -> Ellipse:
    """Thin ellipse around collinear points (the limit case of the enclosing ellipse)."""
    if len(pts) == 1:
        return Ellipse(float(pts[0, 0]), float(pts[0, 1]), 1e-6, 1e-6, 0.0)
    i, j = 0, len(pts) - 1
    d = pts[j] - pts[i]
    length = float(np.hypot(d[0], d[1]))
    centre = 0.5 * (pts[i] + pts[j])
    half = 0.5 * length * (1.0 + 1e-6) + 1e-9
    return Ellipse(float(centre[0]), float(centre[1]), half, max(1e-6 * half, 1e-9),
                   float(np.arctan2(d[1], d[0])))
