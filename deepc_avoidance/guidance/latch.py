"""The course through a reversal: the direction of the turn is latched.

When the gradient points more than ``REVERSAL_RAD`` (90 deg) away from the vehicle's heading (an
escape from a zone that formed or grew around it), the direction of the turn is latched, and a
course more than ``MAX_COURSE_OFFSET_RAD`` (135 deg) away is published as heading + 135 deg on
the latched side. A course near heading + 180 deg is ambiguous to any autopilot that turns by
wrap(course - yaw): as the gradient swings across the antipode the vehicle would turn left,
right, left and keep going straight toward the obstacle. The latched direction is the shorter
turn unless its turning circle (radius cruise / max_turn_rate, up to the new course) cuts into a
single safety zone deeper than the other one does. While latched, the turn still to go is checked
again at every step: the course can move on during the turn (a zone grows, a common zone opens,
its way out points back), and the turn decided for the first course may then cut into a zone
the other way round does not (trap Monte Carlo seed 799: a cup of rocks). The latched direction
is reversed when its circle cuts into a single zone and the other one's stays at least a vehicle
length further out (the hysteresis keeps it from flipping). The gradient itself is unchanged; the
latch is released when the turn still to go is within 90 deg, and by ``release``. A gradient
that comes back within 90 deg of the heading the other way releases it only where that shorter
turn would now be chosen (``turn_direction``): a latch that took the long way because the short
turn's circle cut a zone was released as the gradient swung back across 90 deg, and the vehicle,
2.4 s into its left turn, turned right into that zone (scan Monte Carlo seed 12, after the
tracker's fixes of session 20: -2.7 m).
"""

from __future__ import annotations

import math
from typing import Dict, Optional

from deepc_avoidance.geometry.zones import radial_distance, ZoneArrays
from deepc_avoidance.types import GuidanceParams, wrap_angle
import numpy as np

REVERSAL_RAD = 0.5 * math.pi
"""A gradient further than this from the heading latches the direction of the turn [rad]."""

MAX_COURSE_OFFSET_RAD = 0.75 * math.pi
"""During a latched turn the course is published at most this far from the heading [rad]."""


class TurnLatch:
    """The latched direction of a turn through a reversal (+1 left, -1 right, None: free)."""

    def __init__(self) -> None:
        """Start unlatched."""
        self.side: Optional[float] = None

    def release(self) -> None:
        """Release the latch (reset)."""
        self.side = None

    def course(self, course: float, yaw: float, px: float, py: float, leaves: ZoneArrays,
               params: GuidanceParams) -> float:
        """Return the course setpoint [rad] with the turn direction latched through a reversal.

        ``leaves`` are the single safety zones the turning circles are checked against.
        """
        delta = wrap_angle(course - yaw)
        if self.side is None:
            if abs(delta) <= REVERSAL_RAD or not math.isfinite(delta):
                return course
            self.side = turn_direction(delta, yaw, px, py, leaves, params)
        to_go = math.fmod(self.side * delta + 2.0 * math.pi, 2.0 * math.pi)
        if to_go <= REVERSAL_RAD:
            self.side = None
            return course
        if to_go >= 2.0 * math.pi - REVERSAL_RAD and (
                not len(leaves)
                or turn_direction(delta, yaw, px, py, leaves, params) != self.side):
            self.side = None      # back within 90 deg the other way, and that turn is clear
            return course
        if len(leaves):
            depth = arc_depths(delta, yaw, px, py, leaves, params)
            if (depth[self.side] < 0.0
                    and depth[-self.side] > depth[self.side] + params.vehicle_length_m):
                self.side = -self.side
                to_go = 2.0 * math.pi - to_go
        if to_go <= MAX_COURSE_OFFSET_RAD:
            return course
        return wrap_angle(yaw + self.side * MAX_COURSE_OFFSET_RAD)


def arc_depths(delta: float, yaw: float, px: float, py: float, leaves: ZoneArrays,
               params: GuidanceParams) -> Dict[float, float]:
    """Return, per side (+1 left, -1 right), how deep [m] its turning circle cuts a zone.

    The circle of radius cruise / max_turn_rate turning by ``delta`` that way; the value is the
    smallest radial distance to a single zone along the arc (< 0: it cuts into one).
    """
    radius = params.cruise_speed_mps / params.max_turn_rate_radps
    depth: Dict[float, float] = {}
    for side in (1.0, -1.0):
        angle = math.fmod(side * delta + 2.0 * math.pi, 2.0 * math.pi)
        phi = np.linspace(0.0, angle, max(2, int(math.ceil(angle / 0.15)) + 1))
        # centre of the turning circle on that side; positions along the arc
        cx, cy = px - side * radius * math.sin(yaw), py + side * radius * math.cos(yaw)
        heading = yaw + side * phi
        arc = np.stack([cx + side * radius * np.sin(heading),
                        cy - side * radius * np.cos(heading)], axis=-1)
        depth[side] = float(np.min(radial_distance(arc, leaves)))
    return depth


def turn_direction(delta: float, yaw: float, px: float, py: float, leaves: ZoneArrays,
                   params: GuidanceParams) -> float:
    """Return +1 (left) or -1 (right): the shorter turn by ``delta`` unless its circle is worse."""
    short = 1.0 if delta >= 0.0 else -1.0
    if len(leaves) == 0:
        return short
    depth = arc_depths(delta, yaw, px, py, leaves, params)
    if depth[short] >= 0.0 or depth[short] >= depth[-short]:
        return short
    return -short
