"""
The fixed-rate replay of a bag through a fresh ``GuidanceSession`` (no DDS).

The bag's inputs (``odom``, ``obstacles``, ``current``, ``goal_pose``) are fed, in log-time
order, into the same ``GuidanceSession`` the node runs, each with ``now_s`` = its log time; the
session ticks at ``rate_hz`` at fixed bag-time instants (the first input's log time + k /
rate_hz). Same bag, same parameters: the same setpoints, bit for bit.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

from deepc_avoidance.bag import (BagMessage, BagReader, BagWriter, float64_msg, INPUT_ROLES,
                                 twist_stamped_msg, vector3_stamped_msg)
from deepc_avoidance.params import SessionParams
from deepc_avoidance.progress import bar, ProgressFactory
from deepc_avoidance.replay.inputs import clearance, feed, OdomStamps, OutputTopics, Truth
from deepc_avoidance.session import cmd_vel_turn_rate, GuidanceSession
from deepc_avoidance.types import GuidanceOutput, Obstacle, SafetyZone


@dataclass(frozen=True)
class ReplayStep:
    """
    One replayed setpoint.

    :ivar t_ns: tick time (bag log time) [ns].
    :ivar odom_stamp_ns: stamp of the odometry sample it was computed for [ns].
    :ivar x_m, y_m, yaw_rad: that odometry pose.
    :ivar output: the guidance output.
    :ivar cmd_wz_radps: ``guidance/cmd_vel`` angular.z [rad/s].
    :ivar clearance_m: smallest distance to a tracked obstacle boundary [m] (None: none seen).
    :ivar truth_clearance_m: smallest distance to a true obstacle boundary (``sim/truth``) [m]
        (None: no ground truth in the bag).
    """

    t_ns: int
    odom_stamp_ns: int
    x_m: float
    y_m: float
    yaw_rad: float
    output: GuidanceOutput
    cmd_wz_radps: float
    clearance_m: Optional[float]
    truth_clearance_m: Optional[float] = None


@dataclass
class ReplayResult:
    """
    Everything one fixed-rate replay produced.

    :ivar steps: the replayed setpoints, in time order.
    :ivar ticks: number of ticks (with or without a setpoint).
    :ivar states: tick state -> count (``ok``, ``stale_odom``, ``no_goal``, ...).
    :ivar path: accepted odometry samples (stamp [ns], x [m], y [m]).
    :ivar snapshots: (t [ns], safety zones, obstacles) every few seconds, for the plot.
    :ivar goal_xy: last goal [m], None if none.
    :ivar rejected: rejected inputs by reason.
    :ivar start_ns, end_ns: log time of the first and last input [ns].
    :ivar messages: inputs fed.
    """

    steps: List[ReplayStep] = field(default_factory=list)
    ticks: int = 0
    states: Counter = field(default_factory=Counter)
    path: List[Tuple[int, float, float]] = field(default_factory=list)
    snapshots: List[Tuple[int, Tuple[SafetyZone, ...], Tuple[Obstacle, ...]]] = field(
        default_factory=list)
    goal_xy: Optional[Tuple[float, float]] = None
    rejected: Counter = field(default_factory=Counter)
    start_ns: int = 0
    end_ns: int = 0
    messages: int = 0


class _Player:
    """One fixed-rate replay: the session, the tick clock and what is written where."""

    def __init__(self, reader: BagReader, params: SessionParams, writer: Optional[BagWriter],
                 snapshot_period_s: float) -> None:
        self.params = params
        self.session = GuidanceSession(params)
        self.result = ReplayResult()
        self.writer = writer
        self.period_ns = max(1, int(round(1e9 / params.rate_hz)))
        self.snap_ns = max(self.period_ns, int(round(snapshot_period_s * 1e9)))
        self.topics = OutputTopics(reader.topics['odom']).names
        self.stamps = OdomStamps()
        self.truth = Truth()
        self.next_tick: Optional[int] = None
        self.next_snap: Optional[int] = None

    def tick(self, t_ns: int) -> None:
        """Tick the session at bag time ``t_ns``; keep (and write) its setpoint."""
        session, result = self.session, self.result
        res = session.tick(t_ns * 1e-9)
        result.ticks += 1
        result.states[res.state] += 1
        odom = session.odom
        if self.next_snap is None or t_ns >= self.next_snap:
            result.snapshots.append((t_ns, session.zones, tuple(session.obstacles)))
            self.next_snap = t_ns + self.snap_ns
        if res.output is None or odom is None or res.odom_stamp_s is None:
            return
        out = res.output
        g = self.params.guidance
        odom_ns = self.stamps.exact(res.odom_stamp_s)
        wz = cmd_vel_turn_rate(out.course_rad, odom.yaw_rad, out.turn_rate_radps,
                               self.params.heading_gain_per_s, g.max_turn_rate_radps)
        result.steps.append(ReplayStep(
            t_ns, odom_ns, odom.x_m, odom.y_m, odom.yaw_rad, out, wz,
            clearance(session.obstacles, odom.x_m, odom.y_m),
            self.truth.clearance(odom.x_m, odom.y_m, odom_ns * 1e-9)
            if self.truth.tracks else None))
        if self.writer is not None:
            self._write(t_ns, odom_ns, out, wz)

    def _write(self, t_ns: int, odom_ns: int, out: GuidanceOutput, wz: float) -> None:
        """Write the four setpoint topics of one tick."""
        topics, writer, p = self.topics, self.writer, self.params
        writer.write(topics['course'], float64_msg(out.course_rad), t_ns)
        writer.write(topics['turn_rate'], float64_msg(out.turn_rate_radps), t_ns)
        writer.write(topics['gradient'], vector3_stamped_msg(
            odom_ns, p.world_frame, out.gradient_xy[0], out.gradient_xy[1]), t_ns)
        writer.write(topics['cmd_vel'], twist_stamped_msg(
            odom_ns, p.base_frame, p.guidance.cruise_speed_mps, 0.0, wz), t_ns)

    def take(self, message: BagMessage) -> None:
        """Tick up to the message's log time, then feed it to the session."""
        result = self.result
        t_ns = message.log_time_ns
        if self.next_tick is None:
            result.start_ns = t_ns
            self.next_tick = t_ns
        while self.next_tick < t_ns:
            self.tick(self.next_tick)
            self.next_tick += self.period_ns
        accepted = feed(self.session, message)
        result.messages += 1
        result.end_ns = t_ns
        if message.role == 'odom':
            self.stamps.note(message, accepted)
            if accepted and self.session.odom is not None:
                result.path.append((self.stamps.latest_ns or 0, self.session.odom.x_m,
                                    self.session.odom.y_m))

    def finish(self) -> ReplayResult:
        """Tick once more at the last input's time if due; return the result."""
        result = self.result
        if self.next_tick is not None and self.next_tick <= result.end_ns:
            self.tick(self.next_tick)
        if self.session.goal is not None:
            result.goal_xy = (self.session.goal.x_m, self.session.goal.y_m)
        result.rejected = Counter(self.session.rejected)
        return result


def replay(reader: BagReader, params: SessionParams, *, writer: Optional[BagWriter] = None,
           with_inputs: bool = False, progress: Optional[ProgressFactory] = None,
           snapshot_period_s: float = 5.0) -> ReplayResult:
    """
    Replay the inputs of ``reader`` through a fresh ``GuidanceSession`` at ``params.rate_hz``.

    :param reader: the open bag.
    :param params: session parameters.
    :param writer: where to write the replayed ``guidance/*`` topics (None: nowhere).
    :param with_inputs: also copy the inputs into ``writer``.
    :param progress: progress bar factory (``deepc_avoidance.progress``; None: none).
    :param snapshot_period_s: period of the zone snapshots kept for the plot [s].
    :raises BagError: the bag is unreadable part-way.
    """
    player = _Player(reader, params, writer, snapshot_period_s)
    roles = [r for r in INPUT_ROLES if r in reader.topics]
    with bar(progress, reader.message_count(roles), 'replay') as shown:
        for message in reader.messages(roles + (['truth'] if 'truth' in reader.topics else [])):
            if message.role == 'truth':
                player.truth.update(message.msg, message.log_time_ns * 1e-9)
                continue
            player.take(message)
            if writer is not None and with_inputs:
                writer.write_raw(message.topic, message.msgtype, message.data,
                                 message.log_time_ns,
                                 typestore=reader.typestore_for(message.msgtype))
            shown.update(1)
    return player.finish()
