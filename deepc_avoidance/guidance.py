"""The guidance step: state in, setpoint out (no ROS, no I/O).

``Guidance`` keeps the safety zones of the current obstacle set (rebuilt only when the
obstacles, the current or the parameters change: ``geometry.zones``), the passing side chosen
for each zone, and evaluates the gradient field (``geometry.fields``) at the vehicle.

Many obstacles (§2.5, eqs. 15-17): only the nearest zone m and the second nearest n are used;
d_veh is the distance from the vehicle to each zone's boundary (0 inside), d_m_n the distance
between the two zone centres, and the two fields are blended within +-d_line_max of the
boundary line, so the gradient is continuous when the nearest zone changes.

Inside a merged zone (§2.6, last paragraph) the vehicle is led out by its nearest member: the
sector 3 direction is the radial escape from the nearest member zone (blended with the second
nearest member by eqs. 15-17), instead of the radial escape from the common zone's centre.

Passing side and hysteresis (no side flipping): each zone remembers the side of its symmetry
axis (zone centre -> goal) on which the vehicle passes it. It is set from the vehicle's signed
lateral offset e = (x_goal - x_c)/|x_goal - x_c| x (x_veh - x_c) when the zone is first used
(from the velocity when e == 0, counter-clockwise side when both are 0) and changes only when the
vehicle is more than ``side_hysteresis_m`` beyond the axis on the other side. The tangent of
sector 1 is taken on the remembered side. Memory is cleared by ``reset()`` and when the goal
moves. Field pictures (``field``) have no memory: each point uses the side it lies on.

Reference turning rate r (the paper's r, §3): the rate of change of the course setpoint along
the vehicle's motion, r = d psi / dt = grad(psi) . v, computed from the field by a central
difference of the course at x_veh +- delta v/|v| (delta = ``FD_STEP_M``) with the same passing
sides, then saturated at +-max_turn_rate.
"""

from __future__ import annotations

import math
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from deepc_avoidance.geometry import equations as eq
from deepc_avoidance.geometry.fields import apf_field, zone_field
from deepc_avoidance.geometry.zones import radial_distance, ZoneArrays, ZoneBuilder
from deepc_avoidance.types import (BENCHMARK_METHODS, GuidanceOutput, GuidanceParams, Obstacle,
                                   SafetyZone, VehicleState)

FD_STEP_M = 0.5
"""Half step [m] of the central difference for the turn rate along the motion."""

GOAL_MOVED_M = 1.0
"""A goal that moves by more than this [m] clears the passing-side memory."""


def validate_params(params: GuidanceParams) -> None:
    """Raise ValueError naming the first invalid field of ``params``."""
    if params.method not in BENCHMARK_METHODS:
        raise ValueError(f'method must be one of {", ".join(BENCHMARK_METHODS)}, '
                         f'got {params.method!r}')
    positive = ('vehicle_length_m', 'cruise_speed_mps', 'max_turn_rate_radps',
                'design_turn_rate_radps', 'apf_influence_m')
    non_negative = ('safety_factor', 'ring_width_m', 'd_line_max_m', 'side_hysteresis_m')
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
        self._zones: Tuple[SafetyZone, ...] = ()
        self._za = ZoneArrays.of(())
        self._dirty = True
        self._sides: Dict[str, float] = {}
        self._goal: Optional[Tuple[float, float]] = None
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
        obstacles = tuple(obstacles)
        current = (float(current_xy[0]), float(current_xy[1]))
        if obstacles != self._obstacles or current != self._current:
            self._obstacles = obstacles
            self._current = current
            self._dirty = True

    def reset(self) -> None:
        """Forget the passing sides (time jumped back, new mission)."""
        self._sides.clear()

    @property
    def zones(self) -> Tuple[SafetyZone, ...]:
        """Safety zones after enlargement, deformation, shaping and merging."""
        self._ensure_zones()
        return self._zones

    @property
    def sides(self) -> Dict[str, float]:
        """Remembered passing side per zone key (+1 left of the axis, -1 right)."""
        return dict(self._sides)

    def _ensure_zones(self) -> None:
        if not self._dirty:
            return
        self._zones = self._builder.build(self._obstacles, self._current, self._params)
        self._za = ZoneArrays.of(self._zones)
        keys = {z.key for z in self._zones}
        self._sides = {k: v for k, v in self._sides.items() if k in keys}
        self._dirty = False
        self.rebuilds += 1

    # --- evaluation ----------------------------------------------------------------------
    def _lateral_offset(self, points: np.ndarray, idx: np.ndarray,
                        goal: np.ndarray) -> np.ndarray:
        """Signed offset e [m] of points from the symmetry axis of zone idx (left > 0)."""
        c = self._za.centre[idx]
        axis = eq.unit(goal[None, :] - c)
        return eq.cross(axis, points - c)

    def _evaluate(self, points: np.ndarray, goal: np.ndarray,
                  side_of: Optional[Dict[int, float]] = None):
        """Field at points (N, 2); side_of maps zone index -> side (None: per-point sides).

        Returns (G (N, 2), sector (N,), nearest zone index (N,), distance to it (N,) [m]).
        """
        p = self._params
        za = self._za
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
                side = np.where(self._lateral_offset(points, idx, goal) >= 0.0, 1.0, -1.0)
            else:
                side = np.array([side_of.get(int(i), 1.0) for i in idx])
            return -side          # left of the axis -> pass clockwise, and vice versa

        if p.method == 'apf':
            g = apf_field(points, goal, za, p.apf_influence_m)
            _, sector = zone_field('dipole', points, goal, za, m, circulation(m), 0.0)
            return g, sector, m, d[rows, m]

        inside_dir = self._merged_escape(points, m, d[rows, m], goal, side_of)
        g_m, sector = zone_field(p.method, points, goal, za, m, circulation(m),
                                 p.ring_width_m, inside_dir)
        if nn is None:
            return g_m, sector, m, d[rows, m]
        g_n, _ = zone_field(p.method, points, goal, za, nn, circulation(nn), p.ring_width_m)
        d_m = np.maximum(d[rows, m], 0.0)
        d_n = np.maximum(d[rows, nn], 0.0)
        d_mn = np.linalg.norm(za.centre[m] - za.centre[nn], axis=-1)
        alpha = eq.switching_weight(eq.d_line(d_m, d_n, d_mn), p.d_line_max_m)   # eqs. 15-17
        return eq.blend(alpha, g_m, g_n), sector, m, d[rows, m]

    def _merged_escape(self, points: np.ndarray, m: np.ndarray, d_m: np.ndarray,
                       goal: np.ndarray, side_of) -> Optional[np.ndarray]:
        """Escape directions for points inside merged zones: led out by the nearest member."""
        mask = self._za.merged[m] & (d_m < 0.0)
        if not np.any(mask):
            return None
        out = np.zeros_like(points)
        for i in np.flatnonzero(mask):
            members = self._zones[int(m[i])].member_zones
            ma = ZoneArrays.of(members)
            pt = points[i:i + 1]
            dm = radial_distance(pt, ma)[0]
            order = np.argsort(dm)
            dirs = eq.unit(pt - ma.centre[order[:2]])
            if np.linalg.norm(dirs[0]) < 0.5:
                continue
            if len(order) > 1 and np.linalg.norm(dirs[1]) > 0.5:
                d_line = eq.d_line(max(dm[order[0]], 0.0), max(dm[order[1]], 0.0),
                                   np.linalg.norm(ma.centre[order[0]] - ma.centre[order[1]]))
                alpha = eq.switching_weight(np.array([d_line]), self._params.d_line_max_m)
                out[i] = eq.blend(alpha, dirs[0:1], dirs[1:2])[0]
            else:
                out[i] = dirs[0]
        return out

    def field(self, points: np.ndarray, goal_xy: Tuple[float, float]) -> np.ndarray:
        """Return the unit gradient G at points (N, 2) [m], without side memory (for pictures, tests)."""
        self._ensure_zones()
        pts = np.asarray(points, float).reshape(-1, 2)
        g, _, _, _ = self._evaluate(pts, np.asarray(goal_xy, float))
        return g

    def goal_in_zone(self, goal_xy: Tuple[float, float]) -> Optional[str]:
        """Key of a safety zone that contains the goal, or None."""
        self._ensure_zones()
        if len(self._za) == 0:
            return None
        d = radial_distance(np.asarray(goal_xy, float).reshape(1, 2), self._za)[0]
        i = int(np.argmin(d))
        return self._zones[i].key if d[i] < 0.0 else None

    def _update_sides(self, pos: np.ndarray, vel: np.ndarray, goal: np.ndarray,
                      idx: Sequence[int]) -> Dict[int, float]:
        """Apply the passing-side rule (module docstring) to zones idx; return index -> side."""
        h = self._params.side_hysteresis_m
        out: Dict[int, float] = {}
        for i in idx:
            key = self._zones[i].key
            c = self._za.centre[i]
            axis = eq.unit(goal - c)
            e = float(eq.cross(axis, pos - c))
            side = self._sides.get(key)
            if side is None:
                if abs(e) > 1e-6:
                    side = 1.0 if e > 0.0 else -1.0
                else:
                    v_lat = float(eq.cross(axis, vel))
                    side = -1.0 if v_lat < -1e-9 else 1.0
            elif side * e < -h:
                side = -side
            self._sides[key] = side
            out[i] = side
        return out

    def step(self, state: VehicleState, goal_xy: Tuple[float, float]) -> GuidanceOutput:
        """Compute G, the course and the reference turning rate r at the vehicle."""
        self._ensure_zones()
        p = self._params
        goal = np.array([float(goal_xy[0]), float(goal_xy[1])])
        if self._goal is None or math.hypot(goal[0] - self._goal[0],
                                            goal[1] - self._goal[1]) > GOAL_MOVED_M:
            self._sides.clear()
            self._goal = (float(goal[0]), float(goal[1]))
        pos = np.array([state.x_m, state.y_m])
        vel = np.array([state.vx_mps, state.vy_mps])
        dist_goal = float(np.hypot(*(goal - pos)))
        goal_zone = self.goal_in_zone((goal[0], goal[1])) is not None
        if dist_goal < 1e-9:
            return GuidanceOutput((math.cos(state.yaw_rad), math.sin(state.yaw_rad)),
                                  state.yaw_rad, 0.0, 0.0, 0, False, goal_zone, None, 0.0)
        speed = float(np.hypot(*vel))
        v_hat = vel / speed if speed > 1e-6 else np.zeros(2)
        pts = np.vstack([pos, pos + FD_STEP_M * v_hat, pos - FD_STEP_M * v_hat])
        side_of: Dict[int, float] = {}
        if len(self._za):
            # The zones used (nearest two) at the vehicle and at both difference points.
            d3 = radial_distance(pts, self._za)
            used = np.unique(np.argsort(d3, axis=1)[:, :2])
            side_of = self._update_sides(pos, vel, goal, [int(i) for i in used])
        g, sector, m, dm = self._evaluate(pts, goal, side_of=side_of)
        course = math.atan2(g[0, 1], g[0, 0])
        if speed > 1e-6:
            # psi(x + delta v^) - psi(x - delta v^), wrapped: the angle from G_minus to G_plus.
            dpsi = math.atan2(float(eq.cross(g[2], g[1])), float(np.dot(g[2], g[1])))
            r_raw = dpsi / (2.0 * FD_STEP_M) * speed
        else:
            r_raw = 0.0
        r = min(max(r_raw, -p.max_turn_rate_radps), p.max_turn_rate_radps)
        active = self._zones[int(m[0])].key if m[0] >= 0 else None
        return GuidanceOutput((float(g[0, 0]), float(g[0, 1])), course, float(r), float(r_raw),
                              int(sector[0]), bool(dm[0] < 0.0), goal_zone, active, dist_goal)
