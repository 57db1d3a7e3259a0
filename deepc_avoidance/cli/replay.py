"""
replay: offline, deterministic replay of a recorded bag through the guidance (no DDS).

The bag's inputs (``odom``, ``obstacles``, ``current``, ``goal_pose``) are fed, in log-time order,
into the same ``GuidanceSession`` the node runs, each with ``now_s`` = its log time; the session
ticks at ``rate_hz`` at fixed bag-time instants (the first input's log time + k / rate_hz). Same
bag, same parameters: the same setpoints, bit for bit.

``--compare`` checks the replay against the ``guidance/*`` topics recorded in the bag. The
node's timer phase and the arrival order of its messages differ from the recorder's, so the
comparison is not made on the fixed-rate ticks: a second pass ticks once per recorded
``guidance/gradient`` message, on exactly the odometry sample named by its ``header.stamp``
(odometry recorded after that sample is held back until the tick) and with the other inputs as
of the recorded message's log time. The recorded ``course``, ``turn_rate`` and ``cmd_vel`` of
the same node tick are paired with it by nearest log time.

Exit status: 0 success, 1 ``--compare`` beyond tolerance, 2 bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import bisect
from collections import Counter
from dataclasses import dataclass, field, replace
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from deepc_avoidance.bag import (BagError, BagMessage, BagReader, BagWriter, float64_msg,
                                 INPUT_ROLES, namespace_of, one_line, OUTPUT_ROLES,
                                 ROLE_SUFFIX_TYPE, stamp_ns, twist_stamped_msg,
                                 vector3_stamped_msg)
from deepc_avoidance.session import cmd_vel_turn_rate, GuidanceSession, SessionParams
from deepc_avoidance.types import GuidanceOutput, METHODS, Obstacle, SafetyZone, wrap_angle

EXIT_OK = 0
EXIT_COMPARE_FAILED = 1
EXIT_ERROR = 2

DEFAULT_TOLERANCE = 1e-6
"""Default ``--tolerance``: rad for course and gradient direction, rad/s for rates."""

NODE_NAME = 'guidance_node'

# Node parameter name -> (object, field, type): object 's' = SessionParams, 'g' = GuidanceParams.
NODE_PARAMETERS: Dict[str, Tuple[str, str, type]] = {
    'rate_hz': ('s', 'rate_hz', float),
    'method': ('g', 'method', str),
    'vehicle_length': ('g', 'vehicle_length_m', float),
    'safety_factor': ('g', 'safety_factor', float),
    'cruise_speed': ('g', 'cruise_speed_mps', float),
    'max_turn_rate': ('g', 'max_turn_rate_radps', float),
    'design_turn_rate': ('g', 'design_turn_rate_radps', float),
    'ring_width': ('g', 'ring_width_m', float),
    'inner_ring': ('g', 'inner_ring_m', float),
    'd_line_max': ('g', 'd_line_max_m', float),
    'side_hysteresis': ('g', 'side_hysteresis_m', float),
    'polygon_vertices': ('g', 'polygon_vertices', int),
    'heading_gain': ('s', 'heading_gain_per_s', float),
    'goal_tolerance': ('s', 'goal_tolerance_m', float),
    'odom_timeout': ('s', 'odom_timeout_s', float),
    'obstacle_memory': ('s', 'obstacle_memory_s', float),
    'world_frame': ('s', 'world_frame', str),
    'base_frame': ('s', 'base_frame', str),
    'max_markers': ('s', 'max_markers', int),
    'future_stamp_tolerance': ('s', 'max_future_s', float),
    'velocity_window': ('s', 'velocity_window_s', float),
    'max_obstacle_speed': ('s', 'max_obstacle_speed_mps', float),
}
"""Parameters of guidance_node (ros/guidance_node.py PARAMETERS) that shape the setpoints."""

IGNORED_PARAMETERS = ('use_sim_time', 'qos_overrides', 'markers_rate_hz', 'diagnostics_period')
"""Node parameters (and prefixes) of a params file that do not affect the guidance."""


class ReplayError(Exception):
    """A problem with the command line or a parameters file (one-line message)."""

    def __init__(self, message: str) -> None:
        """Create the error with its message on one line."""
        super().__init__(one_line(message))


# -- parameters --------------------------------------------------------------------------------

def _flatten(prefix: str, raw: Mapping[str, Any], out: Dict[str, Any]) -> None:
    """Flatten nested parameter dicts into dotted names (the ROS 2 params-file rule)."""
    for key, value in raw.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            _flatten(name, value, out)
        else:
            out[name] = value


def _node_sections(doc: Mapping[str, Any]) -> List[Mapping[str, Any]]:
    """Return the ``ros__parameters`` dicts that apply to guidance_node, wildcards first."""
    wildcard, specific = [], []
    for key, section in doc.items():
        name = str(key)
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            continue
        params = section['ros__parameters']
        if not isinstance(params, Mapping):
            raise ReplayError(f'ros__parameters of {name!r} is not a mapping')
        if name in ('/**', '**'):
            wildcard.append(params)
        elif name.strip('/').split('/')[-1] == NODE_NAME or name.endswith('/**/' + NODE_NAME):
            specific.append(params)
    return wildcard + specific


def parameters_from_yaml(path: str) -> Dict[str, Any]:
    """
    Read the guidance_node parameters of a ROS 2 params file.

    Sections ``guidance_node:``, ``/guidance_node:``, ``/<ns>/guidance_node:`` and ``/**:``
    (each with ``ros__parameters:``) apply, the node's own over the wildcard.

    :raises ReplayError: unreadable file, bad YAML, no section for guidance_node, unknown
        parameter.
    """
    import yaml
    try:
        with open(path, encoding='utf-8') as stream:
            doc = yaml.safe_load(stream)
    except FileNotFoundError:
        raise ReplayError(f'--params {path}: no such file') from None
    except OSError as err:
        raise ReplayError(f'--params {path}: cannot read: {err.strerror or err}') from None
    except yaml.YAMLError as err:
        raise ReplayError(f'--params {path}: invalid YAML: {err}') from None
    if not isinstance(doc, Mapping):
        raise ReplayError(f'--params {path}: expected "guidance_node: ros__parameters: ..."')
    sections = _node_sections(doc)
    if not sections:
        raise ReplayError(f'--params {path}: no "{NODE_NAME}:" or "/**:" section with '
                          f'ros__parameters')
    values: Dict[str, Any] = {}
    for section in sections:
        _flatten('', section, values)
    for name in list(values):
        if name.split('.')[0] in IGNORED_PARAMETERS:
            del values[name]
        elif name not in NODE_PARAMETERS:
            raise ReplayError(f'--params {path}: unknown guidance_node parameter {name!r}')
    return values


def session_params(values: Mapping[str, Any], base: Optional[SessionParams] = None
                   ) -> SessionParams:
    """
    Apply node parameter values (``NODE_PARAMETERS`` names) to ``base`` and validate them.

    :raises ReplayError: a value of the wrong type or one that breaks a rule of the session.
    """
    base = base or SessionParams()
    s_fields: Dict[str, Any] = {}
    g_fields: Dict[str, Any] = {}
    for name, value in values.items():
        target, attr, kind = NODE_PARAMETERS[name]
        if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = float(value)
        elif kind is int and isinstance(value, int) and not isinstance(value, bool):
            value = int(value)
        elif not (kind is str and isinstance(value, str)):
            raise ReplayError(f'parameter {name} must be {kind.__name__}, got {value!r}')
        (s_fields if target == 's' else g_fields)[attr] = value
    params = replace(base, guidance=replace(base.guidance, **g_fields), **s_fields)
    problems = params.problems(METHODS)
    if problems:
        raise ReplayError('invalid parameters: ' + '; '.join(problems))
    return params


# -- the replay --------------------------------------------------------------------------------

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


def _clearance(obstacles: Sequence[Obstacle], x_m: float, y_m: float) -> Optional[float]:
    """Smallest signed distance from (x, y) to the obstacles' true boundaries [m]."""
    if not obstacles:
        return None
    from deepc_avoidance.sim.collision import obstacle_signed_distance
    best = min(obstacle_signed_distance(ob, x_m, y_m) for ob in obstacles)
    return best if math.isfinite(best) else None


def _stamp_of(message: BagMessage) -> int:
    """Return the stamp of an input [ns] (first marker's for obstacles; log time if unstamped)."""
    msg = message.msg
    try:
        if message.role == 'obstacles':
            stamp = stamp_ns(msg.markers[0].header.stamp) if len(msg.markers) else 0
        else:
            stamp = stamp_ns(msg.header.stamp)
    except (AttributeError, TypeError, ValueError):
        stamp = 0
    if message.role == 'odom':
        return stamp  # odometry stamped 0 is the start of sim time, not 'unstamped'
    return stamp if stamp > 0 else message.log_time_ns


class _Truth:
    """
    The true obstacles of ``sim/truth`` (1 Hz), extrapolated to any time from their last two.

    Only for the summary: the guidance never sees them.
    """

    def __init__(self) -> None:
        self.tracks: Dict[str, List[Tuple[float, float, float, float, float, float]]] = {}

    def update(self, msg: Any, now_s: float) -> None:
        """Take one MarkerArray of true obstacles (ADD markers of type SPHERE/CYLINDER)."""
        from deepc_avoidance.adapters import yaw_from_quaternion
        for marker in getattr(msg, 'markers', ()):
            try:
                if int(marker.type) not in (2, 3) or int(marker.action) != 0:
                    continue
                stamp = stamp_ns(marker.header.stamp) * 1e-9 or now_s
                values = (stamp, float(marker.pose.position.x), float(marker.pose.position.y),
                          0.5 * float(marker.scale.x), 0.5 * float(marker.scale.y),
                          yaw_from_quaternion(marker.pose.orientation))
            except Exception:  # noqa: B902 - a bad truth marker only loses a summary value
                continue
            if all(math.isfinite(v) for v in values) and values[3] > 0.0 and values[4] > 0.0:
                track = self.tracks.setdefault(f'{marker.ns}/{marker.id}', [])
                track[:] = (track + [values])[-2:]

    def clearance(self, x_m: float, y_m: float, t_s: float) -> Optional[float]:
        """Return the smallest signed distance to the true obstacles at ``t_s`` [m]."""
        from deepc_avoidance.sim.collision import obstacle_signed_distance
        best: Optional[float] = None
        for key, track in self.tracks.items():
            t1, x1, y1, a, b, yaw = track[-1]
            vx = vy = 0.0
            if len(track) == 2 and track[1][0] > track[0][0]:
                dt = track[1][0] - track[0][0]
                vx, vy = (x1 - track[0][1]) / dt, (y1 - track[0][2]) / dt
            dt = max(0.0, t_s - t1)
            ob = Obstacle(key, x1 + vx * dt, y1 + vy * dt, max(a, b), min(a, b),
                          yaw if a >= b else yaw + 0.5 * math.pi)
            d = obstacle_signed_distance(ob, x_m, y_m)
            if math.isfinite(d) and (best is None or d < best):
                best = d
        return best


def _feed(session: GuidanceSession, message: BagMessage, now_s: Optional[float] = None) -> bool:
    """Hand one input message to the session at ``now_s`` (default: its log time)."""
    if now_s is None:
        now_s = message.log_time_ns * 1e-9
    if message.role == 'odom':
        return session.on_odom(message.msg, now_s)
    if message.role == 'obstacles':
        session.on_obstacles(message.msg, now_s)
        return True
    if message.role == 'current':
        return session.on_current(message.msg, now_s)
    return session.on_goal(message.msg, now_s)


class _OdomStamps:
    """Exact integer stamps of the accepted odometry samples (the session keeps float s)."""

    def __init__(self) -> None:
        self.latest_ns: Optional[int] = None

    def note(self, message: BagMessage, accepted: bool) -> None:
        if accepted:
            self.latest_ns = stamp_ns(message.msg.header.stamp)

    def exact(self, stamp_s: float) -> int:
        """Return the integer stamp of the sample whose float stamp is ``stamp_s``."""
        if self.latest_ns is not None and abs(self.latest_ns * 1e-9 - stamp_s) < 1e-6:
            return self.latest_ns
        return int(round(stamp_s * 1e9))


def _progress(total: int, enabled: bool, desc: str) -> Any:
    """Return a tqdm bar on stderr that shows itself only after 2 s of work."""
    from tqdm import tqdm
    return tqdm(total=total, unit='msg', desc=desc, file=sys.stderr, delay=2.0,
                disable=not enabled, leave=False, mininterval=0.5)


class _OutputTopics:
    """Topic names of the replayed outputs: the odometry's namespace + ``guidance/...``."""

    def __init__(self, odom_topic: str) -> None:
        ns = namespace_of(odom_topic, ROLE_SUFFIX_TYPE['odom'][0])
        self.names = {role: f'{ns}/{ROLE_SUFFIX_TYPE[role][0]}' for role in OUTPUT_ROLES}


def replay(reader: BagReader, params: SessionParams, *, writer: Optional[BagWriter] = None,
           with_inputs: bool = False, progress: bool = False,
           snapshot_period_s: float = 5.0) -> ReplayResult:
    """
    Replay the inputs of ``reader`` through a fresh ``GuidanceSession`` at ``params.rate_hz``.

    :param reader: the open bag.
    :param params: session parameters.
    :param writer: where to write the replayed ``guidance/*`` topics (None: nowhere).
    :param with_inputs: also copy the inputs into ``writer``.
    :param progress: show a progress bar on long bags.
    :param snapshot_period_s: period of the zone snapshots kept for the plot [s].
    :raises BagError: the bag is unreadable part-way.
    """
    session = GuidanceSession(params)
    result = ReplayResult()
    period_ns = max(1, int(round(1e9 / params.rate_hz)))
    snap_ns = max(period_ns, int(round(snapshot_period_s * 1e9)))
    topics = _OutputTopics(reader.topics['odom']).names
    stamps = _OdomStamps()
    truth = _Truth()
    g = params.guidance
    next_tick: Optional[int] = None
    next_snap: Optional[int] = None

    def tick(t_ns: int) -> None:
        nonlocal next_snap
        res = session.tick(t_ns * 1e-9)
        result.ticks += 1
        result.states[res.state] += 1
        odom = session.odom
        if next_snap is None or t_ns >= next_snap:
            result.snapshots.append((t_ns, session.zones, tuple(session.obstacles)))
            next_snap = t_ns + snap_ns
        if res.output is None or odom is None or res.odom_stamp_s is None:
            return
        out = res.output
        odom_ns = stamps.exact(res.odom_stamp_s)
        wz = cmd_vel_turn_rate(out.course_rad, odom.yaw_rad, out.turn_rate_radps,
                               params.heading_gain_per_s, g.max_turn_rate_radps)
        result.steps.append(ReplayStep(
            t_ns, odom_ns, odom.x_m, odom.y_m, odom.yaw_rad, out, wz,
            _clearance(session.obstacles, odom.x_m, odom.y_m),
            truth.clearance(odom.x_m, odom.y_m, odom_ns * 1e-9) if truth.tracks else None))
        if writer is not None:
            writer.write(topics['course'], float64_msg(out.course_rad), t_ns)
            writer.write(topics['turn_rate'], float64_msg(out.turn_rate_radps), t_ns)
            writer.write(topics['gradient'], vector3_stamped_msg(
                odom_ns, params.world_frame, out.gradient_xy[0], out.gradient_xy[1]), t_ns)
            writer.write(topics['cmd_vel'], twist_stamped_msg(
                odom_ns, params.base_frame, g.cruise_speed_mps, 0.0, wz), t_ns)

    roles = [r for r in INPUT_ROLES if r in reader.topics]
    with _progress(reader.message_count(roles), progress, 'replay') as bar:
        for message in reader.messages(roles + (['truth'] if 'truth' in reader.topics else [])):
            t_ns = message.log_time_ns
            if message.role == 'truth':
                truth.update(message.msg, t_ns * 1e-9)
                continue
            if next_tick is None:
                result.start_ns = t_ns
                next_tick = t_ns
            while next_tick < t_ns:
                tick(next_tick)
                next_tick += period_ns
            accepted = _feed(session, message)
            result.messages += 1
            result.end_ns = t_ns
            if message.role == 'odom':
                stamps.note(message, accepted)
                if accepted and session.odom is not None:
                    result.path.append((stamps.latest_ns or 0, session.odom.x_m,
                                        session.odom.y_m))
            if writer is not None and with_inputs:
                writer.write_raw(message.topic, message.msgtype, message.data, t_ns,
                                 typestore=reader.typestore_for(message.msgtype))
            bar.update(1)
    if next_tick is not None and next_tick <= result.end_ns:
        tick(next_tick)
    if session.goal is not None:
        result.goal_xy = (session.goal.x_m, session.goal.y_m)
    result.rejected = Counter(session.rejected)
    return result


# -- comparison with the recorded outputs ------------------------------------------------------

@dataclass
class _Recorded:
    """One node tick as recorded: the gradient and the outputs paired with it."""

    log_ns: int
    odom_stamp_ns: int
    odom_index: int
    gradient_xy: Tuple[float, float]
    course_rad: Optional[float] = None
    turn_rate_radps: Optional[float] = None
    cmd: Optional[Tuple[float, float]] = None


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


def _recorded_value(role: str, msg: Any) -> Tuple[float, ...]:
    """Return the compared values of a recorded output message."""
    if role == 'cmd_vel':
        return (float(msg.twist.linear.x), float(msg.twist.angular.z),
                float(stamp_ns(msg.header.stamp)))
    return (float(msg.data),)


def _pair_outputs(records: List[_Recorded], role: str,
                  messages: List[Tuple[int, Tuple[float, ...]]], max_gap_ns: int) -> None:
    """
    Pair the recorded ``course``/``turn_rate``/``cmd_vel`` messages with the gradient records.

    The node publishes the four outputs of a tick one after the other, so the k-th message of a
    topic belongs to the (k + offset)-th gradient, where the offset counts messages the
    recorder lost on one topic but not the other (at discovery). The offset is the one that
    pairs the most messages consistently: log times within ``max_gap_ns``, the course equal to
    the direction of the gradient, the cmd_vel stamped with the gradient's odometry stamp.
    """
    n, m = len(records), len(messages)
    if not n or not m:
        return

    def good(k: int, j: int) -> bool:
        rec = records[j]
        log_ns, value = messages[k]
        if abs(rec.log_ns - log_ns) > max_gap_ns:
            return False
        if role == 'course':
            direction = math.atan2(rec.gradient_xy[1], rec.gradient_xy[0])
            return abs(wrap_angle(value[0] - direction)) <= 1e-6
        if role == 'cmd_vel':
            return int(value[2]) == 0 or abs(int(value[2]) - rec.odom_stamp_ns) <= 1000
        return True

    offsets = sorted({o for base in (0, n - m) for o in range(base - 3, base + 4)})
    best_key, best_pairs = None, []
    for off in offsets:
        pairs = [(k, k + off) for k in range(max(0, -off), min(m, n - off)) if good(k, k + off)]
        gap = sum(abs(records[j].log_ns - messages[k][0]) for k, j in pairs)
        key = (-len(pairs), gap)
        if best_key is None or key < best_key:
            best_key, best_pairs = key, pairs
    for k, j in best_pairs:
        value = messages[k][1]
        if role == 'course':
            records[j].course_rad = value[0]
        elif role == 'turn_rate':
            records[j].turn_rate_radps = value[0]
        else:
            records[j].cmd = (value[0], value[1])


def _recorded_ticks(reader: BagReader, period_ns: int) -> List[_Recorded]:
    """Read the recorded outputs: one record per recorded gradient, the others paired to it."""
    records: List[_Recorded] = []
    others: Dict[str, List[Tuple[int, Tuple[float, ...]]]] = {r: [] for r in OUTPUT_ROLES}
    for message in reader.messages(list(OUTPUT_ROLES)):
        if message.role == 'gradient':
            v = message.msg.vector
            records.append(_Recorded(message.log_time_ns, stamp_ns(message.msg.header.stamp), -1,
                                     (float(v.x), float(v.y))))
        else:
            others[message.role].append((message.log_time_ns,
                                         _recorded_value(message.role, message.msg)))
    records.sort(key=lambda r: r.log_ns)
    for role in ('course', 'turn_rate', 'cmd_vel'):
        _pair_outputs(records, role, others[role], period_ns // 2)
    return records


Channels = Dict[str, Tuple[float, float, float]]
"""channel -> (deviation, replayed, recorded) of one compared setpoint."""


def _deviations(session: GuidanceSession, res: Any, rec: _Recorded, stamps: '_OdomStamps',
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


def _note(result: CompareResult, rec: _Recorded, chans: Channels) -> None:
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


def compare(reader: BagReader, params: SessionParams, *, tolerance: float = DEFAULT_TOLERANCE,
            window_s: Optional[float] = None, progress: bool = False) -> CompareResult:
    """
    Replay the bag once per recorded node tick and compare with the recorded outputs.

    Each recorded ``guidance/gradient`` names (``header.stamp``) the odometry sample S it was
    computed for: the replay ticks on exactly that sample. Which other inputs the node had at
    its tick is reconstructed from their stamps, not from the recorder's log times (a recorder
    under load delivers one topic seconds later than another, so log order is not the order in
    which the node received them): inputs are fed in stamp order with ``now_s`` = stamp, and
    the node had those stamped before S. Those stamped from S to S + ``window_s`` may have
    reached it before its tick as well: when the setpoint is beyond tolerance, taking the
    first k of them is tried too and the best is kept (reported as ``reordered``). Inputs
    without a stamp use their log time.

    :param reader: the open bag; it must contain ``guidance/gradient``.
    :param params: session parameters (those the node ran with, for a passing comparison).
    :param tolerance: largest accepted deviation (rad, rad/s).
    :param window_s: arrival window after S [s] (default: one guidance period).
    :param progress: show a progress bar on long bags.
    :raises BagError: no recorded ``guidance/gradient`` topic, or the bag is unreadable.
    """
    import copy
    if 'gradient' not in reader.topics:
        raise BagError('--compare: the bag has no recorded guidance/gradient topic')
    period_ns = max(1, int(round(1e9 / params.rate_hz)))
    window_ns = int(round(window_s * 1e9)) if window_s is not None else period_ns
    records = _recorded_ticks(reader, period_ns)
    result = CompareResult(tolerance=tolerance, recorded=len(records), window_s=window_ns * 1e-9)
    odoms: List[Tuple[int, int, BagMessage]] = []
    others: List[Tuple[int, int, BagMessage]] = []
    roles = [r for r in INPUT_ROLES if r in reader.topics]
    for seq, message in enumerate(reader.messages(roles)):
        (odoms if message.role == 'odom' else others).append((_stamp_of(message), seq, message))
    odoms.sort(key=lambda item: item[:2])
    others.sort(key=lambda item: item[:2])
    odom_stamps = [item[0] for item in odoms]
    other_stamps = [item[0] for item in others]
    for rec in records:
        rec.odom_index = _odometry_index(odom_stamps, rec.odom_stamp_ns)
    events = [r for r in records if r.odom_index >= 0]
    events.sort(key=lambda r: (odom_stamps[r.odom_index], r.log_ns))
    result.unmatched = len(records) - len(events)
    starts = [m.log_time_ns for _, _, m in odoms[:1] + others[:1]]
    result.start_ns = min(starts) if starts else 0
    session = GuidanceSession(params)
    stamps = _OdomStamps()
    fed = {'odom': 0, 'other': 0, 'goals': 0, 'now': 0}

    def feed_main(n_odom: int, n_other: int) -> None:
        """Feed the main session up to n odometry and n other messages, in stamp order."""
        while fed['odom'] < n_odom or fed['other'] < n_other:
            take_odom = fed['other'] >= n_other or (
                fed['odom'] < n_odom and odoms[fed['odom']][:2] < others[fed['other']][:2])
            if take_odom:
                stamp, _, message = odoms[fed['odom']]
                stamps.note(message, _feed(session, message, stamp * 1e-9))
                fed['odom'] += 1
            else:
                stamp, _, message = others[fed['other']]
                _feed(session, message, stamp * 1e-9)
                fed['goals'] += message.role == 'goal'
                fed['other'] += 1
            fed['now'] = max(fed['now'], stamp)

    with _progress(len(events), progress, 'compare') as bar:
        for rec in events:
            bar.update(1)
            s_ns = odom_stamps[rec.odom_index]
            before = bisect.bisect_left(other_stamps, s_ns)
            last = bisect.bisect_right(other_stamps, s_ns + window_ns)
            feed_main(max(fed['odom'], rec.odom_index + 1), max(fed['other'], before))
            now_s = max(s_ns, fed['now']) * 1e-9
            res = session.tick(now_s)
            best = _deviations(session, res, rec, stamps, params)
            best_state, best_goals, reordered = res.state, fed['goals'], False
            k = fed['other']
            while _score(best) > tolerance and k < last:
                k += 1  # the node had also received the next input stamped after S
                candidate = copy.deepcopy(session)
                goals = fed['goals']
                c_now = now_s
                for stamp, _, message in others[fed['other']:k]:
                    c_now = max(c_now, stamp * 1e-9)
                    _feed(candidate, message, c_now)
                    goals += message.role == 'goal'
                c_res = candidate.tick(c_now)
                chans = _deviations(candidate, c_res, rec, stamps, params)
                if _score(chans) < _score(best):
                    best, best_state, best_goals, reordered = chans, c_res.state, goals, True
            if best is None:
                if best_state == 'no_goal' and best_goals == 0:
                    result.before_inputs += 1
                else:
                    result.missing[best_state if best_state != 'ok'
                                   else 'odometry sample rejected'] += 1
                continue
            result.matched += 1
            result.reordered += reordered
            _note(result, rec, best)
    return result


# -- summary and plot --------------------------------------------------------------------------

def _finite(value: Optional[float]) -> Optional[float]:
    """Return ``value`` if finite, else None (JSON has no NaN)."""
    return value if value is not None and math.isfinite(value) else None


def summary(result: ReplayResult, params: SessionParams, bag_path: str,
            wall_s: Optional[float] = None) -> Dict[str, Any]:
    """
    Build the ``--summary`` JSON object of a replay.

    Keys: ``bag, method, rate_hz, duration_s, ticks, setpoints, states, min_clearance,
    min_clearance_truth, max_abs_turn_rate, mean_abs_turn_rate, sector_occupancy,
    time_inside_safety_zone_s, time_goal_in_zone_s, path_length, distance_to_goal_end_m,
    rejected, wall_time_s, speed_x``. ``min_clearance`` is to the obstacles as the guidance
    saw them (tracked sonar obstacles, physical boundaries) [m]; ``min_clearance_truth`` to the
    true obstacles of ``sim/truth`` (closed_loop bags; None without), both at the setpoint
    ticks; times are bag (simulated) seconds.
    """
    steps = result.steps
    period_s = 1.0 / params.rate_hz
    rates = [abs(s.output.turn_rate_radps) for s in steps]
    clearances = [s.clearance_m for s in steps if s.clearance_m is not None]
    truths = [s.truth_clearance_m for s in steps if s.truth_clearance_m is not None]
    sectors = Counter(s.output.sector for s in steps)
    path_m = 0.0
    for (_, x0, y0), (_, x1, y1) in zip(result.path, result.path[1:]):
        path_m += math.hypot(x1 - x0, y1 - y0)
    duration_s = max(0.0, (result.end_ns - result.start_ns) * 1e-9)
    out: Dict[str, Any] = {
        'bag': bag_path,
        'method': params.guidance.method,
        'rate_hz': params.rate_hz,
        'duration_s': duration_s,
        'ticks': result.ticks,
        'setpoints': len(steps),
        'states': dict(sorted(result.states.items())),
        'min_clearance': _finite(min(clearances)) if clearances else None,
        'min_clearance_truth': _finite(min(truths)) if truths else None,
        'max_abs_turn_rate': _finite(max(rates)) if rates else None,
        'mean_abs_turn_rate': _finite(sum(rates) / len(rates)) if rates else None,
        'sector_occupancy': {str(k): (sectors.get(k, 0) / len(steps) if steps else 0.0)
                             for k in (0, 1, 2, 3)},
        'time_inside_safety_zone_s': sum(1 for s in steps if s.output.inside_zone) * period_s,
        'time_goal_in_zone_s': sum(1 for s in steps if s.output.goal_in_zone) * period_s,
        'path_length': path_m,
        'distance_to_goal_end_m': _finite(steps[-1].output.distance_to_goal_m) if steps else None,
        'rejected': dict(sorted(result.rejected.items())),
    }
    if wall_s is not None:
        out['wall_time_s'] = wall_s
        out['speed_x'] = _finite(duration_s / wall_s) if wall_s > 0.0 else None
    return out


def plot(result: ReplayResult, params: SessionParams, path: str, title: str) -> None:
    """Draw the path, the safety zones and obstacles as seen, and the turn rate, to a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    fig, (ax, ax_r) = plt.subplots(1, 2, figsize=(13, 5.5),
                                   gridspec_kw={'width_ratios': [1.4, 1.0]})
    for i, (_, zones, obstacles) in enumerate(result.snapshots):
        last = i == len(result.snapshots) - 1
        for z in zones:
            ax.add_patch(Ellipse((z.cx_m, z.cy_m), 2 * z.a_m, 2 * z.b_m,
                                 angle=math.degrees(z.theta_rad), fill=False,
                                 color='tab:red' if z.merged else 'tab:orange',
                                 alpha=0.9 if last else 0.15, lw=1.2 if last else 0.6))
        for ob in obstacles:
            ax.add_patch(Ellipse((ob.x_m, ob.y_m), 2 * ob.a_m, 2 * ob.b_m,
                                 angle=math.degrees(ob.yaw_rad), color='0.3',
                                 alpha=0.8 if last else 0.08))
    if result.path:
        ax.plot([p[1] for p in result.path], [p[2] for p in result.path], color='tab:blue',
                lw=1.2, label='vehicle (odom)')
    inside = [s for s in result.steps if s.output.inside_zone]
    if inside:
        ax.plot([s.x_m for s in inside], [s.y_m for s in inside], '.', color='tab:red', ms=3,
                label='inside a safety zone')
    if result.goal_xy is not None:
        ax.plot(*result.goal_xy, marker='*', color='tab:green', ms=14, ls='', label='goal')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x east [m]')
    ax.set_ylabel('y north [m]')
    ax.set_title(title, fontsize=10)
    ax.legend(loc='best', fontsize=8)
    ax.grid(alpha=0.3)
    t0 = result.start_ns
    ts = [(s.t_ns - t0) * 1e-9 for s in result.steps]
    ax_r.plot(ts, [s.output.turn_rate_radps for s in result.steps], lw=1.0,
              label='guidance/turn_rate')
    ax_r.plot(ts, [s.cmd_wz_radps for s in result.steps], lw=0.8, alpha=0.7,
              label='guidance/cmd_vel angular.z')
    lim = params.guidance.max_turn_rate_radps
    ax_r.axhline(lim, color='0.5', ls='--', lw=0.8)
    ax_r.axhline(-lim, color='0.5', ls='--', lw=0.8)
    ax_r.set_xlabel('bag time [s]')
    ax_r.set_ylabel('turn rate [rad/s]')
    ax_r.legend(loc='best', fontsize=8)
    ax_r.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format='png')
    plt.close(fig)


# -- command line ------------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print one line naming the problem and exit with status 2."""
        self.exit(EXIT_ERROR, f'{self.prog}: error: {one_line(message)} (see --help)\n')


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``replay``."""
    p = _Parser(
        prog='replay',
        description='Replay a recorded bag offline (no DDS) through the guidance, '
                    'deterministically, on bag time at rate_hz.',
        epilog='Exit status: 0 success, 1 --compare beyond tolerance, 2 bad input '
               '(one line on stderr). Outputs are written to temporary files and moved into '
               'place only when everything succeeded.')
    p.add_argument('bag', metavar='BAG',
                   help='rosbag2 directory (mcap or sqlite3 storage) or a bare .mcap file')
    p.add_argument('--method', choices=METHODS,
                   help='guidance method (overrides --params; default: the node default, '
                        'geometric)')
    p.add_argument('--params', metavar='FILE.yaml',
                   help='guidance_node parameters file ("guidance_node: ros__parameters:" '
                        'or "/**:")')
    p.add_argument('--out', metavar='DIR',
                   help='write the replayed guidance/* topics as a rosbag2 (mcap) directory; '
                        'DIR must not exist')
    p.add_argument('--with-inputs', action='store_true',
                   help='with --out: copy the input topics too (one file for Foxglove)')
    p.add_argument('--summary', metavar='FILE.json', help='write a JSON summary')
    p.add_argument('--plot', metavar='FILE.png', help='draw path, zones and turn rate')
    p.add_argument('--compare', action='store_true',
                   help='compare with the guidance/* topics recorded in BAG; exit 1 beyond '
                        'tolerance')
    p.add_argument('--tolerance', type=float, default=DEFAULT_TOLERANCE,
                   help='largest accepted --compare deviation: rad for course and gradient '
                        'direction, rad/s for turn_rate and cmd_vel (default %(default)g)')
    p.add_argument('--window', type=float, metavar='S',
                   help='--compare: inputs stamped up to this many seconds after the '
                        'odometry sample of a recorded output may have reached the node before '
                        'its tick (default: one guidance period)')
    for role, flag in (('odom', 'odom'), ('obstacles', 'obstacles'), ('current', 'current'),
                       ('goal', 'goal')):
        p.add_argument(f'--{flag}-topic', metavar='TOPIC', dest=f'{role}_topic',
                       help=f'{ROLE_SUFFIX_TYPE[role][1]} topic (default: the topic named '
                            f'".../{ROLE_SUFFIX_TYPE[role][0]}")')
    p.add_argument('--no-progress', action='store_true', help='never show a progress bar')
    return p


def _fail(message: str) -> int:
    """Print one line on stderr and return the error exit status."""
    print(f'replay: error: {one_line(message)}', file=sys.stderr)
    return EXIT_ERROR


def _temp_beside(path: str, suffix: str, flag: str) -> str:
    """Create an empty temporary file in the directory of ``path``; return its name."""
    parent = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(parent, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f'.{os.path.basename(path)}.', suffix=suffix,
                                    dir=parent)
    except OSError as err:
        raise ReplayError(f'{flag} {path}: cannot write: {err.strerror or err}') from None
    os.close(fd)
    return name


def _check_output(path: Optional[str], flag: str) -> None:
    """Refuse, before any work, an output file that cannot be written where it is asked for."""
    if path is None:
        return
    if os.path.isdir(path):
        raise ReplayError(f'{flag} {path} is a directory')
    parent = os.path.dirname(os.path.abspath(path))
    while not os.path.isdir(parent):  # created at the end: check the nearest existing ancestor
        if os.path.lexists(parent) or os.path.dirname(parent) == parent:
            raise ReplayError(f'{flag} {path}: cannot write: {parent} is not a directory')
        parent = os.path.dirname(parent)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ReplayError(f'{flag} {path}: cannot write in {parent}')


def run(args: argparse.Namespace) -> int:
    """Run ``replay`` on parsed arguments; return the exit status."""
    if not math.isfinite(args.tolerance) or args.tolerance < 0.0:
        raise ReplayError(f'--tolerance must be a finite number >= 0 (got {args.tolerance})')
    if args.window is not None and not (math.isfinite(args.window) and args.window >= 0.0):
        raise ReplayError(f'--window must be a finite number >= 0 (got {args.window})')
    if args.with_inputs and not args.out:
        raise ReplayError('--with-inputs needs --out DIR')
    values = parameters_from_yaml(args.params) if args.params else {}
    if args.method:
        values['method'] = args.method
    params = session_params(values)
    if args.out and os.path.lexists(args.out):
        raise ReplayError(f'--out {args.out} exists already, not overwriting')
    _check_output(args.summary, '--summary')
    _check_output(args.plot, '--plot')
    overrides = {role: getattr(args, f'{role}_topic') for role in INPUT_ROLES
                 if getattr(args, f'{role}_topic')}
    progress = not args.no_progress
    temps: List[str] = []
    writer: Optional[BagWriter] = None
    try:
        with BagReader(args.bag, topics=overrides) as reader:
            wall0 = time.perf_counter()
            writer = BagWriter(args.out) if args.out else None
            result = replay(reader, params, writer=writer, with_inputs=args.with_inputs,
                            progress=progress)
            wall_s = time.perf_counter() - wall0
            cmp_result = (compare(reader, params, tolerance=args.tolerance,
                                  window_s=args.window, progress=progress)
                          if args.compare else None)
        info = summary(result, params, str(args.bag), wall_s)
        if cmp_result is not None:
            info['compare'] = cmp_result.as_dict()
        summary_tmp = plot_tmp = None
        if args.summary:
            summary_tmp = _temp_beside(args.summary, '.json', '--summary')
            temps.append(summary_tmp)
            with open(summary_tmp, 'w', encoding='utf-8') as stream:
                json.dump(info, stream, indent=2, allow_nan=False)
                stream.write('\n')
        if args.plot:
            plot_tmp = _temp_beside(args.plot, '.png', '--plot')
            temps.append(plot_tmp)
            plot(result, params, plot_tmp,
                 f'replay of {Path(args.bag).name} ({params.guidance.method})')
        if writer is not None:
            writer.close()
            writer = None
        if summary_tmp:
            os.replace(summary_tmp, args.summary)
            temps.remove(summary_tmp)
        if plot_tmp:
            os.replace(plot_tmp, args.plot)
            temps.remove(plot_tmp)
    finally:
        if writer is not None:
            writer.abort()
        for name in temps:
            try:
                os.unlink(name)
            except OSError:
                pass
    speed = info.get('speed_x')
    print(f'replay: {info["setpoints"]} setpoints in {info["ticks"]} ticks from '
          f'{info["duration_s"]:.1f} s of bag ({params.guidance.method}, '
          f'{params.rate_hz:g} Hz) in {wall_s:.2f} s'
          + (f' ({speed:.0f}x real time)' if speed else '')
          + ''.join(f'; {n} ticks {state}' for state, n in info['states'].items()
                    if state != 'ok'))
    if cmp_result is not None:
        print(cmp_result.describe())
        return EXIT_OK if cmp_result.passed else EXIT_COMPARE_FAILED
    return EXIT_OK


def main(argv: Optional[Iterable[str]] = None) -> int:
    """Entry point of ``replay``."""
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as done:  # --help (0) or a usage error (2, one line already printed)
        return int(done.code or 0)
    try:
        return run(args)
    except (BagError, ReplayError) as err:
        return _fail(str(err))
    except KeyboardInterrupt:
        print('replay: interrupted', file=sys.stderr)
        return 130
    except OSError as err:
        return _fail(f'{err.filename or ""}: {err.strerror or err}')
    except Exception as err:  # noqa: B902 - last resort: one line, never a traceback
        return _fail(f'{type(err).__name__}: {err}')


if __name__ == '__main__':
    sys.exit(main())
