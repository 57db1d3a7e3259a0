"""
closed_loop: guidance_node and sim_vehicle as two processes over DDS on one scenario.

Starts ``guidance_node`` (``use_sim_time``, the scenario's vehicle length, cruise speed, turn-rate
limit, heading gain and goal tolerance, ``--method``) and ``sim_vehicle`` (the scenario, the
real-time factor) as separate processes on a private ROS domain, records every contract topic
into a rosbag2 MCAP directory (``--record``) from an in-process rclpy recorder, shows a progress
line, prints a one-line result and writes the summary JSON (``--summary``, the result fields of
INTERFACE.md) plus two pictures next to it: ``<stem>_paths.png`` (path through the obstacles
and safety zones, like the paper's Fig. 11) and ``<stem>_turn_rate.png`` (the turn-rate
setpoint over time, Fig. 12).

Domain: ``ROS_DOMAIN_ID`` when set in the environment (the tests give each run its own),
otherwise 50 + (pid mod 50); discovery is limited to localhost unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` is set.

Exit status: 0 when the run completed and its outcome matches the scenario's ``expect``
(default: goal reached, no collision); 3 when it completed but did not (collision, goal not
reached), 2 for bad arguments, 1 when the closed loop itself failed (a process died, no
summary, timeout). Every failure prints one line naming the problem; no half-written bag,
summary or picture is left behind.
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
from typing import Any, Dict, List, Optional

from deepc_avoidance.atomic import write_json_atomic
from deepc_avoidance.params import scenario_values
from deepc_avoidance.sim.metrics import format_row
from deepc_avoidance.sim.scenario import load_scenario, Scenario, ScenarioError
from deepc_avoidance.types import METHODS

PROG = 'closed_loop'
DEFAULT_RTF = 20.0
"""Default real-time factor of closed_loop (simulated seconds per wall second)."""


GUIDANCE_START_TIMEOUT_S = 60.0
"""Wall time the guidance_node process may take to come up [s]."""


class ClosedLoopError(Exception):
    """The closed loop failed (one-line message)."""


def _one_line(text: object) -> str:
    return ' '.join(str(text).split()) or 'unknown error'


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (math.isfinite(value) and 0.01 <= value <= 1000.0):
        raise argparse.ArgumentTypeError(f'must be within 0.01 .. 1000, got {text!r}')
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f'{PROG}: {_one_line(message)}\n')


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser (flags of INTERFACE.md)."""
    p = _Parser(prog=PROG, description=(
        'Run guidance_node and sim_vehicle as two processes over DDS on one scenario, record '
        'the contract topics to a rosbag2 (MCAP) bag, print the result and write the summary '
        'JSON and two PNGs (<stem>_paths.png, <stem>_turn_rate.png) next to it.'))
    p.add_argument('--scenario', required=True, metavar='FILE', help='scenario YAML file')
    p.add_argument('--method', default='geometric', choices=METHODS,
                   help='guidance method (default: geometric)')
    p.add_argument('--record', metavar='DIR',
                   help='rosbag2 directory to create (MCAP storage); must not exist')
    p.add_argument('--summary', metavar='FILE.json',
                   help='summary JSON to write; the pictures <stem>_paths.png and '
                        '<stem>_turn_rate.png go next to it')
    p.add_argument('--real-time-factor', type=_positive_float, default=DEFAULT_RTF,
                   metavar='X', help=f'simulated seconds per wall second '
                                     f'(default: {DEFAULT_RTF:g})')
    return p


def _float_arg(value: float) -> str:
    return repr(float(value))


PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
"""Directory holding the ``deepc_avoidance`` package that runs this command: the child processes
run from it (``python -m`` puts the working directory first on ``sys.path``), so they execute the
same code as closed_loop itself (installed or source tree)."""


def _ros_env() -> Dict[str, str]:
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


def sim_command(scenario_path: str, summary_path: str, method: str, rtf: float,
                start_file: str = '') -> List[str]:
    """Command line of the sim_vehicle process."""
    params = {
        'use_sim_time': 'true', 'scenario': scenario_path, 'summary': summary_path,
        'method': method, 'real_time_factor': _float_arg(rtf),
        'wait_for_subscribers': '2',        # guidance_node and the recorder
        'wait_for_guidance': '60.0',        # a loaded machine may start slowly
        'start_file': start_file,
    }
    cmd = [sys.executable, '-m', 'deepc_avoidance.ros.sim_vehicle_node', '--ros-args']
    for name, value in params.items():
        cmd += ['-p', f'{name}:={value}']
    return cmd


def _last_line(path: str) -> str:
    try:
        with open(path, 'r', encoding='utf-8', errors='replace') as f:
            lines = [ln.strip() for ln in f.read().splitlines() if ln.strip()]
    except OSError:
        return ''
    return lines[-1] if lines else ''


def _check_alive(proc: subprocess.Popen, name: str, log: str) -> None:
    if proc.poll() is not None:
        raise ClosedLoopError(f'{name} exited with status {proc.returncode}: {_last_line(log)}')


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


def run(args: argparse.Namespace) -> int:
    """Run the closed loop; return the exit status (raises ClosedLoopError on failure)."""
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise _ArgError(_one_line(exc)) from None
    if args.record and os.path.exists(args.record):
        raise _ArgError(f'--record {args.record} exists already, not overwriting')
    env = _ros_env()
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})

    # rclpy and the bag are imported here: --help and argument errors need neither
    from deepc_avoidance.bag import BagError, BagWriter
    from deepc_avoidance.plotting import plot_paths, plot_turn_rates
    from deepc_avoidance.ros.recorder import RecordingSession

    workdir = tempfile.mkdtemp(prefix='closed_loop-')
    summary_path = os.path.abspath(args.summary) if args.summary else \
        os.path.join(workdir, 'summary.json')
    sim_summary = os.path.join(workdir, 'sim_summary.json')
    start_file = os.path.join(workdir, 'start')
    logs = {'guidance': os.path.join(workdir, 'guidance.log'),
            'sim': os.path.join(workdir, 'sim.log')}
    writer = None
    if args.record:
        try:
            writer = BagWriter(args.record)
        except BagError as exc:
            raise _ArgError(_one_line(exc)) from None
    guidance = sim = None
    ok = False
    rtf = args.real_time_factor
    timeout_s = 120.0 + 3.0 * scenario.max_time / rtf
    try:
        with RecordingSession(writer) as recorder, \
                open(logs['guidance'], 'wb') as glog, open(logs['sim'], 'wb') as slog:
            guidance = subprocess.Popen(guidance_command(scenario, args.method), env=env,
                                        cwd=PACKAGE_ROOT, stdout=glog,
                                        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            sim = subprocess.Popen(sim_command(os.path.abspath(args.scenario), sim_summary,
                                               args.method, rtf, start_file),
                                   env=env, cwd=PACKAGE_ROOT, stdout=slog,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            progress = _Progress(scenario)
            try:
                # the recorder must hear the guidance from its first setpoint: the simulator
                # (which owns time) starts when the start file appears, once it is matched
                up_by = time.monotonic() + GUIDANCE_START_TIMEOUT_S
                while not recorder.node.sees_guidance() and sim.poll() is None:
                    recorder.spin_once(0.05)
                    _check_alive(guidance, 'guidance_node', logs['guidance'])
                    if time.monotonic() > up_by:
                        raise ClosedLoopError(f'guidance_node did not come up within '
                                              f'{GUIDANCE_START_TIMEOUT_S:.0f} s')
                recorder.spin_for(0.5)
                with open(start_file, 'w', encoding='utf-8') as f:
                    f.write('go\n')
                start = time.monotonic()
                while sim.poll() is None:
                    recorder.spin_once(0.02)
                    progress.show(recorder)
                    _check_alive(guidance, 'guidance_node', logs['guidance'])
                    if time.monotonic() - start > timeout_s:
                        raise ClosedLoopError(f'timeout after {timeout_s:.0f} s wall time')
                recorder.spin_for(0.5)           # the last messages in flight
                progress.show(recorder, force=True)
            finally:
                progress.done()
                _stop(sim)
                _stop(guidance)
            if sim.returncode != 0:
                raise ClosedLoopError(f'sim_vehicle exited with status {sim.returncode}: '
                                      f'{_last_line(logs["sim"])}')
            if recorder.node.errors:
                raise ClosedLoopError(f'cannot record: {recorder.node.errors[0]}')
            node = recorder.node
            try:
                with open(sim_summary, 'r', encoding='utf-8') as f:
                    row = json.load(f)
            except (OSError, ValueError) as exc:
                raise ClosedLoopError(f'no summary from sim_vehicle: {_one_line(exc)}') from None
            row['method'] = args.method
            row['bag'] = os.path.abspath(args.record) if args.record else None
            row['messages_recorded'] = node.total
            row['ros_domain_id'] = int(env['ROS_DOMAIN_ID'])
            path_xy = (list(node.path_x_m), list(node.path_y_m))
            turn_rate = (list(node.turn_rate_t_s), list(node.turn_rate_radps))
        if writer is not None:
            writer.close()
            writer = None
        if args.summary:
            pics = picture_paths(summary_path)
            plot_paths(pics['paths'], {args.method: path_xy}, scenario=scenario,
                       t_end_s=row.get('duration'),
                       title=f'{scenario.name}: closed loop over DDS ({args.method})')
            plot_turn_rates(pics['turn_rate'], {args.method: turn_rate},
                            max_turn_rate_radps=scenario.vehicle.max_turn_rate,
                            title=f'{scenario.name}: turn-rate setpoint ({args.method})')
            write_json_atomic(summary_path, row)
        ok = True
    except OSError as exc:
        raise ClosedLoopError(f'cannot write output: {_one_line(exc)}') from None
    finally:
        _stop(sim)              # no-ops unless an error left a process running
        _stop(guidance)
        if writer is not None:
            writer.abort()
        if ok:
            for path in (sim_summary, start_file, logs['guidance'], logs['sim']):
                if os.path.exists(path):
                    os.unlink(path)
            if os.path.isdir(workdir) and not os.listdir(workdir):
                os.rmdir(workdir)
    print(format_row(row) + (f' bag={row["bag"]}' if row.get('bag') else ''))
    problems = []
    if row.get('collision') and not scenario.expect.collision:
        problems.append(f'collision (min_clearance {row.get("min_clearance", 0.0):.2f} m < '
                        f'{scenario.vehicle.length / 2.0:g} m)')
    if scenario.expect.reached and not row.get('reached'):
        problems.append(f'goal not reached within {scenario.max_time:g} s')
    if problems:
        print(f'{PROG}: {scenario.name}: ' + '; '.join(problems), file=sys.stderr)
        return 3
    return 0


class _ArgError(Exception):
    """A bad argument (exit status 2)."""


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``closed_loop``; return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except _ArgError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    except ClosedLoopError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
