"""The gradient field of one set of safety zones (§2.2-2.6), at grids and at single points.

``FieldEvaluator`` holds a zone set (the zones as built, or with opened common zones split
into their members) and evaluates the unit gradient G there:

* the nearest zone m and the second nearest n are used (§2.5, eqs. 15-17): each gives its
  field (``geometry.fields``: sectors 1-3, tangents, blending ring; the dipole; the APF
  reference), and the two are blended within +-d_line_max of the boundary line so that G is
  continuous when the nearest zone changes;
* inside a merged zone (§2.6, last paragraph) the sector 3 direction blends the common zone's
  outward normal with the radial escape from its nearest member (``merged_escape``);
* inside zone m and outside n (``geometric``), m's escape is steered round n where n blocks
  it (``escape_around``: n's field toward a far target along the escape, eqs. 3-4, blended in
  with the depth in m): the radial escape of eq. (2) ignores what lies its way, and with the
  raw sonar a zone that grew over the vehicle sent it out straight into a rock it had tracked
  for 40-60 s (scan Monte Carlo seeds 12 and 88). Where n does not block the escape it is
  unchanged. Not between the members of an opened common zone: they overlap, and the way
  round one leads into the other (trap Monte Carlo seed 500, a V of two walls: -2.4 m with
  it, 15.8 m clear without). The side of n's axis taken is the one the point lies on; a side
  remembered with the passing sides' hysteresis flew scan seed 12 into its rock (0.3 m).

``field`` evaluates many points at once (numpy) with the side each point lies on;
``field_point`` evaluates one point in plain float arithmetic (numpy's per-call overhead
dominates for a single position) with the passing sides the caller gives. The tests check that
both give the same gradients.
"""

from __future__ import annotations

import math
from typing import Callable, Dict, Optional, Tuple

from deepc_avoidance.geometry import equations as eq
from deepc_avoidance.geometry.fields import (apf_field, apf_field_point, zone_field,
                                             zone_field_point)
from deepc_avoidance.geometry.zones import radial_distance, radial_distance_point, ZoneArrays
from deepc_avoidance.types import GuidanceParams, SafetyZone
import numpy as np

Pair = Tuple[int, float, int, float]
"""Nearest and second nearest zone: (index, radial distance [m], index, distance [m])."""

PointField = Tuple[float, float, int, int, float]
"""(G_x, G_y, sector, nearest zone index, distance to it [m]) at one point."""

ESCAPE_TARGET_M = 1.0e4
"""Distance [m] of the target along an escape that another zone's field is steered toward."""

SLIDE_DEPTH_M = 0.5
"""``not_deeper`` holds G out of a zone from this deep on [m] (radial distance): the corner it
puts in a gradient line is then beyond the reach of the reference turn rate's central
difference (``core.FD_STEP_M`` = 0.5 m along G) from a vehicle outside every zone, and is
turned inside the zone. Held from the boundary itself, the runs above the design rate outside
the zones went from 34 to 61 of 200 in the currents suite at 0.5 rad/s (peak 0.264 -> 0.5
rad/s); from 0.5 m: 37, peak 0.264. From 1.0 m, scan Monte Carlo seed 673 collided again."""


MemberRow = Tuple[float, float, float, float, float, float, float, float]
"""A member zone for ``nearest_member``: (cx, cy [m], a, b [m], cos theta, sin theta, min(a, b),
max(a, b) [m]); cos and sin as numpy computes them over the members' array of theta."""


def member_rows(members: ZoneArrays) -> Tuple[MemberRow, ...]:
    """Return the ``MemberRow`` of each zone of ``members``."""
    cos, sin = np.cos(members.theta).tolist(), np.sin(members.theta).tolist()
    return tuple((row[0], row[1], row[2], row[3], c, s, min(row[2], row[3]), max(row[2], row[3]))
                 for row, c, s in zip(members.rows, cos, sin))


def nearest_member(rows: Tuple[MemberRow, ...], px: float, py: float) -> Tuple[int, float]:
    """
    Return (j, d_j): the member nearest to (px, py) by radial distance [m], and that distance.

    Bit for bit ``radial_distance`` of the point to every member, then ``argmin`` (the first of
    equal minima), in float arithmetic with numpy's rounding (eqs. 10-12; norms as
    sqrt(x^2 + y^2)). Along the ray from a centre the boundary lies between min(a, b) and
    max(a, b) from it, so |x - c| - max(a, b) <= d <= |x - c| - min(a, b): only the members
    whose lower bound reaches the least upper bound (plus a rounding slack) are evaluated
    exactly. Inside a common zone of 50 members this is ~3x faster than the array call.
    """
    lower = []
    least_upper = math.inf
    for cx, cy, _, _, _, _, r_min, r_max in rows:
        tx, ty = px - cx, py - cy
        r = math.sqrt(tx * tx + ty * ty)
        lower.append(r - r_max)
        if r - r_min < least_upper:
            least_upper = r - r_min
    limit = least_upper + 1e-9 * (1.0 + abs(least_upper))
    best_j, best_d = 0, math.inf
    for j, low in enumerate(lower):
        if low <= limit:
            cx, cy, a, b, c, s, r_min, _ = rows[j]
            tx, ty = px - cx, py - cy
            ux = (c * tx + s * ty) / a                                 # eqs. (10)-(12)
            uy = (-s * tx + c * ty) / b
            rho = math.sqrt(ux * ux + uy * uy)
            d = (math.sqrt(tx * tx + ty * ty) * (1.0 - 1.0 / rho) if rho > 1e-12
                 else -r_min)
            if d < best_d:
                best_j, best_d = j, d
    return best_j, best_d


def ring_width_m(params: GuidanceParams) -> float:
    """Return the ring width [m]: inside the zone for geometric, outside for the others."""
    return params.inner_ring_m if params.method == 'geometric' else params.ring_width_m


class FieldEvaluator:
    """The gradient field of one zone set."""

    def __init__(self, params: GuidanceParams, zones: Tuple[SafetyZone, ...],
                 za: Optional[ZoneArrays] = None, opened: Tuple[SafetyZone, ...] = ()) -> None:
        """Evaluate ``zones`` (``za``: their arrays, when already packed) with ``params``.

        ``opened``: the common zones split into their members among ``zones``. Members of one
        overlap, so an escape from one is not steered round another (that way lies the first).
        """
        self.params = params
        self.zones = zones
        self.za = ZoneArrays.of(zones) if za is None else za
        group = {k: z.key for z in opened for k in z.members}
        self._group = tuple(group.get(z.key, z.key) for z in zones)   # own key when alone
        self._group_array = np.array(self._group, object)
        self._ring_m = ring_width_m(params)
        self._members: Dict[str, ZoneArrays] = {}
        self._member_rows: Dict[str, Tuple[MemberRow, ...]] = {}

    # --- many points -----------------------------------------------------------------------
    def field(self, points: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Return G at points (N, 2), each point passing on the side of the axis it lies on."""
        p, za = self.params, self.za
        n_pts = len(points)
        if len(za) == 0:
            return eq.goal_gradient(points, goal[None, :])
        d = radial_distance(points, za)                                # (N, Z)
        rows = np.arange(n_pts)
        if len(za) == 1:
            m = np.zeros(n_pts, int)
            nn = None
        else:
            two = np.argpartition(d, 1, axis=1)[:, :2]
            first_is_m = d[rows, two[:, 0]] <= d[rows, two[:, 1]]
            m = np.where(first_is_m, two[:, 0], two[:, 1])
            nn = np.where(first_is_m, two[:, 1], two[:, 0])

        def circulation(idx: np.ndarray) -> np.ndarray:
            c = za.centre[idx]
            offset = eq.cross(eq.unit(goal[None, :] - c), points - c)
            return -np.where(offset >= 0.0, 1.0, -1.0)   # left of the axis -> clockwise

        if p.method == 'apf':
            return apf_field(points, goal, za, p.apf_influence_m)
        inside_dir, in_member = self.merged_escape(points, m, d[rows, m])
        g_m, _ = zone_field(p.method, points, goal, za, m, circulation(m), self._ring_m,
                            inside_dir)
        if in_member is not None:
            g_m = np.where(in_member[:, None], inside_dir, g_m)
        if nn is None:
            return g_m
        group = self._group_array
        around = (d[rows, m] < 0.0) & (d[rows, nn] >= 0.0) & (group[m] != group[nn])
        if p.method == 'geometric' and np.any(around):
            g_m = g_m.copy()
            g_m[around] = self._escape_around_many(points[around], g_m[around],
                                                   d[rows, m][around], nn[around])
        g_n, _ = zone_field(p.method, points, goal, za, nn, circulation(nn), self._ring_m)
        d_m = np.maximum(d[rows, m], 0.0)
        d_n = np.maximum(d[rows, nn], 0.0)
        d_mn = np.linalg.norm(za.centre[m] - za.centre[nn], axis=-1)
        alpha = eq.switching_weight(eq.d_line(d_m, d_n, d_mn), p.d_line_max_m)   # eqs. 15-17
        g = eq.blend(alpha, g_m, g_n)
        if p.method == 'geometric':
            g = self._not_deeper_many(points, g, g_m, m, nn, d)
        return g

    def _not_deeper_many(self, points: np.ndarray, g: np.ndarray, g_m: np.ndarray,
                         m: np.ndarray, nn: Optional[np.ndarray], d: np.ndarray) -> np.ndarray:
        """``not_deeper`` at many points (d: their radial distances to every zone [m])."""
        rows = np.arange(len(points))
        inside_m = d[rows, m] < -SLIDE_DEPTH_M
        inside_n = (np.zeros(len(points), bool) if nn is None
                    else d[rows, nn] < -SLIDE_DEPTH_M)
        todo = np.flatnonzero(inside_m | inside_n)
        if not len(todo):
            return g
        g = g.copy()
        for i in todo:
            zones = tuple(int(k) for k, inside in ((m[i], inside_m[i]),
                                                   (-1 if nn is None else nn[i], inside_n[i]))
                          if inside)
            g[i] = self.not_deeper(float(points[i, 0]), float(points[i, 1]), float(g[i, 0]),
                                   float(g[i, 1]), float(g_m[i, 0]), float(g_m[i, 1]), zones)
        return g

    def merged_escape(self, points: np.ndarray, m: np.ndarray, d_m: np.ndarray
                      ) -> Tuple[Optional[np.ndarray], Optional[np.ndarray]]:
        """Escape directions for points inside merged zones (§2.6, last paragraph).

        Inside a common zone the vehicle is led out, and away from the members it covers: the
        direction blends the outward normal of the common zone (through the point) with the
        radial escape from the nearest member (eq. 2 of that member), weighted by how close
        that member is — fully the member's escape inside it, fully the normal from
        ``inner_ring_m`` outside it on. Returns (directions, inside a member zone): inside a
        member the escape is used alone (the common zone's inner ring runs along its boundary
        and would cut through the members there). (None, None) when no point is inside one.
        """
        mask = self.za.merged[m] & (d_m < 0.0)
        if not np.any(mask):
            return None, None
        out = np.zeros_like(points)
        in_member = np.zeros(len(points), bool)
        for i in np.flatnonzero(mask):
            out[i], in_member[i] = self.merged_escape_point(float(points[i, 0]),
                                                            float(points[i, 1]), int(m[i]))
        return out, in_member

    def _escape_around_many(self, points: np.ndarray, g_m: np.ndarray, d_m: np.ndarray,
                            nn: np.ndarray) -> np.ndarray:
        """``escape_around`` for many points, each on the side of n's axis it lies on."""
        target = points + ESCAPE_TARGET_M * g_m
        offset = eq.cross(eq.unit(target - self.za.centre[nn]), points - self.za.centre[nn])
        circulation = -np.where(offset >= 0.0, 1.0, -1.0)   # left of the axis -> clockwise
        f, _ = zone_field(self.params.method, points, target, self.za, nn, circulation,
                          self._ring_m)
        w = np.minimum(1.0, -d_m / max(self.params.inner_ring_m, 1e-6))[:, None]
        out = eq.unit(w * f + (1.0 - w) * g_m)
        return np.where(np.linalg.norm(out, axis=-1, keepdims=True) > 0.5, out, g_m)

    def members(self, k: int) -> ZoneArrays:
        """Return the arrays of the member zones of merged zone ``k`` (cached per zone)."""
        zone = self.zones[k]
        members = self._members.get(zone.key)
        if members is None:
            members = self._members[zone.key] = ZoneArrays.of(zone.member_zones)
        return members

    def member_rows(self, k: int) -> Tuple[MemberRow, ...]:
        """Return the ``MemberRow``s of the members of merged zone ``k`` (cached per zone)."""
        zone = self.zones[k]
        rows = self._member_rows.get(zone.key)
        if rows is None:
            rows = self._member_rows[zone.key] = member_rows(self.members(k))
        return rows

    # --- one point -------------------------------------------------------------------------
    def merged_escape_point(self, px: float, py: float, k: int
                            ) -> Tuple[Tuple[float, float], bool]:
        """``merged_escape`` at one point inside merged zone ``k``: (direction, in a member).

        In float arithmetic, the same operations in the same order as the paper's equations
        in numpy (``eq.unit_xy`` is ``eq.unit``, ``nearest_member`` is ``radial_distance``
        and ``argmin``; the tests compare the bits).
        """
        normal = _outward_normal(self.za.rows[k], px, py)
        rows = self.member_rows(k)
        j, d_j = nearest_member(rows, px, py)
        mx, my = rows[j][0], rows[j][1]
        away = eq.unit_xy(px - mx, py - my)
        w = min(max(1.0 - d_j / max(self.params.inner_ring_m, 1e-6), 0.0), 1.0)
        direction = eq.unit_xy(w * away[0] + (1.0 - w) * normal[0],
                               w * away[1] + (1.0 - w) * normal[1])
        if direction[0] or direction[1]:
            return direction, d_j < 0.0
        return (normal if normal[0] or normal[1] else (1.0, 0.0)), d_j < 0.0

    def escape_around(self, px: float, py: float, ax: float, ay: float, d_m: float,
                      nn: int) -> Tuple[float, float]:
        """Steer the escape (ax, ay) from the zone the point is in (depth -d_m) round zone nn.

        Inside zone m its field leads out radially (eq. 2), whatever lies that way: zone n's
        field is evaluated toward a far target along the escape, passing n on the side of its
        axis (n's centre -> target) the point lies on; that equals the escape where n does not
        block it (sector 2, eq. 4 toward that target) and follows n's tangent (sector 1, eq. 3)
        where it does. It is blended in with the depth inside m: 0 at m's boundary, so G stays
        continuous there, fully from ``inner_ring_m`` deep.
        """
        ex, ey = px + ESCAPE_TARGET_M * ax, py + ESCAPE_TARGET_M * ay
        row = self.za.rows[nn]
        ux, uy = eq.unit_xy(ex - row[0], ey - row[1])
        side = 1.0 if ux * (py - row[1]) - uy * (px - row[0]) >= 0.0 else -1.0
        fx, fy, _ = zone_field_point(self.params.method, px, py, ex, ey, *row, -side,
                                     self._ring_m)
        w = min(1.0, -d_m / max(self.params.inner_ring_m, 1e-6))
        wx, wy = w * fx + (1.0 - w) * ax, w * fy + (1.0 - w) * ay
        n = math.hypot(wx, wy)
        return (wx / n, wy / n) if n > 1e-9 else (ax, ay)

    def nearest_two(self, px: float, py: float) -> Pair:
        """Nearest and second nearest zone (index, radial distance [m]); -1 when absent."""
        rows = self.za.rows
        if len(rows) > 24:
            d = radial_distance(np.array([[px, py]]), self.za)[0]
            two = np.argpartition(d, 1)[:2]
            i, j = (int(two[0]), int(two[1])) if d[two[0]] <= d[two[1]] else (
                int(two[1]), int(two[0]))
            return i, float(d[i]), j, float(d[j])
        best = (-1, math.inf, -1, math.inf)
        for k, row in enumerate(rows):
            dk = radial_distance_point(px, py, row)
            if dk < best[1]:
                best = (k, dk, best[0], best[1])
            elif dk < best[3]:
                best = (best[0], best[1], k, dk)
        return best

    def field_point(self, px: float, py: float, goal: Tuple[float, float],
                    side: Callable[[int], float], pair: Optional[Pair] = None) -> PointField:
        """Return (G_x, G_y, sector, nearest zone index, distance to it [m]) at one point.

        ``side(i)`` gives zone i's passing side (+1 left of its axis); ``pair`` fixes the zones
        m and n (their distances are recomputed at this point).
        """
        p, za = self.params, self.za
        gx, gy = goal
        if not za.rows:
            n = math.hypot(gx - px, gy - py)
            return (gx - px) / n, (gy - py) / n, 0, -1, math.inf
        if pair is None:
            m, d_m, nn, d_n = self.nearest_two(px, py)
        else:
            m, nn = pair[0], pair[2]
            d_m = radial_distance_point(px, py, za.rows[m])
            d_n = radial_distance_point(px, py, za.rows[nn]) if nn >= 0 else math.inf
        if p.method == 'apf':
            ax, ay = apf_field_point(px, py, gx, gy, za.rows, p.apf_influence_m)
            sector = zone_field_point('dipole', px, py, gx, gy, *za.rows[m], 1.0, 0.0)[2]
            return ax, ay, sector, m, d_m
        inside_dir, in_member = None, False
        if d_m < 0.0 and za.merged[m]:
            inside_dir, in_member = self.merged_escape_point(px, py, m)
        ax, ay, sector = zone_field_point(p.method, px, py, gx, gy, *za.rows[m], -side(m),
                                          self._ring_m, inside_dir)
        if in_member:
            ax, ay = inside_dir
        if nn < 0:
            return ax, ay, sector, m, d_m
        if (d_m < 0.0 and d_n >= 0.0 and p.method == 'geometric'
                and self._group[m] != self._group[nn]):
            ax, ay = self.escape_around(px, py, ax, ay, d_m, nn)
        bx, by, _ = zone_field_point(p.method, px, py, gx, gy, *za.rows[nn], -side(nn),
                                     self._ring_m)
        row_m, row_n = za.rows[m], za.rows[nn]
        d_mn = math.hypot(row_m[0] - row_n[0], row_m[1] - row_n[1])
        dl = eq.d_line(max(d_m, 0.0), max(d_n, 0.0), d_mn)                 # eq. (15)
        dlm = p.d_line_max_m
        alpha = min(max(0.5 * (1.0 + dl / dlm), 0.0), 1.0) if dlm > 0 else float(dl >= 0.0)
        wx, wy = alpha * ax + (1.0 - alpha) * bx, alpha * ay + (1.0 - alpha) * by   # eq. (16)
        n = math.hypot(wx, wy)
        gx, gy = (wx / n, wy / n) if n > 1e-9 else (ax, ay)
        if p.method == 'geometric' and min(d_m, d_n) < -SLIDE_DEPTH_M:
            gx, gy = self.not_deeper(px, py, gx, gy, ax, ay,
                                     tuple(k for k, dk in ((m, d_m), (nn, d_n))
                                           if dk < -SLIDE_DEPTH_M))
        return gx, gy, sector, m, d_m

    def not_deeper(self, px: float, py: float, gx: float, gy: float, ax: float, ay: float,
                   zones: Tuple[int, ...]) -> Tuple[float, float]:
        """Keep G (gx, gy) from leading deeper into the ``zones`` (each SLIDE_DEPTH_M deep).

        Zone n's field, blended in by eqs. (15)-(17), can point into m where the two overlap:
        the members of an opened common zone (§2.6 merges overlapping zones; opening one
        splits them again), which the paper's switching never meets; and inside both, the two
        radial escapes (eq. 2) can point into each other and nearly cancel. G is replaced by
        the direction nearest to it that leads deeper into none of them: not against the
        outward normal of any (the normal of its ellipse scaled through the point, eqs.
        10-12), so it slides along the one it would have entered. With one zone that is G
        without its inward component; m's own field (``ax, ay``: outward, or along the
        boundary in the inner ring) never leads into m. Where no such direction exists
        (normals exactly opposite) m's own field is used. Scan Monte Carlo seeds 425 and 960:
        inside two overlapping member zones the blend led 2.8 m from a rock and 5.1 m into a
        mover. The price is a corner in the gradient line, ``SLIDE_DEPTH_M`` inside the zone,
        where the blend pointed into it.
        """
        normals = [_outward_normal(self.za.rows[k], px, py) for k in zones]
        if all(gx * nx + gy * ny >= 0.0 for nx, ny in normals):
            return gx, gy
        best, best_dot = (ax, ay), -math.inf
        for nx, ny in normals:
            for tx, ty in ((-ny, nx), (ny, -nx)):        # along that zone's ellipse
                if (tx * gx + ty * gy > best_dot
                        and all(tx * mx + ty * my >= -1e-12 for mx, my in normals)):
                    best, best_dot = (tx, ty), tx * gx + ty * gy
        return best


def _outward_normal(row: Tuple[float, ...], px: float, py: float) -> Tuple[float, float]:
    """Return the outward unit normal at (px, py) of a zone's ellipse scaled through it.

    ``row`` is a ``ZoneArrays`` row (cx, cy, a, b, cos, sin); eqs. (10)-(12) take the point to
    the unit-circle space, where the normal is the point itself, and back with 1/a, 1/b.
    """
    cx, cy, a, b, c, s = row
    tx, ty = px - cx, py - cy
    ux, uy = (c * tx + s * ty) / a, (-s * tx + c * ty) / b          # eqs. (10)-(12)
    vx, vy = ux / a, uy / b
    return eq.unit_xy(c * vx - s * vy, s * vx + c * vy)
