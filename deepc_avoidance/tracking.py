"""
Obstacle memory with RViz marker semantics and velocity estimation (no rclpy).

``ObstacleTracker`` turns a stream of ``MarkerUpdate`` values (see ``adapters``) into the tuple of
world-frame ``Obstacle`` values the guidance core works on:

* ADD/MODIFY inserts or updates an identity (``ns/id``), DELETE removes it, DELETEALL removes all.
  A publisher that sends DELETEALL followed by its complete list in every message (the common way
  to keep RViz free of stale markers) must get the same velocities as one that sends ADD only:
  DELETEALL therefore retires the tracks instead of destroying them. A retired track is not an
  obstacle any more (RViz semantics: an identity not re-added is gone), but an identity re-added
  within ``relist_window_s`` of its retirement (in the same message, or in the next list after
  a detection dropped out) continues its track with its history and velocity estimate.
* ``lifetime_s > 0``: the obstacle expires ``lifetime_s`` after it was last received;
  ``lifetime_s == 0``: it is kept until deleted or until it has not been refreshed for
  ``obstacle_memory_s`` (the sonar sees only a sector ahead, obstacles that leave its view must
  not be forgotten at once). Ages are measured on the caller's clock ``now_s`` (the node clock or
  bag time), so a replay is deterministic.
* Body-frame markers are placed in the world with the odometry pose nearest their stamp, taken
  from a short odometry history.
* The velocity over ground of each identity (v_obst of eq. 6) is the least-squares slope of its
  world positions: zero on the first sighting and until three detections span
  ``min_velocity_span_s``; a least-squares fit averages out position jitter instead of
  differencing two noisy detections. Two fits are made, over ``velocity_window_s`` (5 s) and
  over ``long_velocity_window_s`` (16 s), and the one with the smaller standard error of the
  slope is used (a rock or a steady mover: the long one; an obstacle that turned: the short
  one); the fit is shrunk toward zero by its significance (see :func:`line_fit`) so that jitter
  does not turn a rock into a moving obstacle. A third, recent fit over the last
  ``recent_velocity_window_s`` (2 s) recognises an obstacle that starts moving from rest
  (:func:`fit_velocity`). The fit functions are module-level: the perception tracks use the
  same estimator.
  A jump (a detection farther from the previous one than ``max_obstacle_speed_mps`` allows, plus
  ``JUMP_SLACK_M``, or a raw fit faster than that cap: an identity reused for another object, an
  outlier) is rejected as a velocity: the history restarts at the new position with zero
  velocity, and the event is counted.
* The position is the least-squares fit's position at the latest detection, with the shrunk
  velocity: mean + v (t_latest - mean t) over the window. A rock seen with position noise sigma
  then sits still within about sigma / sqrt(n) instead of jumping by sigma on every ping (its
  zone would be rebuilt and, next to another zone, merged and split again), and a mover seen
  exactly is placed exactly at its latest detection. Before a velocity is fitted (fewer than
  three detections) it is the latest detection. Nothing is extrapolated past the latest
  detection, so a static scene yields the same tuple on every step and the core's zone cache is
  not rebuilt.
"""

from __future__ import annotations

import bisect
from collections import Counter, deque
from dataclasses import dataclass, field
import math
from typing import Deque, Dict, List, Optional, Sequence, Tuple

from .adapters import body_to_world, BodyPose, MarkerUpdate, OdomSample
from .types import Obstacle, wrap_angle

MIN_VELOCITY_SAMPLES = 3
"""Detections needed before a velocity is estimated (two noisy detections say nothing)."""

VELOCITY_SIGNIFICANCE = 2.0
"""k: a fitted velocity is shrunk by |v|^2 / (|v|^2 + (k se)^2), se its standard error."""

JUMP_SLACK_M = 5.0
"""Position jitter allowed on top of max_obstacle_speed * dt between two detections [m]."""

STAMP_EPS_S = 1e-6
"""Two detections closer in time than this are the same sample [s]."""

RELIST_WINDOW_S = 2.0
"""Default: a track retired by DELETEALL continues if re-added within this long [s] (four
periods of a 2 Hz sonar: a detection lost in one list and back in a later one keeps its track)."""


RECENT_WINDOW_S = 2.0
"""Default window of the recent velocity fit [s] (an obstacle that starts to move)."""

MIN_RECENT_SAMPLES = 5
"""Detections the recent fit needs (3 degrees of freedom: its t penalty is then ~3.1)."""

MISFIT_RATIO = 9.0
"""The recent fit also replaces a longer one whose residual variance is this many times its
own: the longer line no longer fits (an obstacle that started to move under position noise,
where the long line's small standard error would otherwise keep it)."""

TIE_SE2 = 1e-12
"""[m^2/s^2] added to the penalised se^2 of the recent fit: exact detections of a steady
mover make every fit exact, and the established choice is then kept."""


@dataclass
class _Track:
    """Internal state of one identity."""

    key: str
    obstacle: Obstacle
    last_seen_s: float                 # receipt time of the last update, caller's clock [s]
    lifetime_s: float                  # 0 = keep until obstacle_memory_s without refresh [s]
    history: Deque[Tuple[float, float, float]] = field(default_factory=deque)  # (t, x, y)
    fit: Optional[Tuple[Tuple[float, float, float], Tuple[float, ...]]] = None
    """(fit parameters, ``fit_velocity`` result) of ``history`` as it is; None once it changed."""


class ObstacleTracker:
    """Obstacle memory: RViz marker semantics, expiry, body-frame placement, velocities."""

    def __init__(self, *, obstacle_memory_s: float = 60.0, velocity_window_s: float = 5.0,
                 long_velocity_window_s: float = 16.0, min_velocity_span_s: float = 0.9,
                 max_obstacle_speed_mps: float = 15.0,
                 odom_history_s: float = 10.0, max_odom_gap_s: float = 1.0,
                 max_history: int = 32, relist_window_s: float = RELIST_WINDOW_S,
                 recent_velocity_window_s: float = RECENT_WINDOW_S) -> None:
        """
        Create an empty tracker.

        :param obstacle_memory_s: forget a lifetime-0 obstacle not refreshed for this long [s].
        :param velocity_window_s: detections used for the short velocity fit [s].
        :param long_velocity_window_s: detections kept for the long velocity fit [s] (at most
            ``max_history`` of them; never fewer seconds than ``velocity_window_s``).
        :param min_velocity_span_s: the fit needs detections spanning at least this long [s].
        :param max_obstacle_speed_mps: faster fits are rejected as jumps [m/s].
        :param odom_history_s: odometry kept for placing body-frame markers [s].
        :param max_odom_gap_s: a body-frame marker farther than this in time from every odometry
            sample is rejected (``'no_odom_at_stamp'``) [s].
        :param max_history: most detections kept per identity.
        :param relist_window_s: a track retired by DELETEALL continues when its identity is
            re-added within this long [s]; 0 = only in the same message.
        :param recent_velocity_window_s: window of the recent fit that recognises an obstacle
            starting to move from rest [s]; 0 = off (see :func:`fit_velocity`).
        """
        self.obstacle_memory_s = float(obstacle_memory_s)
        self.velocity_window_s = float(velocity_window_s)
        self.long_velocity_window_s = float(long_velocity_window_s)
        self.min_velocity_span_s = float(min_velocity_span_s)
        self.max_obstacle_speed_mps = float(max_obstacle_speed_mps)
        self.odom_history_s = float(odom_history_s)
        self.max_odom_gap_s = float(max_odom_gap_s)
        self.max_history = max(2, int(max_history))
        self.relist_window_s = max(0.0, float(relist_window_s))
        self.recent_velocity_window_s = max(0.0, float(recent_velocity_window_s))
        self.counters: Counter = Counter()
        self._tracks: Dict[str, _Track] = {}
        self._retired: Dict[str, Tuple[float, _Track]] = {}   # key -> (retired at [s], track)
        self._odom_t: List[float] = []
        self._odom: List[OdomSample] = []
        self._cache: Optional[Tuple[Obstacle, ...]] = None
        self._last: Tuple[Obstacle, ...] = ()      # the tuple last returned by obstacles()

    # -- odometry history -------------------------------------------------------------------

    def push_odom(self, sample: OdomSample) -> None:
        """Record an odometry sample for placing body-frame markers (kept sorted by stamp)."""
        if self._odom_t and sample.stamp_s >= self._odom_t[-1]:
            self._odom_t.append(sample.stamp_s)
            self._odom.append(sample)
        else:
            index = bisect.bisect_right(self._odom_t, sample.stamp_s)
            self._odom_t.insert(index, sample.stamp_s)
            self._odom.insert(index, sample)
        horizon = self._odom_t[-1] - self.odom_history_s
        drop = bisect.bisect_left(self._odom_t, horizon)
        if drop > 0:
            del self._odom_t[:drop]
            del self._odom[:drop]

    def pose_at(self, stamp_s: float) -> Optional[BodyPose]:
        """
        Return the odometry pose (x, y, yaw) nearest ``stamp_s``, or None if none is close.

        ``stamp_s == 0`` means "latest" (RViz semantics for unstamped markers).
        """
        if not self._odom_t:
            return None
        if stamp_s == 0.0:
            sample = self._odom[-1]
        else:
            index = bisect.bisect_left(self._odom_t, stamp_s)
            candidates = [i for i in (index - 1, index) if 0 <= i < len(self._odom_t)]
            best = min(candidates, key=lambda i: abs(self._odom_t[i] - stamp_s))
            if abs(self._odom_t[best] - stamp_s) > self.max_odom_gap_s:
                return None
            sample = self._odom[best]
        return sample.x_m, sample.y_m, sample.yaw_rad

    # -- marker updates ---------------------------------------------------------------------

    def apply(self, updates: Sequence[MarkerUpdate], now_s: float) -> List[str]:
        """
        Apply the marker updates of one message in order (last duplicate wins).

        :param updates: the converted markers of one MarkerArray.
        :param now_s: receipt time on the caller's clock [s].

        :return: Reasons of the updates that could not be used (e.g. ``'no_odom_at_stamp'``).
        :return: Duplicate identities within the message are counted in ``counters`` under
        :return: ``'duplicate_id'``; velocity jumps under ``'velocity_jump'``.
        """
        rejected: List[str] = []
        seen = set()
        for update in updates:
            if update.action == 'deleteall':
                self._retire_all(now_s)
                seen.clear()
                continue
            if update.action == 'delete':
                self._retired.pop(update.key, None)
                if self._tracks.pop(update.key, None) is not None:
                    self._cache = None
                continue
            if update.key in seen:
                self.counters['duplicate_id'] += 1
            seen.add(update.key)
            reason = self._add(update, now_s)
            if reason:
                rejected.append(reason)
        return rejected

    def _retire_all(self, now_s: float) -> None:
        """DELETEALL: every live track leaves the obstacle list but may be re-added (relist)."""
        for key, track in self._tracks.items():
            self._retired[key] = (now_s, track)
        if self._tracks:
            self._tracks.clear()
            self._cache = None

    def _revive(self, key: str, now_s: float) -> Optional[_Track]:
        """Return the retired track of ``key`` if it was retired within the relist window."""
        entry = self._retired.pop(key, None)
        if entry is None or now_s - entry[0] > self.relist_window_s:
            return None
        self.counters['relisted'] += 1
        return entry[1]

    def _add(self, update: MarkerUpdate, now_s: float) -> Optional[str]:
        """Insert or update one identity; return a rejection reason or None."""
        stamp_s = update.stamp_s if update.stamp_s > 0.0 else now_s
        x_m, y_m, yaw = update.x_m, update.y_m, update.yaw_rad
        if update.frame == 'body':
            pose = self.pose_at(update.stamp_s)
            if pose is None:
                return 'no_odom_at_stamp'
            x_m, y_m = body_to_world(pose, x_m, y_m)
            yaw = wrap_angle(yaw + pose[2])
        track = self._tracks.get(update.key)
        if track is None and self._retired:
            track = self._revive(update.key, now_s)
            if track is not None:
                self._tracks[update.key] = track
                self._cache = None
        if track is not None and track.history and stamp_s < track.history[-1][0] - STAMP_EPS_S:
            return 'out_of_order'
        if track is None:
            track = _Track(update.key, Obstacle(update.key, x_m, y_m, update.a_m, update.b_m,
                                                yaw), now_s, update.lifetime_s)
            self._tracks[update.key] = track
            self._cache = None
        history = track.history
        if history:
            last_t, last_x, last_y = history[-1]
            allowed_m = self.max_obstacle_speed_mps * max(0.0, stamp_s - last_t) + JUMP_SLACK_M
            if math.hypot(x_m - last_x, y_m - last_y) > allowed_m:
                self.counters['velocity_jump'] += 1
                history.clear()
                track.fit = None
        if history and abs(stamp_s - history[-1][0]) <= STAMP_EPS_S:
            last_t, last_x, last_y = history[-1]
            if not (_same_bits(x_m, last_x) and _same_bits(y_m, last_y)):
                history[-1] = (last_t, x_m, y_m)
                track.fit = None
        else:
            history.append((stamp_s, x_m, y_m))
            track.fit = None
        keep_s = max(self.long_velocity_window_s, self.velocity_window_s)
        while len(history) > self.max_history or (
                len(history) > 2 and history[0][0] < stamp_s - keep_s):
            history.popleft()
            track.fit = None
        # A list re-sent with a held track's detection unchanged (same stamp and position, as
        # sonar_obstacles re-sends its tracks) leaves the history as it was: its fit is reused,
        # the same numbers as fitting it again.
        fit_params = (self.velocity_window_s, self.recent_velocity_window_s,
                      self.min_velocity_span_s)
        if track.fit is not None and track.fit[0] == fit_params:
            vx, vy, raw_speed, fit_x, fit_y = track.fit[1]
        else:
            fitted = self._velocity(history)
            track.fit = (fit_params, fitted)
            vx, vy, raw_speed, fit_x, fit_y = fitted
        if raw_speed > self.max_obstacle_speed_mps:
            self.counters['velocity_jump'] += 1
            history.clear()
            history.append((stamp_s, x_m, y_m))
            track.fit = None
            vx = vy = 0.0
        else:
            x_m, y_m = fit_x, fit_y
        obstacle = Obstacle(update.key, x_m, y_m, update.a_m, update.b_m, yaw, vx, vy)
        if obstacle != track.obstacle:
            track.obstacle = obstacle
            self._cache = None
        track.last_seen_s = now_s
        track.lifetime_s = update.lifetime_s
        return None

    def _velocity(self, history: Deque[Tuple[float, float, float]],
                  ) -> Tuple[float, float, float, float, float]:
        """Return (vx, vy, raw speed, x, y) of ``history`` (see :func:`fit_velocity`)."""
        return fit_velocity(history, velocity_window_s=self.velocity_window_s,
                            recent_window_s=self.recent_velocity_window_s,
                            min_span_s=self.min_velocity_span_s)

    # -- output -----------------------------------------------------------------------------

    def expire(self, now_s: float) -> None:
        """Drop obstacles whose lifetime or ``obstacle_memory_s`` has run out at ``now_s``."""
        expired = []
        for key, track in self._tracks.items():
            age_s = now_s - track.last_seen_s
            limit_s = track.lifetime_s if track.lifetime_s > 0.0 else self.obstacle_memory_s
            if age_s > limit_s:
                expired.append(key)
        for key in expired:
            del self._tracks[key]
            self.counters['expired'] += 1
        if expired:
            self._cache = None
        if self._retired:
            self._retired = {key: entry for key, entry in self._retired.items()
                             if now_s - entry[0] <= self.relist_window_s}

    def obstacles(self, now_s: float) -> Tuple[Obstacle, ...]:
        """
        Return the tracked obstacles at ``now_s`` (world frame), sorted by key.

        The same tuple object is returned as long as nothing changed (also when a DELETEALL
        and the re-added complete list left every obstacle as it was).
        """
        self.expire(now_s)
        if self._cache is None:
            fresh = tuple(self._tracks[key].obstacle for key in sorted(self._tracks))
            self._cache = fresh if fresh != self._last else self._last
            self._last = self._cache
        return self._cache

    def __len__(self) -> int:
        """Return the number of tracked identities."""
        return len(self._tracks)

    def clear(self) -> None:
        """Forget every obstacle and the odometry history (time jumped backwards)."""
        self._tracks.clear()
        self._retired.clear()
        self._odom_t.clear()
        self._odom.clear()
        self._cache = None


def _same_bits(a: float, b: float) -> bool:
    """Return True if the floats a and b are the same number, the sign of a zero included."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


# -- velocity fit (shared with the perception tracks) ----------------------------------------

History = Sequence[Tuple[float, float, float]]
"""Detections (t [s], x [m], y [m]) in time order, world frame."""

FitResult = Tuple[float, float, float, float, float, float, int, float]
"""(vx, vy [m/s] shrunk, raw speed [m/s], x, y [m] at the latest stamp, se^2 [m^2/s^2],
degrees of freedom, residual variance [m^2]) of one straight-line fit."""


def t_quantile_975(dof: int) -> float:
    """
    Return (approximately) the 97.5 % quantile of Student's t with ``dof`` degrees of freedom.

    1.96 + 2.5 / dof + 3 / dof^2: within 0.1 of the exact value for dof >= 3 (3.12 vs 3.18 at
    3, 2.11 vs 2.10 at 18); it penalises fits whose residual scatter rests on few detections.
    """
    dof = max(1, int(dof))
    return 1.96 + 2.5 / dof + 3.0 / (dof * dof)


def line_fit(history: History, min_span_s: float,
             significance: float = VELOCITY_SIGNIFICANCE) -> Optional[FitResult]:
    """
    Fit a straight line to ``history``; return a :data:`FitResult` or None.

    None with fewer than ``MIN_VELOCITY_SAMPLES`` detections or a span below ``min_span_s``.
    The fitted velocity v is multiplied by |v|^2 / (|v|^2 + (k se)^2), se = standard error of
    the slope from the fit residuals, k = ``significance``: a velocity well above its noise
    passes unchanged (exact detections: factor 1), a velocity made of position jitter shrinks
    toward zero, and the estimate stays continuous (no threshold to flicker across). The
    position [m] is the fit at the latest stamp with that velocity.
    """
    n = len(history)
    if n < MIN_VELOCITY_SAMPLES or history[-1][0] - history[0][0] < min_span_s:
        return None
    t0 = history[-1][0]
    sum_t = sum_x = sum_y = 0.0                 # in history order, as sum() adds them
    for t, x, y in history:
        sum_t += t - t0
        sum_x += x
        sum_y += y
    mean_t, mean_x, mean_y = sum_t / n, sum_x / n, sum_y / n
    stt = sxt = syt = 0.0
    for t, x, y in history:
        dt = t - t0 - mean_t
        stt += dt * dt
        sxt += dt * (x - mean_x)
        syt += dt * (y - mean_y)
    if not stt > 0.0:
        return None
    vx, vy = sxt / stt, syt / stt
    ssr = 0.0                                   # residual sum of squares, both axes [m^2]
    for t, x, y in history:
        dt = t - t0 - mean_t
        ex = x - mean_x - vx * dt
        ey = y - mean_y - vy * dt
        ssr += ex * ex + ey * ey
    se2 = ssr / (n - 2) / stt                   # squared standard error of |v| [m^2/s^2]
    speed2 = vx * vx + vy * vy
    raw_speed = math.sqrt(speed2)
    noise2 = significance ** 2 * se2
    if not speed2 + noise2 > 0.0:
        return (0.0, 0.0, 0.0, mean_x, mean_y, 0.0, n - 2, 0.0)
    factor = speed2 / (speed2 + noise2)
    vx, vy = factor * vx, factor * vy
    x, y = mean_x - vx * mean_t, mean_y - vy * mean_t     # the fit at the latest stamp
    if not all(math.isfinite(v) for v in (vx, vy, raw_speed, x, y, se2)):
        return None
    return vx, vy, raw_speed, x, y, se2, n - 2, ssr / (n - 2)


def fit_velocity(history: History, *, velocity_window_s: float = 5.0,
                 recent_window_s: float = RECENT_WINDOW_S, min_span_s: float = 0.9,
                 ) -> Tuple[float, float, float, float, float]:
    """
    Return (vx, vy, raw speed, x, y): the shrunk least-squares velocity [m/s] and position [m].

    Straight-line fits (:func:`line_fit`) are made over the detections of the last
    ``velocity_window_s`` (short) and over the whole ``history`` (long; the caller keeps up to
    its long window). The one whose slope has the smaller standard error is used: for a rock or
    a steady mover the long fit averages out several times more jitter; for an obstacle that
    turned the straight line no longer fits the long history, its residuals grow and the short
    fit wins. (With a 1 m sonar the 5 s fit alone gave a rock 0.3 m/s now and then, enough to
    stretch its zone over a vehicle passing on the boundary.)

    A third, recent fit over the last ``recent_window_s`` (at least ``MIN_RECENT_SAMPLES``
    detections) recognises an obstacle that starts to move from rest: the 5 s line through 2 s
    of rest and 2 s of motion halves the speed, the recent line does not. It replaces the chosen
    fit when its half confidence interval t(dof) se is smaller (t = Student's 97.5 %
    quantile, :func:`t_quantile_975`) or the chosen line's residual variance is
    ``MISFIT_RATIO`` times the recent one's (the longer line does not fit the motion any more);
    it is shrunk with k = t(dof): a short fit whose
    residual scatter happens to be small on few detections neither wins nor passes unshrunk,
    so jitter on a rock does not become a velocity. ``recent_window_s`` = 0 disables it.

    :param history: detections (t, x, y), time order, at least one.
    :return: The velocity, the raw (unshrunk) speed of the chosen fit, and the position; zero
        velocity and the latest detection when no fit is possible.
    """
    latest = (0.0, 0.0, 0.0, history[-1][1], history[-1][2])
    t_latest = history[-1][0]
    points = list(history)
    start = 0
    while start < len(points) - 1 and points[start][0] < t_latest - velocity_window_s:
        start += 1
    best = line_fit(points[start:], min_span_s)
    if start > 0:
        long_fit = line_fit(points, min_span_s)
        if long_fit is not None and (best is None or long_fit[5] < best[5]):
            best = long_fit
    if recent_window_s > 0.0:
        recent_start = start
        while (recent_start < len(points) - 1
               and points[recent_start][0] < t_latest - recent_window_s - STAMP_EPS_S):
            recent_start += 1
        if len(points) - recent_start >= MIN_RECENT_SAMPLES and recent_start > start:
            dof = len(points) - recent_start - 2
            k = t_quantile_975(dof)
            recent = line_fit(points[recent_start:], 0.0, significance=k)
            if recent is not None and (
                    best is None or k * k * recent[5] + TIE_SE2
                    < t_quantile_975(best[6]) ** 2 * best[5]
                    or best[7] > MISFIT_RATIO * recent[7] + TIE_SE2):
                best = recent
    return latest if best is None else best[:5]
