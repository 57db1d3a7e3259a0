"""
The soak over DDS: random scenarios back to back through one long-lived guidance_node.

The library of the ``soak`` command. One ``guidance_node`` process lives through the whole soak
(its memory and CPU are what a long mission meets); each scenario (``scenario_gen`` seeds S, S+1,
..., or S .. S+N-1 over and over with ``cycle`` N; the ``--faults`` put over each) is flown by a
fresh ``sim_vehicle`` process, which owns simulated time from 0. Between two scenarios the guidance
is reset the way a mission layer does it, through its lifecycle (deactivate, cleanup, configure:
obstacles and goal forgotten, subscriptions and timers created anew); the new goal then comes from
``goal_pose``. The guidance is activated once its inactive diagnostics show the new run's odometry
(as a mission layer activates it when the navigation is up): an active guidance without odometry
reports ERROR 'no odometry received' (INTERFACE.md), which is right on a vehicle and would only
count the soak's own start-up order here. It starts with ``autostart:=false`` for the same reason.
A monitor node in this process reads ``/diagnostics`` (step time, ERROR statuses) and samples the
processes' RSS and CPU time from /proc every ``sample_period_s`` wall seconds. Figures:
``deepc_avoidance.evaluation.soak``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
import os
import shutil
import subprocess
import tempfile
import time
from typing import Any, Callable, Dict, List, Mapping, Optional

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
import yaml

from .supervisor import (_stop, ClosedLoopError, guidance_command, last_line, PACKAGE_ROOT,
                         sim_command)
from .. import diagnostics as D
from ..evaluation import soak as figures
from ..params import scenario_values
from ..scenario_gen import generate_dict
from ..sim.faults import overlay_faults
from ..sim.scenario import parse_scenario, Scenario

RESET_TRANSITIONS = (Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP,
                     Transition.TRANSITION_CONFIGURE)
"""The lifecycle transitions that reset the guidance between two scenarios (to inactive)."""

ODOMETRY_WAIT_S = 60.0
"""Wall time the inactive guidance may take to show the new run's odometry [s]."""

SERVICE_TIMEOUT_S = 20.0
"""Wall time a lifecycle transition may take [s]."""

RUN_FIELDS = ('scenario', 'reached', 'collision', 'min_clearance', 'time_to_goal', 'duration',
              'wall_time_s', 'p99_step_us', 'sync_waits', 'start_h', 'fault_counts')
"""Fields of each run in the report (``run_rows``; from sim_vehicle's summary)."""

NOT_EXPECTED_FIELDS = ('scenario', 'reached', 'collision', 'min_clearance', 'start_h')
"""Fields of the runs that were not as their scenario expects."""


@dataclass
class SoakConfig:
    """
    What to soak.

    :ivar hours: simulated hours to fly (the last scenario is finished).
    :ivar rtf: real-time factor of sim_vehicle.
    :ivar seed: seed of the first scenario (then seed + 1, ...).
    :ivar method: guidance method.
    :ivar faults: a ``faults`` mapping put over every scenario (None: none).
    :ivar warmup_h: simulated hours of warm-up before the RSS growth is measured.
    :ivar window_h: length of the first / last step-time window [h].
    :ivar sample_period_s: wall seconds between process samples.
    :ivar report: JSON file rewritten after every scenario (None: none).
    :ivar cycle: fly seeds seed .. seed + cycle - 1 over and over (0: never repeat).
    """

    hours: float
    rtf: float = 40.0
    seed: int = 0
    method: str = 'geometric'
    faults: Optional[Mapping[str, Any]] = None
    warmup_h: float = 0.25
    window_h: float = 1.0
    sample_period_s: float = 2.0
    report: Optional[str] = None
    cycle: int = 0

    def seed_of(self, run: int) -> int:
        """Return the scenario seed of run ``run`` (0, 1, ...)."""
        return self.seed + (run % self.cycle if self.cycle else run)


@dataclass
class _Samples:
    wall_s: List[float] = field(default_factory=list)
    sim_h: List[float] = field(default_factory=list)
    rss_kib: List[float] = field(default_factory=list)
    cpu_s: List[float] = field(default_factory=list)


class SoakMonitor(Node):
    """Reads /diagnostics (step times, ERROR statuses) and calls the guidance's lifecycle."""

    def __init__(self, context: Context) -> None:
        """Subscribe /diagnostics; create the change_state client."""
        super().__init__('soak_monitor', context=context)
        self.offset_s = 0.0                 # simulated time of the runs before this one [s]
        self.in_run = False                 # a sim_vehicle is flying (not: a reset)
        self.step_h: List[float] = []
        self.step_us: List[float] = []
        self.step_run: List[int] = []       # index of the run of each step-time sample
        self.step_cpu_us: List[float] = []  # the same samples' CPU time (nan: not reported)
        self.run_index = 0
        self.errors: List[Any] = []         # (soak time [h], time into the run [s], message)
        self.odometry_seen = False          # an inactive diagnostic of this run had odometry
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.change_state = self.create_client(ChangeState, '/guidance_node/change_state')

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        run_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if not self.in_run:                 # the reset before a run: its start
            run_s = 0.0
        t_h = (self.offset_s + run_s) / 3600.0
        for status in msg.status:
            level = status.level if isinstance(status.level, int) else ord(status.level)
            values = {kv.key: kv.value for kv in status.values}
            if level == D.ERROR:
                self.errors.append((t_h, run_s, status.message))
            if (self.in_run and values.get(D.LIFECYCLE) == 'inactive'
                    and _finite(values.get(D.ODOMETRY_AGE_S))):
                self.odometry_seen = True
            us = _number(values.get(D.COMPUTE_TIME_US))
            if math.isfinite(us) and run_s > 0.0 and self.in_run:
                self.step_h.append(t_h)
                self.step_us.append(us)
                self.step_run.append(self.run_index)
                self.step_cpu_us.append(_number(values.get(D.COMPUTE_CPU_TIME_US)))


def _number(text: Optional[str]) -> float:
    try:
        return float(text) if text is not None else math.nan
    except ValueError:
        return math.nan


def _finite(text: Optional[str]) -> bool:
    return math.isfinite(_number(text))


def soak_scenario(seed: int, faults: Optional[Mapping[str, Any]]) -> Dict[str, Any]:
    """Return the raw scenario of ``seed`` (``scenario_gen``) with ``faults`` put over it."""
    raw = generate_dict(seed)
    raw['name'] = f'random_{int(seed)}'
    if faults:
        scenario = parse_scenario(raw)
        spec = overlay_faults(scenario.faults, faults)
        raw['faults'] = {
            'seed': spec.seed,
            'odom': {'drop': spec.odom.drop, 'delay': spec.odom.delay_s,
                     'jitter': spec.odom.jitter_s, 'duplicate': spec.odom.duplicate,
                     'reorder': spec.odom.reorder},
            'sonar': {'drop': spec.sonar.drop, 'delay': spec.sonar.delay_s,
                      'jitter': spec.sonar.jitter_s, 'duplicate': spec.sonar.duplicate,
                      'reorder': spec.sonar.reorder},
            'sonar_outages': [{'start': o.start_s, 'duration': o.duration_s}
                              for o in spec.sonar_outages]}
    return raw


class Soak:
    """One soak: the guidance process, the monitor, the runs and the samples."""

    def __init__(self, config: SoakConfig, env: Dict[str, str],
                 progress: Optional[Callable[[str], None]] = None) -> None:
        """Prepare the working directory; nothing runs yet."""
        self.config = config
        self.env = env
        self.progress = progress or (lambda line: None)
        self.workdir = tempfile.mkdtemp(prefix='soak-')
        self.runs: List[Dict[str, Any]] = []
        self.samples: Dict[str, _Samples] = {'guidance_node': _Samples(),
                                             'soak_monitor': _Samples()}
        self.sim_peaks: List[Dict[str, Any]] = []
        self.guidance: Optional[subprocess.Popen] = None
        self.guidance_values: Dict[str, float] = {}
        self.wall_start = time.monotonic()
        self.failure: Optional[str] = None
        self.context = Context()
        # no rclpy SIGINT handler: Ctrl-C must raise KeyboardInterrupt here, so that the soak
        # stops with the figures so far (rclpy's handler only shuts the context down)
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.monitor = SoakMonitor(self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.monitor)
        self._next_sample = 0.0

    # -- plumbing ---------------------------------------------------------------------------

    def _spin(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def _sample(self, sim: Optional[subprocess.Popen], run_s: float,
                force: bool = False) -> None:
        now = time.monotonic()
        if not force and now < self._next_sample:
            return
        self._next_sample = now + self.config.sample_period_s
        sim_h = (self.monitor.offset_s + run_s) / 3600.0
        pids = {'guidance_node': self.guidance.pid if self.guidance else None,
                'soak_monitor': os.getpid()}
        for name, pid in pids.items():
            got = figures.read_proc(pid) if pid else None
            if got is not None:
                s = self.samples[name]
                s.wall_s.append(now - self.wall_start)
                s.sim_h.append(sim_h)
                s.rss_kib.append(got[0])
                s.cpu_s.append(got[1])
        if sim is not None and sim.poll() is None:
            got = figures.read_proc(sim.pid)
            if got is not None:
                peak = self.sim_peaks[-1]
                peak['rss_max_kib'] = max(peak['rss_max_kib'], got[0])
                peak['cpu_s'] = got[1]

    def _transition(self, transition_id: int) -> None:
        request = ChangeState.Request()
        request.transition.id = transition_id
        future = self.monitor.change_state.call_async(request)
        deadline = time.monotonic() + SERVICE_TIMEOUT_S
        while not future.done():
            self._spin(0.05)
            self._check_guidance()
            if time.monotonic() > deadline:
                raise ClosedLoopError(f'guidance_node: lifecycle transition {transition_id} '
                                      f'not answered within {SERVICE_TIMEOUT_S:.0f} s')
        if not future.result().success:
            raise ClosedLoopError(f'guidance_node refused lifecycle transition {transition_id}')

    def _check_guidance(self) -> None:
        if self.guidance is not None and self.guidance.poll() is not None:
            raise ClosedLoopError(f'guidance_node exited with status {self.guidance.returncode}:'
                                  f' {last_line(os.path.join(self.workdir, "guidance.log"))}')

    def _start_guidance(self, scenario: Scenario) -> None:
        self.guidance_values = scenario_values(scenario)
        self._glog = open(os.path.join(self.workdir, 'guidance.log'), 'wb')
        cmd = guidance_command(scenario, self.config.method) + ['-p', 'autostart:=false']
        self.guidance = subprocess.Popen(cmd,
                                         env=self.env, cwd=PACKAGE_ROOT, stdout=self._glog,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        up_by = time.monotonic() + 60.0
        while not (self.monitor.change_state.service_is_ready()
                   and self.monitor.count_publishers('guidance/turn_rate') > 0):
            self._spin(0.1)
            self._check_guidance()
            if time.monotonic() > up_by:
                raise ClosedLoopError('guidance_node did not come up within 60 s')

    # -- one run ----------------------------------------------------------------------------

    def fly(self, seed: int) -> Dict[str, Any]:
        """Fly the scenario of ``seed``; return its row."""
        cfg = self.config
        raw = soak_scenario(seed, cfg.faults)
        scenario = parse_scenario(raw)
        if self.guidance is None:
            self._start_guidance(scenario)      # unconfigured (autostart:=false)
            self._transition(Transition.TRANSITION_CONFIGURE)
        else:
            if scenario_values(scenario) != self.guidance_values:
                raise ClosedLoopError(f'{scenario.name}: vehicle parameters differ from the '
                                      f'first scenario (the soak keeps one guidance_node)')
            for transition in RESET_TRANSITIONS:
                self._transition(transition)
        # diagnostics the reset published (stamped with the previous run's end) may arrive
        # after the answer: take them now, as the reset's, before the next run
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            self._spin(0.05)
        path = os.path.join(self.workdir, 'scenario.yaml')
        with open(path, 'w', encoding='utf-8') as f:
            yaml.safe_dump(raw, f)
        summary = os.path.join(self.workdir, 'summary.json')
        if os.path.exists(summary):
            os.unlink(summary)
        start_file = os.path.join(self.workdir, 'start')    # the guidance is up: start at once
        with open(start_file, 'w', encoding='utf-8') as f:
            f.write('go\n')
        cmd = sim_command(path, summary, cfg.method, cfg.rtf, start_file)
        cmd = [('wait_for_subscribers:=1' if a == 'wait_for_subscribers:=2' else a) for a in cmd]
        self.sim_peaks.append({'seed': seed, 'rss_max_kib': 0.0, 'cpu_s': None})
        with open(os.path.join(self.workdir, 'sim.log'), 'wb') as slog:
            sim = subprocess.Popen(cmd, env=self.env, cwd=PACKAGE_ROOT, stdout=slog,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            self.monitor.odometry_seen = False
            self.monitor.in_run = True
            try:
                self._activate_on_odometry(sim)
                timeout_s = 120.0 + 3.0 * scenario.max_time / cfg.rtf
                start = time.monotonic()
                while sim.poll() is None:
                    self._spin(0.05)
                    run_s = self.monitor.step_h[-1] * 3600.0 - self.monitor.offset_s \
                        if self.monitor.step_h else 0.0
                    self._sample(sim, max(0.0, run_s))
                    self._check_guidance()
                    if time.monotonic() - start > timeout_s:
                        raise ClosedLoopError(f'{scenario.name}: timeout after '
                                              f'{timeout_s:.0f} s wall time')
            finally:
                _stop(sim)
        end = time.monotonic() + 0.3                # the last diagnostics in flight
        while time.monotonic() < end:
            self._spin(0.05)
        self.monitor.in_run = False
        if sim.returncode != 0:
            raise ClosedLoopError(f'sim_vehicle exited with status {sim.returncode}: '
                                  f'{last_line(os.path.join(self.workdir, "sim.log"))}')
        try:
            with open(summary, 'r', encoding='utf-8') as f:
                row = json.load(f)
        except (OSError, ValueError) as exc:
            raise ClosedLoopError(f'no summary from sim_vehicle: {exc}') from None
        row['seed'] = seed
        row['expect_reached'] = scenario.expect.reached
        row['expect_collision'] = scenario.expect.collision
        row['start_h'] = self.monitor.offset_s / 3600.0
        self.monitor.offset_s += float(row['duration'])
        self._sample(None, 0.0, force=True)
        self.runs.append(row)
        return row

    def _activate_on_odometry(self, sim: subprocess.Popen) -> None:
        """Activate the guidance once its inactive diagnostics show the run's odometry."""
        deadline = time.monotonic() + ODOMETRY_WAIT_S
        while not self.monitor.odometry_seen:
            self._spin(0.005)
            self._check_guidance()
            if sim.poll() is not None:
                return                          # reported by the caller (exit status, log)
            if time.monotonic() > deadline:
                raise ClosedLoopError(f'guidance_node showed no odometry of the run within '
                                      f'{ODOMETRY_WAIT_S:.0f} s')
        self._transition(Transition.TRANSITION_ACTIVATE)

    def run(self) -> Dict[str, Any]:
        """Fly until ``hours`` of simulated time; return the report (also on a failure)."""
        cfg = self.config
        try:
            while self.monitor.offset_s < cfg.hours * 3600.0:
                self.monitor.run_index = len(self.runs)
                row = self.fly(cfg.seed_of(len(self.runs)))
                self.progress(
                    f'{row["scenario"]}: reached={row["reached"]} collision={row["collision"]} '
                    f'clearance={row["min_clearance"]:.1f} m, {row["duration"]:.0f} s in '
                    f'{row["wall_time_s"]:.1f} s wall; soak {self.monitor.offset_s / 3600:.2f}'
                    f' / {cfg.hours:g} h simulated')
                if cfg.report:
                    self.write_report()
        except ClosedLoopError as exc:
            self.failure = str(exc)
        except KeyboardInterrupt:
            self.failure = 'interrupted'
        return self.report()

    def report(self) -> Dict[str, Any]:
        """Return the figures measured so far."""
        cfg = self.config
        wall_s = time.monotonic() - self.wall_start
        sim_s = self.monitor.offset_s
        nodes = {}
        for name, s in self.samples.items():
            nodes[name] = dict(figures.memory_figures(s.sim_h, s.rss_kib, cfg.warmup_h),
                               **figures.cpu_figures(s.wall_s, s.cpu_s, s.sim_h))
        peaks = [p['rss_max_kib'] / figures.KIB_PER_MIB for p in self.sim_peaks
                 if p['rss_max_kib'] > 0.0]
        nodes['sim_vehicle'] = {
            'note': 'a fresh process per scenario: peak RSS per run',
            'runs_sampled': len(peaks),
            'first_peak_mib': peaks[0] if peaks else None,
            'last_peak_mib': peaks[-1] if peaks else None,
            'max_peak_mib': max(peaks) if peaks else None,
            'cpu_s_per_sim_h': (sum(p['cpu_s'] or 0.0 for p in self.sim_peaks)
                                / (sim_s / 3600.0) if sim_s > 0 else None)}
        expected = [r for r in self.runs
                    if bool(r['reached']) == r['expect_reached']
                    and bool(r['collision']) == r['expect_collision']]
        return {
            'simulated_h': sim_s / 3600.0,
            'wall_h': wall_s / 3600.0,
            'real_time_factor_set': cfg.rtf,
            'real_time_factor_overall': sim_s / wall_s if wall_s > 0 else None,
            'seeds': [cfg.seed, max(r['seed'] for r in self.runs)] if self.runs else [],
            'cycle': cfg.cycle,
            'method': cfg.method,
            'faults': dict(cfg.faults) if cfg.faults else None,
            'runs': len(self.runs),
            'reached': sum(1 for r in self.runs if r['reached']),
            'collisions': sum(1 for r in self.runs if r['collision']),
            'as_expected': len(expected),
            'not_as_expected': [{k: r.get(k) for k in NOT_EXPECTED_FIELDS}
                                for r in self.runs if r not in expected],
            'sync_waits': sum(int(r.get('sync_waits') or 0) for r in self.runs),
            'warmup_h': cfg.warmup_h,
            'nodes': nodes,
            'step_time': figures.drift_figures(self.monitor.step_h, self.monitor.step_us,
                                               cfg.window_h),
            'step_cpu_time': figures.drift_figures(self.monitor.step_h,
                                                   self.monitor.step_cpu_us, cfg.window_h),
            'step_time_by_cycle': (figures.cycle_drift_figures(
                self.monitor.step_run, self.monitor.step_us, cfg.cycle, len(self.runs))
                if cfg.cycle else None),
            'step_cpu_time_by_cycle': (figures.cycle_drift_figures(
                self.monitor.step_run, self.monitor.step_cpu_us, cfg.cycle, len(self.runs))
                if cfg.cycle else None),
            'step_samples': len(self.monitor.step_us),
            'error_diagnostics': figures.error_summary(self.monitor.errors),
            'failure': self.failure,
            'run_rows': [{k: r.get(k) for k in RUN_FIELDS} for r in self.runs],
        }

    def write_report(self) -> None:
        """Write the report JSON (atomically)."""
        from ..atomic import write_json_atomic
        write_json_atomic(self.config.report, self.report())

    def close(self) -> None:
        """Stop the guidance, shut the monitor down, remove the working directory."""
        _stop(self.guidance)
        if self.guidance is not None:
            self._glog.close()
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.monitor.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
        if self.failure is None:
            shutil.rmtree(self.workdir, ignore_errors=True)
