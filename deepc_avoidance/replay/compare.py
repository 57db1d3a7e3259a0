"""
``replay --compare``: the replay against the ``guidance/*`` topics recorded in the bag.

The node's timer phase and the arrival order of its messages differ from the recorder's, so
the comparison is not made on the fixed-rate ticks: a second pass ticks once per recorded
``guidance/gradient`` message, on exactly the odometry sample named by its ``header.stamp``
(odometry recorded after that sample is held back until the tick) and with the other inputs as
of the recorded message's stamp. The recorded ``course``, ``turn_rate`` and ``cmd_vel`` of the
same node tick are paired with it by nearest log time (``replay/pairing.py``).
"""

from __future__ import annotations

import bisect
from collections import Counter
import copy
from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Optional, Tuple

from deepc_avoidance.bag import BagError, BagMessage, BagReader, INPUT_ROLES
from deepc_avoidance.params import SessionParams
from deepc_avoidance.progress import bar, ProgressFactory
from deepc_avoidance.replay.inputs import feed, OdomStamps, stamp_of
from deepc_avoidance.replay.pairing import Recorded, recorded_ticks
from deepc_avoidance.session import cmd_vel_turn_rate, GuidanceSession
from deepc_avoidance.types import wrap_angle

DEFAULT_TOLERANCE = 1e-6
"""Default ``--tolerance``: rad for course and gradient direction, rad/s for rates."""


@dataclass
class Deviation:
    """
    Worst deviation of one output channel.

    :ivar value: |replayed - recorded| (rad or rad/s; for ``gradient`` the angle [rad]).
    :ivar log_ns: log time of the recorded message [ns].
    :ivar odom_stamp_ns: stamp of the odometry sample [ns].
    :ivar replayed, recorded: the two values there.
    """

    value: float = 0.0
    log_ns: int = 0
    odom_stamp_ns: int = 0
    replayed: float = 0.0
    recorded: float = 0.0
    count: int = 0


@dataclass
class CompareResult:
    """
    Replayed setpoints against the recorded ones.

    :ivar recorded: recorded ``guidance/gradient`` messages.
    :ivar matched: those replayed (for exactly their odometry sample).
    :ivar unmatched: those whose odometry sample is not in the bag (skipped).
    :ivar before_inputs: those recorded before the bag holds the goal the node evidently had
        (skipped: the recorder started late).
    :ivar missing: those for which the replay gave no setpoint although it had the inputs,
        by tick state (a failure).
    :ivar reordered: matched only when the node is taken to have received inputs stamped up to
        ``window_s`` after the odometry sample as well.
    :ivar worst: channel -> worst deviation.
    :ivar tolerance: the tolerance applied.
    :ivar window_s: the arrival-order window [s].
    """

    recorded: int = 0
    matched: int = 0
    unmatched: int = 0
    before_inputs: int = 0
    missing: Counter = field(default_factory=Counter)
    reordered: int = 0
    worst: Dict[str, Deviation] = field(default_factory=dict)
    tolerance: float = DEFAULT_TOLERANCE
    window_s: float = 0.0
    start_ns: int = 0

    @property
    def passed(self) -> bool:
        """Return True when at least half was compared, within tolerance, nothing missing."""
        return (self.matched > 0 and 2 * self.matched >= self.recorded and not self.missing
                and all(d.value <= self.tolerance for d in self.worst.values()))

    def describe(self) -> str:
        """Return the human verdict (a few lines)."""
        parts = [f'compare: {self.recorded} recorded setpoints, {self.matched} replayed for the '
                 f'same odometry sample']
        if self.reordered:
            parts.append(f'{self.reordered} of them with inputs stamped up to '
                         f'{self.window_s * 1e3:g} ms after the odometry sample')
        if self.unmatched:
            parts.append(f'{self.unmatched} skipped (their odometry sample is not in the bag)')
        if self.before_inputs:
            parts.append(f'{self.before_inputs} skipped (recorded before the bag holds a goal)')
        if self.missing:
            parts.append('NO replayed setpoint for ' + ', '.join(
                f'{n} ({state})' for state, n in sorted(self.missing.items())))
        if self.recorded and 2 * self.matched < self.recorded:
            parts.append('FEWER THAN HALF compared')
        lines = ['; '.join(parts)]
        for name in ('course', 'turn_rate', 'gradient', 'cmd_vel'):
            d = self.worst.get(name)
            if d is None:
                lines.append(f'  {name:9s}: not recorded')
                continue
            unit = 'rad/s' if name in ('turn_rate', 'cmd_vel') else 'rad'
            flag = 'OK' if d.value <= self.tolerance else 'BEYOND TOLERANCE'
            lines.append(
                f'  {name:9s}: worst {d.value:.3g} {unit} over {d.count} at '
                f't=+{(d.log_ns - self.start_ns) * 1e-9:.3f} s (odom stamp '
                f'{d.odom_stamp_ns * 1e-9:.3f} s): replayed {d.replayed:.6g}, recorded '
                f'{d.recorded:.6g}  {flag}')
        lines.append(f'compare {"PASSED" if self.passed else "FAILED"} '
                     f'(tolerance {self.tolerance:g})')
        return '\n'.join(lines)

    def as_dict(self) -> Dict[str, Any]:
        """Return the result as JSON-ready values."""
        return {
            'passed': self.passed, 'tolerance': self.tolerance, 'window_s': self.window_s,
            'recorded': self.recorded, 'matched': self.matched, 'reordered': self.reordered,
            'unmatched': self.unmatched, 'before_inputs': self.before_inputs,
            'missing': dict(self.missing),
            'worst': {name: {'deviation': d.value, 'count': d.count,
                             't_s': (d.log_ns - self.start_ns) * 1e-9,
                             'odom_stamp_s': d.odom_stamp_ns * 1e-9,
                             'replayed': d.replayed, 'recorded': d.recorded}
                      for name, d in self.worst.items()},
        }


Channels = Dict[str, Tuple[float, float, float]]
"""channel -> (deviation, replayed, recorded) of one compared setpoint."""


def _deviations(session: GuidanceSession, res: Any, rec: Recorded, stamps: OdomStamps,
                params: SessionParams) -> Optional[Channels]:
    """Compare one replayed tick with a recorded one; None if it gave no comparable setpoint."""
    odom = session.odom
    if res.output is None or odom is None or res.odom_stamp_s is None:
        return None
    if abs(stamps.exact(res.odom_stamp_s) - rec.odom_stamp_ns) > 1000:  # node: float seconds
        return None
    out = res.output
    g = params.guidance
    gx, gy = rec.gradient_xy
    rx, ry = out.gradient_xy
    chans: Channels = {'gradient': (abs(math.atan2(rx * gy - ry * gx, rx * gx + ry * gy)),
                                    math.atan2(ry, rx), math.atan2(gy, gx))}
    if rec.course_rad is not None:
        chans['course'] = (abs(wrap_angle(out.course_rad - rec.course_rad)), out.course_rad,
                           rec.course_rad)
    if rec.turn_rate_radps is not None:
        chans['turn_rate'] = (abs(out.turn_rate_radps - rec.turn_rate_radps),
                              out.turn_rate_radps, rec.turn_rate_radps)
    if rec.cmd is not None:
        wz = cmd_vel_turn_rate(out.course_rad, odom.yaw_rad, out.turn_rate_radps,
                               params.heading_gain_per_s, g.max_turn_rate_radps)
        chans['cmd_vel'] = (max(abs(wz - rec.cmd[1]), abs(g.cruise_speed_mps - rec.cmd[0])),
                            wz, rec.cmd[1])
    for name, (dev, a, b) in chans.items():
        if not math.isfinite(dev):
            chans[name] = (math.inf, a, b)
    return chans


def _score(chans: Optional[Channels]) -> float:
    """Return the largest deviation of a compared setpoint (inf when there is none)."""
    return math.inf if chans is None else max(v[0] for v in chans.values())


def _note(result: CompareResult, rec: Recorded, chans: Channels) -> None:
    """Keep the worst deviation of every channel."""
    for name, (value, replayed, recorded) in chans.items():
        d = result.worst.setdefault(name, Deviation())
        d.count += 1
        if value > d.value or d.count == 1:
            d.value, d.log_ns, d.odom_stamp_ns = value, rec.log_ns, rec.odom_stamp_ns
            d.replayed, d.recorded = replayed, recorded


def _odometry_index(stamps_sorted: List[int], stamp: int) -> int:
    """Return the index of ``stamp`` in the sorted odometry stamps (within 1 us), or -1."""
    i = bisect.bisect_left(stamps_sorted, stamp - 1000)
    if i < len(stamps_sorted) and abs(stamps_sorted[i] - stamp) <= 1000:
        return i
    return -1


RECORDER_CLOCK_S = 0.5
"""The recorder logged on the stamps' clock when the odometry's median log time - stamp is
within [0, this] [s] (closed_loop's recorder on sim time: 0)."""


def _recorded_on_the_stamps_clock(odoms: List[Tuple[int, int, BagMessage]]) -> bool:
    """Tell whether the bag's log times are on the clock of the odometry stamps."""
    if not odoms:
        return False
    lags = sorted(m.log_time_ns - stamp for stamp, _, m in odoms)
    return 0 <= lags[len(lags) // 2] <= RECORDER_CLOCK_S * 1e9


class _StampOrder:
    """The inputs of a bag in stamp order, fed to the session up to each recorded tick."""

    def __init__(self, reader: BagReader, session: GuidanceSession) -> None:
        self.session = session
        self.stamps = OdomStamps()
        self.odoms: List[Tuple[int, int, BagMessage]] = []
        self.others: List[Tuple[int, int, BagMessage]] = []
        roles = [r for r in INPUT_ROLES if r in reader.topics]
        for seq, message in enumerate(reader.messages(roles)):
            (self.odoms if message.role == 'odom' else self.others).append(
                (stamp_of(message), seq, message))
        if _recorded_on_the_stamps_clock(self.odoms):
            # an obstacle list is a tracker's output: stamped with its data's time (a scanning
            # sonar's cluster: seconds before the list is sent), received when it was sent,
            # which the recorder's log time tells on this clock
            self.others = [(max(stamp, m.log_time_ns) if m.role == 'obstacles' else stamp,
                            seq, m) for stamp, seq, m in self.others]
        self.odoms.sort(key=lambda item: item[:2])
        self.others.sort(key=lambda item: item[:2])
        self.odom_stamps = [item[0] for item in self.odoms]
        self.other_stamps = [item[0] for item in self.others]
        starts = [m.log_time_ns for _, _, m in self.odoms[:1] + self.others[:1]]
        self.start_ns = min(starts) if starts else 0
        self.n_odom = self.n_other = self.goals = self.now_ns = 0

    def feed_to(self, n_odom: int, n_other: int) -> None:
        """Feed the session up to n odometry and n other messages, in stamp order."""
        while self.n_odom < n_odom or self.n_other < n_other:
            take_odom = self.n_other >= n_other or (
                self.n_odom < n_odom
                and self.odoms[self.n_odom][:2] < self.others[self.n_other][:2])
            if take_odom:
                stamp, _, message = self.odoms[self.n_odom]
                self.stamps.note(message, feed(self.session, message, stamp * 1e-9))
                self.n_odom += 1
            else:
                stamp, _, message = self.others[self.n_other]
                feed(self.session, message, stamp * 1e-9)
                self.goals += message.role == 'goal'
                self.n_other += 1
            self.now_ns = max(self.now_ns, stamp)

    def candidate(self, k: int, now_s: float) -> Tuple[GuidanceSession, float, int]:
        """Return a copy of the session that also had the other inputs up to the k-th."""
        candidate = copy.deepcopy(self.session)
        goals = self.goals
        c_now = now_s
        for stamp, _, message in self.others[self.n_other:k]:
            c_now = max(c_now, stamp * 1e-9)
            feed(candidate, message, c_now)
            goals += message.role == 'goal'
        return candidate, c_now, goals


def _compare_one(inputs: _StampOrder, rec: Recorded, params: SessionParams, tolerance: float,
                 window_ns: int, result: CompareResult) -> None:
    """Tick on the recorded tick's odometry sample (reordered inputs if need be); note it."""
    s_ns = inputs.odom_stamps[rec.odom_index]
    before = bisect.bisect_left(inputs.other_stamps, s_ns)
    last = bisect.bisect_right(inputs.other_stamps, s_ns + window_ns)
    inputs.feed_to(max(inputs.n_odom, rec.odom_index + 1), max(inputs.n_other, before))
    now_s = max(s_ns, inputs.now_ns) * 1e-9
    res = inputs.session.tick(now_s)
    best = _deviations(inputs.session, res, rec, inputs.stamps, params)
    best_state, best_goals, reordered = res.state, inputs.goals, False
    k = inputs.n_other
    while _score(best) > tolerance and k < last:
        k += 1  # the node had also received the next input stamped after S
        candidate, c_now, goals = inputs.candidate(k, now_s)
        c_res = candidate.tick(c_now)
        chans = _deviations(candidate, c_res, rec, inputs.stamps, params)
        if _score(chans) < _score(best):
            best, best_state, best_goals, reordered = chans, c_res.state, goals, True
    if best is None:
        if best_state == 'no_goal' and best_goals == 0:
            result.before_inputs += 1
        else:
            result.missing[best_state if best_state != 'ok'
                           else 'odometry sample rejected'] += 1
        return
    result.matched += 1
    result.reordered += reordered
    _note(result, rec, best)


def compare(reader: BagReader, params: SessionParams, *, tolerance: float = DEFAULT_TOLERANCE,
            window_s: Optional[float] = None, progress: Optional[ProgressFactory] = None
            ) -> CompareResult:
    """
    Replay the bag once per recorded node tick and compare with the recorded outputs.

    Each recorded ``guidance/gradient`` names (``header.stamp``) the odometry sample S it was
    computed for: the replay ticks on exactly that sample. Which other inputs the node had at
    its tick is reconstructed from their stamps, not from the recorder's log times (a recorder
    under load delivers one topic seconds later than another, so log order is not the order in
    which the node received them): inputs are fed in stamp order with ``now_s`` = stamp, and
    the node had those stamped before S. An obstacle list is the exception when the recorder
    logged on the stamps' clock (``closed_loop``'s bags, sim time): a tracker stamps it with
    its newest datum, which may be seconds older than the list (a scanning sonar's sweep), so
    it counts from the later of its stamp and its log time. Those stamped from S to
    S + ``window_s`` may have reached it before its tick as well: when the setpoint is beyond
    tolerance, taking the first k of them is tried too and the best is kept (reported as
    ``reordered``). Inputs without a stamp use their log time.

    :param reader: the open bag; it must contain ``guidance/gradient``.
    :param params: session parameters (those the node ran with, for a passing comparison).
    :param tolerance: largest accepted deviation (rad, rad/s).
    :param window_s: arrival window after S [s] (default: one guidance period).
    :param progress: progress bar factory (``deepc_avoidance.progress``; None: none).
    :raises BagError: no recorded ``guidance/gradient`` topic, or the bag is unreadable.
    """
    if 'gradient' not in reader.topics:
        raise BagError('--compare: the bag has no recorded guidance/gradient topic')
    period_ns = max(1, int(round(1e9 / params.rate_hz)))
    window_ns = int(round(window_s * 1e9)) if window_s is not None else period_ns
    records = recorded_ticks(reader, period_ns)
    result = CompareResult(tolerance=tolerance, recorded=len(records), window_s=window_ns * 1e-9)
    inputs = _StampOrder(reader, GuidanceSession(params))
    for rec in records:
        rec.odom_index = _odometry_index(inputs.odom_stamps, rec.odom_stamp_ns)
    events = [r for r in records if r.odom_index >= 0]
    events.sort(key=lambda r: (inputs.odom_stamps[r.odom_index], r.log_ns))
    result.unmatched = len(records) - len(events)
    result.start_ns = inputs.start_ns
    with bar(progress, len(events), 'compare') as shown:
        for rec in events:
            shown.update(1)
            _compare_one(inputs, rec, params, tolerance, window_ns, result)
    return result
