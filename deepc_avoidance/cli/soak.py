"""
soak: random scenarios back to back through the real nodes over DDS; memory, CPU, step-time drift.

One ``guidance_node`` process lives through the whole soak; every scenario (``scenario_gen``
seeds ``--seed``, ``--seed`` + 1, ...; with ``--cycle N`` the first N over and over) is flown by
a fresh ``sim_vehicle`` process in simulated time at ``--real-time-factor``; between two
scenarios the guidance is reset through its lifecycle (deactivate, cleanup, configure) and
activated once it has the new run's odometry. The soak ends after the scenario that
brings the simulated time to ``--hours``. Library: ``deepc_avoidance.ros.soak`` (processes,
monitor) and ``deepc_avoidance.evaluation.soak`` (figures).

Reported (stdout; ``--json``: the full report, rewritten after every scenario): simulated and
wall hours and the overall real-time factor; runs, goals reached, collisions, runs not as the
scenario expects; per process RSS (start, after the ``--warmup-hours``, end, growth after the
warm-up, slope per simulated hour) and CPU (share of one core, CPU seconds per simulated hour);
sim_vehicle's peak RSS per run (a fresh process each scenario); the guidance step time
(``/diagnostics`` 'compute time per step [us]', one sample per diagnostics period) p50 / p99 in
the first and the last ``--window-hours`` of simulated time and the p99 drift; every ERROR
diagnostic by message (how many at the start of a run, before its first odometry).

Domain: ``ROS_DOMAIN_ID`` when set, otherwise 50 + (pid mod 50); discovery on localhost unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` is set.

Exit status: 0 the soak completed and every run was as its scenario expects (goal reached, no
collision); 3 it completed but some run was not; 1 the soak failed (a process died, a timeout,
a refused transition; the figures so far are still printed and written); 2 bad arguments;
130 interrupted (figures so far printed and written).
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any, Dict, List, Optional

from deepc_avoidance.cli.common import (float_within, non_negative_int, OneLineParser,
                                        run_command)
from deepc_avoidance.sim.faults import fault_option
from deepc_avoidance.types import METHODS

PROG = 'soak'


class _ArgError(Exception):
    """A bad argument (exit status 2)."""


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    p = OneLineParser(prog=PROG, error_format='{prog}: {message}', description=(
        'Fly random scenarios back to back through guidance_node and sim_vehicle over DDS '
        '(simulated time) and report RSS growth, CPU, step-time drift, ERROR diagnostics, '
        'collisions and goals.'))
    p.add_argument('--hours', type=float_within(0.001, 1000.0), required=True, metavar='H',
                   help='simulated hours to fly (the last scenario is finished)')
    p.add_argument('--real-time-factor', type=float_within(0.01, 1000.0), default=40.0,
                   metavar='X', help='simulated seconds per wall second (default: 40)')
    p.add_argument('--seed', type=non_negative_int, default=0, metavar='S',
                   help='seed of the first random scenario (default 0; then S+1, ...)')
    p.add_argument('--method', default='geometric', choices=METHODS,
                   help='guidance method (default: geometric)')
    p.add_argument('--faults', metavar='KEY=VALUE,...',
                   help='input faults put over every scenario (as benchmark --faults), e.g. '
                        'drop=0.3,jitter=0.2,duplicate=0.05,reorder=0.05')
    p.add_argument('--warmup-hours', type=float_within(0.0, 1000.0), default=0.25,
                   metavar='W', help='simulated hours before the RSS growth is measured '
                                     '(default: 0.25)')
    p.add_argument('--window-hours', type=float_within(0.001, 1000.0), default=1.0,
                   metavar='H', help='first / last window of the step-time drift (default: 1; '
                                     'a third of the soak when it is shorter than 3 windows)')
    p.add_argument('--sample-period', type=float_within(0.1, 600.0), default=2.0,
                   metavar='S', help='wall seconds between RSS / CPU samples (default: 2)')
    p.add_argument('--cycle', type=non_negative_int, default=0, metavar='N',
                   help='fly seeds S .. S+N-1 over and over, and compare the step time of the '
                        'first and the last complete cycle: the same encounters, so a drift is '
                        "the node's (default 0: never repeat)")
    p.add_argument('--json', metavar='FILE', help='report JSON, rewritten after every scenario')
    return p


def _mib(value: Optional[float]) -> str:
    return '-' if value is None else f'{value:.1f}'


def _drift_line(head: str, fig: Dict[str, Any], first: str, last: str) -> str:
    """Return one step-time line: p50 / p99 of the first and the last part, the p99 drift."""
    def part(name: str, row: Dict[str, Any]) -> str:
        return (f'{name} p50 {row["p50_us"]:.0f} us, p99 {row["p99_us"]:.0f} us '
                f'({row["samples"]} samples)')
    drift = fig['p99_drift']
    return (f'{head}: {part(first, fig["first"])}; {part(last, fig["last"])}; p99 drift '
            + ('-' if drift is None else f'{100 * drift:+.1f} %'))


def report_lines(rep: Dict[str, Any]) -> List[str]:
    """Return the report as text lines."""
    lines = [
        f'{rep["simulated_h"]:.2f} h simulated in {rep["wall_h"]:.2f} h wall (real-time factor '
        f'{rep["real_time_factor_overall"] or 0:.1f} overall, {rep["real_time_factor_set"]:g} '
        f'set), {rep["runs"]} scenarios (seeds {"-".join(map(str, rep["seeds"]))}), method '
        f'{rep["method"]}, faults {rep["faults"] or "none"}',
        f'goals reached {rep["reached"]} / {rep["runs"]}, collisions {rep["collisions"]}, as '
        f'expected {rep["as_expected"]} / {rep["runs"]}, sync waits {rep["sync_waits"]}',
    ]
    for name, n in rep['nodes'].items():
        if name == 'sim_vehicle':
            lines.append(f'{name}: peak RSS per run first {_mib(n["first_peak_mib"])} MiB, last '
                         f'{_mib(n["last_peak_mib"])} MiB, max {_mib(n["max_peak_mib"])} MiB '
                         f'(a fresh process per scenario); CPU '
                         f'{_mib(n["cpu_s_per_sim_h"])} s per simulated h')
            continue
        lines.append(
            f'{name}: RSS {_mib(n["start_mib"])} MiB at start, {_mib(n["after_warmup_mib"])} '
            f'after the warm-up ({rep["warmup_h"]:g} h), {_mib(n["end_mib"])} at the end: '
            f'growth {_mib(n["growth_after_warmup_mib"])} MiB (max '
            f'{_mib(n["max_growth_after_warmup_mib"])}), slope {_mib(n["slope_mib_per_h"])} '
            f'MiB/h; CPU {_mib(n["cpu_percent"])} % of a core, {_mib(n["cpu_s_per_sim_h"])} s '
            f'per simulated h')
    st = rep['step_time']
    if st['first'] is not None:
        lines.append(_drift_line('guidance step time', st, f'first {st["window_h"]:.2f} h',
                                 'last'))
    cpu = rep.get('step_cpu_time')
    if cpu and cpu['first'] is not None and cpu['first']['p99_us'] is not None:
        lines.append(_drift_line('guidance step CPU time', cpu, 'first', 'last'))
    for key, what in (('step_time_by_cycle', 'step time'),
                      ('step_cpu_time_by_cycle', 'step CPU time')):
        by_cycle = rep.get(key)
        if not by_cycle or by_cycle['first'] is None or by_cycle['first']['p99_us'] is None:
            continue
        lines.append(_drift_line(f'guidance {what}, the same {by_cycle["cycle"]} scenarios',
                                 by_cycle, 'first cycle', f'cycle {by_cycle["cycles"]}'))
        trend = by_cycle.get('p99_trend') or {}
        if trend.get('fitted_drift') is not None:
            lines.append(
                f'  p99 trend over the {trend["cycles"]} cycles (least squares): '
                f'{trend["fitted_first_us"]:.0f} -> {trend["fitted_last_us"]:.0f} us, drift '
                f'{100 * trend["fitted_drift"]:+.1f} % (slope {trend["slope_us_per_cycle"]:+.1f}'
                f' +- {trend["slope_se_us"]:.1f} us per cycle), scatter of single cycles '
                f'{100 * trend["scatter"]:.1f} %')
    errors = rep['error_diagnostics']
    lines.append(f'ERROR diagnostics: {sum(e["count"] for e in errors)}')
    for e in errors:
        lines.append(f'  {e["count"]} x "{e["message"]}" ({e["at_run_start"]} at a run start; '
                     f'{e["first_h"]:.2f} .. {e["last_h"]:.2f} h)')
    for r in rep['not_as_expected']:
        lines.append(f'  not as expected: {r["scenario"]} reached={r["reached"]} '
                     f'collision={r["collision"]} clearance={r["min_clearance"]}')
    if rep['failure']:
        lines.append(f'failure: {rep["failure"]}')
    return lines


def run(args: argparse.Namespace) -> int:
    """Run the soak; return the exit status."""
    faults = None
    if args.faults is not None:
        try:
            faults = fault_option(args.faults)
        except ValueError as exc:
            raise _ArgError(f'--faults: {exc}') from None
    if args.json and os.path.isdir(args.json):
        raise _ArgError(f'--json {args.json} is a directory')
    from deepc_avoidance.ros.supervisor import ros_env
    env = ros_env()
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    # rclpy is imported here: --help and argument errors need none
    from deepc_avoidance.ros.soak import Soak, SoakConfig
    config = SoakConfig(hours=args.hours, rtf=args.real_time_factor, seed=args.seed,
                        method=args.method, faults=faults, warmup_h=args.warmup_hours,
                        window_h=args.window_hours, sample_period_s=args.sample_period,
                        report=args.json, cycle=args.cycle)
    soak = Soak(config, env, progress=lambda line: print(f'{PROG}: {line}', file=sys.stderr,
                                                         flush=True))
    try:
        rep = soak.run()
        if args.json:
            soak.write_report()
    finally:
        soak.close()
    for line in report_lines(rep):
        print(line)
    if rep['failure'] == 'interrupted':
        print(f'{PROG}: interrupted', file=sys.stderr)
        return 130
    if rep['failure']:
        print(f'{PROG}: {rep["failure"]} (working files kept in {soak.workdir})',
              file=sys.stderr)
        return 1
    return 0 if rep['as_expected'] == rep['runs'] else 3


FAILURES = ((_ArgError, 2, str), (OSError, 2, lambda e: f'cannot write: {e}'))
"""Exceptions -> exit status and the line printed after ``soak: ``."""


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``soak``; return the exit status."""
    args = build_parser().parse_args(argv)
    return run_command(PROG, lambda: run(args), FAILURES)


if __name__ == '__main__':
    sys.exit(main())
