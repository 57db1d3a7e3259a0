"""Safety zones: enlargement (§2.1), deformation by speed (§2.3), flyable shaping, merging (§2.6).

Pipeline, run when the obstacle set, the current or the parameters change (not every step):

1. **Enlargement (§2.1).** A circle of radius r becomes the circle r + n L. An ellipse (a, b)
   becomes the smallest coaxial ellipse with semi-axis a + n L that contains every point within
   n L of the obstacle (``enlarge``; (a + n L, b + n L) would not: for a thin ellipse the gap
   shrinks below n L between the vertices).
2. **Deformation (§2.3, eqs. 6-9).** v_res = v_obst - v_current, v_rel = |v_res| / v_cruise.
   For a circle of radius R, eq. (7) stretches it to a = R (1 + v_rel) along v_res and
   b = R sqrt(1 + v_rel) across, and eq. (9) shifts its centre by R v_rel along v_res. An obstacle
   that is already an ellipse gets the same linear stretch M = (1 + v_rel) u u^T +
   sqrt(1 + v_rel) (I - u u^T) (u = v_res / |v_res|) applied to its shape, and its centre is
   shifted by h v_rel u, where h is the zone's half-width along u (its support function): both
   reduce exactly to eqs. (7) and (9) for a circle, whose stretched zone contains the static
   one. A tilted ellipse's stretched zone may miss a sliver of the static one; it is then grown
   about its centre until it contains it. v_rel is capped at ``MAX_V_REL``.
3. **Flyable shaping (method ``geometric`` only).** A vehicle that follows the boundary of a zone
   at cruise speed v turns at v / kappa_radius; the smallest curvature radius of an ellipse
   a >= b is b^2 / a (at the ends of the major axis). Every zone whose b^2 / a is below
   rho_min = v_cruise / design_turn_rate is enlarged to reach it: b -> sqrt(rho_min a) if
   a >= rho_min, else a circle of radius rho_min. Enlarging only grows a zone, so it still
   contains the safety zone.
4. **Merging (§2.6, eqs. 18-19).** Zones that overlap, transitively (a chain of three is one
   group), are covered by one common zone: each member is replaced by its circumscribing
   polygon (edges tangent to the zone, eqs. 18-19 mapped by eqs. 13-14), and the smallest
   enclosing ellipse of all vertices is computed (``ellipse_fit``). For ``geometric`` the
   common zone is shaped (step 3) and merging repeats until no two zones overlap.
   Merging has hysteresis (``ZoneBuilder``): zones that were in one group at the previous build
   stay in it until their gap exceeds ``MERGE_HYSTERESIS_M``, so two zones that just touch, seen
   through a noisy sonar or moving side by side, do not merge and split on every ping (the
   gradient at the vehicle would jump between the common zone's field and the members' fields).
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.geometry import equations as eq
from deepc_avoidance.geometry.ellipse_fit import min_enclosing_ellipse
from deepc_avoidance.types import GuidanceParams, Obstacle, SafetyZone
import numpy as np

MAX_V_REL = 5.0
"""Cap of v_rel (eq. 8): a resulting speed of more than 5 cruise speeds stretches no further."""

MERGE_HYSTERESIS_M = 6.0
"""Zones merged at the previous build stay merged until their gap exceeds this [m]."""

OVERLAP_SAMPLES = 48
"""Boundary samples per zone in the overlap test."""

MERGE_MEMO_SIZE = 512
"""Merged zones that ``ZoneBuilder._merge`` remembers across builders (~1 kB each)."""


def _canonical(a: float, b: float, theta: float) -> Tuple[float, float, float]:
    """Order semi-axes so that a >= b; theta = orientation of a, wrapped to (-pi/2, pi/2]."""
    if b > a:
        a, b, theta = b, a, theta + 0.5 * np.pi
    theta = float(np.arctan2(np.sin(2 * theta), np.cos(2 * theta)) / 2.0)
    return float(a), float(b), theta


def enlarge(obstacle: Obstacle, margin_m: float) -> SafetyZone:
    """§2.1: the safety zone of an obstacle, enlarged by n L = ``margin_m``.

    The set of points within ``margin_m`` of an ellipse (its offset curve) is not an ellipse;
    the zone is the ellipse with the same centre and axes, semi-axis A = a + margin (the offset
    curve's extent along a) and the smallest B that contains the offset curve, found on 256
    boundary samples and at least the curvature condition at the a vertex (B^2 / A >=
    b^2 / a + margin). For a circle this is exactly r + margin.
    """
    a, b, theta = _canonical(obstacle.a_m, obstacle.b_m, obstacle.yaw_rad)
    big_a = a + margin_m
    if a - b <= 1e-9 * a or margin_m <= 0.0:
        big_b = b + margin_m
    else:
        t = np.linspace(0.0, 0.5 * np.pi, 256)
        x, y = a * np.cos(t), b * np.sin(t)
        nx, ny = b * np.cos(t), a * np.sin(t)              # outward normal (unnormalised)
        nn = np.hypot(nx, ny)
        ox, oy = x + margin_m * nx / nn, y + margin_m * ny / nn
        ok = ox * ox < big_a * big_a * (1.0 - 1e-9)
        need = np.sqrt(oy[ok] ** 2 / (1.0 - ox[ok] ** 2 / big_a ** 2))
        vertex = np.sqrt(big_a * (b * b / a + margin_m))
        big_b = float(max(np.max(need, initial=b + margin_m), vertex)) * (1.0 + 1e-4)
    a2, b2, theta2 = _canonical(big_a, big_b, theta)
    return SafetyZone(obstacle.key, float(obstacle.x_m), float(obstacle.y_m), a2, b2, theta2)


def deform(zone: SafetyZone, v_obst: Tuple[float, float], v_current: Tuple[float, float],
           v_cruise: float) -> SafetyZone:
    """§2.3, eqs. (6)-(9): stretch a zone toward the resulting speed (see module docstring)."""
    v_res = eq.resulting_speed(v_obst, v_current)                          # eq. (6)
    v_rel = min(float(eq.relative_speed(v_res, v_cruise)), MAX_V_REL)      # eq. (8)
    if v_rel < 1e-9:
        return zone
    u = v_res / np.linalg.norm(v_res)
    c, s = np.cos(zone.theta_rad), np.sin(zone.theta_rad)
    rot = np.array([[c, -s], [s, c]])
    shape = rot @ np.diag([zone.a_m ** 2, zone.b_m ** 2]) @ rot.T         # E: x^T E^-1 x <= 1
    uu = np.outer(u, u)
    stretch = (1.0 + v_rel) * uu + np.sqrt(1.0 + v_rel) * (np.eye(2) - uu)  # eq. (7), general
    new_shape = stretch @ shape @ stretch.T
    w, v = np.linalg.eigh(new_shape)
    a, b = float(np.sqrt(w[1])), float(np.sqrt(w[0]))
    theta = float(np.arctan2(v[1, 1], v[0, 1]))
    half_width = float(np.sqrt(u @ shape @ u))                              # support along u
    centre = np.array([zone.cx_m, zone.cy_m]) + half_width * v_rel * u      # eq. (9), general
    a, b, theta = _canonical(a, b, theta)
    # For a circle the stretched zone contains the static one (they touch at the back); for a
    # tilted ellipse it may miss a sliver, so grow it about its centre until it contains it.
    grown = SafetyZone(zone.key, float(centre[0]), float(centre[1]), a, b, theta,
                       zone.members, zone.member_zones)
    if zone.a_m - zone.b_m <= 1e-9 * zone.a_m:
        return grown
    x = eq.to_display_space(_boundary(zone, 96), centre, theta, a, b)
    scale = float(np.sqrt(np.max(np.sum(x * x, axis=-1))))
    if scale > 1.0 + 1e-9:
        scale *= 1.001        # covers the boundary between the 96 samples
        grown = SafetyZone(zone.key, grown.cx_m, grown.cy_m, a * scale, b * scale, theta,
                           zone.members, zone.member_zones)
    return grown


def shape_flyable(zone: SafetyZone, rho_min_m: float) -> SafetyZone:
    """Enlarge a zone until its smallest boundary curvature radius b^2 / a >= rho_min_m."""
    a, b = zone.a_m, zone.b_m
    if b * b / a >= rho_min_m:
        return zone
    if a <= rho_min_m:
        a = b = rho_min_m
    else:
        b = float(np.sqrt(rho_min_m * a))
    return SafetyZone(zone.key, zone.cx_m, zone.cy_m, a, b, zone.theta_rad,
                      zone.members, zone.member_zones)


def zone_polygon(zone: SafetyZone, n_vertices: int) -> np.ndarray:
    """Eqs. (18)-(19) mapped by eqs. (13)-(14): polygon vertices circumscribing the zone."""
    return eq.point_from_display_space(_unit_polygon(n_vertices), np.array([zone.cx_m, zone.cy_m]),
                                       zone.theta_rad, zone.a_m, zone.b_m)


@functools.lru_cache(maxsize=8)
def _unit_polygon(n_vertices: int) -> np.ndarray:
    """Return eqs. (18)-(19)'s polygon around the unit circle (read-only; once per n)."""
    poly = eq.circumscribing_polygon(n_vertices)
    poly.flags.writeable = False
    return poly


@functools.lru_cache(maxsize=8)
def _unit_circle(n: int) -> np.ndarray:
    """Return n points on the unit circle (read-only; computed once per n)."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    circle = np.stack([np.cos(t), np.sin(t)], axis=-1)
    circle.flags.writeable = False
    return circle


def _boundary(zone: SafetyZone, n: int = OVERLAP_SAMPLES) -> np.ndarray:
    """Return n points on the zone boundary."""
    circle = _unit_circle(n)
    return eq.point_from_display_space(circle, np.array([zone.cx_m, zone.cy_m]),
                                       zone.theta_rad, zone.a_m, zone.b_m)


def _inside(zone: SafetyZone, pts: np.ndarray) -> np.ndarray:
    x = eq.to_display_space(pts, np.array([zone.cx_m, zone.cy_m]), zone.theta_rad,
                            zone.a_m, zone.b_m)
    return np.sum(x * x, axis=-1) <= 1.0


def zones_overlap(z1: SafetyZone, z2: SafetyZone) -> bool:
    """Return True when two zones overlap (boundary samples or a centre inside the other).

    Two ellipses that cross must have a boundary point of one inside the other; the test
    samples ``OVERLAP_SAMPLES`` boundary points of each, so crossings thinner than the sample
    spacing (about 2 pi a / 48) can be missed — far below the size of a safety zone.
    """
    d = np.hypot(z1.cx_m - z2.cx_m, z1.cy_m - z2.cy_m)
    if d > z1.a_m + z2.a_m:
        return False
    if _inside(z1, np.array([[z2.cx_m, z2.cy_m]]))[0] or _inside(
            z2, np.array([[z1.cx_m, z1.cy_m]]))[0]:
        return True
    return bool(np.any(_inside(z2, _boundary(z1))) or np.any(_inside(z1, _boundary(z2))))


def grow(zone: SafetyZone, margin_m: float) -> SafetyZone:
    """Return the zone with both semi-axes longer by ``margin_m`` (contains the zone)."""
    return SafetyZone(zone.key, zone.cx_m, zone.cy_m, zone.a_m + margin_m, zone.b_m + margin_m,
                      zone.theta_rad, zone.members, zone.member_zones)


def leaf_keys(zone: SafetyZone) -> Tuple[str, ...]:
    """Return the keys of the single zones a zone is made of (itself when not merged)."""
    return zone.members if zone.merged else (zone.key,)


def overlap_groups(zones: Sequence[SafetyZone], linked: Optional[Dict[str, int]] = None,
                   hysteresis_m: float = 0.0,
                   overlap: Callable[[SafetyZone, SafetyZone], bool] = zones_overlap
                   ) -> List[List[int]]:
    """Group zone indices by transitive overlap (union-find); singletons included.

    ``linked`` maps single-zone keys to the group they were in before: two zones with leaves in
    the same earlier group also count as overlapping while their gap is below ``hysteresis_m``
    (both grown by half of it). ``overlap``: the pair test (``zones_overlap``, or a memo of it).
    """
    n = len(zones)
    linked = linked or {}
    before = [{linked[k] for k in leaf_keys(z) if k in linked} for z in zones]
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    if n > 1:
        cx = np.array([z.cx_m for z in zones])
        cy = np.array([z.cy_m for z in zones])
        ra = np.array([z.a_m for z in zones])
        # Broad phase: bounding circles of radius a (vectorised), then the exact-ish test.
        dist = np.hypot(cx[:, None] - cx[None, :], cy[:, None] - cy[None, :])
        half = 0.5 * hysteresis_m
        reach = ra + (half if linked else 0.0)
        cand = np.argwhere(np.triu(dist <= reach[:, None] + reach[None, :], k=1))
        for i, j in cand:
            i, j = int(i), int(j)
            ri, rj = find(i), find(j)
            if ri == rj:
                continue
            if overlap(zones[i], zones[j]) or (
                    hysteresis_m > 0.0 and before[i] & before[j]
                    and overlap(grow(zones[i], half), grow(zones[j], half))):
                parent[ri] = rj
    groups: Dict[int, List[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return [sorted(g) for g in groups.values()]


class ZoneBuilder:
    """Build the zone set from obstacles; caches each merged ellipse by its exact members.

    When the obstacle set changes but a group's members do not (another obstacle moved), the
    common zone is reused instead of solved again. The builder remembers which zones formed a
    group at the last build (merging hysteresis, see the module docstring); ``forget()`` clears
    that memory.
    """

    def __init__(self) -> None:
        self._cache: Dict[Tuple[SafetyZone, ...], SafetyZone] = {}
        self._linked: Dict[str, int] = {}
        # Pure steps memoised from one build to the next (same inputs, the same result): the
        # zone of each obstacle (enlarge, deform, shape) and the pairwise overlap tests, so a
        # rebuild for one moving obstacle does not redo the static ones.
        self._single: Dict[Tuple[Any, ...], SafetyZone] = {}
        self._overlaps: Dict[Tuple[SafetyZone, SafetyZone], bool] = {}
        self._overlaps_now: Dict[Tuple[SafetyZone, SafetyZone], bool] = {}

    def _overlap(self, z1: SafetyZone, z2: SafetyZone) -> bool:
        """``zones_overlap``, remembered for the zones of the last and the current build."""
        key = (z1, z2)
        hit = self._overlaps_now.get(key)
        if hit is None:
            hit = self._overlaps.get(key)
            if hit is None:
                hit = zones_overlap(z1, z2)
            self._overlaps_now[key] = hit
        return hit

    def forget(self) -> None:
        """Forget the groups of the last build (merging starts without hysteresis)."""
        self._linked = {}

    def build(self, obstacles: Sequence[Obstacle], current_xy: Tuple[float, float],
              params: GuidanceParams) -> Tuple[SafetyZone, ...]:
        """Return the safety zones for the guidance (see module docstring for the steps)."""
        margin = params.safety_margin_m
        flyable = params.method == 'geometric'
        rho_min = params.min_curvature_radius_m
        zones: List[SafetyZone] = []
        single: Dict[Tuple[Any, ...], SafetyZone] = {}
        for ob in obstacles:
            key = (ob, margin, current_xy, params.cruise_speed_mps, flyable, rho_min)
            z = single.get(key) or self._single.get(key)
            if z is None:
                z = enlarge(ob, margin)
                z = deform(z, (ob.vx_mps, ob.vy_mps), current_xy, params.cruise_speed_mps)
                if flyable:
                    z = shape_flyable(z, rho_min)
            single[key] = z
            zones.append(z)
        self._single = single
        self._overlaps, self._overlaps_now = self._overlaps_now, {}
        cache: Dict[Tuple[SafetyZone, ...], SafetyZone] = {}
        for _ in range(len(zones) + 1):
            groups = overlap_groups(zones, self._linked, MERGE_HYSTERESIS_M, self._overlap)
            if all(len(g) == 1 for g in groups):
                break
            merged: List[SafetyZone] = []
            for g in groups:
                if len(g) == 1:
                    merged.append(zones[g[0]])
                    continue
                members = tuple(zones[i] for i in g)
                z = self._cache.get(members) or cache.get(members)
                if z is None:
                    z = self._merge(members, params.polygon_vertices)
                    if flyable:
                        z = shape_flyable(z, rho_min)
                cache[members] = z
                merged.append(z)
            zones = merged
        self._cache = cache
        self._linked = {k: i for i, z in enumerate(zones) if z.merged for k in z.members}
        return tuple(zones)

    @staticmethod
    @functools.lru_cache(maxsize=MERGE_MEMO_SIZE)
    def _merge(members: Tuple[SafetyZone, ...], n_vertices: int) -> SafetyZone:
        """§2.6: the smallest ellipse around the circumscribing polygons of the members.

        A pure function of its arguments, remembered for the process (``MERGE_MEMO_SIZE``
        calls): in a campaign the runs of one scenario by different methods, on one worker,
        see the same groups until their tracks part (about a quarter of all merges).
        """
        leaves: List[SafetyZone] = []
        for m in members:
            leaves.extend(m.member_zones if m.merged else (m,))
        keys = tuple(sorted(z.key for z in leaves))
        vertices = np.vstack([zone_polygon(m, n_vertices) for m in members])
        ell, _, _ = min_enclosing_ellipse(vertices)
        a, b, theta = _canonical(ell.a, ell.b, ell.theta)
        return SafetyZone('merged:' + '+'.join(keys), ell.cx, ell.cy, a, b, theta,
                          members=keys, member_zones=tuple(leaves))


@dataclass(frozen=True)
class ZoneArrays:
    """Zones as arrays for vectorised field evaluation (index i = zone i)."""

    centre: np.ndarray   # (Z, 2) [m]
    a: np.ndarray        # (Z,) [m]
    b: np.ndarray        # (Z,) [m]
    theta: np.ndarray    # (Z,) [rad]
    merged: np.ndarray   # (Z,) bool
    rows: Tuple[Tuple[float, float, float, float, float, float], ...]
    """Per zone (cx, cy, a, b, cos theta, sin theta) as floats, for the scalar hot path."""

    @staticmethod
    def of(zones: Sequence[SafetyZone]) -> 'ZoneArrays':
        """Pack zones into arrays."""
        return ZoneArrays(
            centre=np.array([[z.cx_m, z.cy_m] for z in zones], float).reshape(-1, 2),
            a=np.array([z.a_m for z in zones], float),
            b=np.array([z.b_m for z in zones], float),
            theta=np.array([z.theta_rad for z in zones], float),
            merged=np.array([z.merged for z in zones], bool),
            rows=tuple((z.cx_m, z.cy_m, z.a_m, z.b_m, float(np.cos(z.theta_rad)),
                        float(np.sin(z.theta_rad))) for z in zones))

    def __len__(self) -> int:
        """Return the number of zones."""
        return len(self.a)


def radial_distance_point(px: float, py: float, row) -> float:
    """Scalar ``radial_distance`` of one point to one zone row (cx, cy, a, b, cos, sin)."""
    cx, cy, a, b, c, s = row
    tx, ty = px - cx, py - cy
    ux = (c * tx + s * ty) / a
    uy = (-s * tx + c * ty) / b
    rho = math.hypot(ux, uy)
    if rho <= 1e-12:
        return -min(a, b)
    return math.hypot(tx, ty) * (1.0 - 1.0 / rho)


def radial_distance(points: np.ndarray, za: ZoneArrays,
                    idx: Optional[np.ndarray] = None) -> np.ndarray:
    """Signed distance [m] from points to zone boundaries, along the ray from the centre.

    With rho = |x~| (eqs. 10-12), the point lies on the zone scaled by rho; its distance to the
    boundary along the centre ray is |x - c| (1 - 1/rho): exact for circles, continuous,
    negative inside, and cheap for thousands of zones. Shape (N, Z), or (N,) with ``idx``
    (one zone index per point).
    """
    if idx is None:
        p = points[:, None, :]
        c, th, a, b = za.centre[None], za.theta[None], za.a[None], za.b[None]
    else:
        p = points
        c, th, a, b = za.centre[idx], za.theta[idx], za.a[idx], za.b[idx]
    xt = eq.to_display_space(p, c, th, a, b)
    rho = np.linalg.norm(xt, axis=-1)
    r = np.linalg.norm(p - c, axis=-1)
    return np.where(rho > 1e-12, r * (1.0 - 1.0 / np.maximum(rho, 1e-12)), -np.minimum(a, b))


def boundary_point(row: Tuple[float, ...], x: float, y: float
                   ) -> Tuple[float, float, float, float, float]:
    """Return the boundary point of a zone on the ray from its centre through (x, y).

    ``row`` is a ``ZoneArrays`` row (cx, cy, a, b, cos, sin). Returns (P_x, P_y, n_x, n_y, rho):
    P [m], the unit outward normal n there, and rho = |display-space position| of (x, y)
    (< 1: inside the zone). At the centre the ray is taken along the zone's a axis.
    """
    cx, cy, a, b, c, s = row
    tx, ty = x - cx, y - cy
    ux, uy = (c * tx + s * ty) / a, (-s * tx + c * ty) / b             # eqs. (10)-(12)
    rho = math.hypot(ux, uy)
    ux, uy = (ux / rho, uy / rho) if rho > 1e-9 else (1.0, 0.0)
    bx, by = a * ux, b * uy                                             # boundary, zone frame
    nx, ny = ux / a, uy / b                                             # normal, zone frame
    nn = math.hypot(nx, ny)
    return (cx + c * bx - s * by, cy + s * bx + c * by,                 # eqs. (13)-(14)
            (c * nx - s * ny) / nn, (s * nx + c * ny) / nn, rho)


def segment_meets_zone(row: Tuple[float, ...], px: float, py: float,
                       goal: Tuple[float, float]) -> bool:
    """Tell whether the segment from (px, py) to the goal passes through a zone row."""
    cx, cy, a, b, c, s = row
    # the segment in display space (eqs. 10-12): the zone is the unit disc there
    x0, y0 = (c * (px - cx) + s * (py - cy)) / a, (-s * (px - cx) + c * (py - cy)) / b
    x1, y1 = (c * (goal[0] - cx) + s * (goal[1] - cy)) / a, (
        -s * (goal[0] - cx) + c * (goal[1] - cy)) / b
    dx, dy = x1 - x0, y1 - y0
    t = min(max(-(x0 * dx + y0 * dy) / max(dx * dx + dy * dy, 1e-18), 0.0), 1.0)
    return math.hypot(x0 + t * dx, y0 + t * dy) < 1.0
