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

The library is ``deepc_avoidance.ros.supervisor`` (processes, recording, summary, pictures);
this command checks the arguments, calls it, prints the result and the verdict
(``deepc_avoidance.evaluation.verdict``).
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import List, Optional

from deepc_avoidance.cli.common import float_within, OneLineParser, run_command
from deepc_avoidance.evaluation.verdict import expectation_problems
from deepc_avoidance.ros.supervisor import (ClosedLoopError, execute, one_line_error,
                                            ros_env, Run)
from deepc_avoidance.ros.supervisor import guidance_command  # noqa: F401,I100 - bags/record.sh
from deepc_avoidance.sim.metrics import format_row
from deepc_avoidance.sim.scenario import load_scenario, ScenarioError
from deepc_avoidance.types import METHODS

PROG = 'closed_loop'
DEFAULT_RTF = 20.0
"""Default real-time factor of closed_loop (simulated seconds per wall second)."""


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser (flags of INTERFACE.md)."""
    p = OneLineParser(prog=PROG, error_format='{prog}: {message}', description=(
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
    p.add_argument('--real-time-factor', type=float_within(0.01, 1000.0), default=DEFAULT_RTF,
                   metavar='X', help=f'simulated seconds per wall second '
                                     f'(default: {DEFAULT_RTF:g})')
    p.add_argument('--sensor', choices=('markers', 'scan'), default=None,
                   help='markers: sim_vehicle publishes the obstacle list; scan: it publishes '
                        'raw LaserScans and sonar_obstacles runs as a third process (default: '
                        'scan if the sonar.output of the scenario is scan)')
    return p


def run(args: argparse.Namespace) -> int:
    """Run the closed loop; return the exit status (raises ClosedLoopError on failure)."""
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise _ArgError(one_line_error(exc)) from None
    if args.record and os.path.exists(args.record):
        raise _ArgError(f'--record {args.record} exists already, not overwriting')
    env = ros_env()
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})

    # rclpy and the bag are imported here: --help and argument errors need neither
    from deepc_avoidance.bag import BagError, BagWriter

    loop = Run(args, scenario, env)
    writer = None
    if args.record:
        try:
            writer = BagWriter(args.record)
        except BagError as exc:
            raise _ArgError(one_line_error(exc)) from None
    row = execute(loop, writer)
    print(format_row(row) + (f' bag={row["bag"]}' if row.get('bag') else ''))
    problems = expectation_problems(row, scenario)
    if problems:
        print(f'{PROG}: {scenario.name}: ' + '; '.join(problems), file=sys.stderr)
        return 3
    return 0


class _ArgError(Exception):
    """A bad argument (exit status 2)."""


FAILURES = (
    (_ArgError, 2, str),
    (ClosedLoopError, 1, str),
)
"""Exceptions -> exit status and the line printed after ``closed_loop: ``."""


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``closed_loop``; return the exit status."""
    args = build_parser().parse_args(argv)
    return run_command(PROG, lambda: run(args), FAILURES)


if __name__ == '__main__':
    sys.exit(main())
