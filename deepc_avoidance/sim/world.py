"""
The simulated world: true obstacles (constant-velocity movers) and sea current at time t.

Pure Python, no rclpy. World frame ENU [m], velocities over ground [m/s], time in simulated
seconds since the scenario's start.
"""

from __future__ import annotations

from typing import List, Sequence, Tuple

from deepc_avoidance.sim.collision import signed_distance
from deepc_avoidance.sim.scenario import ObstacleSpec, Scenario
from deepc_avoidance.types import Obstacle


def nearest_obstacle(specs: Sequence[ObstacleSpec], t_s: float, x_m: float, y_m: float
                     ) -> Tuple[float, int]:
    """
    Return the smallest signed distance from (x, y) to the boundaries of ``specs`` moved to t_s.

    :return: (distance [m] (negative inside; +inf without obstacles), index of that obstacle in
        ``specs`` or -1).
    """
    best = float('inf')
    best_i = -1
    for i, o in enumerate(specs):
        ox, oy = o.x + o.vx * t_s, o.y + o.vy * t_s
        # cheap lower bound first: |p - c| - a <= distance
        dx, dy = x_m - ox, y_m - oy
        if (dx * dx + dy * dy) ** 0.5 - o.a >= best:
            continue
        d = signed_distance(o.a, o.b, ox, oy, o.yaw, x_m, y_m)
        if d < best:
            best, best_i = d, i
    return best, best_i


class World:
    """True obstacles and current of a scenario as functions of time."""

    def __init__(self, scenario: Scenario) -> None:
        """Build the world of a validated scenario."""
        self.scenario = scenario
        self._specs = scenario.obstacles

    @property
    def specs(self) -> Tuple[ObstacleSpec, ...]:
        """Obstacle specifications at t = 0."""
        return self._specs

    def obstacle_specs_at(self, t_s: float) -> List[ObstacleSpec]:
        """Obstacles (as specs) at time t_s."""
        return [o.at(t_s) for o in self._specs]

    def obstacles_at(self, t_s: float) -> List[Obstacle]:
        """Return the true obstacles at time t_s as ``Obstacle`` values (key = str(id))."""
        return [o.to_obstacle(t_s) for o in self._specs]

    def current_at(self, t_s: float) -> Tuple[float, float]:
        """Sea current (vx, vy) [m/s] at time t_s (world frame, toward which the water flows)."""
        return self.scenario.current.at(t_s)

    def clearance(self, t_s: float, x_m: float, y_m: float) -> Tuple[float, int]:
        """
        Smallest signed distance from (x, y) to any true obstacle boundary at t_s.

        :return: (distance [m] (negative inside; +inf without obstacles), index of that obstacle
            or -1).
        """
        return nearest_obstacle(self._specs, t_s, x_m, y_m)
