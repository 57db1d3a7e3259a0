"""The guidance's /diagnostics: levels, the key names and the level/message rules (no rclpy).

``GuidanceSession.diagnostics`` fills the key/values; readers of ``/diagnostics`` (sim_vehicle
takes the compute time and the method from it) use the key constants below, never literals.
"""

from __future__ import annotations

import math
from typing import Any, Optional, Tuple

OK, WARN, ERROR = 0, 1, 2
"""Diagnostic levels (diagnostic_msgs/DiagnosticStatus OK, WARN, ERROR)."""

STATE = 'state'
LIFECYCLE = 'lifecycle'
"""Lifecycle state of the managed node: ``unconfigured``, ``inactive`` or ``active``."""
METHOD = 'method'
OBSTACLES_TRACKED = 'obstacles tracked'
ZONES = 'zones'
MERGED_ZONES = 'merged zones'
OPENED_MERGED_ZONES = 'opened merged zones'
ACTIVE_SECTOR = 'active sector'
ACTIVE_ZONE = 'active zone'
INSIDE_SAFETY_ZONE = 'inside safety zone'
GOAL_IN_ZONE = 'goal in zone'
GOAL_LOITER_CIRCLE = 'goal loiter circle'
TRAPPED = 'trapped'
"""Why there is no way out of the opened common zone the vehicle is in, or ``no``."""
DEAD_ENDS = 'dead ends remembered'
ODOMETRY_AGE_S = 'odometry age [s]'
DISTANCE_TO_GOAL_M = 'distance to goal [m]'
COMPUTE_TIME_US = 'compute time per step [us]'
COMPUTE_TIME_MEAN_US = 'compute time mean [us]'
COMPUTE_TIME_MAX_US = 'compute time max [us]'
COMPUTE_CPU_TIME_US = 'compute CPU time per step [us]'
"""The last step's CPU time of the node's thread (the wall times above include preemption)."""
REJECTED_MESSAGES = 'rejected messages'
DUPLICATE_IDS = 'duplicate ids'
VELOCITY_JUMPS = 'velocity jumps'
TIME_JUMPS = 'time jumps'
STEPS = 'steps'
DECODED_BY_RCLPY = 'inputs decoded by rclpy'
"""Odometry and obstacle messages that ``wire`` could not read (handed to rclpy's decoder)."""
LAST_ERROR = 'last error'
REJECTED_PREFIX = 'rejected: '
"""``rejected: <reason>``: one key per rejection reason."""

NONE = 'none'
"""Value of ``GOAL_LOITER_CIRCLE`` (and ``ACTIVE_ZONE``) when there is none."""

NOT_AVAILABLE = 'n/a'
"""Value of a number that is not known."""

NO = 'no'
"""Value of ``TRAPPED`` when the vehicle is not trapped."""


def fmt(value: Optional[float], digits: int = 3) -> str:
    """Format a number with ``digits`` decimals, ``n/a`` when unknown or not finite."""
    if value is None or not math.isfinite(value):
        return NOT_AVAILABLE
    return f'{value:.{digits}f}'


def loiter_text(circle: Optional[Tuple[float, float, float, float]]) -> str:
    """Return the loiter beside a goal zone as text (centre, radius, sense), ``none`` without."""
    if circle is None:
        return NONE
    sense = 'counter-clockwise' if circle[3] > 0 else 'clockwise'
    return f'centre ({circle[0]:.1f}, {circle[1]:.1f}) m, radius {circle[2]:.1f} m, {sense}'


def status(state: str, out: Any, *, age_s: Optional[float], loitering: bool,
           last_error: str, trapped: Optional[str] = None) -> Tuple[int, str]:
    """Return (level, message) of a tick state and its output (None without setpoints).

    ``trapped``: why the vehicle has no way out (WARN), None when it has one.
    """
    if state == 'no_odom':
        return ERROR, 'no odometry received'
    if state == 'stale_odom':
        return ERROR, f'odometry stale ({fmt(age_s, 2)} s old)'
    if state == 'error':
        return ERROR, f'guidance step failed: {last_error or "bad clock"}'
    if state == 'no_goal':
        return OK, 'waiting for a goal'
    if state == 'goal_reached':
        return OK, 'goal reached'
    if trapped:
        return WARN, f'trapped: {trapped}'
    if out is not None and out.inside_zone:
        return WARN, 'inside a safety zone: radial escape'
    if out is not None and out.goal_in_zone:
        return WARN, 'goal inside a safety zone' + (': loitering beside it' if loitering else '')
    return OK, 'guiding'
