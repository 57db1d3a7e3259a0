"""
Quality metrics of one run: the result row of INTERFACE.md plus a few extras.

Pure Python + numpy, no rclpy. Inputs are time series in simulated seconds, world frame [m].

Row fields (INTERFACE.md "Run results"):
    scenario, method, reached, collision, min_clearance [m], path_length [m],
    max_abs_turn_rate [rad/s], mean_abs_turn_rate [rad/s], time_to_goal [s],
    steps, mean_step_us, p99_step_us
and the extras
    chatter_per_min   sign changes of the published turn-rate setpoint per minute of run
                      (setpoints with |r| < 1e-3 rad/s are ignored)
    near_misses       separate episodes with clearance under 5 m
    side_switches     changes of the side on which the vehicle passes an obstacle while within
                      3 zone radii of it; side = sign of cross(goal direction, vehicle->obstacle),
                      defined when that lateral offset exceeds the obstacle's smaller semi-axis
    duration          simulated time of the run [s]
and, from the offline runner (``flyability``, issue 18):
    max_abs_turn_rate_outside   peak |r| [rad/s] over the ticks with the vehicle outside every
                                safety zone (the flyability bound's domain; 0.0 if none)
    max_abs_yaw_rate            peak |yaw rate| [rad/s] of the simulated vehicle itself
    max_course_step             largest change [rad] of the course setpoint between two ticks
                                (a zone appearing or changing; what r leaves to the heading
                                feedback wrap(course - yaw))
and, from the offline runner (``VelocityAudit``, issue 17), the obstacle velocities the
guidance used against the true ones, once a simulated second for every obstacle in its memory
within ``AUDIT_RANGE_M`` of the vehicle whose centre is within ``AUDIT_MATCH_M`` of a true body:
    still_fast_share            share of the samples of bodies at rest whose speed exceeds
                                ``AUDIT_STILL_MPS`` (a velocity stretches a zone, eq. 6)
    still_speed_p95             95th percentile of those speeds [m/s]
    mover_velocity_error_p50    median |v - v_true| over the samples of moving bodies [m/s]
    (None without such samples)

``min_clearance`` is the smallest signed distance between the vehicle's position and any true
obstacle boundary (negative = inside), ``collision = min_clearance < vehicle_length / 2``.
Values that do not exist are ``None`` (JSON null), never NaN/inf: ``time_to_goal`` when the goal
was not reached, ``min_clearance`` without obstacles, the step timings without guidance ticks.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.sim.collision import signed_distances
from deepc_avoidance.sim.scenario import ObstacleSpec, Scenario
from deepc_avoidance.sim.world import nearest_obstacle
from deepc_avoidance.types import Obstacle
import numpy as np

NEAR_MISS_M = 5.0
"""Clearance below which an episode counts as a near miss [m]."""

TURN_RATE_DEADBAND_RADPS = 1e-3
"""Setpoints smaller than this do not count for chatter [rad/s]."""

SIDE_RANGE_ZONE_RADII = 3.0
"""Side switches are counted while within this many zone radii of an obstacle."""

SIDE_DEADBAND_M = 1.0
"""Lateral offsets below this, or below the obstacle's smaller semi-axis, define no side [m].

While the vehicle passes an obstacle the centre lies at least about its radius off the line to
the goal; offsets smaller than that (approach with the obstacle ahead, vehicle near the axis) say
nothing about the passing side."""


def clearance_series(scenario: Scenario, t_s: Sequence[float], x_m: Sequence[float],
                     y_m: Sequence[float]) -> np.ndarray:
    """Per-sample smallest signed distance to any true obstacle (+inf without obstacles)."""
    t = np.asarray(t_s, float)
    x = np.asarray(x_m, float)
    y = np.asarray(y_m, float)
    out = np.full(len(t), np.inf)
    # circles in closed form first (vectorised), ellipses exactly where they may be nearer
    for o in sorted(scenario.obstacles, key=lambda o: not o.is_circle):
        centre_dist = np.hypot(x - (o.x + o.vx * t), y - (o.y + o.vy * t))
        if o.is_circle:
            np.minimum(out, centre_dist - o.a, out=out)
            continue
        ks = np.nonzero(centre_dist - o.a < out)[0]
        if len(ks):
            d = signed_distances(o.a, o.b, o.x + o.vx * t[ks], o.y + o.vy * t[ks], o.yaw,
                                 x[ks], y[ks])
            out[ks] = np.where(d < out[ks], d, out[ks])
    return out


def path_length(x_m: Sequence[float], y_m: Sequence[float]) -> float:
    """Length of the polyline through the positions [m]."""
    if len(x_m) < 2:
        return 0.0
    return float(np.sum(np.hypot(np.diff(np.asarray(x_m, float)),
                                 np.diff(np.asarray(y_m, float)))))


def chatter_per_min(turn_rate_radps: Sequence[float], duration_s: float) -> float:
    """Sign changes of the turn-rate setpoint per minute (|r| < 1e-3 rad/s ignored)."""
    r = np.asarray([v for v in turn_rate_radps if math.isfinite(v)], float)
    signs = np.sign(r[np.abs(r) >= TURN_RATE_DEADBAND_RADPS])
    changes = int(np.count_nonzero(signs[1:] != signs[:-1])) if len(signs) > 1 else 0
    if duration_s <= 0.0:
        return 0.0
    return changes / (duration_s / 60.0)


def near_misses(clearance_m: Sequence[float], threshold_m: float = NEAR_MISS_M) -> int:
    """Count separate episodes with clearance below threshold_m."""
    below = np.asarray(clearance_m, float) < threshold_m
    if len(below) == 0:
        return 0
    return int(below[0]) + int(np.count_nonzero(below[1:] & ~below[:-1]))


def side_switches(scenario: Scenario, t_s: Sequence[float], x_m: Sequence[float],
                  y_m: Sequence[float], *, safety_factor: float = 2.0) -> int:
    """
    Count changes of passing side per obstacle while within 3 zone radii of it (summed).

    The side of obstacle o at a sample is sign(cross(g, p_o - p)) with g the unit direction
    from the vehicle to the goal; lateral offsets |cross| below max(1 m, the obstacle's smaller
    semi-axis) are ignored. The side memory of an obstacle is cleared when the vehicle leaves its
    neighbourhood. A mover that crosses the vehicle's track also changes sides (counted).
    """
    gx, gy = scenario.goal
    margin = safety_factor * scenario.vehicle.length
    total = 0
    t_a, x_a, y_a = (np.asarray(v, float) for v in (t_s, x_m, y_m))
    for o in scenario.obstacles:
        reach = SIDE_RANGE_ZONE_RADII * (o.a + margin)
        # Samples surely out of reach (1e-6 relative beyond it, far above rounding) only clear
        # the side memory; the exact test below runs on the others, in order.
        near = np.flatnonzero(~(np.hypot(o.x + o.vx * t_a - x_a, o.y + o.vy * t_a - y_a)
                                > reach * (1.0 + 1e-6))).tolist()
        last = 0
        previous = -1
        for k in near:
            if k != previous + 1:
                last = 0                       # a sample out of reach lies between
            previous = k
            t, x, y = t_s[k], x_m[k], y_m[k]
            ox, oy = o.x + o.vx * t, o.y + o.vy * t
            if math.hypot(ox - x, oy - y) > reach:
                last = 0
                continue
            dgx, dgy = gx - x, gy - y
            norm = math.hypot(dgx, dgy)
            if norm < 1e-9:
                continue
            lateral = (dgx * (oy - y) - dgy * (ox - x)) / norm
            if abs(lateral) < max(SIDE_DEADBAND_M, o.b):
                continue
            side = 1 if lateral > 0.0 else -1
            if last != 0 and side != last:
                total += 1
            last = side
    return total


def _finite_or_none(value: Optional[float]) -> Optional[float]:
    if value is None or not math.isfinite(value):
        return None
    return float(value)


def result_row(scenario: Scenario, method: str, *, t_s: Sequence[float],
               x_m: Sequence[float], y_m: Sequence[float],
               turn_rate_setpoints_radps: Sequence[float], reached: bool,
               time_to_goal_s: Optional[float], step_us: Sequence[float] = (),
               safety_factor: float = 2.0) -> Dict:
    """
    Compute the result row of one run (INTERFACE.md fields plus extras; see module docstring).

    :param scenario: the scenario run (true obstacles, vehicle length, goal).
    :param method: guidance method name.
    :param t_s, x_m, y_m: vehicle trajectory samples (simulated time, world frame).
    :param turn_rate_setpoints_radps: every published turn-rate setpoint.
    :param reached: the goal was reached (within goal tolerance).
    :param time_to_goal_s: simulated time of reaching the goal (None if not reached).
    :param step_us: compute time of each guidance tick [us].
    :param safety_factor: n of the safety zone (for the side-switch neighbourhood).

    :return: A JSON-ready dict (no NaN/inf).
    """
    t = list(t_s)
    clear = clearance_series(scenario, t, x_m, y_m)
    min_clear = float(np.min(clear)) if len(clear) else math.inf
    rates = np.asarray([v for v in turn_rate_setpoints_radps if math.isfinite(v)], float)
    steps = np.asarray([v for v in step_us if math.isfinite(v)], float)
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    collision = bool(math.isfinite(min_clear) and min_clear < scenario.vehicle.length / 2.0)
    return {
        'scenario': scenario.name,
        'method': method,
        'reached': bool(reached),
        'collision': collision,
        'min_clearance': _finite_or_none(min_clear),
        'path_length': path_length(x_m, y_m),
        'max_abs_turn_rate': float(np.max(np.abs(rates))) if len(rates) else 0.0,
        'mean_abs_turn_rate': float(np.mean(np.abs(rates))) if len(rates) else 0.0,
        'time_to_goal': _finite_or_none(time_to_goal_s) if reached else None,
        'steps': int(len(steps)) if len(steps) else int(len(rates)),
        'mean_step_us': float(np.mean(steps)) if len(steps) else None,
        'p99_step_us': float(np.percentile(steps, 99)) if len(steps) else None,
        'chatter_per_min': chatter_per_min(rates, duration),
        'near_misses': near_misses(clear),
        'side_switches': side_switches(scenario, t, x_m, y_m, safety_factor=safety_factor),
        'duration': duration,
    }


def flyability(turn_rate_radps: Sequence[float], inside_zone: Sequence[bool],
               course_rad: Sequence[float], yaw_rate_radps: Sequence[float]) -> Dict[str, float]:
    """Return the flyability fields of a run (module docstring), per tick and per sample.

    :param turn_rate_radps: the published turn-rate setpoints, one per tick.
    :param inside_zone: per tick, whether the vehicle was inside a safety zone.
    :param course_rad: the published course setpoints, one per tick.
    :param yaw_rate_radps: the vehicle's yaw rate per simulation sample.
    """
    r = np.abs(np.asarray(turn_rate_radps, float))
    out = ~np.asarray(inside_zone, bool)[:len(r)]
    r_out = r[:len(out)][out & np.isfinite(r[:len(out)])]
    yaw = np.abs(np.asarray(yaw_rate_radps, float))
    yaw = yaw[np.isfinite(yaw)]
    c = np.asarray(course_rad, float)
    steps = np.abs(np.angle(np.exp(1j * np.diff(c)))) if len(c) > 1 else np.zeros(0)
    steps = steps[np.isfinite(steps)]
    return {
        'max_abs_turn_rate_outside': float(np.max(r_out)) if len(r_out) else 0.0,
        'max_abs_yaw_rate': float(np.max(yaw)) if len(yaw) else 0.0,
        'max_course_step': float(np.max(steps)) if len(steps) else 0.0,
    }


def format_row(row: Dict) -> str:
    """One-line human summary of a result row."""
    def f(key: str, fmt: str) -> str:
        v = row.get(key)
        return 'n/a' if v is None else format(v, fmt)
    return (f"{row.get('scenario')} [{row.get('method')}]: "
            f"reached={row.get('reached')} collision={row.get('collision')} "
            f"min_clearance={f('min_clearance', '.1f')} m "
            f"path={f('path_length', '.1f')} m time={f('time_to_goal', '.1f')} s "
            f"max|r|={f('max_abs_turn_rate', '.4f')} mean|r|={f('mean_abs_turn_rate', '.4f')} "
            f"rad/s chatter={f('chatter_per_min', '.2f')}/min "
            f"side_switches={row.get('side_switches')} "
            f"step={f('mean_step_us', '.0f')}/{f('p99_step_us', '.0f')} us")


def trajectory_arrays(samples: List[Tuple[float, float, float]]
                      ) -> Tuple[List[float], List[float], List[float]]:
    """Split [(t, x, y), ...] into three lists."""
    if not samples:
        return [], [], []
    t, x, y = zip(*samples)
    return list(t), list(x), list(y)


AUDIT_RANGE_M = 150.0
"""Obstacles of the guidance's memory farther than this from the vehicle are not audited [m]
(the sonar's range: what the guidance acts on)."""

AUDIT_MATCH_M = 5.0
"""An obstacle belongs to the true body whose boundary is nearest its centre, when within this
[m] (a track's centre may lie off a body seen from one side; farther: a false track)."""

AUDIT_STILL_MPS = 0.3
"""A body at rest given a speed above this counts as made a mover [m/s] (the perception's
``STILL_MPS``)."""


class VelocityAudit:
    """
    The obstacle velocities the guidance uses, against the true bodies', once a second.

    The obstacle list has no velocity: the guidance estimates it from the positions of each
    identity (``tracking.ObstacleTracker``), and a body at rest whose published centre slides
    (a long rock seen part by part) is given one, which stretches its zone (eq. 6) along it.
    """

    def __init__(self, period_s: float = 1.0) -> None:
        """Start with no samples; ``observe`` samples every ``period_s`` [s]."""
        self.period_s = period_s
        self.next_s = 0.0
        self.still_speeds: List[float] = []
        self.mover_errors: List[float] = []

    def due(self, t_s: float) -> bool:
        """Tell whether a sample is due at ``t_s`` (and count it as taken)."""
        if t_s < self.next_s - 1e-9:
            return False
        self.next_s = t_s + self.period_s
        return True

    def observe(self, x_m: float, y_m: float, obstacles: Sequence[Obstacle],
                truth: Sequence[ObstacleSpec]) -> None:
        """Sample the obstacles near the vehicle at (x, y) against the true bodies now."""
        for ob in obstacles:
            if math.hypot(ob.x_m - x_m, ob.y_m - y_m) > AUDIT_RANGE_M:
                continue
            d, i = nearest_obstacle(truth, 0.0, ob.x_m, ob.y_m)     # truth is at now
            if not d <= AUDIT_MATCH_M:
                continue
            spec = truth[i]
            if spec.vx == 0.0 and spec.vy == 0.0:
                self.still_speeds.append(math.hypot(ob.vx_mps, ob.vy_mps))
            else:
                self.mover_errors.append(math.hypot(ob.vx_mps - spec.vx, ob.vy_mps - spec.vy))

    def fields(self) -> Dict[str, Optional[float]]:
        """Return the audit's figures for the result row, as the module docstring lists."""
        still = np.array(self.still_speeds)
        return {
            'still_fast_share': (float(np.mean(still > AUDIT_STILL_MPS)) if len(still)
                                 else None),
            'still_speed_p95': float(np.percentile(still, 95)) if len(still) else None,
            'mover_velocity_error_p50': (float(np.median(self.mover_errors))
                                         if self.mover_errors else None)}
