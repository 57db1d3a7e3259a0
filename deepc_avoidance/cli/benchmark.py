"""benchmark: the offline scenario suite, methods side by side, quality metrics, compute cost.

The library is ``deepc_avoidance.evaluation`` (tasks and the suite runner, verdicts, tables,
plots, perf, the results report); this command parses the arguments, calls it and prints.

Runs every (scenario, method) pair through the offline closed loop
(:func:`deepc_avoidance.sim.runner.run_offline`: world + sonar -> the same ``GuidanceSession`` as
``guidance_node`` -> the vehicle model of ``sim_vehicle``), no DDS, at full speed, on Dask
(``evaluation.tasks.run_tasks``): ``--scheduler ADDRESS`` uses an existing Dask distributed
cluster (``dask scheduler`` / ``dask worker`` on any machines); without it a ``LocalCluster`` of
``--workers`` processes on 127.0.0.1 (default: the machine's cores); ``--workers 1`` runs in
this process on Dask's synchronous scheduler. A tqdm progress bar (rate, ETA over the whole
campaign) on stderr, the table on stdout; rows are sorted in task order (scenario,
configuration, method) whatever the order they finished in.

``--rows FILE.jsonl`` appends each finished row to a JSON Lines file as it arrives (one line
written at once: a kill leaves at most a torn last line, ignored on resume); ``--resume``
continues such a file: the tasks already in it (same scenario name or seed, method, params,
sensor, turn-rate and time caps) are not run again (those ``--plot`` draws are), and the
output is the same as a run that was never interrupted. Without ``--resume`` an existing
non-empty rows file is refused.

``--sweep NAME=V1,V2,...`` (repeatable): every combination of values of guidance_node
parameters (``evaluation.sweep.SWEEP_PARAMETERS``: safety_factor, design_turn_rate,
side_hysteresis, ...), each checked like the node checks it; every (scenario, method) runs with
each configuration and its rows carry ``params``. The summary then has one line per
configuration and method, plus the per-configuration lines of the Pareto picture (path /
shortest path vs peak |r| vs min clearance; ``--pareto FILE.png`` draws it).

Scenarios come from files (``--scenario``) and from the seeded generator
(:mod:`deepc_avoidance.scenario_gen`, ``--random N --seed S``: seeds S .. S+N-1, scenario names
``random_<seed>``; ``--random 1 --seed K`` reproduces seed K alone). Without either, the
scenario library ``config/scenarios/*.yaml`` (installed share directory or source tree) is run.
The sonar's noise and dropouts are seeded with the random scenario's seed (0 for files), so the
same command gives the same rows (apart from the timing fields ``mean_step_us``,
``p99_step_us``).

``--vehicle-turn-rate X`` overrides every scenario's ``vehicle.max_turn_rate`` [rad/s], which is
both the vehicle's limit and the guidance's ``max_turn_rate`` (so setpoints saturate at X). The
``geometric`` zones stay shaped for ``design_turn_rate_radps`` (0.1 rad/s), so this only removes
the saturation that would hide the peaks of the other methods (the paper's comparison, §3).

Rows (``--json``, a list): the contract fields of INTERFACE.md (``scenario, method, reached,
collision, min_clearance, path_length, max_abs_turn_rate, mean_abs_turn_rate, time_to_goal,
steps, mean_step_us, p99_step_us``) plus ``chatter_per_min``, ``side_switches``,
``near_misses``, ``duration`` (see :mod:`deepc_avoidance.sim.metrics`), ``seed`` (random
scenarios; null for files), ``max_turn_rate`` (the limit used), ``failure`` (null, or the
reason: collision, goal not reached, run error) and ``as_expected`` (the result agrees with
the scenario's ``expect``: e.g. ``goal_inside_zone`` does not require reaching the goal) and
``goal_required`` (the scenario's ``expect.reached``).

``--plot FILE.png``: per scenario, the paths of all methods over the true obstacles and the
safety zones (Fig. 11 style) and the turn-rate setpoints over time (Fig. 12 style). One
scenario: ``FILE.png`` and ``FILE_turn_rate.png``; several: ``FILE_<scenario>.png`` and
``FILE_<scenario>_turn_rate.png``, for at most ``MAX_PLOTTED_SCENARIOS`` scenarios (the first).

``--faults KEY=VALUE,...``: input faults (``deepc_avoidance.sim.faults``) put over every
scenario's own, e.g. ``--faults drop=0.3,jitter=0.2,duplicate=0.05,reorder=0.05`` (both links;
``odom.drop=0.3`` one link; ``outage=START:DURATION`` a sonar outage [s]; ``seed=N``).

``--perf``: compute cost instead of the suite. For 1, 10, 100 and 1000 random static obstacles
(circles and ellipses at constant density, placed so that no safety zones overlap) the vehicle
moves among them at cruise speed along the guidance's course (dt 0.1 s, ``PERF_STEPS`` steps) and
every ``Guidance.set_world`` + ``Guidance.step`` call is timed (the core's step; the obstacle
list is rebuilt each step as the tracker does, the zones stay cached because nothing moved; the
cold zone build, merging included, is timed once as ``build_ms``). Then the offline loop is run
on the paper-like scenario (``paper_course``) and its simulated seconds per wall second are
printed. ``--json`` then writes the perf rows ``{obstacles, mean_step_us, p99_step_us}`` plus
``kind`` (``guidance_step``), ``method``, ``steps``, ``build_ms``, ``timed`` and
``loop_sim_s_per_wall_s``, followed by one row of ``kind`` ``sonar_extraction``: the
sonar_obstacles core per 256-beam scan with 20 obstacles in view (``mean_us``, ``p99_us``,
``mean_cpu_us``, ``core_mean_us``, ``core_p99_us``; ``evaluation/perf.py``), also printed.

Exit status: 0 when every run completed (failed runs are results, listed with their reason),
1 when a run raised an error (rows still written), 2 for bad arguments or unreadable scenarios.
"""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
from typing import Any, Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.atomic import write_atomic, write_json_atomic
from deepc_avoidance.cli.common import (count, non_negative_int, OneLineParser, os_error_text,
                                        positive_float, progress_bar, run_command)
from deepc_avoidance.evaluation.perf import (extraction_table, guidance_rows, LOOP_SCENARIO,
                                             PERF_REPEATS, PERF_STEPS, run_perf)
from deepc_avoidance.evaluation.plots import MAX_PLOTTED_SCENARIOS, write_pareto, write_plots
from deepc_avoidance.evaluation.rows_file import key_of, RowsFile, RowsFileError
from deepc_avoidance.evaluation.sweep import parse_sweep, SWEEP_PARAMETERS, SweepError
from deepc_avoidance.evaluation.tables import (configuration_cells, configurations,
                                               failure_lines, markdown_table, summarize,
                                               summary_cells, swept, table_cells, text_table)
from deepc_avoidance.evaluation.tasks import (library_files, run_tasks, suite_tasks, Task,
                                              task_id, with_turn_rate)
from deepc_avoidance.sim.faults import fault_option
from deepc_avoidance.sim.runner import SENSORS
from deepc_avoidance.sim.scenario import load_scenario, Scenario, ScenarioError
from deepc_avoidance.types import BENCHMARK_METHODS


class UsageError(Exception):
    """A bad argument or input; the message is the one line printed before exit status 2."""


def _progress_bar(total: int, desc: str) -> Any:
    """Return the tqdm bar of the runs on stderr."""
    return progress_bar(total, unit='run', dynamic_ncols=True)


def _campaign_bar(done: int) -> Any:
    """Return a bar factory over the whole campaign: ``done`` runs already in the rows file."""
    def factory(total: int, desc: str) -> Any:
        return progress_bar(total + done, initial=done, unit='run', dynamic_ncols=True,
                            smoothing=0.05)
    return factory


def default_workers() -> int:
    """Return the cores this process may use (the default of ``--workers``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:          # not on Linux
        return max(1, os.cpu_count() or 1)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``benchmark``."""
    p = OneLineParser(prog='benchmark', collapse=False, description=(
        'Offline scenario suite (no DDS): guidance methods side by side on scenario files and '
        'seeded random scenarios, quality metrics, compute timings. Table on stdout, progress '
        'on stderr.'), formatter_class=argparse.RawDescriptionHelpFormatter, epilog=(
        'Without --scenario and --random the scenario library config/scenarios/*.yaml is run.\n'
        'Plots: one scenario -> FILE.png (paths) and FILE_turn_rate.png; several -> '
        'FILE_<scenario>.png\nand FILE_<scenario>_turn_rate.png (first '
        f'{MAX_PLOTTED_SCENARIOS} scenarios).\n'
        'Engine: Dask. --scheduler tcp://HOST:8786 runs on an existing cluster (start it with\n'
        '`dask scheduler` and `dask worker tcp://HOST:8786 --nthreads 1` on each machine, the\n'
        'package installed there); else a LocalCluster of --workers processes; --workers 1:\n'
        "in this process (Dask's synchronous scheduler). Rows are identical whatever runs them.\n"
        'Campaigns: --rows FILE.jsonl streams each finished row; after a kill, the same command\n'
        'with --resume runs only what is missing. --sweep NAME=V1,V2 (repeatable) over:\n'
        + textwrap.fill(', '.join(SWEEP_PARAMETERS) + '.', 92) + '\n'
        'Exit: 0 all runs completed (failures are results), 1 a run raised an error, '
        '2 bad arguments.'))
    p.add_argument('--scenario', nargs='+', action='extend', metavar='FILE', default=[],
                   help='scenario YAML file(s); may be repeated')
    p.add_argument('--random', type=count, metavar='N',
                   help='add N random scenarios of seeds S .. S+N-1 (scenario_gen)')
    p.add_argument('--seed', type=non_negative_int, default=0, metavar='S',
                   help='first seed of --random (default 0)')
    p.add_argument('--sensor', choices=SENSORS, default=None,
                   help='markers: the obstacle-list sonar; scan: the raw-scan sonar model and '
                        'the sonar_obstacles core in the loop (default: scan for the scenarios '
                        'whose sonar.output is scan)')
    p.add_argument('--traps', action='store_true',
                   help='with --random: dead ends (U walls, cups of rocks; scenario_gen traps, '
                        'named trap_<seed>) instead of the ordinary random scenarios')
    p.add_argument('--currents', action='store_true',
                   help='with --random: the flyability suite (scenario_gen currents, named '
                        'current_<seed>): a sea current in every scenario up to 0.5 m/s in any '
                        'direction, ellipses up to 4:1; fly it with --vehicle-turn-rate 0.5 '
                        'and read the "max |r| out" / "> design out" columns')
    p.add_argument('--method', nargs='+', action='extend', metavar='M', default=[],
                   choices=BENCHMARK_METHODS,
                   help=f'methods (default all: {" ".join(BENCHMARK_METHODS)}); may be repeated')
    p.add_argument('--json', metavar='FILE', help='write the rows (or --perf rows) as JSON')
    p.add_argument('--markdown', metavar='FILE',
                   help='write the table and the per-method summary as Markdown')
    p.add_argument('--plot', metavar='FILE.png',
                   help='paths (Fig. 11 style) and turn rates (Fig. 12 style) per scenario')
    p.add_argument('--perf', action='store_true',
                   help='time the guidance step for 1/10/100/1000 obstacles and the offline '
                        'loop speed instead of running the suite')
    p.add_argument('--vehicle-turn-rate', type=positive_float, metavar='X',
                   help='override the vehicle.max_turn_rate of every scenario [rad/s] (vehicle '
                        'limit and guidance max_turn_rate), e.g. 0.5 so saturation hides nothing')
    p.add_argument('--max-time', type=positive_float, metavar='S',
                   help='cap every run at S simulated seconds (default: the scenario max_time)')
    p.add_argument('--faults', metavar='KEY=VALUE,...',
                   help='input faults over those of every scenario: drop, delay [s], '
                        'jitter [s], duplicate, reorder for both links (odom.KEY / sonar.KEY: '
                        'one), outage=START:DURATION [s], seed=N; e.g. drop=0.3,jitter=0.2,'
                        'duplicate=0.05,reorder=0.05')
    p.add_argument('--workers', type=count, default=None, metavar='K',
                   help='worker processes of the local Dask cluster (default: the cores, '
                        f'{default_workers()} here); 1: in this process')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='address of a running Dask scheduler (e.g. tcp://HOST:8786): run '
                        'the tasks on its workers instead of a local cluster')
    p.add_argument('--rows', metavar='FILE.jsonl',
                   help='append each finished row to this JSON Lines file as it arrives')
    p.add_argument('--resume', action='store_true',
                   help='with --rows: continue that file, skipping the tasks already in it')
    p.add_argument('--sweep', action='append', default=[], metavar='NAME=V1,V2,...',
                   help='run every combination of these guidance parameter values (repeatable);'
                        ' rows carry their params')
    p.add_argument('--pareto', metavar='FILE.png',
                   help='Pareto picture of the configurations: path / shortest vs peak |r| vs '
                        'min clearance')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


def _load(files: Sequence[str]) -> List[Scenario]:
    out = []
    for f in files:
        try:
            out.append(load_scenario(f))
        except ScenarioError as e:
            raise UsageError(str(e).splitlines()[0])
    names = [s.name for s in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f'scenario name {dup[0]!r} given twice (rows are keyed by name)')
    return out


def _find_loop_scenario(scenarios: Sequence[Scenario]) -> Optional[Scenario]:
    for s in scenarios:
        if s.name == LOOP_SCENARIO:
            return s
    for f in library_files():
        if os.path.splitext(os.path.basename(f))[0] == LOOP_SCENARIO:
            return load_scenario(f)
    return scenarios[0] if scenarios else None


def write_text(path: str, text: str) -> None:
    """Write text to path atomically (``deepc_avoidance.atomic``: temporary file, rename)."""
    write_atomic(path, lambda f: f.write(text))


def _perf(args: argparse.Namespace, methods: List[str], scenarios: List[Scenario]) -> int:
    """Run ``--perf``: print the tables, write the rows; return the exit status."""
    loop_sc = _find_loop_scenario(scenarios)
    progress = None if args.no_progress else _progress_bar
    rows, loops = run_perf(methods, loop_sc, progress=progress)
    header = ['method', 'obstacles', 'mean step [us]', 'p99 step [us]', 'cold build [ms]',
              'zones (merged)', 'inside zone']
    cells = [[r['method'], str(r['obstacles']), f'{r["mean_step_us"]:.0f}',
              f'{r["p99_step_us"]:.0f}', f'{r["build_ms"]:.1f}',
              f'{r["zones"]} ({r["merged_zones"]})', f'{100 * r["inside_zone_share"]:.0f} %']
             for r in guidance_rows(rows)]
    print(f'guidance step (timed: Guidance.set_world + Guidance.step, {PERF_STEPS} steps, '
          f'best of {PERF_REPEATS} flights, static random obstacles)')
    print(text_table(header, cells))
    loop_cells = [[lo['method'], lo['scenario'], f'{lo["sim_s"]:.0f}', f'{lo["wall_s"]:.2f}',
                   f'{lo["sim_s_per_wall_s"]:.0f}', f'{100 * lo["guidance_share"]:.0f} %']
                  for lo in loops]
    loop_header = ['method', 'scenario', 'sim [s]', 'wall [s]', 'sim s / wall s',
                   'guidance share']
    if loops:
        print('\noffline loop (run_offline: sonar + session + vehicle, dt 0.05 s, 10 Hz)')
        print(text_table(loop_header, loop_cells))
    ex_header, ex_cells = extraction_table(rows)
    print('\nsonar_obstacles core per raw scan (still obstacles, 2 clutter returns per scan)')
    print(text_table(ex_header, ex_cells))
    if args.json:
        write_json_atomic(args.json, rows)
    if args.markdown:
        text = markdown_table(header, cells)
        if loops:
            text += '\n\n' + markdown_table(loop_header, loop_cells)
        text += '\n\n' + markdown_table(ex_header, ex_cells)
        write_text(args.markdown, text + '\n')
    return 0


def _plan(args: argparse.Namespace, methods: List[str], scenarios: List[Scenario]
          ) -> Tuple[List[Any], List[Task]]:
    """Return the sources and the tasks of the suite (every source x configuration x method)."""
    sources: List[Any] = list(scenarios)
    if args.random is not None:
        sources += list(range(args.seed, args.seed + args.random))
    try:
        configs = parse_sweep(args.sweep, methods)
    except SweepError as e:
        raise UsageError(str(e))
    plotted = min(len(sources), MAX_PLOTTED_SCENARIOS) if args.plot else 0
    tasks = suite_tasks(sources, methods, turn_rate_radps=args.vehicle_turn_rate,
                        max_time_s=args.max_time, plotted=plotted, traps=args.traps,
                        sensor=args.sensor, configurations=configs,
                        currents=args.currents, faults=args.fault_map)
    return sources, tasks


def _execute(args: argparse.Namespace, tasks: List[Task]
             ) -> Tuple[List[Dict[str, Any]], List[Dict[str, Any]]]:
    """Run the tasks not yet in ``--rows`` (streaming each row there).

    Returns (rows in task order, trajectories of the plotted tasks).
    """
    rows_file = None
    if args.rows:
        try:
            rows_file = RowsFile(args.rows, args.resume)
        except RowsFileError as e:
            raise UsageError(str(e))
    try:
        done: Dict[int, Dict[str, Any]] = {}
        todo = []
        for t in tasks:
            row = rows_file.done.get(key_of(task_id(t))) if rows_file else None
            if row is not None and not t.keep_trajectory:
                done[t.index] = row
            else:
                todo.append(t)

        def stream(task: Task, row: Dict[str, Any]) -> None:
            rows_file.append(task_id(task), row)
        results = run_tasks(todo, args.workers or default_workers(), scheduler=args.scheduler,
                            progress=None if args.no_progress else _campaign_bar(len(done)),
                            on_row=stream if rows_file is not None else None)
    finally:
        if rows_file is not None:
            rows_file.close()
    for t, (row, _) in zip(sorted(todo, key=lambda t: t.index), results):
        done[t.index] = row
    rows = [done[i] for i in sorted(done)]
    return rows, [tr for _, tr in results if tr is not None]


def _suite(args: argparse.Namespace, methods: List[str], scenarios: List[Scenario]) -> int:
    """Run the suite: print the tables, write rows, Markdown and plots; return the status."""
    sources, tasks = _plan(args, methods, scenarios)
    rows, trajectories = _execute(args, tasks)
    header, cells = table_cells(rows)
    print(text_table(header, cells))
    s_header, s_cells = summary_cells(summarize(rows))
    sweeping = swept(rows)
    print(f'\nsummary per {"configuration and " if sweeping else ""}method '
          f'({len(sources)} scenarios)')
    print(text_table(s_header, s_cells))
    entries = configurations(rows)
    c_header, c_cells = configuration_cells(entries)
    if sweeping or args.pareto:
        print(f'\nconfigurations ({len(entries)}; path / shortest path of the campaign on the '
              'same scenario, largest peak |r|, smallest clearance)')
        print(text_table(c_header, c_cells))
    failures = failure_lines(rows)
    print(f'\nfailures: {len(failures)}')
    for line in failures:
        print('  ' + line)
    if args.json:
        write_json_atomic(args.json, rows)
    if args.markdown:
        text = (markdown_table(header, cells) + '\n\n' + markdown_table(s_header, s_cells)
                + (('\n\n' + markdown_table(c_header, c_cells)) if sweeping else '')
                + f'\n\nFailures: {len(failures)}\n' + ''.join(f'\n- {x}' for x in failures))
        write_text(args.markdown, text + '\n')
    if args.plot:
        for f in write_plots(args.plot, trajectories):
            print(f'plot: {f}', file=sys.stderr)
    if args.pareto:
        print(f'plot: {write_pareto(args.pareto, entries)}', file=sys.stderr)
    errors = sum(1 for r in rows if (r['failure'] or '').startswith('error'))
    if errors:
        print(f'benchmark: {errors} run(s) raised an error (see failures)', file=sys.stderr)
        return 1
    return 0


def _main(argv: Optional[Sequence[str]]) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:        # --help (0) or a bad argument (2, message already printed)
        return int(e.code or 0)
    methods = list(dict.fromkeys(args.method)) or list(BENCHMARK_METHODS)
    for path in (args.json, args.markdown, args.plot, args.rows, args.pareto):
        if path and os.path.isdir(path):
            raise UsageError(f'output path {path} is a directory')
    if args.perf:
        for flag, given in (('--plot', args.plot), ('--rows', args.rows),
                            ('--sweep', args.sweep), ('--pareto', args.pareto),
                            ('--scheduler', args.scheduler)):
            if given:
                raise UsageError(f'{flag} and --perf cannot be combined')
    if args.resume and not args.rows:
        raise UsageError('--resume needs --rows FILE.jsonl')
    if args.scheduler and args.workers is not None:
        raise UsageError('--workers is for the local cluster; --scheduler uses the workers '
                         'of that cluster')
    if args.random is None and args.seed != 0 and not args.perf:
        raise UsageError('--seed needs --random N')
    if args.traps and args.random is None:
        raise UsageError('--traps needs --random N')
    if args.currents and args.random is None:
        raise UsageError('--currents needs --random N')
    if args.currents and args.traps:
        raise UsageError('--currents and --traps cannot be combined')
    args.fault_map = None
    if args.faults is not None:
        if args.perf:
            raise UsageError('--faults and --perf cannot be combined')
        try:
            args.fault_map = fault_option(args.faults)
        except ValueError as e:
            raise UsageError(f'--faults: {e}') from None
    files = list(args.scenario)
    if not files and args.random is None:
        files = library_files()
        if not files:
            raise UsageError('no --scenario or --random given and no scenario library found')
    scenarios = [with_turn_rate(s, args.vehicle_turn_rate) for s in _load(files)]
    return (_perf if args.perf else _suite)(args, methods, scenarios)


FAILURES = (
    (UsageError, 2, lambda e: f'error: {e}'),
    (OSError, 2, lambda e: f'error: {os_error_text(e)}'),
)
"""Exceptions -> exit status and the line printed after ``benchmark: ``."""


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``benchmark`` (see the module docstring); returns the exit status."""
    return run_command('benchmark', lambda: _main(argv), FAILURES)


if __name__ == '__main__':
    sys.exit(main())
