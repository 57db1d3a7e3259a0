"""Goal inside a safety zone: a loiter circle beside the zone (bounded, no oscillation).

``geometric`` leads the vehicle to a loiter circle beside the zone (radius rho_min, the design
turn radius, L outside the zone at the boundary point nearest the goal) and keeps it there with
a circle guidance field, blended in over 1.5 radii so the lines join the circle within the
design rate. On a circle beside the zone a forward-looking sonar sees the obstacle once per
orbit, so it is not forgotten; on the zone's own boundary it would stay abeam. When another
zone comes too close to the circle, and for the other methods, the zone that contains the goal
keeps its passing side and the vehicle circles it on its boundary. The same circle field holds
a trapped vehicle on its refuge (``opening``).
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

from deepc_avoidance.geometry.zones import boundary_point, ZoneArrays
from deepc_avoidance.types import GuidanceParams
import numpy as np

LOITER_FULL = 1.0
"""Goal inside a zone: the loiter field is used alone within this many loiter radii of S ..."""

LOITER_REACH = 2.5
"""... and blended in from this many loiter radii on (smoothstep): over 1.5 radii the lines
turn from "toward S" onto the circle within the design turn rate (measured: 0.099 rad/s at
2 m/s and a 20 m radius; a 1.2-1.6 band gave 0.43)."""

Circle = Tuple[float, float, float]
"""(S_x, S_y, radius) [m]."""


class GoalLoiter:
    """The loiter circle in use and its sense of rotation."""

    def __init__(self) -> None:
        """Start with no loiter."""
        self.circulation: Optional[float] = None       # +1 counter-clockwise, -1 clockwise
        self._cache: Tuple[Optional[tuple], Optional[Circle]] = (None, None)

    def clear(self) -> None:
        """Forget the sense of rotation (no loiter in use, new goal, reset)."""
        self.circulation = None

    def in_use(self) -> Optional[Tuple[float, float, float, float]]:
        """Return (S_x, S_y, radius, circulation) of the goal loiter in use, or None."""
        if self.circulation is None or self._cache[1] is None:
            return None
        return self._cache[1] + (self.circulation,)

    def circle(self, goal: Tuple[float, float], rebuilds: int, zone_index: Optional[int],
               za: ZoneArrays, params: GuidanceParams) -> Optional[Circle]:
        """Return the loiter beside the goal's zone, (S_x, S_y, radius) [m], or None.

        ``zone_index`` is the index of the zone that contains the goal among ``za``.

        Radius rho = ``min_curvature_radius_m`` (flown at the design turn rate); centre
        S = P + (rho + L) n, P the zone's boundary point on the ray from its centre through
        the goal, n the outward normal there: the circle stays L outside the zone (the zone
        is convex and the circle lies beyond its tangent line at P), twice the L/2 over which
        the loiter field fades out before a zone boundary. None when another zone comes within
        ``LOITER_REACH`` radii of S (the vehicle then loiters on the zone's own boundary, as
        the field alone does). Cached per goal and zone build (``rebuilds``).
        """
        cache_key = (goal[0], goal[1], rebuilds)
        if self._cache[0] == cache_key:
            return self._cache[1]
        result = None
        if zone_index is not None:
            i = zone_index
            px_, py_, nx, ny, _ = boundary_point(za.rows[i], goal[0], goal[1])
            rho = params.min_curvature_radius_m
            out = rho + params.vehicle_length_m
            sx, sy = px_ + out * nx, py_ + out * ny
            # Every other zone at least LOITER_REACH radii away (centre distance - semi-major).
            gap = np.hypot(za.centre[:, 0] - sx, za.centre[:, 1] - sy) - za.a
            gap[i] = np.inf
            if float(np.min(gap)) >= LOITER_REACH * rho:
                result = (sx, sy, rho)
        self._cache = (cache_key, result)
        return result

    def start(self, px: float, py: float, yaw: float, circle: Circle) -> None:
        """Choose the sense of rotation once: the side of S the vehicle is heading past."""
        if self.circulation is None:
            cross = (px - circle[0]) * math.sin(yaw) - (py - circle[1]) * math.cos(yaw)
            self.circulation = 1.0 if cross >= 0.0 else -1.0

    def blend(self, px: float, py: float, gx: float, gy: float, d_zone: float,
              circle: Circle, vehicle_length_m: float) -> Tuple[float, float]:
        """Blend the circle's field into G at a point outside the zones.

        The circle field (a Lyapunov guidance vector field): course = theta + c (pi/2 +
        atan((d - rho) / rho)), theta the bearing of the point from S, d its distance, c the
        circulation: the tangent on the circle, toward S far away, outward at S. It is used
        alone within ``LOITER_FULL`` radii of S, blended out by ``LOITER_REACH`` radii and over
        the last L/2 before any zone boundary (``d_zone`` [m], the nearest zone's distance).
        """
        sx, sy, rho = circle
        dx, dy = px - sx, py - sy
        d = math.hypot(dx, dy)
        u = min(max((LOITER_REACH * rho - d) / ((LOITER_REACH - LOITER_FULL) * rho), 0.0), 1.0)
        margin = 0.5 * vehicle_length_m
        w = u * u * (3.0 - 2.0 * u) * min(max(d_zone / margin, 0.0), 1.0)
        if w <= 0.0 or d < 1e-9:
            return gx, gy
        chi = math.atan2(dy, dx) + self.circulation * (0.5 * math.pi + math.atan((d - rho) / rho))
        wx = w * math.cos(chi) + (1.0 - w) * gx
        wy = w * math.sin(chi) + (1.0 - w) * gy
        n = math.hypot(wx, wy)
        return (wx / n, wy / n) if n > 1e-9 else (gx, gy)
