"""
The fixed-rate guidance step shared by guidance_node, replay and the tests (no rclpy).

``GuidanceSession`` owns the state between two ticks: the latest odometry (and a short history for
body-frame obstacles), the obstacle memory (``ObstacleTracker``), the sea current, the goal and the
guidance core. Inputs arrive either as messages (``on_*``: duck-typed rclpy or rosbags objects,
validated by ``adapters``) or as plain values (``push_*``: the offline simulator and benchmark).
``tick(now_s)`` runs one guidance step on the LATEST odometry sample and says why it did not when
it cannot ('no_odom', 'stale_odom', 'no_goal', 'goal_reached', 'error').

Time is whatever the caller says it is (``now_s``: the node clock, sim time or bag time); nothing
here reads the wall clock, so a replay of the same inputs is bit-exact. The compute time per step
is measured only with an injected ``clock`` and never influences the output.

Time jumping backwards (``now_s`` or odometry stamps going back by more than ``time_jump_s``: bag
loop, simulator restart) clears the obstacle memory, the odometry history, the goal-reached latch
and the core's side memory, is counted, and guidance carries on with the new inputs.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass
import math
from typing import Any, Callable, Deque, Dict, Iterable, List, Optional, Tuple

from . import diagnostics as D
from .adapters import (current_from_msg, CurrentSample, goal_from_msg,
                       GoalSample, marker_updates_from_msg, MarkerUpdate, odom_from_msg,
                       OdomSample, Rejected)
from .guidance import Guidance
from .params import MAX_CURVATURE_RADIUS_M, SessionParams  # noqa: F401 - re-exported
from .tracking import ObstacleTracker
from .types import (GuidanceOutput, GuidanceParams, Obstacle, SafetyZone,
                    VehicleState, wrap_angle)

STATES = ('ok', 'no_odom', 'stale_odom', 'no_goal', 'goal_reached', 'error')
"""States of ``TickResult.state``."""

OK, WARN, ERROR = D.OK, D.WARN, D.ERROR
"""Diagnostic levels (diagnostic_msgs/DiagnosticStatus OK, WARN, ERROR)."""

NEW_GOAL_EPS_M = 1e-3
"""A goal farther than this from the current one is a new goal (restarts guidance) [m]."""

RECENT_REJECTION_S = 5.0
"""Diagnostics WARN for this long after a rejected input [s]."""

IGNORED_REASONS = frozenset({'unsupported_type'})
"""Rejections that are counted but do not make the diagnostics WARN."""


@dataclass(frozen=True)
class TickResult:
    """
    Result of one guidance tick.

    :ivar output: the guidance step, or None when no setpoint is due (see ``state``).
    :ivar state: one of ``STATES``.
    :ivar odom_stamp_s: stamp of the odometry sample the step was computed for [s] (None without
        odometry).
    """

    output: Optional[GuidanceOutput]
    state: str
    odom_stamp_s: Optional[float]


def cmd_vel_turn_rate(course_rad: float, yaw_rad: float, turn_rate_radps: float,
                      heading_gain_per_s: float, max_turn_rate_radps: float) -> float:
    """
    Return ``clamp(heading_gain * wrap(course - yaw) + turn_rate, +-max_turn_rate)`` [rad/s].

    The angular velocity of ``guidance/cmd_vel``: heading feedback plus the reference turning rate
    as feed-forward. Non-finite inputs give 0.
    """
    value = heading_gain_per_s * wrap_angle(course_rad - yaw_rad) + turn_rate_radps
    if not math.isfinite(value):
        return 0.0
    return max(-max_turn_rate_radps, min(max_turn_rate_radps, value))


def _output_finite(out: GuidanceOutput) -> bool:
    """Return True if every number of ``out`` is finite."""
    values = (out.gradient_xy[0], out.gradient_xy[1], out.course_rad, out.turn_rate_radps,
              out.turn_rate_raw_radps, out.distance_to_goal_m)
    return all(math.isfinite(v) for v in values)


class GuidanceSession:
    """Odometry, obstacle memory, current, goal and guidance core between two fixed-rate ticks."""

    def __init__(self, params: Optional[SessionParams] = None, *,
                 clock: Optional[Callable[[], float]] = None,
                 core_factory: Optional[Callable[[GuidanceParams], Any]] = None,
                 cpu_clock: Optional[Callable[[], float]] = None) -> None:
        """
        Create a session.

        :param params: session parameters (defaults of ``SessionParams``).
        :param clock: monotonic clock [s] used ONLY to measure the compute time per step (e.g.
            ``time.perf_counter``); None = not measured.
        :param core_factory: builds the guidance core from ``GuidanceParams`` (default
            ``deepc_avoidance.guidance.Guidance``).
        :param cpu_clock: CPU-time clock of the calling thread [s] (e.g. ``time.thread_time``)
            for the CPU time per step, which a loaded machine's scheduling does not inflate;
            None = not measured.

        :raises ValueError: when ``params`` violates a rule of ``SessionParams.problems``.
        """
        self.params = params if params is not None else SessionParams()
        problems = self.params.problems()
        if problems:
            raise ValueError('; '.join(problems))
        self._clock = clock
        self._cpu_clock = cpu_clock
        self._core_factory = core_factory or Guidance
        self.core = self._core_factory(self.params.guidance)
        self.tracker = self._make_tracker(self.params)
        self.rejected: Counter = Counter()
        self.counters: Counter = Counter()
        self.odom: Optional[OdomSample] = None
        self.current: Optional[CurrentSample] = None
        self.goal: Optional[GoalSample] = None
        self.goal_reached = False
        self.obstacles: Tuple[Obstacle, ...] = ()
        self.last_output: Optional[GuidanceOutput] = None
        self.last_state = 'no_odom'
        self.last_error = ''
        self._last_now_s: Optional[float] = None
        self._last_reject_s: Optional[float] = None
        self._last_reject_reason = ''
        self._compute_us: Deque[float] = deque(maxlen=100)
        self._compute_cpu_us: Optional[float] = None

    @staticmethod
    def _make_tracker(params: SessionParams) -> ObstacleTracker:
        return ObstacleTracker(obstacle_memory_s=params.obstacle_memory_s,
                               velocity_window_s=params.velocity_window_s,
                               max_obstacle_speed_mps=params.max_obstacle_speed_mps,
                               max_odom_gap_s=max(1.0, params.odom_timeout_s))

    # -- parameters -------------------------------------------------------------------------

    def set_params(self, params: SessionParams) -> None:
        """
        Use new parameters from the next tick on (the obstacle memory is kept).

        :raises ValueError: when ``params`` violates a rule (the old parameters are kept).
        """
        problems = params.problems()
        if problems:
            raise ValueError('; '.join(problems))
        old = self.params
        self.params = params
        if params.guidance != old.guidance:
            self.core.set_params(params.guidance)
        self.tracker.obstacle_memory_s = params.obstacle_memory_s
        self.tracker.velocity_window_s = params.velocity_window_s
        self.tracker.max_obstacle_speed_mps = params.max_obstacle_speed_mps
        self.tracker.max_odom_gap_s = max(1.0, params.odom_timeout_s)

    # -- bookkeeping ------------------------------------------------------------------------

    def reject(self, reason: str, now_s: Optional[float] = None) -> None:
        """
        Count a rejected input (message or marker) by reason.

        Diagnostics WARN for ``RECENT_REJECTION_S`` after it, except for ``IGNORED_REASONS``
        (markers of other types are ignored by contract: counted, not a fault).
        """
        self.rejected[reason] += 1
        if reason in IGNORED_REASONS:
            return
        self._last_reject_reason = reason
        if now_s is not None and math.isfinite(now_s):
            self._last_reject_s = now_s

    def _clock_ok(self, now_s: float) -> bool:
        """Check the caller's clock; handle a backward jump. False for a non-finite clock."""
        if not math.isfinite(now_s):
            self.reject('bad_clock')
            return False
        if self._last_now_s is not None and now_s < self._last_now_s - self.params.time_jump_s:
            self.time_jump()
        self._last_now_s = now_s
        return True

    def time_jump(self) -> None:
        """Clear everything that depends on time (bag loop, simulator restart) and count it."""
        self.counters['time_jump'] += 1
        self.tracker.clear()
        self.odom = None
        self.obstacles = ()
        self.goal_reached = False
        self.last_output = None
        self.core.reset()

    def _future(self, stamp_s: float, now_s: float) -> bool:
        """Return True (and count) if ``stamp_s`` lies too far ahead of ``now_s``."""
        if stamp_s > now_s + self.params.max_future_s:
            self.reject('stamp_in_future', now_s)
            return True
        return False

    def _body_pose(self) -> Optional[Tuple[float, float, float]]:
        if self.odom is None:
            return None
        return self.odom.x_m, self.odom.y_m, self.odom.yaw_rad

    # -- plain values -----------------------------------------------------------------------

    def _bad_values(self, values: Tuple[float, ...], now_s: float) -> bool:
        """Return True (and count ``'nan'``) if a plain input value is not finite."""
        if all(math.isfinite(v) for v in values):
            return False
        self.reject('nan', now_s)
        return True

    def push_odom(self, sample: OdomSample, now_s: float) -> bool:
        """Take an odometry sample; return False if it was rejected (and counted)."""
        if not self._clock_ok(now_s) or self._bad_values(
                (sample.stamp_s, sample.x_m, sample.y_m, sample.yaw_rad, sample.vx_mps,
                 sample.vy_mps), now_s) or self._future(sample.stamp_s, now_s):
            return False
        if self.odom is not None and sample.stamp_s < self.odom.stamp_s:
            fresh = now_s - sample.stamp_s <= self.params.odom_timeout_s
            if sample.stamp_s < self.odom.stamp_s - self.params.time_jump_s and fresh:
                # Fresh on the caller's clock yet far behind the latest: the source restarted.
                self.time_jump()
            elif sample.stamp_s < self.odom.stamp_s - self.params.time_jump_s:
                self.reject('stamp_too_old', now_s)
                return False
            else:
                self.reject('out_of_order', now_s)
                self.tracker.push_odom(sample)
                return False
        self.tracker.push_odom(sample)
        self.odom = sample
        return True

    def push_markers(self, updates: Iterable[MarkerUpdate], now_s: float) -> List[str]:
        """Apply the obstacle markers of one message; return the reasons of rejected markers."""
        if not self._clock_ok(now_s):
            return ['bad_clock']
        good: List[MarkerUpdate] = []
        reasons: List[str] = []
        for update in updates:
            if self._bad_values((update.stamp_s, update.x_m, update.y_m, update.yaw_rad,
                                 update.a_m, update.b_m, update.lifetime_s), now_s):
                reasons.append('nan')
            elif update.action == 'add' and not (0.0 < update.a_m and 0.0 < update.b_m):
                reasons.append('bad_size')
                self.reject('bad_size', now_s)
            elif self._future(update.stamp_s, now_s):
                reasons.append('stamp_in_future')
            elif update.action == 'add' and 0.0 < update.stamp_s < (
                    now_s - self.params.obstacle_memory_s):
                reasons.append('stamp_too_old')
                self.reject('stamp_too_old', now_s)
            else:
                good.append(update)
        for reason in self.tracker.apply(good, now_s):
            reasons.append(reason)
            self.reject(reason, now_s)
        return reasons

    def push_current(self, sample: CurrentSample, now_s: float) -> bool:
        """Take a sea-current estimate; return False if it was rejected (and counted)."""
        if not self._clock_ok(now_s) or self._bad_values(
                (sample.stamp_s, sample.vx_mps, sample.vy_mps), now_s) or self._future(
                sample.stamp_s, now_s):
            return False
        self.current = sample
        return True

    def push_goal(self, sample: GoalSample, now_s: float) -> bool:
        """Take a goal; a goal that differs from the current one restarts guidance."""
        if not self._clock_ok(now_s) or self._bad_values(
                (sample.stamp_s, sample.x_m, sample.y_m), now_s) or self._future(
                sample.stamp_s, now_s):
            return False
        if self.goal is None or math.hypot(sample.x_m - self.goal.x_m,
                                           sample.y_m - self.goal.y_m) > NEW_GOAL_EPS_M:
            self.goal_reached = False
            self.core.reset()
            self.counters['goals'] += 1
        self.goal = sample
        return True

    # -- messages ---------------------------------------------------------------------------

    def _convert(self, convert: Callable[[], Any], now_s: float) -> Any:
        """Run an adapter; count a rejection (never raise) and return None on failure."""
        try:
            return convert()
        except Rejected as exc:
            self.reject(exc.reason, now_s)
        except Exception:  # noqa: B902 - a malformed duck-typed message must not crash anything
            self.reject('malformed', now_s)
        return None

    def on_odom(self, msg: Any, now_s: float) -> bool:
        """Take a nav_msgs/Odometry (duck-typed)."""
        p = self.params
        sample = self._convert(lambda: odom_from_msg(msg, p.world_frame, p.base_frame), now_s)
        return sample is not None and self.push_odom(sample, now_s)

    def on_obstacles(self, msg: Any, now_s: float) -> List[str]:
        """Take a visualization_msgs/MarkerArray (duck-typed); return the marker rejections."""
        p = self.params
        result = self._convert(lambda: marker_updates_from_msg(
            msg, p.world_frame, p.base_frame, p.max_markers), now_s)
        if result is None:
            return ['malformed']
        updates, reasons = result
        for reason in reasons:
            self.reject(reason, now_s)
        return reasons + self.push_markers(updates, now_s)

    def on_current(self, msg: Any, now_s: float) -> bool:
        """Take a geometry_msgs/TwistStamped sea-current estimate (duck-typed)."""
        p = self.params
        sample = self._convert(lambda: current_from_msg(
            msg, p.world_frame, p.base_frame, self._body_pose()), now_s)
        return sample is not None and self.push_current(sample, now_s)

    def on_goal(self, msg: Any, now_s: float) -> bool:
        """Take a geometry_msgs/PoseStamped goal (duck-typed)."""
        p = self.params
        sample = self._convert(lambda: goal_from_msg(
            msg, p.world_frame, p.base_frame, self._body_pose()), now_s)
        return sample is not None and self.push_goal(sample, now_s)

    # -- the fixed-rate step ----------------------------------------------------------------

    def observe(self, now_s: float) -> None:
        """Bring the obstacle list up to ``now_s`` without a guidance step (no output)."""
        if math.isfinite(now_s):
            self.obstacles = self.tracker.obstacles(now_s)

    def tick(self, now_s: float) -> TickResult:
        """Run one guidance step at ``now_s`` on the latest odometry sample."""
        result = self._tick(float(now_s))
        self.last_state = result.state
        self.last_output = result.output
        return result

    def _tick(self, now_s: float) -> TickResult:
        if not self._clock_ok(now_s):
            return TickResult(None, 'error', None)
        self.obstacles = self.tracker.obstacles(now_s)
        odom = self.odom
        if odom is None:
            return TickResult(None, 'no_odom', None)
        if now_s - odom.stamp_s > self.params.odom_timeout_s:
            return TickResult(None, 'stale_odom', odom.stamp_s)
        goal = self.goal
        if goal is None:
            return TickResult(None, 'no_goal', odom.stamp_s)
        if self.goal_reached:
            return TickResult(None, 'goal_reached', odom.stamp_s)
        if math.hypot(goal.x_m - odom.x_m, goal.y_m - odom.y_m) <= self.params.goal_tolerance_m:
            self.goal_reached = True
            self.counters['goals_reached'] += 1
            self.core.reset()
            return TickResult(None, 'goal_reached', odom.stamp_s)
        current = self.current
        current_xy = (current.vx_mps, current.vy_mps) if current is not None else (0.0, 0.0)
        state = VehicleState(odom.x_m, odom.y_m, odom.yaw_rad, odom.vx_mps, odom.vy_mps)
        start_s = self._clock() if self._clock is not None else 0.0
        start_cpu_s = self._cpu_clock() if self._cpu_clock is not None else 0.0
        try:
            self.core.set_world(self.obstacles, current_xy=current_xy)
            output = self.core.step(state, (goal.x_m, goal.y_m))
        except Exception as exc:  # noqa: B902 - a core failure must not stop the node
            self.counters['core_error'] += 1
            self.last_error = f'{type(exc).__name__}: {exc}'[:200]
            return TickResult(None, 'error', odom.stamp_s)
        if self._clock is not None:
            self._compute_us.append(max(0.0, (self._clock() - start_s) * 1e6))
        if self._cpu_clock is not None:
            self._compute_cpu_us = max(0.0, (self._cpu_clock() - start_cpu_s) * 1e6)
        if not _output_finite(output):
            self.counters['nonfinite_output'] += 1
            self.last_error = 'core returned a non-finite value'
            return TickResult(None, 'error', odom.stamp_s)
        self.counters['steps'] += 1
        return TickResult(output, 'ok', odom.stamp_s)

    # -- views ------------------------------------------------------------------------------

    @property
    def zones(self) -> Tuple[SafetyZone, ...]:
        """Safety zones of the last step (after deformation, shaping and merging)."""
        return tuple(self.core.zones)

    def odom_age_s(self, now_s: float) -> Optional[float]:
        """Age of the latest odometry on the caller's clock [s], None without odometry."""
        return None if self.odom is None else now_s - self.odom.stamp_s

    def distance_to_goal_m(self) -> Optional[float]:
        """Distance from the latest odometry position to the goal [m], None if unknown."""
        if self.odom is None or self.goal is None:
            return None
        return math.hypot(self.goal.x_m - self.odom.x_m, self.goal.y_m - self.odom.y_m)

    def compute_time_us(self) -> Tuple[Optional[float], Optional[float], Optional[float]]:
        """(last, mean, max) compute time of the recent steps [us]; None when not measured."""
        if not self._compute_us:
            return None, None, None
        values = list(self._compute_us)
        return values[-1], sum(values) / len(values), max(values)

    def diagnostics(self, now_s: float) -> Tuple[int, str, Dict[str, str]]:
        """Return (level 0/1/2, message, key/values) describing the session at ``now_s``."""
        state = self.last_state
        out = self.last_output
        age = self.odom_age_s(now_s)
        values = self._diagnostic_values(state, out, age)
        level, message = D.status(state, out, age_s=age,
                                  loitering=values[D.GOAL_LOITER_CIRCLE] != D.NONE,
                                  last_error=self.last_error,
                                  trapped=getattr(self.core, 'trapped', None)
                                  if state == 'ok' else None)
        if (level == OK and self._last_reject_s is not None
                and 0.0 <= now_s - self._last_reject_s < RECENT_REJECTION_S):
            level = WARN
            message = f'{message}; rejected input ({self._last_reject_reason})'
        return level, message, values

    def _diagnostic_values(self, state: str, out: Optional[GuidanceOutput],
                           age_s: Optional[float]) -> Dict[str, str]:
        """Return the key/values of the diagnostics (keys: ``deepc_avoidance.diagnostics``)."""
        zones = self.zones if state == 'ok' else ()
        last_us, mean_us, max_us = self.compute_time_us()
        values: Dict[str, str] = {
            D.STATE: state,
            D.METHOD: self.params.guidance.method,
            D.OBSTACLES_TRACKED: str(len(self.obstacles)),
            D.ZONES: str(len(zones)),
            D.MERGED_ZONES: str(sum(1 for z in zones if z.merged)),
            D.OPENED_MERGED_ZONES: str(len(getattr(self.core, 'open_zones', ())))
            if state == 'ok' else '0',
            D.ACTIVE_SECTOR: str(out.sector) if out is not None else D.NOT_AVAILABLE,
            D.ACTIVE_ZONE: (out.active_zone or D.NONE) if out is not None else D.NOT_AVAILABLE,
            D.INSIDE_SAFETY_ZONE: str(bool(out and out.inside_zone)).lower(),
            D.GOAL_IN_ZONE: str(bool(out and out.goal_in_zone)).lower(),
            D.GOAL_LOITER_CIRCLE: D.loiter_text(getattr(self.core, 'loiter_circle', None))
            if state == 'ok' else D.NONE,
            D.TRAPPED: (getattr(self.core, 'trapped', None) or D.NO) if state == 'ok' else D.NO,
            D.DEAD_ENDS: str(len(getattr(self.core, 'dead_ends', ()))),
            D.ODOMETRY_AGE_S: D.fmt(age_s),
            D.DISTANCE_TO_GOAL_M: D.fmt(self.distance_to_goal_m(), 2),
            D.COMPUTE_TIME_US: D.fmt(last_us, 1),
            D.COMPUTE_TIME_MEAN_US: D.fmt(mean_us, 1),
            D.COMPUTE_TIME_MAX_US: D.fmt(max_us, 1),
            D.COMPUTE_CPU_TIME_US: D.fmt(self._compute_cpu_us, 1),
            D.REJECTED_MESSAGES: str(sum(self.rejected.values())),
            D.DUPLICATE_IDS: str(self.tracker.counters['duplicate_id']),
            D.VELOCITY_JUMPS: str(self.tracker.counters['velocity_jump']),
            D.TIME_JUMPS: str(self.counters['time_jump']),
            D.STEPS: str(self.counters['steps']),
            D.DECODED_BY_RCLPY: str(self.counters['decoded_by_rclpy']),
        }
        for reason in sorted(self.rejected):
            values[f'{D.REJECTED_PREFIX}{reason}'] = str(self.rejected[reason])
        if self.last_error:
            values[D.LAST_ERROR] = self.last_error
        return values
