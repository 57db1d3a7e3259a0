"""The paper's equations (1)-(19), one small function each, cited by number.

Eichhorn, "A reactive obstacle avoidance system for an autonomous underwater vehicle",
IFAC 2005 (`../shared/paper/`). Every function is vectorised: points are arrays of shape
(..., 2) [m] in the ENU world frame (or in the unit-circle "display space" of §2.4, where
lengths are in units of the ellipse's semi-axes). Angles in radians.

Where the printed equation is wrong or ambiguous the docstring says so and what is done.
"""

from __future__ import annotations

import math
from typing import Tuple

import numpy as np

EPS = 1e-12


def unit(v: np.ndarray) -> np.ndarray:
    """Normalise vectors (..., 2); zero vectors stay zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > EPS, v / np.maximum(n, EPS), 0.0)


def unit_xy(x: float, y: float) -> Tuple[float, float]:
    """Normalise one vector (x, y) as ``unit`` does, in float arithmetic.

    With numpy's rounding (sqrt(x^2 + y^2), not ``math.hypot``), so the scalar hot paths give
    the vectorised results bit for bit; a zero vector stays zero.
    """
    n = math.sqrt(x * x + y * y)
    return (x / n, y / n) if n > EPS else (0.0, 0.0)


def perp(v: np.ndarray) -> np.ndarray:
    """Rotate vectors (..., 2) by +90 degrees (counter-clockwise)."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Return the z component of the 2-D cross product u x v."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def rotate(v: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Rotate vectors (..., 2) counter-clockwise by angle_rad (broadcast over ...)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


# --- §2.1 harmonic dipole potentials -------------------------------------------------------

def dipole_charge(radius: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """Eq. (1): obstacle charge q = R / (R + D); the goal carries -1.

    Args:
        radius: R, radius of the safety circle.
        distance: D, distance between the two charges (obstacle centre and goal).
    """
    return radius / (radius + distance)


def dipole_gradient(x_veh: np.ndarray, x_obst: np.ndarray, x_goal: np.ndarray,
                    q: np.ndarray) -> np.ndarray:
    """Gradient of the 2-D harmonic dipole (§2.1): superposition of the two point charges.

    The field of a 2-D point charge (logarithmic potential, harmonic in the plane) is
    q (x - x_i) / |x - x_i|^2. Field lines run from the positive obstacle charge to the
    negative goal charge; with q of eq. (1) the stagnation point lies exactly on the circle
    (at distance R behind the obstacle), so lines starting outside the circle stay outside.
    Returns the (not normalised) field E; the course follows E.
    """
    d_o = x_veh - x_obst
    d_g = x_veh - x_goal
    r_o2 = np.maximum(np.sum(d_o * d_o, axis=-1, keepdims=True), EPS)
    r_g2 = np.maximum(np.sum(d_g * d_g, axis=-1, keepdims=True), EPS)
    return q[..., None] * d_o / r_o2 - d_g / r_g2


# --- §2.2 geometric construction, sectors 1-3 ----------------------------------------------

def sector3_gradient(x_veh: np.ndarray, x_obst: np.ndarray) -> np.ndarray:
    """Eq. (2): inside the safety circle, G = x_obst^dist / |x_obst^dist| (radially out)."""
    return unit(x_veh - x_obst)


def tangent_gradient(x_veh: np.ndarray, circulation: np.ndarray) -> np.ndarray:
    """Eq. (3) in the display space: unit direction of the tangent from x_veh to the unit circle.

    Args:
        x_veh: vehicle position relative to the circle centre, radius 1 (display space).
        circulation: +1 to pass the circle counter-clockwise (the obstacle on the left of
            the vehicle), -1 clockwise.

    The tangent direction makes the angle asin(1/rho) with the direction to the centre
    (rho = |x_veh|). Written that way it tends continuously to the boundary tangent
    circulation * perp(x_veh) as rho -> 1, so no degenerate zero-length tangent appears.
    For rho < 1 (inside) the boundary tangent is returned.
    """
    rho = np.linalg.norm(x_veh, axis=-1)
    beta = np.arcsin(np.clip(1.0 / np.maximum(rho, EPS), 0.0, 1.0))
    to_centre = unit(-x_veh)
    return rotate(to_centre, -circulation * beta)


def goal_gradient(x_veh: np.ndarray, x_goal: np.ndarray) -> np.ndarray:
    """Eq. (4) with its sign corrected: G = (x_goal - x_veh) / |x_goal - x_veh|.

    As printed, eq. (4) defines x_goal^dist = x_veh - x_goal, which points from the goal to the
    vehicle; the course must point to the goal, so the difference is taken the other way.
    """
    return unit(x_goal - x_veh)


def line_of_sight_blocked(x_veh: np.ndarray, x_goal: np.ndarray) -> np.ndarray:
    """Sector 1 test in the display space: does the unit circle cover the view to the goal.

    Outside the circle: the segment vehicle-goal passes through the open unit disc. On or
    inside the circle: the direction to the goal points inward (the straight line would go
    deeper into the zone). A goal inside the circle is always blocked.
    """
    d = x_goal - x_veh
    dd = np.maximum(np.sum(d * d, axis=-1), EPS)
    t = np.clip(-np.sum(x_veh * d, axis=-1) / dd, 0.0, 1.0)
    closest = x_veh + t[..., None] * d
    rho = np.linalg.norm(x_veh, axis=-1)
    goal_inside = np.linalg.norm(x_goal, axis=-1) < 1.0
    outside_test = np.sum(closest * closest, axis=-1) < 1.0
    inside_test = np.sum(d * x_veh, axis=-1) < 0.0
    return goal_inside | np.where(rho > 1.0, outside_test, inside_test)


def ring_weight(rho: np.ndarray, r_inner: float, r_outer: float) -> np.ndarray:
    """Eq. (5): alpha = (|x_veh - x_obst| - R) / (R_slid - R), clipped to [0, 1].

    Written for a ring from r_inner to r_outer so that it serves both the published ring
    outside the zone (r_inner = R, r_outer = R_slid) and the ring inside the zone of the
    ``geometric`` method (r_inner = R - w, r_outer = R). A ring of zero width is a step.
    """
    width = r_outer - r_inner
    if width <= EPS:
        return (rho >= r_outer).astype(float)
    return np.clip((rho - r_inner) / width, 0.0, 1.0)


def blend(alpha: np.ndarray, g_outside: np.ndarray, g_inside: np.ndarray) -> np.ndarray:
    """Eq. (5): G = alpha G_sector1or2 + (1 - alpha) G_sector3, normalised."""
    g = alpha[..., None] * g_outside + (1.0 - alpha[..., None]) * g_inside
    n = np.linalg.norm(g, axis=-1, keepdims=True)
    # Opposite directions cancel only on a set of measure zero: keep the outside one there.
    return np.where(n > 1e-9, g / np.maximum(n, EPS), g_outside)


# --- §2.3 speed information ----------------------------------------------------------------

def resulting_speed(v_obst: np.ndarray, v_current: np.ndarray) -> np.ndarray:
    """Eq. (6): v_res = v_obst - v_current [m/s]."""
    return np.asarray(v_obst, float) - np.asarray(v_current, float)


def relative_speed(v_res: np.ndarray, v_cruise: float) -> np.ndarray:
    """Eq. (8): v_rel = |v_res| / v_cruise."""
    return np.linalg.norm(v_res, axis=-1) / v_cruise


# --- §2.4 elliptic zones through the unit circle -------------------------------------------

def to_display_space(x: np.ndarray, centre: np.ndarray, theta: np.ndarray, a: np.ndarray,
                     b: np.ndarray) -> np.ndarray:
    """Eqs. (10)-(12): translate by the centre, rotate by -theta, scale by 1/a, 1/b.

    All of centre (..., 2), theta, a, b broadcast against x (..., 2).
    """
    t = x - centre                                             # eq. (10)
    c, s = np.cos(theta), np.sin(theta)
    xr = c * t[..., 0] + s * t[..., 1]                         # eq. (11)
    yr = -s * t[..., 0] + c * t[..., 1]
    return np.stack([xr / a, yr / b], axis=-1)                 # eq. (12)


def from_display_space(g_tilde: np.ndarray, theta: np.ndarray, a: np.ndarray,
                       b: np.ndarray) -> np.ndarray:
    """Eqs. (13)-(14): rescale a direction by a, b and rotate back by theta, normalised.

    Directions transform with the forward map (rescaling, then re-rotation), so tangency and
    straight lines are kept: the tangent to the unit circle maps to the tangent to the ellipse.
    """
    gx = a * g_tilde[..., 0]                                   # eq. (13)
    gy = b * g_tilde[..., 1]
    c, s = np.cos(theta), np.sin(theta)
    g = np.stack([c * gx - s * gy, s * gx + c * gy], axis=-1)  # eq. (14)
    return unit(g)


def point_from_display_space(x_tilde: np.ndarray, centre: np.ndarray, theta: float, a: float,
                             b: float) -> np.ndarray:
    """Invert eqs. (10)-(12) for points (used to place polygon vertices, §2.6)."""
    gx = a * x_tilde[..., 0]
    gy = b * x_tilde[..., 1]
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * gx - s * gy, s * gx + c * gy], axis=-1) + centre


# --- §2.5 many obstacles ------------------------------------------------------------------

def d_line(d_veh_m: np.ndarray, d_veh_n: np.ndarray, d_m_n: np.ndarray) -> np.ndarray:
    """Eq. (15): d_line = (d_veh_n^2 - d_veh_m^2) / (2 d_m_n).

    The signed distance to the boundary line between the fields of the nearest zone m and the
    second nearest n (positive on m's side).
    """
    return (d_veh_n * d_veh_n - d_veh_m * d_veh_m) / (2.0 * np.maximum(d_m_n, EPS))


def switching_weight(dl: np.ndarray, d_line_max: float) -> np.ndarray:
    """Eqs. (16)-(17): alpha = 0.5 (1 + d_line / d_line_max), clipped to [0, 1].

    alpha = 1 (only G_obst_m) for d_line > d_line_max, 0 (only G_obst_n) for
    d_line < -d_line_max, linear in between: G = alpha G_m + (1 - alpha) G_n.
    """
    if d_line_max <= EPS:
        return (dl >= 0.0).astype(float)
    return np.clip(0.5 * (1.0 + dl / d_line_max), 0.0, 1.0)


# --- §2.6 overlapping zones ---------------------------------------------------------------

def circumscribing_polygon(n_vertices: int) -> np.ndarray:
    """Eqs. (18)-(19): vertices S_0..S_{n-1} of a polygon whose edges touch the unit circle.

    P_n = [cos n alpha, sin n alpha] are touching points with edge directions
    d_n = [-sin n alpha, cos n alpha]; two neighbouring edges cross at S_n = P_n + t d_n with
    t = (E x d_{n+1}) / (d_n x d_{n+1}), E = P_{n+1} - P_n. The paper computes the first
    quadrant and mirrors it; n_vertices must be a multiple of 4 so the mirror is exact.
    Here all quadrants come from the same formula (identical result, no sign bookkeeping).
    """
    if n_vertices < 4 or n_vertices % 4:
        raise ValueError(f'polygon_vertices must be a multiple of 4 and >= 4, got {n_vertices}')
    alpha = 2.0 * np.pi / n_vertices
    k = np.arange(n_vertices)
    p_n = np.stack([np.cos(k * alpha), np.sin(k * alpha)], axis=-1)
    d_n = perp(p_n)
    p_n1 = np.roll(p_n, -1, axis=0)
    d_n1 = np.roll(d_n, -1, axis=0)
    e = p_n1 - p_n
    t = cross(e, d_n1) / cross(d_n, d_n1)
    return p_n + t[:, None] * d_n
