"""The guidance step: state in, setpoint out (no ROS, no I/O). The method: docs/METHOD.md.

``Guidance`` orchestrates named parts:

* ``ZoneCache`` — the safety zones of the obstacle set, rebuilt only when it changes;
* ``OpenedZones`` — common zones opened around the vehicle, the way out of them through free
  water, dead ends remembered, traps reported;
* ``GoalLoiter`` — the loiter circle beside a zone that contains the goal (and around the
  refuge of a trapped vehicle);
* ``PassingSides`` — the side each zone is passed on, with hysteresis;
* ``FieldEvaluator`` — the gradient field of a zone set (§2.2-2.6), one for the zones as
  built (field pictures) and one with the opened zones split (the vehicle's step);
* ``TurnLatch`` — the direction of a turn through a reversal.

Reference turning rate r (the paper's r, §3): the rate of change of the course setpoint along
the vehicle's motion on its gradient line, r = |v| d psi / ds, s the arc length along G through
the vehicle, |v| the speed over ground; computed from the field as a central difference of the
course at x_veh +- delta G (delta = ``FD_STEP_M``) with the same passing sides, then saturated
at +-max_turn_rate. Along a tangent or a goal ray r = 0; along a zone boundary r = |v| /
curvature radius, so the flyable zones of ``geometric`` bound r by the design turn rate.
"""

from __future__ import annotations

import math
from typing import Dict, Optional, Sequence, Tuple

from deepc_avoidance.geometry.zones import radial_distance
from deepc_avoidance.types import (GuidanceOutput, GuidanceParams, Obstacle, SafetyZone,
                                   VehicleState)
import numpy as np

from .evaluator import FieldEvaluator
from .latch import TurnLatch
from .loiter import Circle, GoalLoiter
from .opening import OpenedZones, split_open
from .sides import PassingSides
from .validation import validate_params
from .zone_cache import ZoneCache

FD_STEP_M = 0.5
"""Half step [m] of the central difference for the turn rate along the motion."""

GOAL_MOVED_M = 1.0
"""A goal that moves by more than this [m] clears the passing sides, loiter and dead ends."""


class Guidance:
    """Reactive guidance: gradient G, course and reference turning rate r at the vehicle."""

    def __init__(self, params: Optional[GuidanceParams] = None) -> None:
        """Create the guidance with ``params`` (defaults: the node's defaults)."""
        self._params = params or GuidanceParams()
        validate_params(self._params)
        self._cache = ZoneCache(self._params)
        self._opening = OpenedZones()
        self._loiter = GoalLoiter()
        self._sides = PassingSides()
        self._latch = TurnLatch()
        self._built_eval = FieldEvaluator(self._params, ())
        self._eval = self._built_eval                  # the zones stepped (opened ones split)
        self._seen: Tuple[Obstacle, ...] = ()
        self._goal: Optional[Tuple[float, float]] = None
        self._goal_zone_cache: Tuple[Optional[tuple], Optional[str]] = (None, None)

    # --- configuration -------------------------------------------------------------------
    @property
    def params(self) -> GuidanceParams:
        """Return the parameters in use."""
        return self._params

    def set_params(self, params: GuidanceParams) -> None:
        """Use new parameters from the next step on (raises ValueError when invalid)."""
        validate_params(params)
        self._params = params
        self._cache.set_params(params)

    def set_world(self, obstacles: Sequence[Obstacle],
                  current_xy: Tuple[float, float] = (0.0, 0.0)) -> None:
        """Set the obstacles (physical shapes, world frame) and the sea current [m/s]."""
        self._seen = tuple(obstacles)
        current = (float(current_xy[0]), float(current_xy[1]))
        self._cache.set_world(self._opening.with_kept(self._seen), current)

    def reset(self) -> None:
        """Forget sides, latch, loiter, opened zones and dead ends (time jumped back)."""
        self._sides.clear()
        self._latch.release()
        self._loiter.clear()
        self._opening.reset()
        self._forget_kept()
        self._cache.forget()

    def _forget_kept(self) -> None:
        if self._opening.forget_kept():
            self.set_world(self._seen, self._cache.current)

    # --- what it knows ---------------------------------------------------------------------
    @property
    def rebuilds(self) -> int:
        """Return how many times the zones were rebuilt (merging included)."""
        return self._cache.rebuilds

    @property
    def zones(self) -> Tuple[SafetyZone, ...]:
        """Safety zones after enlargement, deformation, shaping and merging."""
        self._ensure_zones()
        return self._cache.built

    @property
    def open_zones(self) -> Tuple[str, ...]:
        """Keys of the common zones opened because they formed around the vehicle."""
        return tuple(sorted(self._opening.open))

    @property
    def dead_ends(self) -> Tuple[str, ...]:
        """Keys of the common zones remembered as dead ends (their walls are kept)."""
        return self._opening.dead_ends

    @property
    def trapped(self) -> Optional[str]:
        """Why the vehicle cannot leave the opened common zone it is in, or None."""
        return self._opening.trapped

    @property
    def loiter_circle(self) -> Optional[Tuple[float, float, float, float]]:
        """(S_x, S_y, radius, circulation) of the loiter beside a goal zone in use, or None."""
        return self._loiter.in_use()

    @property
    def sides(self) -> Dict[str, float]:
        """Remembered passing side per zone key (+1 left of the axis, -1 right)."""
        return self._sides.as_dict()

    def _ensure_zones(self) -> None:
        if not self._cache.ensure():
            return
        c = self._cache
        self._sides.keep_only(c.keys())
        self._built_eval = FieldEvaluator(self._params, c.built, c.built_za)
        self._set_open(self._opening.on_rebuild(c.merged_keys))

    def _set_open(self, keys: frozenset) -> None:
        """Step the built zones with the common zones ``keys`` split into their members."""
        self._opening.set_open(frozenset(keys))
        if not keys:
            self._eval = self._built_eval
        else:
            self._eval = FieldEvaluator(
                self._params, tuple(split_open(self._cache.built, frozenset(keys))),
                opened=tuple(z for z in self._cache.built if z.key in keys))

    # --- the field -------------------------------------------------------------------------
    def field(self, points: np.ndarray, goal_xy: Tuple[float, float]) -> np.ndarray:
        """Return the unit gradient G at points (N, 2) [m], with per-point sides (no memory)."""
        self._ensure_zones()
        pts = np.asarray(points, float).reshape(-1, 2)
        return self._built_eval.field(pts, np.asarray(goal_xy, float))

    def goal_in_zone(self, goal_xy: Tuple[float, float]) -> Optional[str]:
        """Return the key of a safety zone that contains the goal, or None."""
        self._ensure_zones()
        cache_key = (float(goal_xy[0]), float(goal_xy[1]), self._cache.rebuilds)
        if self._goal_zone_cache[0] == cache_key:
            return self._goal_zone_cache[1]
        key = None
        za = self._cache.built_za
        if len(za):
            d = radial_distance(np.asarray(cache_key[:2], float).reshape(1, 2), za)[0]
            i = int(np.argmin(d))
            key = self._cache.built[i].key if d[i] < 0.0 else None
        self._goal_zone_cache = (cache_key, key)
        return key

    # --- the step --------------------------------------------------------------------------
    def step(self, state: VehicleState, goal_xy: Tuple[float, float]) -> GuidanceOutput:
        """Compute G, the course and the reference turning rate r at the vehicle."""
        self._ensure_zones()
        p = self._params
        goal = (float(goal_xy[0]), float(goal_xy[1]))
        px, py = float(state.x_m), float(state.y_m)
        self._track_goal(goal, px, py)
        self._ensure_zones()
        vx, vy = float(state.vx_mps), float(state.vy_mps)
        c = self._cache
        opened = self._opening.update(px, py, goal, c.merged, c.merged_keys, c.obstacles)
        if opened is not None:
            self._set_open(opened)
        dist_goal = math.hypot(goal[0] - px, goal[1] - py)
        goal_zone = self.goal_in_zone((goal[0], goal[1])) is not None
        if dist_goal < 1e-9:
            return GuidanceOutput((math.cos(state.yaw_rad), math.sin(state.yaw_rad)),
                                  state.yaw_rad, 0.0, 0.0, 0, False, goal_zone, None, 0.0)
        ev = self._eval
        if self._opening.open:
            leaves, leaf_za = c.leaves()
            self._opening.decide(px, py, float(state.yaw_rad), goal, c.merged, c.obstacles,
                                 leaves, leaf_za, ev, p, self._latch.side)
        target, loiter = self._target(px, py, float(state.yaw_rad), goal, goal_zone)
        sides: Dict[int, float] = {}

        def side(i: int) -> float:
            if i not in sides:
                sides[i] = self._sides.update(ev.zones[i].key, ev.za.rows[i], px, py, vx, vy,
                                              target, p.side_hysteresis_m)
            return sides[i]

        pair = ev.nearest_two(px, py) if ev.za.rows else None

        def evaluate(x: float, y: float):
            out = ev.field_point(x, y, target, side, pair)
            if loiter is None:
                return out
            return self._loiter.blend(x, y, out[0], out[1], out[4], loiter,
                                      p.vehicle_length_m) + out[2:]

        gx, gy, sector, m, d_m = evaluate(px, py)
        r_raw = self._turn_rate(evaluate, px, py, gx, gy, math.hypot(vx, vy))
        r = min(max(r_raw, -p.max_turn_rate_radps), p.max_turn_rate_radps)
        active = ev.zones[m].key if m >= 0 else None
        course = self._latch.course(math.atan2(gy, gx), float(state.yaw_rad), px, py,
                                    c.leaves()[1], p)
        return GuidanceOutput((gx, gy), course, float(r), float(r_raw), sector,
                              d_m < 0.0, goal_zone, active, dist_goal)

    @staticmethod
    def _turn_rate(evaluate, px: float, py: float, gx: float, gy: float,
                   speed: float) -> float:
        """Return r [rad/s] before saturation: |v| d psi / ds along the gradient line."""
        if speed <= 1e-6:
            return 0.0
        # The course along the gradient line through the vehicle: psi(x +- delta G), with
        # the vehicle's two zones (the d_line blend is continuous, so this is exact enough).
        h = FD_STEP_M
        ax, ay, _, _, _ = evaluate(px + h * gx, py + h * gy)
        bx, by, _, _, _ = evaluate(px - h * gx, py - h * gy)
        dpsi = math.atan2(bx * ay - by * ax, bx * ax + by * ay)
        return dpsi / (2.0 * h) * speed

    def _track_goal(self, goal: Tuple[float, float], px: float, py: float) -> None:
        """Clear sides, loiter and dead ends for a goal that moved; release passed dead ends."""
        if self._goal is None or math.hypot(goal[0] - self._goal[0],
                                            goal[1] - self._goal[1]) > GOAL_MOVED_M:
            self._sides.clear()
            self._loiter.clear()
            self._goal = goal
            self._forget_kept()
        elif self._opening.keeps_walls and self._opening.release(px, py, goal):
            self.set_world(self._seen, self._cache.current)

    def _target(self, px: float, py: float, yaw: float, goal: Tuple[float, float],
                goal_zone: bool) -> Tuple[Tuple[float, float], Optional[Circle]]:
        """Return the point the field leads to and the loiter circle in use (or None).

        Inside an opened common zone: its way out (or, trapped, the refuge's circle); with the
        goal inside a zone (``geometric``): the loiter circle beside it; else the goal.
        """
        c = self._cache
        exit_goal, loiter = self._opening.escape(px, py, goal, c.merged, c.leaves()[1],
                                                 self._params)
        if exit_goal is not None:
            goal = exit_goal
        elif loiter is None and goal_zone and self._params.method == 'geometric':
            key = self.goal_in_zone(goal)
            index = [z.key for z in c.built].index(key)
            loiter = self._loiter.circle(goal, c.rebuilds, index, c.built_za, self._params)
        if loiter is None:
            self._loiter.clear()
            return goal, None
        self._loiter.start(px, py, yaw, loiter)
        return (loiter[0], loiter[1]), loiter
