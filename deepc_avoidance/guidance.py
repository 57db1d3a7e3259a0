"""The guidance step: state in, setpoint out (no ROS, no I/O).

``Guidance`` keeps the safety zones of the current obstacle set (rebuilt only when the
obstacles, the current or the parameters change: ``geometry.zones``), the passing side chosen
for each zone, and evaluates the gradient field (``geometry.fields``) at the vehicle.

Many obstacles (§2.5, eqs. 15-17): only the nearest zone m and the second nearest n are used;
d_veh is the distance from the vehicle to each zone's boundary (0 inside), d_m_n the distance
between the two zone centres, and the two fields are blended within +-d_line_max of the
boundary line, so the gradient is continuous when the nearest zone changes.

Inside a merged zone (§2.6, last paragraph) the vehicle is led out by its nearest member: the
sector 3 direction blends the common zone's outward normal with the radial escape from the
nearest member, the member's share growing as it comes closer (``_merged_escape``).

A merge never swallows the vehicle: a common zone that forms (its member set is new) while the
vehicle is inside it is opened — its members are used as separate zones (§2.5) — until the
vehicle is outside its ellipse; then it closes and is passed as one zone. While it is open the
vehicle is led OUT of it, not through the group: the members' fields are evaluated toward an
exit point instead of the goal, the point ``inner_ring_m`` beyond the common zone's boundary on
the ray from its centre through the vehicle (``_exit_goal``) — unless going on toward the goal
through the group is safer: when the zone opens, both are predicted (``_predict_clearance``: the
vehicle turning at its limit, following the members' field for ``PREDICTION_S``, the members
moving with their obstacles' velocities) and the goal is kept when its predicted path stays out
of every member zone or further from the obstacles than the exit's. (Merging exists so
that the vehicle is led AROUND a group of overlapping zones; a vehicle that is already between
the members when they come to overlap — two movers closing a gap, a late detection — is better
served by the members' own fields, including the radial escape of the member it is in, than by a
common zone around it.) Field pictures (``field``) and ``zones`` show the zones as built.

Passing side and hysteresis (no side flipping): each zone remembers the side of its symmetry
axis (zone centre -> goal) on which the vehicle passes it. It is set from the vehicle's signed
lateral offset e = (x_goal - x_c)/|x_goal - x_c| x (x_veh - x_c) when the zone is first used
(from the velocity when e == 0, counter-clockwise side when both are 0) and changes only when the
vehicle is more than ``side_hysteresis_m`` beyond the axis on the other side. The tangent of
sector 1 is taken on the remembered side. Memory is cleared by ``reset()`` and when the goal
moves. Field pictures (``field``) have no memory: each point uses the side it lies on.

Goal inside a safety zone (detected, reported, bounded, no oscillation): ``geometric`` leads
the vehicle to a loiter circle beside the zone (``_loiter_circle``: radius rho_min, the design
turn radius, L outside the zone at the boundary point nearest the goal) and keeps it there
(``_loitered``: a circle guidance field, blended in over 1.5 radii so the lines join the circle
within the design rate). On a circle beside the zone a forward-looking sonar sees the obstacle
once per orbit, so it is not forgotten; on the zone's own boundary it would stay abeam. When
another zone comes too close to the circle, and for the other methods, the zone that contains
the goal keeps its passing side and the vehicle circles it on its boundary. Field pictures do
not show the loiter (it has a memory: its sense of rotation).

Reference turning rate r (the paper's r, §3): the rate of change of the course setpoint along
the vehicle's motion on its gradient line, r = |v| d psi / ds, where s is the arc length along G
through the vehicle position and |v| the speed over ground. It is computed from the field (not by
differencing published setpoints) as a central difference of the course at x_veh +- delta G
(delta = ``FD_STEP_M``) with the same passing sides, then saturated at +-max_turn_rate.
Along a tangent or a goal ray r = 0; along a zone boundary r = |v| / curvature radius; so the
flyable zones of ``geometric`` bound r by the design turn rate. (The derivative along the
vehicle's actual heading is not used: next to a zone boundary the tangent field's derivative
across the lines grows as 1 / tangent length, so any heading error would show up as a spike.)

Course through a reversal: when the gradient points more than ``REVERSAL_RAD`` (90 deg) away from
the vehicle's heading (an escape from a zone that formed or grew around it), the direction of
the turn is latched, and a course more than ``MAX_COURSE_OFFSET_RAD`` (135 deg) away is
published as heading + 135 deg on the latched side. A course near heading + 180 deg is ambiguous
to any autopilot that turns by wrap(course - yaw): as the gradient swings across the antipode
the vehicle would turn left, right, left and keep going straight toward the obstacle. The
latched direction is the shorter turn unless its turning circle (radius cruise / max_turn_rate,
up to the new course) cuts into a single safety zone deeper than the other one does: with a
20 m turning radius the long way round is often the one that misses the rock. The
gradient itself is unchanged; the latch is released when the gradient is within 90 deg of the
heading (either way), and by ``reset()``.

Scalar hot path: ``step`` evaluates one point at a time in plain float arithmetic
(``fields.zone_field_point``), because numpy's per-call overhead dominates for a single
position; ``field`` evaluates grids with the vectorised ``fields.zone_field``. The tests check
that both give the same gradients.
"""

from __future__ import annotations

import math
from typing import Dict, Optional, Sequence, Tuple

from deepc_avoidance.geometry import equations as eq
from deepc_avoidance.geometry.fields import apf_field, zone_field, zone_field_point
from deepc_avoidance.geometry.free_space import escape_map, EscapeMap
from deepc_avoidance.geometry.zones import radial_distance, radial_distance_point
from deepc_avoidance.geometry.zones import ZoneArrays, ZoneBuilder
from deepc_avoidance.types import (BENCHMARK_METHODS, GuidanceOutput, GuidanceParams, Obstacle,
                                   SafetyZone, VehicleState, wrap_angle)
import numpy as np

FD_STEP_M = 0.5
"""Half step [m] of the central difference for the turn rate along the motion."""

REVERSAL_RAD = 0.5 * math.pi
"""A gradient further than this from the heading latches the direction of the turn [rad]."""

MAX_COURSE_OFFSET_RAD = 0.75 * math.pi
"""During a latched turn the course is published at most this far from the heading [rad]."""

ESCAPE_CELL_M = 4.0
"""Cell [m] of the free-water grid of an opened common zone (``geometry.free_space``)."""

ESCAPE_LOOKAHEAD_M = 60.0
"""The way out of an opened common zone is steered for this far ahead along it [m]."""

DEAD_END_STATIC_MPS = 0.2
"""Only obstacles slower than this [m/s] are remembered as the walls of a dead end."""

GOAL_MOVED_M = 1.0
"""A goal that moves by more than this [m] clears the passing-side memory."""

LOITER_FULL = 1.0
"""Goal inside a zone: the loiter field is used alone within this many loiter radii of S ..."""

LOITER_REACH = 2.5
"""... and blended in from this many loiter radii on (smoothstep): over 1.5 radii the lines
turn from "toward S" onto the circle within the design turn rate (measured: 0.099 rad/s at
2 m/s and a 20 m radius; a 1.2-1.6 band gave 0.43)."""


def _boundary_point(row: Tuple[float, ...], x: float, y: float
                    ) -> Tuple[float, float, float, float, float]:
    """Boundary point of a zone on the ray from its centre through (x, y), world frame.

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


def _segment_meets_zone(row: Tuple[float, ...], px: float, py: float,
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


def validate_params(params: GuidanceParams) -> None:
    """Raise ValueError naming the first invalid field of ``params``."""
    if params.method not in BENCHMARK_METHODS:
        raise ValueError(f'method must be one of {", ".join(BENCHMARK_METHODS)}, '
                         f'got {params.method!r}')
    positive = ('vehicle_length_m', 'cruise_speed_mps', 'max_turn_rate_radps',
                'design_turn_rate_radps', 'apf_influence_m')
    non_negative = ('safety_factor', 'ring_width_m', 'inner_ring_m', 'd_line_max_m',
                    'side_hysteresis_m')
    for name in positive + non_negative:
        v = getattr(params, name)
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f'{name} must be a finite number, got {v!r}')
        if name in positive and v <= 0.0:
            raise ValueError(f'{name} must be > 0, got {v}')
        if v < 0.0:
            raise ValueError(f'{name} must be >= 0, got {v}')
    if params.polygon_vertices < 4 or params.polygon_vertices % 4:
        raise ValueError('polygon_vertices must be a multiple of 4 and >= 4, '
                         f'got {params.polygon_vertices}')


class Guidance:
    """Reactive guidance: gradient G, course and reference turning rate r at the vehicle."""

    def __init__(self, params: Optional[GuidanceParams] = None) -> None:
        """Create the guidance with ``params`` (defaults: the node's defaults)."""
        self._params = params or GuidanceParams()
        validate_params(self._params)
        self._builder = ZoneBuilder()
        self._obstacles: Tuple[Obstacle, ...] = ()
        self._current = (0.0, 0.0)
        self._built: Tuple[SafetyZone, ...] = ()
        self._built_za = ZoneArrays.of(())
        self._zones: Tuple[SafetyZone, ...] = ()      # the zones evaluated (opened ones split)
        self._za = ZoneArrays.of(())
        self._built_merged: list = []
        self._built_merged_keys: frozenset = frozenset()
        self._open: frozenset = frozenset()
        self._known_merged: frozenset = frozenset()
        self._turn_side: Optional[float] = None
        self._leaves: Optional[Tuple[Tuple[SafetyZone, ...], ZoneArrays]] = None
        self._escapes: Dict[str, EscapeMap] = {}     # opened zone -> its escape map (per build)
        self._opened_at: Dict[str, float] = {}       # opened zone -> distance to goal then [m]
        # common zone -> (its static walls, its ellipse row, dead end): walls kept while the
        # vehicle is inside the opened zone, and after it as long as it stays a dead end
        self._kept: Dict[str, Tuple[Tuple[Obstacle, ...], Tuple[float, ...], bool]] = {}
        self._seen: Tuple[Obstacle, ...] = ()
        self._escape_goal: Optional[Tuple[float, float]] = None
        self._refuge: Optional[Tuple[float, float, float]] = None   # trapped: loiter circle
        self._trapped: Optional[str] = None
        self._members: Dict[str, ZoneArrays] = {}
        self._dirty = True
        self._sides: Dict[str, float] = {}
        self._goal: Optional[Tuple[float, float]] = None
        self._goal_zone_cache: Tuple[Optional[tuple], Optional[str]] = (None, None)
        self._loiter_cache: Tuple[Optional[tuple], Optional[Tuple[float, float, float]]] = (
            None, None)
        self._loiter_circ: Optional[float] = None      # +1 counter-clockwise, -1 clockwise
        self.rebuilds = 0
        """How many times the zones were rebuilt (merging included)."""

    # --- configuration -------------------------------------------------------------------
    @property
    def params(self) -> GuidanceParams:
        """Return the parameters in use."""
        return self._params

    def set_params(self, params: GuidanceParams) -> None:
        """Use new parameters from the next step on (raises ValueError when invalid)."""
        validate_params(params)
        if params != self._params:
            self._params = params
            self._dirty = True

    def set_world(self, obstacles: Sequence[Obstacle],
                  current_xy: Tuple[float, float] = (0.0, 0.0)) -> None:
        """Set the obstacles (physical shapes, world frame) and the sea current [m/s]."""
        self._seen = tuple(obstacles)
        current = (float(current_xy[0]), float(current_xy[1]))
        obstacles = self._with_dead_ends(self._seen)
        if obstacles != self._obstacles or current != self._current:
            self._obstacles = obstacles
            self._current = current
            self._dirty = True

    def _with_dead_ends(self, seen: Tuple[Obstacle, ...]) -> Tuple[Obstacle, ...]:
        """Return the obstacles seen plus the kept walls (open zones, dead ends) not seen."""
        if not self._kept:
            return seen
        keys = {o.key for o in seen}
        extra = {o.key: o for walls, _, _ in self._kept.values() for o in walls
                 if o.key not in keys}
        return seen + tuple(extra[k] for k in sorted(extra)) if extra else seen

    def _keep_walls(self, zone: SafetyZone, row: Tuple[float, ...]) -> None:
        """Keep the static walls of an opened common zone while the vehicle is inside it."""
        members = set(zone.members)
        walls = tuple(o for o in self._obstacles if o.key in members
                      and math.hypot(o.vx_mps, o.vy_mps) <= DEAD_END_STATIC_MPS)
        if walls:
            self._kept[zone.key] = (walls, row, False)

    def _release_dead_ends(self, px: float, py: float, goal: Tuple[float, float]) -> None:
        """Forget a dead end's walls once it no longer stands between the vehicle and the goal."""
        done = [k for k, (_, row, dead) in self._kept.items()
                if dead and radial_distance_point(px, py, row) > 0.0
                and not _segment_meets_zone(row, px, py, goal)]
        for key in done:
            del self._kept[key]
        if done:
            self.set_world(self._seen, self._current)

    def reset(self) -> None:
        """Forget the passing sides and the merged groups (time jumped back, new mission)."""
        self._sides.clear()
        self._turn_side = None
        self._loiter_circ = None
        self._open = self._known_merged = frozenset()
        self._escapes = {}
        self._opened_at = {}
        self._trapped = None
        self._forget_dead_ends()
        self._builder.forget()
        self._dirty = True

    def _forget_dead_ends(self) -> None:
        """Drop every kept wall (new goal, reset)."""
        if self._kept:
            self._kept = {}
            self.set_world(self._seen, self._current)

    @property
    def dead_ends(self) -> Tuple[str, ...]:
        """Keys of the common zones remembered as dead ends (their walls are kept)."""
        return tuple(sorted(k for k, (_, _, dead) in self._kept.items() if dead))

    @property
    def zones(self) -> Tuple[SafetyZone, ...]:
        """Safety zones after enlargement, deformation, shaping and merging."""
        self._ensure_zones()
        return self._built

    @property
    def open_zones(self) -> Tuple[str, ...]:
        """Keys of the common zones opened because they formed around the vehicle."""
        return tuple(sorted(self._open))

    @property
    def loiter_circle(self) -> Optional[Tuple[float, float, float, float]]:
        """(S_x, S_y, radius, circulation) of the loiter beside a goal zone in use, or None."""
        if self._loiter_circ is None or self._loiter_cache[1] is None:
            return None
        return self._loiter_cache[1] + (self._loiter_circ,)

    @property
    def trapped(self) -> Optional[str]:
        """Why the vehicle cannot leave the opened common zone it is in, or None."""
        return self._trapped

    @property
    def sides(self) -> Dict[str, float]:
        """Remembered passing side per zone key (+1 left of the axis, -1 right)."""
        return dict(self._sides)

    @property
    def _ring_m(self) -> float:
        """Ring width [m] of the method: inside the zone for geometric, outside for 2005."""
        p = self._params
        return p.inner_ring_m if p.method == 'geometric' else p.ring_width_m

    def _ensure_zones(self) -> None:
        if not self._dirty:
            return
        self._built = self._builder.build(self._obstacles, self._current, self._params)
        self._built_za = ZoneArrays.of(self._built)
        self._members = {}
        keys = {k for z in self._built for k in (z.key,) + z.members}
        self._sides = {k: v for k, v in self._sides.items() if k in keys}
        self._built_merged = [(z, row) for z, row in zip(self._built, self._built_za.rows)
                              if z.merged]
        self._built_merged_keys = frozenset(z.key for z, _ in self._built_merged)
        self._dirty = False
        self._leaves = None
        self._escapes = {}
        self.rebuilds += 1
        self._set_open(self._open & self._built_merged_keys)

    def _set_open(self, keys: frozenset) -> None:
        """Evaluate the built zones with the common zones ``keys`` split into their members."""
        self._open = frozenset(keys)
        if not self._open:
            self._zones, self._za = self._built, self._built_za
            return
        zones: list = []
        for z in self._built:
            zones.extend(z.member_zones if z.key in self._open else (z,))
        self._zones = tuple(zones)
        self._za = ZoneArrays.of(self._zones)

    def _leaf_zones(self) -> Tuple[Tuple[SafetyZone, ...], ZoneArrays]:
        """Return the single (unmerged) safety zones and their arrays, cached per build."""
        if self._leaves is None:
            leaves = tuple(m for z in self._built for m in (z.member_zones if z.merged else (z,)))
            self._leaves = leaves, ZoneArrays.of(leaves)
        return self._leaves

    def _update_open(self, px: float, py: float, goal: Tuple[float, float]) -> None:
        """Open common zones that formed around the vehicle; close those it has left.

        A zone left farther from the goal than the vehicle was when it opened is a dead end:
        its walls are remembered (``_remember_dead_end``) until it no longer stands between
        the vehicle and the goal, so that the vehicle does not fly back in once the sonar has
        forgotten the wall it turned back from.
        """
        merged = self._built_merged
        current = self._built_merged_keys
        if not self._open and current <= self._known_merged:
            self._known_merged = current
            return
        opened = set()
        dist_goal = math.hypot(goal[0] - px, goal[1] - py)
        for z, row in merged:
            inside = radial_distance_point(px, py, row) < 0.0
            if inside and (z.key in self._open or z.key not in self._known_merged):
                opened.add(z.key)
                self._opened_at.setdefault(z.key, dist_goal)
                self._keep_walls(z, row)
        for key, (walls, row, dead) in list(self._kept.items()):
            if dead or key in opened:
                continue
            if (radial_distance_point(px, py, row) > 0.0
                    and dist_goal > self._opened_at.get(key, math.inf)):
                self._kept[key] = (walls, row, True)      # left away from the goal: dead end
            else:
                del self._kept[key]
        self._opened_at = {k: v for k, v in self._opened_at.items() if k in opened}
        self._known_merged = current
        if opened != self._open:
            self._set_open(frozenset(opened))

    # --- evaluation ----------------------------------------------------------------------
    @staticmethod
    def _lateral_offset(za: ZoneArrays, points: np.ndarray, idx: np.ndarray,
                        goal: np.ndarray) -> np.ndarray:
        """Signed offset e [m] of points from the symmetry axis of zone idx (left > 0)."""
        c = za.centre[idx]
        axis = eq.unit(goal[None, :] - c)
        return eq.cross(axis, points - c)

    def _evaluate(self, points: np.ndarray, goal: np.ndarray,
                  side_of: Optional[Dict[int, float]] = None,
                  za: Optional[ZoneArrays] = None):
        """Field at points (N, 2); side_of maps zone index -> side (None: per-point sides).

        ``za`` evaluates another zone set (the members of a merged zone) instead of the zones.
        Returns (G (N, 2), sector (N,), nearest zone index (N,), distance to it (N,) [m]).
        """
        p = self._params
        members = za is not None
        za = self._za if za is None else za
        n_pts = len(points)
        if len(za) == 0:
            g = eq.goal_gradient(points, goal[None, :])
            return g, np.zeros(n_pts, int), np.full(n_pts, -1), np.full(n_pts, np.inf)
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
            if side_of is None:
                side = np.where(self._lateral_offset(za, points, idx, goal) >= 0.0, 1.0, -1.0)
            else:
                side = np.array([side_of.get(int(i), 1.0) for i in idx])
            return -side          # left of the axis -> pass clockwise, and vice versa

        if p.method == 'apf':
            g = apf_field(points, goal, za, p.apf_influence_m)
            _, sector = zone_field('dipole', points, goal, za, m, circulation(m), 0.0)
            return g, sector, m, d[rows, m]

        inside_dir, in_member = (None, None) if members else self._merged_escape(
            points, m, d[rows, m], goal)
        g_m, sector = zone_field(p.method, points, goal, za, m, circulation(m),
                                 self._ring_m, inside_dir)
        if in_member is not None:
            g_m = np.where(in_member[:, None], inside_dir, g_m)
        if nn is None:
            return g_m, sector, m, d[rows, m]
        g_n, _ = zone_field(p.method, points, goal, za, nn, circulation(nn), self._ring_m)
        d_m = np.maximum(d[rows, m], 0.0)
        d_n = np.maximum(d[rows, nn], 0.0)
        d_mn = np.linalg.norm(za.centre[m] - za.centre[nn], axis=-1)
        alpha = eq.switching_weight(eq.d_line(d_m, d_n, d_mn), p.d_line_max_m)   # eqs. 15-17
        return eq.blend(alpha, g_m, g_n), sector, m, d[rows, m]

    def _merged_escape(self, points: np.ndarray, m: np.ndarray, d_m: np.ndarray,
                       goal: np.ndarray) -> Tuple[Optional[np.ndarray], Optional[np.ndarray]]:
        """Escape directions for points inside merged zones (§2.6, last paragraph).

        Inside a common zone the vehicle is led out, and away from the members it covers: the
        direction blends the outward normal of the common zone (through the point) with the
        radial escape from the nearest member (eq. 2 of that member), weighted by how close
        that member is — fully the member's escape inside it, fully the normal from
        ``inner_ring_m`` outside it on. Returns (directions, inside a member zone): inside a
        member the escape is used alone (the common zone's inner ring runs along its boundary
        and would cut through the members there).
        """
        mask = self._za.merged[m] & (d_m < 0.0)
        if not np.any(mask):
            return None, None
        out = np.zeros_like(points)
        in_member = np.zeros(len(points), bool)
        reach = max(self._params.inner_ring_m, 1e-6)
        for i in np.flatnonzero(mask):
            k = int(m[i])
            zone = self._zones[k]
            za = self._members.get(zone.key)
            if za is None:
                za = self._members[zone.key] = ZoneArrays.of(zone.member_zones)
            pt = points[i:i + 1]
            xt = eq.to_display_space(pt, self._za.centre[k], self._za.theta[k], self._za.a[k],
                                     self._za.b[k])[0]
            normal = eq.unit(eq.rotate(np.array([xt[0] / self._za.a[k], xt[1] / self._za.b[k]]),
                                       self._za.theta[k]))
            dm = radial_distance(pt, za)[0]
            j = int(np.argmin(dm))
            away = eq.unit(pt[0] - za.centre[j])
            w = float(np.clip(1.0 - dm[j] / reach, 0.0, 1.0))
            direction = eq.unit(w * away + (1.0 - w) * normal)
            out[i] = direction if np.linalg.norm(direction) > 0.5 else (
                normal if np.linalg.norm(normal) > 0.5 else np.array([1.0, 0.0]))
            in_member[i] = dm[j] < 0.0
        return out, in_member

    def field(self, points: np.ndarray, goal_xy: Tuple[float, float]) -> np.ndarray:
        """Return the unit gradient G at points (N, 2) [m], with per-point sides (no memory)."""
        self._ensure_zones()
        pts = np.asarray(points, float).reshape(-1, 2)
        evaluated = self._zones, self._za
        self._zones, self._za = self._built, self._built_za
        try:
            g, _, _, _ = self._evaluate(pts, np.asarray(goal_xy, float))
        finally:
            self._zones, self._za = evaluated
        return g

    def goal_in_zone(self, goal_xy: Tuple[float, float]) -> Optional[str]:
        """Return the key of a safety zone that contains the goal, or None."""
        self._ensure_zones()
        cache_key = (float(goal_xy[0]), float(goal_xy[1]), self.rebuilds)
        if self._goal_zone_cache[0] == cache_key:
            return self._goal_zone_cache[1]
        key = None
        if len(self._built_za):
            d = radial_distance(np.asarray(cache_key[:2], float).reshape(1, 2),
                                self._built_za)[0]
            i = int(np.argmin(d))
            key = self._built[i].key if d[i] < 0.0 else None
        self._goal_zone_cache = (cache_key, key)
        return key

    def _update_side(self, i: int, px: float, py: float, vx: float, vy: float,
                     goal: Tuple[float, float]) -> float:
        """Apply the passing-side rule (module docstring) to zone i; return its side."""
        key = self._zones[i].key
        cx, cy = self._za.rows[i][0], self._za.rows[i][1]
        ax, ay = goal[0] - cx, goal[1] - cy
        n = math.hypot(ax, ay)
        ax, ay = (ax / n, ay / n) if n > 1e-12 else (0.0, 0.0)
        e = ax * (py - cy) - ay * (px - cx)
        side = self._sides.get(key)
        if side is None:
            if abs(e) > 1e-6:
                side = 1.0 if e > 0.0 else -1.0
            else:
                v_lat = ax * vy - ay * vx
                side = -1.0 if v_lat < -1e-9 else 1.0
        elif (side * e < -self._params.side_hysteresis_m
              and radial_distance_point(goal[0], goal[1], self._za.rows[i]) >= 0.0):
            # (A zone that contains the goal keeps its side: the vehicle loiters around it.)
            side = -side
        self._sides[key] = side
        return side

    def step(self, state: VehicleState, goal_xy: Tuple[float, float]) -> GuidanceOutput:
        """Compute G, the course and the reference turning rate r at the vehicle."""
        self._ensure_zones()
        p = self._params
        goal = (float(goal_xy[0]), float(goal_xy[1]))
        px, py = float(state.x_m), float(state.y_m)
        if self._goal is None or math.hypot(goal[0] - self._goal[0],
                                            goal[1] - self._goal[1]) > GOAL_MOVED_M:
            self._sides.clear()
            self._loiter_circ = None
            self._goal = goal
            self._forget_dead_ends()
        elif self._kept:
            self._release_dead_ends(px, py, goal)
        self._ensure_zones()
        vx, vy = float(state.vx_mps), float(state.vy_mps)
        self._update_open(px, py, goal)
        dist_goal = math.hypot(goal[0] - px, goal[1] - py)
        goal_zone = self.goal_in_zone((goal[0], goal[1])) is not None
        if dist_goal < 1e-9:
            return GuidanceOutput((math.cos(state.yaw_rad), math.sin(state.yaw_rad)),
                                  state.yaw_rad, 0.0, 0.0, 0, False, goal_zone, None, 0.0)
        exit_goal, loiter = self._escape(px, py, goal)
        if exit_goal is not None:
            goal = exit_goal                         # inside an opened common zone: get out
        elif loiter is None and goal_zone and p.method == 'geometric':
            loiter = self._loiter_circle(goal)       # goal inside a zone: loiter beside it
        if loiter is not None:
            if self._loiter_circ is None:
                cross = (px - loiter[0]) * math.sin(state.yaw_rad) - (
                    py - loiter[1]) * math.cos(state.yaw_rad)
                self._loiter_circ = 1.0 if cross >= 0.0 else -1.0
            goal = (loiter[0], loiter[1])
        else:
            self._loiter_circ = None
        sides: Dict[int, float] = {}

        def side(i: int) -> float:
            if i not in sides:
                sides[i] = self._update_side(i, px, py, vx, vy, goal)
            return sides[i]

        pair = self._nearest_two(px, py) if self._za.rows else None

        def evaluate(x: float, y: float):
            out = self._evaluate_point(x, y, goal, side, pair)
            if loiter is None:
                return out
            return self._loitered(x, y, out[0], out[1], out[4], loiter) + out[2:]

        gx, gy, sector, m, d_m = evaluate(px, py)
        speed = math.hypot(vx, vy)
        r_raw = 0.0
        if speed > 1e-6:
            # The course along the gradient line through the vehicle: psi(x +- delta G), with
            # the vehicle's two zones (the d_line blend is continuous, so this is exact enough).
            h = FD_STEP_M
            ax, ay, _, _, _ = evaluate(px + h * gx, py + h * gy)
            bx, by, _, _, _ = evaluate(px - h * gx, py - h * gy)
            dpsi = math.atan2(bx * ay - by * ax, bx * ax + by * ay)
            r_raw = dpsi / (2.0 * h) * speed
        r = min(max(r_raw, -p.max_turn_rate_radps), p.max_turn_rate_radps)
        active = self._zones[m].key if m >= 0 else None
        course = self._latched_course(math.atan2(gy, gx), float(state.yaw_rad), px, py)
        return GuidanceOutput((gx, gy), course, float(r), float(r_raw), sector,
                              d_m < 0.0, goal_zone, active, dist_goal)

    def _latched_course(self, course: float, yaw: float, px: float, py: float) -> float:
        """Course setpoint [rad] with the turn direction latched through a reversal."""
        delta = wrap_angle(course - yaw)
        if self._turn_side is None:
            if abs(delta) <= REVERSAL_RAD or not math.isfinite(delta):
                return course
            self._turn_side = self._turn_direction(delta, yaw, px, py)
        to_go = math.fmod(self._turn_side * delta + 2.0 * math.pi, 2.0 * math.pi)
        if to_go <= REVERSAL_RAD or to_go >= 2.0 * math.pi - REVERSAL_RAD:
            self._turn_side = None
            return course
        if to_go <= MAX_COURSE_OFFSET_RAD:
            return course
        return wrap_angle(yaw + self._turn_side * MAX_COURSE_OFFSET_RAD)

    def _escape(self, px: float, py: float, goal: Tuple[float, float]
                ) -> Tuple[Optional[Tuple[float, float]],
                           Optional[Tuple[float, float, float]]]:
        """Way out of the opened common zone the vehicle is in: (target, trapped loiter).

        The target is the waypoint of the zone's escape map (``geometry.free_space``): the
        way out through free water, outside the union of the single zones, toward the exit
        nearest the goal. On no free cell (inside a member zone, whose own radial escape
        leads) the last target is kept. When no exit can be reached the vehicle is trapped:
        it loiters at the reachable point farthest from every zone, and ``trapped`` says why.
        Returns (None, None) outside every opened zone.
        """
        self._trapped = None
        for z, row in self._built_merged:
            if z.key not in self._open or radial_distance_point(px, py, row) >= 0.0:
                continue
            emap = self._escapes.get(z.key)
            if emap is None:
                p = self._params
                emap = self._escapes[z.key] = escape_map(
                    row, self._leaf_zones()[1], goal, cell_m=ESCAPE_CELL_M,
                    clearance_m=ESCAPE_CELL_M, exit_margin_m=max(p.inner_ring_m, 1.0))
            start = emap.start_cell(px, py)
            if start is not None and math.isinf(emap.cost_m[start]):
                refuge = emap.refuge(px, py)
                self._refuge = (refuge[0], refuge[1], self._params.min_curvature_radius_m)
                self._escape_goal = None
            elif start is not None:
                self._refuge = None
                self._escape_goal = emap.waypoint(px, py, ESCAPE_LOOKAHEAD_M)
            if self._refuge is not None:           # (kept while off the free water)
                self._trapped = (f'no way out of {z.key} in what the sonar has seen: '
                                 'loitering in free water')
                return None, self._refuge
            return self._escape_goal or self._exit_point(row, px, py), None
        self._escape_goal = self._refuge = None
        return None, None

    def _exit_point(self, row: Tuple[float, ...], px: float, py: float) -> Tuple[float, float]:
        """Point [m] ``inner_ring_m`` beyond the common zone on the ray from its centre."""
        wx, wy, _, _, _ = _boundary_point(row, px, py)
        cx, cy = row[0], row[1]
        out = max(self._params.inner_ring_m, 1.0) / max(math.hypot(wx - cx, wy - cy), 1e-9)
        return wx + (wx - cx) * out, wy + (wy - cy) * out

    def _loiter_circle(self, goal: Tuple[float, float]
                       ) -> Optional[Tuple[float, float, float]]:
        """Loiter circle (S_x, S_y, radius) [m] beside the zone that contains the goal, or None.

        Radius rho = ``min_curvature_radius_m`` (flown at the design turn rate); centre
        S = P + (rho + L) n, P the zone's boundary point on the ray from its centre through
        the goal, n the outward normal there: the circle stays L outside the zone (the zone
        is convex and the circle lies beyond its tangent line at P), twice the L/2 over which
        the loiter field fades out before a zone boundary. None when another zone
        comes within ``LOITER_REACH`` radii of S (the vehicle then loiters on the zone's own
        boundary, as the field alone does). Cached per goal and build.
        """
        cache_key = (goal[0], goal[1], self.rebuilds)
        if self._loiter_cache[0] == cache_key:
            return self._loiter_cache[1]
        result = None
        key = self.goal_in_zone(goal)
        if key is not None:
            p = self._params
            i = [z.key for z in self._built].index(key)
            za = self._built_za
            px_, py_, nx, ny, _ = _boundary_point(za.rows[i], goal[0], goal[1])
            rho = p.min_curvature_radius_m
            out = rho + p.vehicle_length_m
            sx, sy = px_ + out * nx, py_ + out * ny
            # Every other zone at least LOITER_REACH radii away (centre distance - semi-major).
            gap = np.hypot(za.centre[:, 0] - sx, za.centre[:, 1] - sy) - za.a
            gap[i] = np.inf
            if float(np.min(gap)) >= LOITER_REACH * rho:
                result = (sx, sy, rho)
        self._loiter_cache = (cache_key, result)
        return result

    def _loitered(self, px: float, py: float, gx: float, gy: float, d_zone: float,
                  loiter: Tuple[float, float, float]) -> Tuple[float, float]:
        """Blend the loiter circle's field into G at a point outside the zones (goal in a zone).

        The circle field (a Lyapunov guidance vector field): course = theta + c (pi/2 +
        atan((d - rho) / rho)), theta the bearing of the point from S, d its distance, c the
        circulation: the tangent on the circle, toward S far away, outward at S. It is used
        alone within ``LOITER_FULL`` radii of S, blended out by ``LOITER_REACH`` radii and over
        the last L/2 before any zone boundary (``d_zone`` [m], the nearest zone's distance).
        """
        sx, sy, rho = loiter
        dx, dy = px - sx, py - sy
        d = math.hypot(dx, dy)
        u = min(max((LOITER_REACH * rho - d) / ((LOITER_REACH - LOITER_FULL) * rho), 0.0), 1.0)
        margin = 0.5 * self._params.vehicle_length_m
        w = u * u * (3.0 - 2.0 * u) * min(max(d_zone / margin, 0.0), 1.0)
        if w <= 0.0 or d < 1e-9:
            return gx, gy
        chi = math.atan2(dy, dx) + self._loiter_circ * (0.5 * math.pi + math.atan((d - rho) / rho))
        wx = w * math.cos(chi) + (1.0 - w) * gx
        wy = w * math.sin(chi) + (1.0 - w) * gy
        n = math.hypot(wx, wy)
        return (wx / n, wy / n) if n > 1e-9 else (gx, gy)

    def _turn_direction(self, delta: float, yaw: float, px: float, py: float) -> float:
        """+1 (left) or -1 (right): the shorter turn by ``delta`` unless its circle is worse."""
        short = 1.0 if delta >= 0.0 else -1.0
        _, leaves = self._leaf_zones()
        if len(leaves) == 0:
            return short
        radius = self._params.cruise_speed_mps / self._params.max_turn_rate_radps
        depth = {}
        for side, angle in ((short, abs(delta)), (-short, 2.0 * math.pi - abs(delta))):
            phi = np.linspace(0.0, angle, max(2, int(math.ceil(angle / 0.15)) + 1))
            # centre of the turning circle on that side; positions along the arc
            cx, cy = px - side * radius * math.sin(yaw), py + side * radius * math.cos(yaw)
            heading = yaw + side * phi
            arc = np.stack([cx + side * radius * np.sin(heading),
                            cy - side * radius * np.cos(heading)], axis=-1)
            depth[side] = float(np.min(radial_distance(arc, leaves)))
        if depth[short] >= 0.0 or depth[short] >= depth[-short]:
            return short
        return -short

    def _nearest_two(self, px: float, py: float) -> Tuple[int, float, int, float]:
        """Nearest and second nearest zone (index, radial distance [m]); -1 when absent."""
        rows = self._za.rows
        if len(rows) > 24:
            d = radial_distance(np.array([[px, py]]), self._za)[0]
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

    def _evaluate_point(self, px: float, py: float, goal: Tuple[float, float], side,
                        pair: Optional[Tuple[int, float, int, float]] = None):
        """Scalar twin of ``_evaluate`` for one point; side(i) gives zone i's passing side.

        ``pair`` fixes the zones m and n (their distances are recomputed at this point).
        Returns (G_x, G_y, sector, nearest zone index, distance to it [m]).
        """
        p = self._params
        gx, gy = goal
        if not self._za.rows:
            n = math.hypot(gx - px, gy - py)
            return (gx - px) / n, (gy - py) / n, 0, -1, math.inf
        if pair is None:
            m, d_m, nn, d_n = self._nearest_two(px, py)
        else:
            m, nn = pair[0], pair[2]
            d_m = radial_distance_point(px, py, self._za.rows[m])
            d_n = radial_distance_point(px, py, self._za.rows[nn]) if nn >= 0 else math.inf
        if p.method == 'apf':
            g = apf_field(np.array([[px, py]]), np.array(goal), self._za, p.apf_influence_m)[0]
            row = self._za.rows[m]
            sector = zone_field_point('dipole', px, py, gx, gy, *row, 1.0, 0.0)[2]
            return float(g[0]), float(g[1]), sector, m, d_m
        inside_dir, in_member = None, False
        if d_m < 0.0 and self._za.merged[m]:
            esc, inside = self._merged_escape(np.array([[px, py]]), np.array([m]),
                                              np.array([d_m]), np.array(goal))
            inside_dir, in_member = (float(esc[0, 0]), float(esc[0, 1])), bool(inside[0])
        ax, ay, sector = zone_field_point(p.method, px, py, gx, gy, *self._za.rows[m],
                                          -side(m), self._ring_m, inside_dir)
        if in_member:
            ax, ay = inside_dir
        if nn < 0:
            return ax, ay, sector, m, d_m
        bx, by, _ = zone_field_point(p.method, px, py, gx, gy, *self._za.rows[nn], -side(nn),
                                     self._ring_m)
        row_m, row_n = self._za.rows[m], self._za.rows[nn]
        d_mn = math.hypot(row_m[0] - row_n[0], row_m[1] - row_n[1])
        dl = eq.d_line(max(d_m, 0.0), max(d_n, 0.0), d_mn)                 # eq. (15)
        dlm = p.d_line_max_m
        alpha = min(max(0.5 * (1.0 + dl / dlm), 0.0), 1.0) if dlm > 0 else float(dl >= 0.0)
        wx, wy = alpha * ax + (1.0 - alpha) * bx, alpha * ay + (1.0 - alpha) * by   # eq. (16)
        n = math.hypot(wx, wy)
        if n > 1e-9:
            return wx / n, wy / n, sector, m, d_m
        return ax, ay, sector, m, d_m
