"""Passing sides with hysteresis: a zone is passed on one side of its symmetry axis.

Each zone remembers the side of its symmetry axis (zone centre -> goal) on which the vehicle
passes it. It is set from the vehicle's signed lateral offset
e = (x_goal - x_c)/|x_goal - x_c| x (x_veh - x_c) when the zone is first used (from the velocity
when e == 0, the counter-clockwise side when both are 0) and changes only when the vehicle is
more than ``side_hysteresis_m`` beyond the axis on the other side, unless the zone contains the
goal (the vehicle then circles it). The tangent of sector 1 is taken on the remembered side.
"""

from __future__ import annotations

import math
from typing import Dict, Iterable, Tuple

from deepc_avoidance.geometry.zones import radial_distance_point


class PassingSides:
    """The remembered passing side of every zone (+1 left of its axis, -1 right)."""

    def __init__(self) -> None:
        """Start with no side remembered."""
        self._sides: Dict[str, float] = {}

    def as_dict(self) -> Dict[str, float]:
        """Return a copy of the remembered sides by zone key."""
        return dict(self._sides)

    def clear(self) -> None:
        """Forget every side (new goal, reset)."""
        self._sides.clear()

    def keep_only(self, keys: Iterable[str]) -> None:
        """Forget the sides of zones that no longer exist."""
        keys = set(keys)
        self._sides = {k: v for k, v in self._sides.items() if k in keys}

    def update(self, key: str, row: Tuple[float, ...], px: float, py: float, vx: float,
               vy: float, goal: Tuple[float, float], hysteresis_m: float) -> float:
        """Apply the passing-side rule to the zone ``key`` (``row``: its arrays); return it."""
        cx, cy = row[0], row[1]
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
        elif side * e < -hysteresis_m and radial_distance_point(goal[0], goal[1], row) >= 0.0:
            side = -side
        self._sides[key] = side
        return side
