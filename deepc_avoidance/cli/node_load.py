"""
node_load: guidance_node's CPU share and RSS beside a bare rclpy node of the same I/O.

Per layout (``apart``: obstacles 100 m apart; ``touching``: zones that merge) and repeat,
starts three processes over real DDS: the load publisher (odometry 20 Hz, 50 obstacles as a
MarkerArray at 2 Hz, goal and current at 1 Hz, into two namespaces), ``guidance_node`` (10 Hz,
default parameters) in one and the bare node (``deepc_avoidance.ros.load_nodes bare``: the same
subscriptions and publications, no computation) in the other, so that both nodes run under the
same load at the same time, both in the executor ``--executor`` (default ``events``, like for
like). guidance_node takes odometry and obstacles as serialized bytes and reads what it needs
(``deepc_avoidance/wire.py``); the bare node decodes them with rclpy, as a plain rclpy node
does, unless ``--bare-raw`` (then it decodes nothing). Once both publish setpoints it waits
``--warmup`` seconds, then reads ``/proc/<pid>`` of each process once a second over
``--window`` seconds: CPU share (% of one core), RSS at the start and the end of the window;
the setpoints received from each node give their rate. Prints a table, writes the JSON
(``--json``: every run and a summary per layout).

Domain: ``ROS_DOMAIN_ID`` when set, otherwise 50 + (pid mod 50); discovery limited to localhost
unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is set. Exit status 0 after a measurement, 2 for bad
arguments, 1 when a process died, did not come up or the output cannot be written (one line).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from typing import Any, Dict, List, Optional

from deepc_avoidance.atomic import write_json_atomic
from deepc_avoidance.cli.common import count, float_within, OneLineParser, run_command
from deepc_avoidance.evaluation import node_load as L
from deepc_avoidance.params import EXECUTORS
from deepc_avoidance.ros.supervisor import last_line, PACKAGE_ROOT, ros_env
from deepc_avoidance.text import one_line

PROG = 'node_load'
GUIDANCE_NS = '/load_guidance'
BARE_NS = '/load_bare'
START_TIMEOUT_S = 60.0
"""Wall time the three processes may take until both nodes publish setpoints [s]."""


class NodeLoadError(Exception):
    """The measurement failed (one-line message)."""


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    p = OneLineParser(prog=PROG, error_format='{prog}: {message}', description=(
        'Measure the CPU share and RSS of guidance_node and of a bare rclpy node with the same '
        'subscriptions and publications, side by side under the same load (odometry 20 Hz, '
        '50 obstacles at 2 Hz, goal and current at 1 Hz) over real DDS; print a table and '
        'write JSON.'))
    p.add_argument('--layout', choices=L.LAYOUTS + ('both',), default='both',
                   help='apart: obstacles 100 m apart; touching: their zones merge '
                        '(default: both)')
    p.add_argument('--window', type=float_within(1.0, 86400.0), default=60.0, metavar='S',
                   help='measurement window [s] (default: 60)')
    p.add_argument('--warmup', type=float_within(0.0, 3600.0), default=10.0, metavar='S',
                   help='wait after both nodes publish setpoints, before the window [s] '
                        '(default: 10)')
    p.add_argument('--repeat', type=count, default=1, metavar='N',
                   help='measurements per layout (default: 1)')
    p.add_argument('--executor', choices=EXECUTORS, default='events',
                   help="the executor of both nodes: guidance_node's executor parameter and "
                        "the bare node's (default: events, guidance_node's default)")
    p.add_argument('--bare-raw', action='store_true',
                   help='the bare node takes odom and obstacles as serialized bytes and decodes '
                        'nothing (guidance_node takes them as bytes too and reads the fields it '
                        'needs; default: the bare node decodes them with rclpy, as a plain '
                        'rclpy node does)')
    p.add_argument('--json', metavar='FILE.json', help='write every run and the summary here')
    return p


class _Monitor:
    """An rclpy node in this process counting the setpoints (guidance/course) of each node."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64
        rclpy.init(args=[])
        self.node = rclpy.create_node('node_load_monitor')
        self.counts = {GUIDANCE_NS: 0, BARE_NS: 0}
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        for ns in self.counts:
            self.node.create_subscription(Float64, ns + '/guidance/course',
                                          lambda _msg, ns=ns: self._count(ns), qos)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def _count(self, ns: str) -> None:
        self.counts[ns] += 1

    def spin_until(self, end_s: float) -> None:
        while time.monotonic() < end_s:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.1, end_s - time.monotonic())))

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


class _Processes:
    """The three processes of one measurement (stopped again in any case)."""

    def __init__(self, layout: str, env: Dict[str, str], workdir: str,
                 executor: str = 'events', bare_raw: bool = False) -> None:
        py = sys.executable
        self.logs = {name: os.path.join(workdir, f'{name}.log')
                     for name in ('load', 'guidance', 'bare')}
        self.cmds = {
            'load': [py, '-m', 'deepc_avoidance.ros.load_nodes', 'publisher', '--layout',
                     layout, '--namespaces', GUIDANCE_NS, BARE_NS],
            'guidance': [py, '-m', 'deepc_avoidance.ros.guidance_node', '--ros-args',
                         '-r', f'__ns:={GUIDANCE_NS}', '-p', f'executor:={executor}'],
            'bare': [py, '-m', 'deepc_avoidance.ros.load_nodes', 'bare', '--executor', executor]
            + (['--raw'] if bare_raw else []) + ['--ros-args', '-r', f'__ns:={BARE_NS}'],
        }
        self.env = env
        self.procs: Dict[str, subprocess.Popen] = {}

    def start(self) -> None:
        for name, cmd in self.cmds.items():
            with open(self.logs[name], 'wb') as log:
                self.procs[name] = subprocess.Popen(
                    cmd, env=self.env, cwd=PACKAGE_ROOT, stdout=log, stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL)

    def check(self) -> None:
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                raise NodeLoadError(f'{name} process exited with status {proc.returncode}: '
                                    f'{last_line(self.logs[name], "(no output)")}')

    def stop(self) -> None:
        import signal
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5.0)


def measure(layout: str, run: int, args: argparse.Namespace, monitor: _Monitor,
            env: Dict[str, str]) -> Dict[str, Any]:
    """Run one measurement of ``layout``; return its row."""
    with tempfile.TemporaryDirectory(prefix='node_load-') as workdir:
        procs = _Processes(layout, env, workdir, args.executor, args.bare_raw)
        try:
            procs.start()
            monitor.counts = dict.fromkeys(monitor.counts, 0)
            up_by = time.monotonic() + START_TIMEOUT_S
            while not all(monitor.counts.values()):
                monitor.spin_until(time.monotonic() + 0.2)
                procs.check()
                if time.monotonic() > up_by:
                    silent = [ns for ns, n in monitor.counts.items() if not n]
                    raise NodeLoadError(f'no setpoints from {", ".join(silent)} within '
                                        f'{START_TIMEOUT_S:.0f} s')
            monitor.spin_until(time.monotonic() + args.warmup)
            procs.check()
            samples: Dict[str, List[L.ProcSample]] = {name: [] for name in procs.procs}
            monitor.counts = dict.fromkeys(monitor.counts, 0)
            start = time.monotonic()
            end = start + args.window
            while True:
                now = time.monotonic()
                for name, proc in procs.procs.items():
                    try:
                        samples[name].append(L.read_proc(proc.pid, now))
                    except OSError:
                        procs.check()
                        raise
                if now >= end:
                    break
                monitor.spin_until(min(end, now + 1.0))
            counted = dict(monitor.counts)
            procs.check()
        finally:
            procs.stop()
    window_s = samples['guidance'][-1].wall_s - samples['guidance'][0].wall_s
    figures = {name: L.process_figures(s) for name, s in samples.items()}
    figures['guidance']['setpoint_hz'] = counted[GUIDANCE_NS] / window_s
    figures['bare']['setpoint_hz'] = counted[BARE_NS] / window_s
    return {'layout': layout, 'run': run, 'window_s': window_s, **figures,
            'ratio': L.ratio(figures['guidance']['cpu_percent'], figures['bare']['cpu_percent'])}


def run(args: argparse.Namespace) -> int:
    """Measure every layout ``--repeat`` times; print the table; write the JSON."""
    if args.json and os.path.isdir(args.json):
        raise _ArgError(f'--json {args.json} is a directory')
    env = ros_env()
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    layouts = L.LAYOUTS if args.layout == 'both' else (args.layout,)
    monitor = _Monitor()
    runs = []
    try:
        for k in range(args.repeat):
            for layout in layouts:
                print(f'{PROG}: {layout} run {k + 1}/{args.repeat}: warm-up {args.warmup:g} s, '
                      f'window {args.window:g} s ...', file=sys.stderr, flush=True)
                runs.append(measure(layout, k + 1, args, monitor, env))
    finally:
        monitor.close()
    print(L.format_table(runs))
    result = {
        'load': {'odom_hz': L.ODOM_HZ, 'obstacles': L.OBSTACLE_COUNT,
                 'obstacles_hz': L.OBSTACLES_HZ, 'goal_hz': L.GOAL_HZ,
                 'current_hz': L.CURRENT_HZ, 'spacing_m': L.SPACING_M,
                 'guidance_rate_hz': 10.0},
        'window_s': args.window, 'warmup_s': args.warmup, 'executor': args.executor,
        'bare_raw': args.bare_raw,
        'runs': runs, 'summary': L.summary(runs),
    }
    if args.json:
        write_json_atomic(args.json, result)
    return 0


class _ArgError(Exception):
    """A bad argument (exit status 2)."""


FAILURES = (
    (_ArgError, 2, str),
    (NodeLoadError, 1, str),
    (OSError, 1, lambda e: f'cannot measure or write: {one_line(e, max_chars=None)}'),
)


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``node_load``; return the exit status."""
    args = build_parser().parse_args(argv)
    return run_command(PROG, lambda: run(args), FAILURES)


if __name__ == '__main__':
    sys.exit(main())
