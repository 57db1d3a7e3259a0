"""Gradient fields of one safety zone, for every method, vectorised over points.

Each point comes with the index of the zone whose field is wanted (the nearest or the second
nearest zone, §2.5) and the circulation (passing side) chosen for it. The computation happens
in the zone's display space (§2.4, eqs. 10-12: the zone is the unit circle) and the direction
is transformed back (eqs. 13-14).

The methods:

``geometric_2005`` — §2.2 exactly as published: sector 3 inside (eq. 2), tangent (eq. 3) when
the zone blocks the view to the goal, straight to the goal (eq. 4) otherwise, and the blending
ring of eq. (5) OUTSIDE the zone, between R and R_slid = R + ``ring_width_m``.

``geometric`` — the flyable construction of this package. Outside the zone the gradient lines
are exactly the tangents and the goal rays, so a vehicle flies the shortest path around a convex
zone: a straight tangent, the arc of the boundary, a straight line to the goal. The radial
escape is blended in only INSIDE the zone, in a ring from R - ``inner_ring_m`` to R, where the
outside direction is the boundary tangent in the chosen circulation (the limit of the tangent
field at the boundary, so the field is continuous across it). Zones are shaped beforehand
(``zones.shape_flyable``) so that their boundary curvature radius is at least
v_cruise / design_turn_rate: following a gradient line then never needs a turn rate above the
design rate — straight segments need none, the boundary arc needs v / rho <= design rate.

``dipole`` — §2.1: the zone's charge q = R / (R + D) (eq. 1; R = 1 and D = |goal| in the
display space) and the goal's -1, superposed.

``apf`` (benchmark reference only) — a Khatib-style artificial potential field: a unit
attraction to the goal plus, for every zone closer than rho_0 = ``apf_influence_m``, the
repulsion eta (1/d - 1/rho_0) / d^2 along the outward distance gradient, eta = rho_0^3 / 18
(repulsion equals attraction at d = rho_0 / 3). It has the classic local minima.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

from deepc_avoidance.geometry import equations as eq
from deepc_avoidance.geometry.equations import EPS
from deepc_avoidance.geometry.zones import radial_distance, ZoneArrays
import numpy as np

MIN_INNER_RING_FRACTION = 0.2
"""The inner ring of ``geometric`` never reaches further in than 20 % of the zone radius."""


def _ring_alpha(method: str, rho: np.ndarray, width_t: np.ndarray) -> np.ndarray:
    """Eq. (5): the blending weight of the outside field, ring outside (2005) or inside."""
    if method == 'geometric_2005':
        with np.errstate(divide='ignore', invalid='ignore'):
            alpha = np.where(width_t > 1e-12, np.clip((rho - 1.0) / width_t, 0.0, 1.0),
                             (rho >= 1.0).astype(float))                      # eq. (5)
        return np.where(rho < 1.0, 0.0, alpha)
    if method == 'geometric':
        r_in = np.maximum(1.0 - width_t, MIN_INNER_RING_FRACTION)
        with np.errstate(divide='ignore', invalid='ignore'):
            return np.where(r_in < 1.0 - 1e-12,
                            np.clip((rho - r_in) / (1.0 - r_in), 0.0, 1.0),    # eq. (5), inside
                            (rho >= 1.0).astype(float))
    raise ValueError(f'unknown method {method!r}')


def _ring_alpha_point(method: str, rho: float, width_t: float) -> float:
    """``_ring_alpha`` for one point (scalar arithmetic)."""
    if method == 'geometric_2005':
        if rho < 1.0:
            return 0.0
        if width_t > 1e-12:
            return min(max((rho - 1.0) / width_t, 0.0), 1.0)    # eq. (5)
        return 1.0
    if method == 'geometric':
        r_in = max(1.0 - width_t, MIN_INNER_RING_FRACTION)
        if r_in < 1.0 - 1e-12:
            return min(max((rho - r_in) / (1.0 - r_in), 0.0), 1.0)  # eq. (5), inside
        return 1.0 if rho >= 1.0 else 0.0
    raise ValueError(f'unknown method {method!r}')


def _blocked_point(ux: float, uy: float, vx: float, vy: float, rho: float) -> bool:
    """Tell whether the unit circle blocks the view from u to the goal v (display space)."""
    dx, dy = vx - ux, vy - uy
    if math.hypot(vx, vy) < 1.0:
        return True
    if rho > 1.0:
        t = min(max(-(ux * dx + uy * dy) / max(dx * dx + dy * dy, EPS), 0.0), 1.0)
        cl_x, cl_y = ux + t * dx, uy + t * dy
        return cl_x * cl_x + cl_y * cl_y < 1.0
    return dx * ux + dy * uy < 0.0


def zone_field(method: str, points: np.ndarray, goal: np.ndarray, za: ZoneArrays,
               idx: np.ndarray, circulation: np.ndarray, ring_width_m: float,
               inside_dir: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Evaluate the gradient of zone ``idx[i]`` at ``points[i]``.

    Args:
        method: ``geometric``, ``geometric_2005`` or ``dipole``.
        points: (N, 2) vehicle positions [m], world frame.
        goal: (2,) goal position [m], or (N, 2): one per point.
        za: the zones as arrays.
        idx: (N,) zone index per point.
        circulation: (N,) +1 counter-clockwise / -1 clockwise passing, per point.
        ring_width_m: width of the method's blending ring [m] (``inner_ring_m`` for geometric).
        inside_dir: optional (N, 2) world-frame escape directions replacing the radial escape
            of sector 3 (used inside a merged zone, where the nearest member leads out).

    Returns:
        (G, sector): unit gradients (N, 2) in the world frame and the sector (N,) int:
        3 inside the zone, 1 when it blocks the view to the goal, 2 otherwise.
    """
    c, th, a, b = za.centre[idx], za.theta[idx], za.a[idx], za.b[idx]
    pt = eq.to_display_space(points, c, th, a, b)                 # eqs. (10)-(12)
    gt = eq.to_display_space(goal if goal.ndim == 2 else goal[None, :], c, th, a, b)
    rho = np.linalg.norm(pt, axis=-1)
    blocked = eq.line_of_sight_blocked(pt, gt)
    sector = np.where(rho < 1.0, 3, np.where(blocked, 1, 2))

    if method == 'dipole':
        q = eq.dipole_charge(1.0, np.linalg.norm(gt, axis=-1))    # eq. (1) in display space
        g_t = eq.dipole_gradient(pt, np.zeros_like(pt), gt, q)
        at_centre = rho < 1e-9
        if np.any(at_centre):
            g_t = np.where(at_centre[:, None], eq.unit(gt - pt), g_t)
        return eq.from_display_space(g_t, th, a, b), sector       # eqs. (13)-(14)

    # Radial escape (eq. 2); at the centre itself: sideways, toward the passing side.
    side = -circulation[:, None]
    fallback = side * eq.perp(eq.unit(gt))
    fallback = np.where(np.linalg.norm(fallback, axis=-1, keepdims=True) > 0.5, fallback,
                        np.array([1.0, 0.0]))
    radial = np.where(rho[:, None] > 1e-9, pt / np.maximum(rho, 1e-12)[:, None], fallback)
    if inside_dir is not None:
        custom = eq.unit(eq.to_display_space(inside_dir, 0.0, th, a, b))
        radial = np.where(np.linalg.norm(custom, axis=-1, keepdims=True) > 0.5, custom, radial)

    g_out = np.where(blocked[:, None], eq.tangent_gradient(pt, circulation),   # eq. (3)
                     eq.goal_gradient(pt, gt))                                 # eq. (4)
    alpha = _ring_alpha(method, rho, ring_width_m / b)   # ring width in display-space units
    g_t = eq.blend(alpha, g_out, radial)
    return eq.from_display_space(g_t, th, a, b), sector


def apf_field(points: np.ndarray, goal: np.ndarray, za: ZoneArrays,
              influence_m: float) -> np.ndarray:
    """Khatib-style potential field direction at points (N, 2) (see module docstring)."""
    attract = eq.unit(goal[None, :] - points)
    if len(za) == 0:
        return attract
    d = radial_distance(points, za)                                  # (N, Z)
    eta = influence_m ** 3 / 18.0
    dpos = np.maximum(d, 1e-3)
    mag = np.where(d < influence_m, eta * (1.0 / dpos - 1.0 / influence_m) / dpos ** 2, 0.0)
    mag = np.minimum(mag, 1e6)
    outward = eq.unit(points[:, None, :] - za.centre[None, :, :])    # (N, Z, 2)
    force = attract + np.sum(mag[..., None] * outward, axis=1)
    g = eq.unit(force)
    return np.where(np.linalg.norm(g, axis=-1, keepdims=True) > 0.5, g, attract)


def apf_field_point(px: float, py: float, gx: float, gy: float,
                    rows: Sequence[Tuple[float, ...]], influence_m: float
                    ) -> Tuple[float, float]:
    """Evaluate ``apf_field`` at one point with scalar arithmetic (the benchmark's hot path).

    The same operations in the same order as the numpy version, one zone row (cx, cy, a, b,
    cos theta, sin theta) at a time; zones farther than rho_0 add nothing and are skipped.
    The test suite checks that both agree.
    """
    ax, ay = eq.unit_xy(gx - px, gy - py)
    if not rows:
        return ax, ay
    eta = influence_m ** 3 / 18.0
    sx = sy = 0.0
    for cx, cy, a, b, c, s in rows:
        tx, ty = px - cx, py - cy
        ux = (c * tx + s * ty) / a                                 # eqs. (10)-(12)
        uy = (-s * tx + c * ty) / b
        rho = math.sqrt(ux * ux + uy * uy)
        r = math.sqrt(tx * tx + ty * ty)
        d = r * (1.0 - 1.0 / rho) if rho > 1e-12 else -min(a, b)
        if not d < influence_m:
            continue
        dpos = max(d, 1e-3)
        mag = min(eta * (1.0 / dpos - 1.0 / influence_m) / (dpos * dpos), 1e6)
        ox, oy = eq.unit_xy(tx, ty)
        sx += mag * ox
        sy += mag * oy
    wx, wy = eq.unit_xy(ax + sx, ay + sy)
    return (wx, wy) if (wx or wy) else (ax, ay)      # forces that cancel: the attraction


def zone_field_point(method: str, px: float, py: float, gx: float, gy: float, cx: float,
                     cy: float, a: float, b: float, cos_t: float, sin_t: float,
                     circulation: float, ring_width_m: float,
                     inside_dir: Optional[Tuple[float, float]] = None
                     ) -> Tuple[float, float, int]:
    """Evaluate ``zone_field`` for one point with scalar arithmetic (the guidance hot path).

    Numpy's per-call overhead dominates for a single vehicle position, so the guidance step
    uses this scalar twin of ``zone_field``; the test suite checks that both agree to
    rounding everywhere. Arguments as in ``zone_field``, for one zone (cos_t, sin_t =
    cos/sin of theta_ellipse). Returns (G_x, G_y, sector).
    """
    tx, ty = px - cx, py - cy                                     # eq. (10)
    ux = (cos_t * tx + sin_t * ty) / a                            # eqs. (11)-(12)
    uy = (-sin_t * tx + cos_t * ty) / b
    tx, ty = gx - cx, gy - cy
    vx = (cos_t * tx + sin_t * ty) / a
    vy = (-sin_t * tx + cos_t * ty) / b
    rho = math.hypot(ux, uy)
    dx, dy = vx - ux, vy - uy
    blocked = _blocked_point(ux, uy, vx, vy, rho)
    sector = 3 if rho < 1.0 else (1 if blocked else 2)

    if method == 'dipole':
        q = 1.0 / (1.0 + math.hypot(vx, vy))                      # eq. (1), R = 1
        if rho < 1e-9:
            wx, wy = _unit2(dx, dy)
        else:
            ro2 = max(ux * ux + uy * uy, EPS)
            rg2 = max(dx * dx + dy * dy, EPS)
            wx = q * ux / ro2 + dx / rg2
            wy = q * uy / ro2 + dy / rg2
        return _back(wx, wy, a, b, cos_t, sin_t) + (sector,)

    if rho > 1e-9:
        rx, ry = ux / rho, uy / rho                               # eq. (2)
    else:
        nvx, nvy = _unit2(vx, vy)
        rx, ry = (circulation * nvy, -circulation * nvx) if (nvx or nvy) else (1.0, 0.0)
    if inside_dir is not None:
        kx = (cos_t * inside_dir[0] + sin_t * inside_dir[1]) / a
        ky = (-sin_t * inside_dir[0] + cos_t * inside_dir[1]) / b
        kx, ky = _unit2(kx, ky)
        if kx or ky:
            rx, ry = kx, ky
    if blocked:                                                    # eq. (3)
        beta = math.asin(min(1.0 / max(rho, EPS), 1.0))
        cx_, cy_ = _unit2(-ux, -uy)
        cb, sb = math.cos(-circulation * beta), math.sin(-circulation * beta)
        ox, oy = cb * cx_ - sb * cy_, sb * cx_ + cb * cy_
    else:                                                          # eq. (4)
        ox, oy = _unit2(dx, dy)
    alpha = _ring_alpha_point(method, rho, ring_width_m / b)
    wx = alpha * ox + (1.0 - alpha) * rx
    wy = alpha * oy + (1.0 - alpha) * ry
    n = math.hypot(wx, wy)
    if n > 1e-9:
        wx, wy = wx / n, wy / n
    else:
        wx, wy = ox, oy
    return _back(wx, wy, a, b, cos_t, sin_t) + (sector,)


def _unit2(x: float, y: float) -> Tuple[float, float]:
    n = math.hypot(x, y)
    return (x / n, y / n) if n > EPS else (0.0, 0.0)


def _back(wx: float, wy: float, a: float, b: float, cos_t: float,
          sin_t: float) -> Tuple[float, float]:
    """Eqs. (13)-(14) for one direction, normalised."""
    sx, sy = a * wx, b * wy
    return _unit2(cos_t * sx - sin_t * sy, sin_t * sx + cos_t * sy)
