"""
The closed loop over DDS: guidance_node and sim_vehicle as processes, recorded in-process.

The library of the ``closed_loop`` command: the two command lines (the scenario's parameters
through ``deepc_avoidance.params.scenario_values``), a private ROS domain, the start-up order
(the recorder must hear the guidance before the simulator, which owns time, starts), the
supervision (a process dying, a timeout), the summary row and the two pictures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Dict, List, Optional, Tuple

from ..atomic import write_json_atomic
from ..params import scenario_values
from ..sim.runner import sensor_of
from ..sim.scenario import Scenario
from ..text import one_line

PROG = 'closed_loop'
"""The command this serves (prefix of its progress lines)."""

GUIDANCE_START_TIMEOUT_S = 60.0
"""Wall time the guidance_node process may take to come up [s]."""


def run_timeout_s(max_time_s: float, real_time_factor: float) -> float:
    """Return the wall time [s] the simulated run may take once started (then: timeout)."""
    return 120.0 + 3.0 * max_time_s / real_time_factor


def worst_case_wall_s(max_time_s: float, real_time_factor: float) -> float:
    """Return the longest closed_loop waits before giving up on its own [s].

    The guidance start-up wait, the run's timeout, the last 0.5 s of messages and the stop of
    up to three processes (SIGINT, then SIGKILL, 5 s each wait): a supervisor of closed_loop
    (a test) must wait longer than this, or it cuts off closed_loop's own error line.
    """
    return (GUIDANCE_START_TIMEOUT_S + run_timeout_s(max_time_s, real_time_factor) + 0.5 +
            3 * 2 * 5.0)


class ClosedLoopError(Exception):
    """The closed loop failed (one-line message)."""


def one_line_error(text: object) -> str:
    """Return an error text on one line (``unknown error`` when blank)."""
    return one_line(text, max_chars=None, empty='unknown error')


def _float_arg(value: float) -> str:
    return repr(float(value))


PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
"""Directory holding the ``deepc_avoidance`` package that runs this command: the child processes
run from it (``python -m`` puts the working directory first on ``sys.path``), so they execute the
same code as closed_loop itself (installed or source tree)."""


def ros_env() -> Dict[str, str]:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (PACKAGE_ROOT, env.get('PYTHONPATH')) if p)
    if not env.get('ROS_DOMAIN_ID'):
        env['ROS_DOMAIN_ID'] = str(50 + os.getpid() % 50)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def guidance_command(scenario: Scenario, method: str) -> List[str]:
    """Command line of the guidance_node process for a scenario."""
    params = {'use_sim_time': 'true', 'method': method}
    params.update((name, _float_arg(value)) for name, value in scenario_values(scenario).items())
    cmd = [sys.executable, '-m', 'deepc_avoidance.ros.guidance_node', '--ros-args']
    for name, value in params.items():
        cmd += ['-p', f'{name}:={value}']
    return cmd


def sonar_command(scenario: Scenario) -> List[str]:
    """Command line of the sonar_obstacles process (``--sensor scan``): the scenario's mount."""
    m = scenario.sonar.mount
    params = {'use_sim_time': 'true', 'mount_x': _float_arg(m.x), 'mount_y': _float_arg(m.y),
              'mount_yaw': _float_arg(m.yaw), 'max_range': _float_arg(scenario.sonar.range_m)}
    cmd = [sys.executable, '-m', 'deepc_avoidance.ros.sonar_obstacles_node', '--ros-args']
    for name, value in params.items():
        cmd += ['-p', f'{name}:={value}']
    return cmd


def sim_command(scenario_path: str, summary_path: str, method: str, rtf: float,
                start_file: str = '', sensor: str = 'markers') -> List[str]:
    """Command line of the sim_vehicle process (``sensor``: markers or scan)."""
    params = {
        'use_sim_time': 'true', 'scenario': scenario_path, 'summary': summary_path,
        'method': method, 'real_time_factor': _float_arg(rtf),
        # guidance_node and the recorder (and sonar_obstacles with raw scans)
        'wait_for_subscribers': '3' if sensor == 'scan' else '2',
        'wait_for_guidance': '60.0',        # a loaded machine may start slowly
        'start_file': start_file,
        'sensor': sensor,
    }
    cmd = [sys.executable, '-m', 'deepc_avoidance.ros.sim_vehicle_node', '--ros-args']
    for name, value in params.items():
        cmd += ['-p', f'{name}:={value}']
    return cmd


def last_line(path: str, empty: str = '') -> str:
    """Return the last non-blank line of a log file (``empty`` when none or unreadable)."""
    try:
        with open(path, 'r', encoding='utf-8', errors='replace') as f:
            lines = [ln.strip() for ln in f.read().splitlines() if ln.strip()]
    except OSError:
        return empty
    return lines[-1] if lines else empty


def _check_alive(proc: subprocess.Popen, name: str, log: str) -> None:
    if proc.poll() is not None:
        raise ClosedLoopError(f'{name} exited with status {proc.returncode}: {last_line(log)}')


def _stop(proc: Optional[subprocess.Popen], timeout_s: float = 5.0) -> None:
    if proc is None or proc.poll() is not None:
        return
    try:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=timeout_s)


def picture_paths(summary_path: str) -> Dict[str, str]:
    """Return the PNG files written next to a summary: ``paths`` and ``turn_rate``."""
    stem = os.path.splitext(os.path.abspath(summary_path))[0]
    return {'paths': stem + '_paths.png', 'turn_rate': stem + '_turn_rate.png'}


class _Progress:
    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.tty = sys.stderr.isatty()
        self.last = 0.0
        self.printed = False

    def show(self, recorder: Any, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last < (0.5 if self.tty else 10.0):
            return
        self.last = now
        node = recorder.node
        if node.path_t_s:
            t = node.path_t_s[-1]
            gx, gy = self.scenario.goal
            dist = math.hypot(gx - node.path_x_m[-1], gy - node.path_y_m[-1])
            text = (f'{PROG}: {self.scenario.name}: t = {t:6.1f} / {self.scenario.max_time:g} s, '
                    f'{dist:6.1f} m to goal, {node.total} messages')
        else:
            text = f'{PROG}: {self.scenario.name}: waiting for the simulator ...'
        if self.tty:
            sys.stderr.write('\r' + text.ljust(90)[:110])
            self.printed = True
        else:
            sys.stderr.write(text + '\n')
        sys.stderr.flush()

    def done(self) -> None:
        if self.tty and self.printed:
            sys.stderr.write('\n')
            sys.stderr.flush()


class Run:
    """The files and processes of one closed-loop run (removed again unless kept)."""

    def __init__(self, args: argparse.Namespace, scenario: Scenario, env: Dict[str, str]) -> None:
        self.args = args
        self.scenario = scenario
        self.env = env
        self.workdir = tempfile.mkdtemp(prefix='closed_loop-')
        self.summary_path = os.path.abspath(args.summary) if args.summary else \
            os.path.join(self.workdir, 'summary.json')
        self.sim_summary = os.path.join(self.workdir, 'sim_summary.json')
        self.start_file = os.path.join(self.workdir, 'start')
        self.logs = {'guidance': os.path.join(self.workdir, 'guidance.log'),
                     'sim': os.path.join(self.workdir, 'sim.log'),
                     'sonar': os.path.join(self.workdir, 'sonar.log')}
        self.sensor = sensor_of(scenario, getattr(args, 'sensor', None))
        self.guidance: Optional[subprocess.Popen] = None
        self.sim: Optional[subprocess.Popen] = None
        self.sonar: Optional[subprocess.Popen] = None

    def _popen(self, cmd: List[str], log: Any) -> subprocess.Popen:
        return subprocess.Popen(cmd, env=self.env, cwd=PACKAGE_ROOT, stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def start(self, glog: Any, slog: Any) -> None:
        """Start guidance_node, sim_vehicle (and sonar_obstacles: --sensor scan)."""
        args = self.args
        self.guidance = self._popen(guidance_command(self.scenario, args.method), glog)
        if self.sensor == 'scan':
            self._sonar_log = open(self.logs['sonar'], 'w', encoding='utf-8')
            self.sonar = self._popen(sonar_command(self.scenario), self._sonar_log)
        self.sim = self._popen(sim_command(os.path.abspath(args.scenario), self.sim_summary,
                                           args.method, args.real_time_factor,
                                           self.start_file, self.sensor), slog)

    def _check_nodes(self) -> None:
        _check_alive(self.guidance, 'guidance_node', self.logs['guidance'])
        if self.sonar is not None:
            _check_alive(self.sonar, 'sonar_obstacles', self.logs['sonar'])

    def supervise(self, recorder: Any) -> None:
        """Start the simulator once the recorder hears the guidance; wait for the end."""
        sim = self.sim
        timeout_s = run_timeout_s(self.scenario.max_time, self.args.real_time_factor)
        progress = _Progress(self.scenario)
        try:
            # the recorder must hear the guidance from its first setpoint: the simulator
            # (which owns time) starts when the start file appears, once it is matched
            up_by = time.monotonic() + GUIDANCE_START_TIMEOUT_S
            while not recorder.node.sees_guidance() and sim.poll() is None:
                recorder.spin_once(0.05)
                self._check_nodes()
                if time.monotonic() > up_by:
                    raise ClosedLoopError(f'guidance_node did not come up within '
                                          f'{GUIDANCE_START_TIMEOUT_S:.0f} s')
            recorder.spin_for(0.5)
            with open(self.start_file, 'w', encoding='utf-8') as f:
                f.write('go\n')
            start = time.monotonic()
            while sim.poll() is None:
                recorder.spin_once(0.02)
                progress.show(recorder)
                self._check_nodes()
                if time.monotonic() - start > timeout_s:
                    raise ClosedLoopError(f'timeout after {timeout_s:.0f} s wall time')
            recorder.spin_for(0.5)           # the last messages in flight
            progress.show(recorder, force=True)
        finally:
            progress.done()
            self.stop()

    def result_row(self, recorder: Any) -> Dict[str, Any]:
        """Return the simulator's summary row with what the recorder saw added."""
        if self.sim.returncode != 0:
            raise ClosedLoopError(f'sim_vehicle exited with status {self.sim.returncode}: '
                                  f'{last_line(self.logs["sim"])}')
        if recorder.node.errors:
            raise ClosedLoopError(f'cannot record: {recorder.node.errors[0]}')
        try:
            with open(self.sim_summary, 'r', encoding='utf-8') as f:
                row = json.load(f)
        except (OSError, ValueError) as exc:
            raise ClosedLoopError(f'no summary from sim_vehicle: {one_line_error(exc)}') from None
        row['method'] = self.args.method
        row['bag'] = os.path.abspath(self.args.record) if self.args.record else None
        row['messages_recorded'] = recorder.node.total
        row['ros_domain_id'] = int(self.env['ROS_DOMAIN_ID'])
        return row

    def stop(self) -> None:
        """Stop the processes (no-ops once they ended)."""
        _stop(self.sim)
        _stop(self.sonar)
        _stop(self.guidance)
        if self.sonar is not None and not self._sonar_log.closed:
            self._sonar_log.close()

    def clean(self) -> None:
        """Remove the working files after a successful run."""
        for path in (self.sim_summary, self.start_file, *self.logs.values()):
            if os.path.exists(path):
                os.unlink(path)
        if os.path.isdir(self.workdir) and not os.listdir(self.workdir):
            os.rmdir(self.workdir)


def _write_summary(run: Run, row: Dict[str, Any], path_xy: Any, turn_rate: Any) -> None:
    """Draw the two pictures next to the summary, then write the summary JSON."""
    from deepc_avoidance.plotting import plot_paths, plot_turn_rates
    args, scenario = run.args, run.scenario
    pics = picture_paths(run.summary_path)
    plot_paths(pics['paths'], {args.method: path_xy}, scenario=scenario,
               t_end_s=row.get('duration'),
               title=f'{scenario.name}: closed loop over DDS ({args.method})')
    plot_turn_rates(pics['turn_rate'], {args.method: turn_rate},
                    max_turn_rate_radps=scenario.vehicle.max_turn_rate,
                    title=f'{scenario.name}: turn-rate setpoint ({args.method})')
    write_json_atomic(run.summary_path, row)


def _record(run: Run, writer: Any) -> Tuple[Dict[str, Any], Any, Any]:
    """Run the loop with the recorder; return (row, path x/y, turn-rate t/r)."""
    from deepc_avoidance.ros.recorder import RecordingSession
    with RecordingSession(writer) as recorder, \
            open(run.logs['guidance'], 'wb') as glog, open(run.logs['sim'], 'wb') as slog:
        run.start(glog, slog)
        run.supervise(recorder)
        row = run.result_row(recorder)
        node = recorder.node
        path_xy = (list(node.path_x_m), list(node.path_y_m))
        turn_rate = (list(node.turn_rate_t_s), list(node.turn_rate_radps))
    return row, path_xy, turn_rate


def execute(run: Run, writer: Any) -> Dict[str, Any]:
    """
    Fly the closed loop of ``run``, close the bag, write the summary and pictures.

    Returns the summary row. Nothing half-written is left behind: on any failure the bag is
    aborted and both processes are stopped; the working files go only after a success.

    :raises ClosedLoopError: a process failed, no summary, a timeout, an output not writable.
    """
    ok = False
    try:
        row, path_xy, turn_rate = _record(run, writer)
        if writer is not None:
            writer.close()
            writer = None
        if run.args.summary:
            _write_summary(run, row, path_xy, turn_rate)
        ok = True
    except OSError as exc:
        raise ClosedLoopError(f'cannot write output: {one_line_error(exc)}') from None
    finally:
        run.stop()              # no-ops unless an error left a process running
        if writer is not None:
            writer.abort()
        if ok:
            run.clean()
    return row
