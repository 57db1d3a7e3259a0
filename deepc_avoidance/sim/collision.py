"""
Exact point-to-ellipse distance (pure Python, no rclpy).

The closest point of an ellipse to a point is found with D. Eberly's robust bisection
("Distance from a Point to an Ellipse, an Ellipsoid, or a Hyperellipsoid", Geometric Tools,
2013): in the ellipse's own frame and the first quadrant, the closest point is
x_i = e_i^2 y_i / (t + e_i^2) where t is the unique root of

    F(t) = (e0 y0 / (t + e0^2))^2 + (e1 y1 / (t + e1^2))^2 - 1,

bracketed and bisected to machine precision. Works for points inside and outside.
All lengths in metres, angles in radians (REP-103 ENU).
"""

from __future__ import annotations

import math
from typing import Tuple

from deepc_avoidance.types import Obstacle
import numpy as np

_MAX_BISECTIONS = 200

CENTRE_EPS = 1e-9
"""A point closer than this fraction of the semi-minor axis to the centre is at the centre (its
distance is then exact to that fraction)."""


def _get_root(r0: float, z0: float, z1: float, g: float) -> float:
    """Root s of (r0 z0 / (s + r0))^2 + (z1 / (s + 1))^2 - 1 (Eberly's GetRoot, 2-D)."""
    n0 = r0 * z0
    s0 = z1 - 1.0
    s1 = 0.0 if g < 0.0 else math.hypot(n0, z1) - 1.0
    s = 0.0
    for _ in range(_MAX_BISECTIONS):
        s = 0.5 * (s0 + s1)
        if s == s0 or s == s1:
            break
        ratio0 = n0 / (s + r0)
        ratio1 = z1 / (s + 1.0)
        g = ratio0 * ratio0 + ratio1 * ratio1 - 1.0
        if g > 0.0:
            s0 = s
        elif g < 0.0:
            s1 = s
        else:
            break
    return s


def _closest_first_quadrant(e0: float, e1: float, y0: float, y1: float
                            ) -> Tuple[float, float]:
    """Closest point on the ellipse (e0 >= e1 > 0, axis-aligned) to (y0, y1) >= 0."""
    if y1 > 0.0:
        if y0 > 0.0:
            n = math.hypot(y0, y1)
            if n < CENTRE_EPS * e1:
                # at the centre to rounding: the root s = -1 + |y|/r of a circle rounds to -1
                # (a division by zero, or a point off the circle); the radial projection, or
                # the end of the minor axis (the nearest boundary point of the centre)
                return (e0 * y0 / n, e0 * y1 / n) if e0 == e1 else (0.0, e1)
            z0 = y0 / e0
            z1 = y1 / e1
            g = z0 * z0 + z1 * z1 - 1.0
            if g == 0.0:
                return y0, y1
            r0 = (e0 / e1) ** 2
            sbar = _get_root(r0, z0, z1, g)
            return r0 * y0 / (sbar + r0), y1 / (sbar + 1.0)
        return 0.0, e1
    numer0 = e0 * y0
    denom0 = e0 * e0 - e1 * e1
    if numer0 < denom0:
        xde0 = numer0 / denom0
        return e0 * xde0, e1 * math.sqrt(max(0.0, 1.0 - xde0 * xde0))
    return e0, 0.0


def closest_point_local(a_m: float, b_m: float, px_m: float, py_m: float
                        ) -> Tuple[float, float, bool]:
    """
    Closest boundary point of the axis-aligned ellipse x^2/a^2 + y^2/b^2 = 1 to (px, py).

    :param a_m, b_m: semi-axes along x and y [m], > 0 (any order).
    :param px_m, py_m: the point in the ellipse's frame [m].

    :return: (qx, qy, inside): the closest boundary point and whether (px, py) is strictly inside.
    """
    swap = b_m > a_m
    e0, e1 = (b_m, a_m) if swap else (a_m, b_m)
    y0, y1 = (py_m, px_m) if swap else (px_m, py_m)
    qx, qy = _closest_first_quadrant(e0, e1, abs(y0), abs(y1))
    qx = math.copysign(qx, y0)
    qy = math.copysign(qy, y1)
    if swap:
        qx, qy = qy, qx
    inside = (px_m / a_m) ** 2 + (py_m / b_m) ** 2 < 1.0
    return qx, qy, inside


def to_local(cx_m: float, cy_m: float, yaw_rad: float, x_m: float, y_m: float
             ) -> Tuple[float, float]:
    """Express a world point in the frame of an ellipse centred at (cx, cy) rotated by yaw."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    dx, dy = x_m - cx_m, y_m - cy_m
    return c * dx + s * dy, -s * dx + c * dy


def closest_point(a_m: float, b_m: float, cx_m: float, cy_m: float, yaw_rad: float,
                  x_m: float, y_m: float) -> Tuple[float, float, float]:
    """
    Closest boundary point of a rotated ellipse to a world point, and the signed distance.

    :param a_m, b_m: semi-axes along the ellipse's own x and y axes [m], > 0.
    :param cx_m, cy_m: centre, world frame [m].
    :param yaw_rad: orientation of the ellipse's x axis [rad].
    :param x_m, y_m: the point, world frame [m].

    :return: (qx, qy, d): boundary point in the world frame and signed distance [m]
        (negative inside the ellipse).
    """
    lx, ly = to_local(cx_m, cy_m, yaw_rad, x_m, y_m)
    qx, qy, inside = closest_point_local(a_m, b_m, lx, ly)
    d = math.hypot(lx - qx, ly - qy)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return cx_m + c * qx - s * qy, cy_m + s * qx + c * qy, -d if inside else d


def signed_distance(a_m: float, b_m: float, cx_m: float, cy_m: float, yaw_rad: float,
                    x_m: float, y_m: float) -> float:
    """
    Signed distance from a world point to a rotated ellipse's boundary [m] (< 0 inside).

    Circles (a == b) take the closed form |p - c| - a.
    """
    if a_m == b_m:
        return math.hypot(x_m - cx_m, y_m - cy_m) - a_m
    return closest_point(a_m, b_m, cx_m, cy_m, yaw_rad, x_m, y_m)[2]


def obstacle_signed_distance(obstacle: Obstacle, x_m: float, y_m: float) -> float:
    """Signed distance from a world point to the true boundary of an obstacle [m]."""
    return signed_distance(obstacle.a_m, obstacle.b_m, obstacle.x_m, obstacle.y_m,
                           obstacle.yaw_rad, x_m, y_m)


def _get_root_many(r0: float, z0: np.ndarray, z1: np.ndarray) -> np.ndarray:
    """Return ``_get_root`` of many points at once (g > 0 or < 0 each).

    The same IEEE operations element by element, so the same roots bit for bit.
    """
    n0 = r0 * z0
    g0 = z0 * z0 + z1 * z1 - 1.0
    s0 = z1 - 1.0
    s1 = np.array([0.0 if g < 0.0 else math.hypot(n, z) - 1.0
                   for g, n, z in zip(g0.tolist(), n0.tolist(), z1.tolist())])
    s = np.zeros_like(z0)
    active = np.ones(len(z0), bool)
    for _ in range(_MAX_BISECTIONS):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        a0, a1 = s0[idx], s1[idx]
        mid = 0.5 * (a0 + a1)
        s[idx] = mid
        done = (mid == a0) | (mid == a1)
        ratio0 = n0[idx] / (mid + r0)
        ratio1 = z1[idx] / (mid + 1.0)
        g = ratio0 * ratio0 + ratio1 * ratio1 - 1.0
        up = ~done & (g > 0.0)
        down = ~done & (g < 0.0)
        s0[idx[up]] = mid[up]
        s1[idx[down]] = mid[down]
        active[idx[~(up | down)]] = False
    return s


def signed_distances(a_m: float, b_m: float, cx_m: np.ndarray, cy_m: np.ndarray,
                     yaw_rad: float, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """
    Return ``signed_distance`` of many points to one ellipse, vectorised.

    The centres may differ per point (a moving obstacle); every element equals
    ``signed_distance`` of that point exactly.
    """
    cx, cy = np.asarray(cx_m, float), np.asarray(cy_m, float)
    x, y = np.asarray(x_m, float), np.asarray(y_m, float)
    if a_m == b_m:
        return np.array([math.hypot(u, v) - a_m
                         for u, v in zip((x - cx).tolist(), (y - cy).tolist())])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    dx, dy = x - cx, y - cy
    lx, ly = c * dx + s * dy, -s * dx + c * dy                       # to_local
    swap = b_m > a_m                                                 # closest_point_local
    e0, e1 = (b_m, a_m) if swap else (a_m, b_m)
    y0, y1 = (ly, lx) if swap else (lx, ly)
    ay0, ay1 = np.abs(y0), np.abs(y1)
    qx = np.empty_like(ay0)
    qy = np.empty_like(ay1)
    # _closest_first_quadrant, branch by branch
    both = (ay1 > 0.0) & (ay0 > 0.0)
    z0 = ay0[both] / e0
    z1 = ay1[both] / e1
    g = z0 * z0 + z1 * z1 - 1.0
    on = g == 0.0
    r0 = (e0 / e1) ** 2
    sbar = np.zeros_like(z0)
    if np.any(~on):
        sbar[~on] = _get_root_many(r0, z0[~on], z1[~on])
    bx = np.where(on, ay0[both], r0 * ay0[both] / (sbar + r0))
    by = np.where(on, ay1[both], ay1[both] / (sbar + 1.0))
    qx[both], qy[both] = bx, by
    axis0 = (ay1 > 0.0) & ~(ay0 > 0.0)
    qx[axis0], qy[axis0] = 0.0, e1
    flat = ~(ay1 > 0.0)
    numer0 = e0 * ay0[flat]
    denom0 = e0 * e0 - e1 * e1
    near = numer0 < denom0
    xde0 = numer0 / denom0 if denom0 != 0.0 else np.zeros_like(numer0)
    fx = np.where(near, e0 * xde0, e0)
    fy = np.where(near, e1 * np.sqrt(np.maximum(0.0, 1.0 - xde0 * xde0)), 0.0)
    qx[flat], qy[flat] = fx, fy
    qx = np.copysign(qx, y0)
    qy = np.copysign(qy, y1)
    if swap:
        qx, qy = qy, qx
    inside = (lx / a_m) ** 2 + (ly / b_m) ** 2 < 1.0
    d = np.array([math.hypot(u, v) for u, v in zip((lx - qx).tolist(), (ly - qy).tolist())])
    return np.where(inside, -d, d)
