"""benchmark: the offline scenario suite, methods side by side, quality metrics, compute cost.

Runs every (scenario, method) pair through the offline closed loop
(:func:`deepc_avoidance.sim.runner.run_offline`: world + sonar -> the same ``GuidanceSession`` as
``guidance_node`` -> the vehicle model of ``sim_vehicle``), no DDS, at full speed, spread over
``--workers`` processes (default 2), with a tqdm progress bar on stderr and the table on stdout.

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

``--perf``: compute cost instead of the suite. For 1, 10, 100 and 1000 random static obstacles
(circles and ellipses at constant density, placed so that no safety zones overlap) the vehicle
moves among them at cruise speed along the guidance's course (dt 0.1 s, ``PERF_STEPS`` steps) and
every ``Guidance.set_world`` + ``Guidance.step`` call is timed (the core's step; the obstacle
list is rebuilt each step as the tracker does, the zones stay cached because nothing moved; the
cold zone build, merging included, is timed once as ``build_ms``). Then the offline loop is run
on the paper-like scenario (``paper_course``) and its simulated seconds per wall second are
printed. ``--json`` then writes the perf rows ``{obstacles, mean_step_us, p99_step_us}`` plus
``method``, ``steps``, ``build_ms``, ``timed`` and ``loop_sim_s_per_wall_s``.

Exit status: 0 when every run completed (failed runs are results, listed with their reason),
1 when a run raised an error (rows still written), 2 for bad arguments or unreadable scenarios.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import glob
import json
import math
import multiprocessing
import os
import sys
import time
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

from deepc_avoidance import scenario_gen
from deepc_avoidance.atomic import write_atomic, write_json_atomic
from deepc_avoidance.guidance import Guidance
from deepc_avoidance.sim.metrics import clearance_series
from deepc_avoidance.sim.runner import guidance_params, run_offline
from deepc_avoidance.sim.scenario import load_scenario, Scenario, ScenarioError
from deepc_avoidance.types import BENCHMARK_METHODS, Obstacle, VehicleState
import numpy as np

CONTRACT_FIELDS = ('scenario', 'method', 'reached', 'collision', 'min_clearance', 'path_length',
                   'max_abs_turn_rate', 'mean_abs_turn_rate', 'time_to_goal', 'steps',
                   'mean_step_us', 'p99_step_us')
"""Fields every row has (INTERFACE.md "Run results")."""

EXTRA_FIELDS = ('chatter_per_min', 'side_switches', 'near_misses', 'duration', 'seed',
                'max_turn_rate', 'failure', 'as_expected', 'goal_required')
"""Fields the benchmark adds."""

TIMING_FIELDS = ('mean_step_us', 'p99_step_us')
"""Fields that differ between identical runs (wall-clock timing)."""

PERF_FIELDS = ('obstacles', 'mean_step_us', 'p99_step_us')
"""Fields every ``--perf`` row has (INTERFACE.md)."""

PERF_OBSTACLES = (1, 10, 100, 1000)
"""Obstacle counts of ``--perf``."""

PERF_STEPS = 600
"""Timed guidance steps per obstacle count and method."""

PERF_REPEATS = 3
"""Repeats of each ``--perf`` flight; the least disturbed (lowest mean) is reported."""

PERF_SPACING_M = 100.0
"""Mean spacing of the ``--perf`` obstacles [m] (constant density)."""

PERF_ZONE_RADIUS_M = 11.6
"""n L of the ``--perf`` zones [m] (DeepC defaults), for keeping the zones apart."""

MAX_PLOTTED_SCENARIOS = 20
"""``--plot`` draws at most this many scenarios (the first ones)."""

LOOP_SCENARIO = 'paper_course'
"""Scenario of the offline-loop speed measurement (the paper-like course)."""


class UsageError(Exception):
    """A bad argument or input; the message is the one line printed before exit status 2."""


# --------------------------------------------------------------------------- arguments

def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}')
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0, got {text!r}')
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}')
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {text!r}')
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}')
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {text!r}')
    return value


class _Parser(argparse.ArgumentParser):
    """ArgumentParser that exits 2 with one line (no usage dump) on errors."""

    def error(self, message: str) -> None:  # noqa: D102 (argparse API)
        self.exit(2, f'benchmark: error: {message}\n')


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``benchmark``."""
    p = _Parser(prog='benchmark', description=(
        'Offline scenario suite (no DDS): guidance methods side by side on scenario files and '
        'seeded random scenarios, quality metrics, compute timings. Table on stdout, progress '
        'on stderr.'), formatter_class=argparse.RawDescriptionHelpFormatter, epilog=(
        'Without --scenario and --random the scenario library config/scenarios/*.yaml is run.\n'
        'Plots: one scenario -> FILE.png (paths) and FILE_turn_rate.png; several -> '
        'FILE_<scenario>.png\nand FILE_<scenario>_turn_rate.png (first '
        f'{MAX_PLOTTED_SCENARIOS} scenarios).\n'
        'Exit: 0 all runs completed (failures are results), 1 a run raised an error, '
        '2 bad arguments.'))
    p.add_argument('--scenario', nargs='+', action='extend', metavar='FILE', default=[],
                   help='scenario YAML file(s); may be repeated')
    p.add_argument('--random', type=_count, metavar='N',
                   help='add N random scenarios of seeds S .. S+N-1 (scenario_gen)')
    p.add_argument('--seed', type=_seed, default=0, metavar='S',
                   help='first seed of --random (default 0)')
    p.add_argument('--traps', action='store_true',
                   help='with --random: dead ends (U walls, cups of rocks; scenario_gen traps, '
                        'named trap_<seed>) instead of the ordinary random scenarios')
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
    p.add_argument('--vehicle-turn-rate', type=_positive_float, metavar='X',
                   help='override the vehicle.max_turn_rate of every scenario [rad/s] (vehicle '
                        'limit and guidance max_turn_rate), e.g. 0.5 so saturation hides nothing')
    p.add_argument('--max-time', type=_positive_float, metavar='S',
                   help='cap every run at S simulated seconds (default: the scenario max_time)')
    p.add_argument('--workers', type=_count, default=2, metavar='K',
                   help='worker processes (default 2)')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    return p


# --------------------------------------------------------------------------- scenarios

def library_files() -> List[str]:
    """Return the scenario library: the installed share directory, else the source tree."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(os.path.join(get_package_share_directory('deepc_avoidance'),
                                       'config', 'scenarios'))
    except Exception:  # noqa: B902 (not installed / no ament index: use the source tree)
        pass
    here = os.path.dirname(os.path.abspath(__file__))
    candidates.append(os.path.join(here, '..', '..', 'config', 'scenarios'))
    for d in candidates:
        files = sorted(glob.glob(os.path.join(d, '*.yaml')))
        if files:
            return files
    return []


def with_turn_rate(scenario: Scenario, max_turn_rate_radps: Optional[float]) -> Scenario:
    """Return the scenario with vehicle.max_turn_rate replaced (None: unchanged)."""
    if max_turn_rate_radps is None:
        return scenario
    return replace(scenario, vehicle=replace(scenario.vehicle,
                                             max_turn_rate=float(max_turn_rate_radps)))


# --------------------------------------------------------------------------- one run

def failure_reason(row: Dict[str, Any], scenario: Scenario, result: Any) -> Optional[str]:
    """Return why a run failed (collision first, then goal not reached), or None."""
    if row.get('collision'):
        clear = clearance_series(scenario, result.t_s, result.x_m, result.y_m)
        k = int(np.argmin(clear))
        return (f'collision: clearance {clear[k]:.1f} m < L/2 = {scenario.vehicle.length / 2:.1f}'
                f' m at t = {result.t_s[k]:.1f} s')
    if not row.get('reached'):
        gx, gy = scenario.goal
        left = math.hypot(gx - result.x_m[-1], gy - result.y_m[-1])
        why = f'goal not reached in {result.t_s[-1]:.0f} s ({left:.0f} m left'
        if result.goal_in_zone and result.goal_in_zone[-1]:
            why += ', goal inside a safety zone'
        if result.inside_zone and result.inside_zone[-1]:
            why += ', vehicle inside a safety zone'
        why += ')'
        if not scenario.expect.reached:
            why += '; expected: the scenario does not require reaching the goal'
        return why
    return None


def _empty_row(scenario: Scenario, method: str) -> Dict[str, Any]:
    row: Dict[str, Any] = dict.fromkeys(CONTRACT_FIELDS + EXTRA_FIELDS)
    row.update(scenario=scenario.name, method=method, reached=False, collision=False, steps=0)
    return row


def run_task(task: Tuple[int, Any, str, Optional[float], Optional[float], bool]
             ) -> Tuple[int, Dict[str, Any], Optional[Dict[str, Any]]]:
    """
    Run one (scenario, method) task (in a worker process).

    Args:
        task: (index, scenario, random seed or ('trap', seed), method, vehicle turn rate
            override [rad/s], max time override [s], keep the trajectory for plots).

    Returns:
        (index, row, trajectory for plots or None).
    """
    index, source, method, turn_rate, max_time, keep = task
    seed: Optional[int] = None
    if isinstance(source, int):
        seed = source
        scenario = scenario_gen.generate_scenario(seed)
    elif isinstance(source, tuple):                   # ('trap', seed)
        seed = source[1]
        scenario = scenario_gen.generate_trap_scenario(seed)
    else:
        scenario = source
    scenario = with_turn_rate(scenario, turn_rate)
    try:
        result = run_offline(scenario, method, seed=seed or 0, max_time_s=max_time)
    except Exception as e:  # noqa: B902 (a crashing run is a result: listed, exit status 1)
        row = _empty_row(scenario, method)
        row.update(seed=seed, max_turn_rate=scenario.vehicle.max_turn_rate, as_expected=False,
                   goal_required=scenario.expect.reached,
                   failure=f'error: {type(e).__name__}: {e}'.splitlines()[0])
        return index, row, None
    row = dict(result.row)
    row.update(seed=seed, max_turn_rate=scenario.vehicle.max_turn_rate,
               failure=failure_reason(row, scenario, result),
               as_expected=bool((row['reached'] or not scenario.expect.reached)
                                and (not row['collision'] or scenario.expect.collision)),
               goal_required=scenario.expect.reached)
    traj = None
    if keep:
        traj = {'scenario': scenario, 'method': method, 't_s': result.t_s, 'x_m': result.x_m,
                'y_m': result.y_m, 'tick_t_s': result.tick_t_s,
                'turn_rate_radps': result.turn_rate_radps, 'zones': result.zones}
    return index, row, traj


def _progress(total: int, disable: bool) -> Any:
    from tqdm import tqdm
    return tqdm(total=total, unit='run', file=sys.stderr, disable=disable, dynamic_ncols=True)


def run_tasks(tasks: Sequence[Tuple], workers: int, *, progress: bool = True
              ) -> List[Tuple[Dict[str, Any], Optional[Dict[str, Any]]]]:
    """Run tasks over ``workers`` processes; return (row, trajectory) in task order."""
    out: List[Optional[Tuple[Dict[str, Any], Optional[Dict[str, Any]]]]] = [None] * len(tasks)
    bar = _progress(len(tasks), not progress)
    try:
        if workers <= 1 or len(tasks) <= 1:
            for t in tasks:
                i, row, traj = run_task(t)
                out[i] = (row, traj)
                bar.update(1)
        else:
            ctx = multiprocessing.get_context('fork' if sys.platform != 'win32' else 'spawn')
            with ctx.Pool(min(workers, len(tasks))) as pool:
                for i, row, traj in pool.imap_unordered(run_task, tasks, chunksize=1):
                    out[i] = (row, traj)
                    bar.update(1)
    finally:
        bar.close()
    return [o for o in out if o is not None]


# --------------------------------------------------------------------------- tables

def _fmt(value: Any, fmt: str) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    return format(value, fmt)


TABLE_COLUMNS = (
    ('scenario', 'scenario', 's'), ('method', 'method', 's'), ('reached', 'reached', ''),
    ('collision', 'coll.', ''), ('min_clearance', 'min clr [m]', '.1f'),
    ('path_length', 'path [m]', '.1f'), ('max_abs_turn_rate', 'max|r| [rad/s]', '.3f'),
    ('mean_abs_turn_rate', 'mean|r| [rad/s]', '.4f'), ('time_to_goal', 't goal [s]', '.1f'),
    ('chatter_per_min', 'chatter [1/min]', '.2f'), ('side_switches', 'side sw.', 'd'),
    ('near_misses', 'near miss', 'd'), ('mean_step_us', 'step mean [us]', '.0f'),
    ('p99_step_us', 'step p99 [us]', '.0f'))


def table_cells(rows: Iterable[Dict[str, Any]]) -> Tuple[List[str], List[List[str]]]:
    """Return the table header and cells of the rows."""
    header = [h for _, h, _ in TABLE_COLUMNS]
    cells = [[_fmt(r.get(k), f) if f != 's' else str(r.get(k)) for k, _, f in TABLE_COLUMNS]
             for r in rows]
    return header, cells


def text_table(header: Sequence[str], cells: Sequence[Sequence[str]]) -> str:
    """Format a plain-text table with aligned columns."""
    widths = [max([len(h)] + [len(c[i]) for c in cells]) for i, h in enumerate(header)]
    lines = ['  '.join(h.ljust(w) for h, w in zip(header, widths)),
             '  '.join('-' * w for w in widths)]
    lines += ['  '.join(c.ljust(w) for c, w in zip(row, widths)) for row in cells]
    return '\n'.join(lines)


def markdown_table(header: Sequence[str], cells: Sequence[Sequence[str]]) -> str:
    """Format a Markdown table (``|`` inside a cell is escaped)."""
    def row(items: Sequence[str]) -> str:
        return '| ' + ' | '.join(str(c).replace('|', '\\|') for c in items) + ' |'
    lines = [row(header), '| ' + ' | '.join('---' for _ in header) + ' |']
    lines += [row(c) for c in cells]
    return '\n'.join(lines)


def summarize(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """
    Return one summary per method over all scenarios.

    Fields: method, runs, reached, collisions, failures, unexpected (runs whose result
    contradicts the scenario's ``expect``), errors, near_misses (sum),
    side_switches (sum), max_abs_turn_rate (max), mean of the per-run peaks, and
    ``path_vs_dipole``: the mean ratio path / dipole path over the scenarios both solved
    (reached, no collision), with ``shorter_or_equal`` of those and their count ``paired``.
    """
    methods: List[str] = []
    for r in rows:
        if r['method'] not in methods:
            methods.append(r['method'])
    dipole = {r['scenario']: r for r in rows
              if r['method'] == 'dipole' and r['reached'] and not r['collision']}
    out = []
    for m in methods:
        mine = [r for r in rows if r['method'] == m]
        ok = [r for r in mine if r['reached'] and not r['collision']]
        peaks = [r['max_abs_turn_rate'] for r in mine if r['max_abs_turn_rate'] is not None]
        ratios = [r['path_length'] / dipole[r['scenario']]['path_length'] for r in ok
                  if r['scenario'] in dipole and dipole[r['scenario']]['path_length'] > 0.0]
        out.append({
            'method': m, 'runs': len(mine), 'reached': sum(bool(r['reached']) for r in mine),
            'collisions': sum(bool(r['collision']) for r in mine),
            'failures': len(mine) - len(ok),
            'unexpected': sum(1 for r in mine if not r.get('as_expected', True)),
            'errors': sum(1 for r in mine if (r['failure'] or '').startswith('error')),
            'near_misses': sum(r['near_misses'] or 0 for r in mine),
            'side_switches': sum(r['side_switches'] or 0 for r in mine),
            'max_abs_turn_rate': max(peaks) if peaks else None,
            'mean_peak_turn_rate': float(np.mean(peaks)) if peaks else None,
            'path_vs_dipole': float(np.mean(ratios)) if ratios else None,
            'shorter_or_equal': sum(1 for x in ratios if x <= 1.0 + 1e-9),
            'paired': len(ratios),
        })
    return out


SUMMARY_COLUMNS = (
    ('method', 'method', 's'), ('runs', 'runs', 'd'), ('reached', 'reached', 'd'),
    ('collisions', 'collisions', 'd'), ('failures', 'failures', 'd'),
    ('unexpected', 'not as expected', 'd'), ('errors', 'errors', 'd'),
    ('near_misses', 'near misses', 'd'), ('side_switches', 'side sw.', 'd'),
    ('max_abs_turn_rate', 'max peak |r|', '.3f'),
    ('mean_peak_turn_rate', 'mean peak |r|', '.3f'),
    ('path_vs_dipole', 'path / dipole', '.3f'), ('shorter_or_equal', '<= dipole', 'd'),
    ('paired', 'paired', 'd'))


def summary_cells(summary: Iterable[Dict[str, Any]]) -> Tuple[List[str], List[List[str]]]:
    """Return the header and cells of the per-method summary."""
    header = [h for _, h, _ in SUMMARY_COLUMNS]
    cells = [[_fmt(s.get(k), f) if f != 's' else str(s.get(k)) for k, _, f in SUMMARY_COLUMNS]
             for s in summary]
    return header, cells


def failure_lines(rows: Iterable[Dict[str, Any]]) -> List[str]:
    """Return one line per failed run: scenario (seed), method, reason."""
    lines = []
    for r in rows:
        if r['failure']:
            seed = f' (seed {r["seed"]})' if r.get('seed') is not None else ''
            lines.append(f'{r["scenario"]}{seed} [{r["method"]}]: {r["failure"]}')
    return lines


# --------------------------------------------------------------------------- output files

def write_text(path: str, text: str) -> None:
    """Write text to path atomically (``deepc_avoidance.atomic``: temporary file, rename)."""
    write_atomic(path, lambda f: f.write(text))


def plot_names(path: str, scenario_names: Sequence[str]) -> Dict[str, Tuple[str, str]]:
    """Return scenario name -> (paths PNG, turn-rate PNG) for ``--plot path``."""
    stem = path[:-4] if path.lower().endswith('.png') else path
    if len(scenario_names) == 1:
        return {scenario_names[0]: (stem + '.png', stem + '_turn_rate.png')}
    return {n: (f'{stem}_{n}.png', f'{stem}_{n}_turn_rate.png') for n in scenario_names}


def write_plots(path: str, trajectories: Sequence[Dict[str, Any]]) -> List[str]:
    """
    Draw the paths and turn-rate PNGs per scenario (``deepc_avoidance.plotting``, atomic).

    The paths are drawn over the true obstacles (movers at their final position), the n L
    safety zones around them and, dotted, the zones the ``geometric`` guidance (else the first
    method) had built at its last tick. Returns the files written.
    """
    from deepc_avoidance import plotting
    by_scenario: Dict[str, List[Dict[str, Any]]] = {}
    for tr in trajectories:
        by_scenario.setdefault(tr['scenario'].name, []).append(tr)
    names = plot_names(path, list(by_scenario))
    written = []
    for name, runs in by_scenario.items():
        scenario = runs[0]['scenario']
        zone_run = next((r for r in runs if r['method'] == 'geometric'), runs[0])
        paths_png, rate_png = names[name]
        written.append(plotting.plot_paths(
            paths_png, {r['method']: (r['x_m'], r['y_m']) for r in runs}, scenario=scenario,
            zones=zone_run['zones'],
            title=f'{name}: paths (dotted: {zone_run["method"]} zones at its last tick)'))
        written.append(plotting.plot_turn_rates(
            rate_png, {r['method']: (r['tick_t_s'], r['turn_rate_radps']) for r in runs},
            max_turn_rate_radps=scenario.vehicle.max_turn_rate,
            title=f'{name}: turn-rate setpoint r'))
    return written


# --------------------------------------------------------------------------- perf

def perf_obstacles(count: int, rng: np.random.Generator, side_m: float,
                   keep_clear: Sequence[Tuple[float, float]],
                   zone_radius_m: float = PERF_ZONE_RADIUS_M) -> List[Obstacle]:
    """
    Return ``count`` random static obstacles in a square of side_m whose safety zones are apart.

    Circles and ellipses (semi-axis a 3-12 m); every obstacle keeps ``a + 40 m`` from the
    ``keep_clear`` points, and the bounding circles of radius ``max(a + zone_radius_m, 20 m)``
    (the zone after enlargement and ``geometric``'s shaping) plus 10 m of two obstacles do not
    touch, so no zones merge: the step cost measured is that of ``count`` separate zones (with
    overlapping zones at this density the iterated merging of §2.6 swallows the whole field into
    one common zone). Raises ValueError when the square cannot hold them (1000 draws per
    obstacle).
    """
    out: List[Obstacle] = []
    xs, ys, rs = np.empty(count), np.empty(count), np.empty(count)
    draws = 0
    while len(out) < count:
        draws += 1
        if draws > 1000 * count:
            raise ValueError(f'cannot place {count} separate obstacles in {side_m:.0f} m')
        x, y = (float(v) for v in rng.uniform(-side_m / 2.0, side_m / 2.0, 2))
        a = float(rng.uniform(3.0, 12.0))
        r = max(a + zone_radius_m, 20.0) + 5.0
        if any(math.hypot(x - px, y - py) < a + 40.0 for px, py in keep_clear):
            continue
        n = len(out)
        if n and np.any(np.hypot(xs[:n] - x, ys[:n] - y) < rs[:n] + r):
            continue
        xs[n], ys[n], rs[n] = x, y, r
        if rng.random() < 0.3:
            out.append(Obstacle(f'p/{n}', x, y, a, float(rng.uniform(0.3, 1.0)) * a,
                                float(rng.uniform(-3.0, 3.0))))
        else:
            out.append(Obstacle.circle(f'p/{n}', x, y, a))
    return out


def perf_row(count: int, method: str, *, steps: int = PERF_STEPS, seed: int = 0,
             repeats: int = PERF_REPEATS) -> Dict[str, Any]:
    """
    Time ``Guidance.set_world`` + ``Guidance.step`` among ``count`` random static obstacles.

    The vehicle starts at the west edge of a square holding the obstacles at constant density
    (side max(300 m, sqrt(count) * PERF_SPACING_M)) and flies at 2 m/s along the guidance's
    course toward the east edge, dt = 0.1 s. Each step passes a freshly built list of equal
    obstacles (new objects, as the tracker delivers them; built outside the timer) and is timed
    with ``time.perf_counter``. The flight is repeated ``repeats`` times (side memory reset) and
    the repeat with the lowest mean is reported (the machine is shared: the least disturbed
    run). The first (cold) call that builds and merges the zones is timed once (``build_ms``).
    Context fields: ``zones`` and ``merged_zones`` after merging, ``inside_zone_share`` of the
    steps (of the last flight) with the vehicle inside a safety zone.
    """
    rng = np.random.default_rng(seed + count)
    side = max(300.0, math.sqrt(count) * PERF_SPACING_M)
    start, goal = (-side / 2.0, 0.0), (side / 2.0, 0.0)
    obstacles = perf_obstacles(count, rng, side, (start, goal))
    g = Guidance(guidance_params(_perf_scenario(), method))
    t0 = time.perf_counter()
    g.set_world(list(obstacles))
    g.step(VehicleState(start[0], start[1], 0.0, 2.0, 0.0), goal)
    build_ms = (time.perf_counter() - t0) * 1e3
    speed, dt = 2.0, 0.1
    best: Optional[np.ndarray] = None
    inside = 0
    for _ in range(max(1, repeats)):
        g.reset()
        x, y, yaw = start[0], start[1], 0.0
        times = np.empty(steps)
        inside = 0
        for k in range(steps):
            world = [Obstacle(o.key, o.x_m, o.y_m, o.a_m, o.b_m, o.yaw_rad) for o in obstacles]
            state = VehicleState(x, y, yaw, speed * math.cos(yaw), speed * math.sin(yaw))
            t0 = time.perf_counter()
            g.set_world(world)
            out = g.step(state, goal)
            times[k] = time.perf_counter() - t0
            inside += bool(out.inside_zone)
            yaw = out.course_rad
            x += speed * math.cos(yaw) * dt
            y += speed * math.sin(yaw) * dt
        if best is None or float(np.mean(times)) < float(np.mean(best)):
            best = times
    us = best * 1e6
    return {'obstacles': count, 'mean_step_us': float(np.mean(us)),
            'p99_step_us': float(np.percentile(us, 99)), 'method': method, 'steps': steps,
            'repeats': max(1, repeats), 'build_ms': build_ms, 'zones': len(g.zones),
            'merged_zones': sum(1 for z in g.zones if z.merged),
            'inside_zone_share': inside / steps, 'timed': 'Guidance.set_world+Guidance.step'}


def _perf_scenario() -> Scenario:
    from deepc_avoidance.sim.scenario import parse_scenario
    return parse_scenario({'name': 'perf', 'vehicle': {}, 'goal': {'x': 1.0, 'y': 0.0}})


def loop_speed(scenario: Scenario, method: str, repeats: int = PERF_REPEATS
               ) -> Dict[str, Any]:
    """Run the offline loop ``repeats`` times; return the fastest: sim s per wall s, split."""
    best: Optional[Dict[str, Any]] = None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        result = run_offline(scenario, method)
        wall = time.perf_counter() - t0
        sim = result.t_s[-1] if result.t_s else 0.0
        guidance_s = sum(result.step_us) * 1e-6
        row = {'method': method, 'scenario': scenario.name, 'sim_s': sim, 'wall_s': wall,
               'sim_s_per_wall_s': sim / wall if wall > 0 else None,
               'guidance_share': guidance_s / wall if wall > 0 else None}
        if best is None or wall < best['wall_s']:
            best = row
    return best


def run_perf(methods: Sequence[str], loop_scenario: Optional[Scenario], *,
             progress: bool = True) -> Tuple[List[Dict[str, Any]], List[Dict[str, Any]]]:
    """Return (perf rows, offline-loop rows), sequentially in this process (clean timings)."""
    rows = []
    loops = []
    total = len(methods) * (len(PERF_OBSTACLES) + (1 if loop_scenario else 0))
    bar = _progress(total, not progress)
    try:
        for m in methods:
            loop: Optional[Dict[str, Any]] = None
            if loop_scenario is not None:
                loop = loop_speed(loop_scenario, m)
                loops.append(loop)
                bar.update(1)
            for n in PERF_OBSTACLES:
                row = perf_row(n, m, steps=PERF_STEPS)
                row['loop_sim_s_per_wall_s'] = loop['sim_s_per_wall_s'] if loop else None
                rows.append(row)
                bar.update(1)
    finally:
        bar.close()
    return rows, loops


# --------------------------------------------------------------------------- results report

PAPER_PEAK_LIMIT_RADPS = 0.1
"""Issue 6 target: ``geometric``'s peak turn-rate setpoint on every scenario [rad/s]."""


def _read_json(directory: str, name: str) -> Any:
    with open(os.path.join(directory, name), encoding='utf-8') as f:
        return json.load(f)


def _rows_table(rows: Sequence[Dict[str, Any]]) -> str:
    return markdown_table(*table_cells(rows))


def _pairs(rows: Sequence[Dict[str, Any]], method: str, other: str
           ) -> List[Tuple[Dict[str, Any], Dict[str, Any]]]:
    """Return (method row, other row) per scenario that both solved (reached, no collision)."""
    ok = {(r['scenario'], r['method']): r for r in rows if r['reached'] and not r['collision']}
    names = list(dict.fromkeys(r['scenario'] for r in rows))
    return [(ok[(n, method)], ok[(n, other)]) for n in names
            if (n, method) in ok and (n, other) in ok]


def _verdict(ok: bool) -> str:
    return 'met' if ok else '**not met**'


def paper_section(rows: Sequence[Dict[str, Any]]) -> List[str]:
    """Return the Markdown lines judging the issue-6 paper targets on the 0.5 rad/s rows."""
    lines = []
    for method in ('geometric', 'geometric_2005'):
        pairs = _pairs(rows, method, 'dipole')
        ratios = [(a['scenario'], a['path_length'] / b['path_length']) for a, b in pairs]
        longer = [f'{n} ({x:.3f})' for n, x in ratios if x > 1.0 + 1e-9]
        mean = float(np.mean([x for _, x in ratios])) if ratios else float('nan')
        lines.append(f'- `{method}` path / `dipole` path on the {len(ratios)} scenarios both '
                     f'solve: mean {mean:.3f} ({100 * (1 - mean):+.1f} % shorter), '
                     f'longer on {len(longer)}: {", ".join(longer) or "none"}.')
        optional = {r['scenario'] for r in rows if r.get('goal_required') is False}
        required = [x for n, x in ratios if n not in optional]
        if required and len(required) < len(ratios):
            lines.append(f'  Without the scenarios that do not require reaching the goal '
                         f'(`expect.reached: false`): mean {float(np.mean(required)):.3f} over '
                         f'{len(required)}.')
        if method == 'geometric':
            lines.append(f'  Target "<= the dipole\'s on every scenario both solve": '
                         f'{_verdict(not longer)}; "5 % shorter on average": '
                         f'{_verdict(mean <= 0.95)}.')
    geo = [r for r in rows if r['method'] == 'geometric']
    over = [f'{r["scenario"]} ({r["max_abs_turn_rate"]:.3f})' for r in geo
            if r['max_abs_turn_rate'] > PAPER_PEAK_LIMIT_RADPS + 1e-9]
    peak = max((r['max_abs_turn_rate'] for r in geo), default=float('nan'))
    lines.append(f'- `geometric` peak turn-rate setpoint: max {peak:.3f} rad/s over '
                 f'{len(geo)} scenarios; above {PAPER_PEAK_LIMIT_RADPS} rad/s on {len(over)}: '
                 f'{", ".join(over) or "none"}. Target: {_verdict(not over)}.')
    unsolved = [f'{r["scenario"]} [{r["method"]}]: {r["failure"]}' for r in rows
                if r['failure']]
    lines.append(f'- Runs that failed: {len(unsolved)}' + ''.join(
        f'\n  - {u}' for u in unsolved))
    return lines


def axis_section(rows: Sequence[Dict[str, Any]]) -> List[str]:
    """Return the Markdown table and verdict of the symmetric-axis approaches (0.5 rad/s)."""
    by: Dict[str, Dict[str, Dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(r['scenario'], {})[r['method']] = r
    header = ['scenario', 'geometric peak', 'geometric_2005 peak', 'dipole peak',
              'apf peak', 'geometric / dipole', 'side switches (geo/2005/dip/apf)']
    cells = []
    within = []
    for name, ms in by.items():
        def peak(m: str) -> str:
            return _fmt(ms[m]['max_abs_turn_rate'], '.3f') if m in ms else '-'
        ratio = None
        if 'geometric' in ms and 'dipole' in ms and ms['dipole']['max_abs_turn_rate'] > 0:
            ratio = ms['geometric']['max_abs_turn_rate'] / ms['dipole']['max_abs_turn_rate']
        offset = float(name.split('_')[-1].rstrip('m')) if name.startswith('axis_offset_') \
            else None
        if offset is not None and offset <= 2.0 and ratio is not None:
            within.append((name, ratio))
        sides = '/'.join(str(ms[m]['side_switches']) if m in ms else '-'
                         for m in BENCHMARK_METHODS)
        cells.append([name, peak('geometric'), peak('geometric_2005'), peak('dipole'),
                      peak('apf'), _fmt(ratio, '.2f'), sides])
    lines = [markdown_table(header, cells), '']
    bad = [f'{n} ({x:.2f})' for n, x in within if x > 0.6]
    lines.append(f'Target "within 2 m of the axis, `geometric` peak <= 0.6 x the dipole\'s": '
                 f'{_verdict(bool(within) and not bad)} ({len(within)} approaches; above 0.6: '
                 f'{", ".join(bad) or "none"}).')
    switches = sum(r['side_switches'] for r in rows if r['method'] == 'geometric')
    lines.append(f'Passing-side switches of `geometric` over these approaches: {switches}.')
    return lines


def montecarlo_section(rows: Sequence[Dict[str, Any]], max_listed: int = 40) -> List[str]:
    """Return the Markdown summary of the Monte Carlo rows, failures listed by seed."""
    summary = summarize(rows)
    lines = [markdown_table(*summary_cells(summary)), '']
    for s in summary:
        if s['method'] == 'geometric':
            rate = s['reached'] / s['runs'] if s['runs'] else float('nan')
            lines.append(f'Target "`geometric`: 0 collisions, >= 99 % goals reached": '
                         f'{s["collisions"]} collisions, {100 * rate:.1f} % reached -> '
                         f'{_verdict(s["collisions"] == 0 and rate >= 0.99)}.')
    lines.append('')
    for m in dict.fromkeys(r['method'] for r in rows):
        fails = failure_lines(r for r in rows if r['method'] == m)
        lines.append(f'Failures of `{m}`: {len(fails)}'
                     + (f' (first {max_listed} listed; all in results/montecarlo.md)'
                        if len(fails) > max_listed else ''))
        lines += [f'- {x}' for x in fails[:max_listed]]
        lines.append('')
    return lines


def perf_section(rows: Sequence[Dict[str, Any]]) -> List[str]:
    """Return the Markdown perf table and verdicts."""
    header = ['method', 'obstacles', 'mean step [us]', 'p99 step [us]', 'cold build [ms]',
              'zones (merged)', 'inside zone', 'offline loop [sim s / wall s]']
    cells = [[r['method'], str(r['obstacles']), f'{r["mean_step_us"]:.0f}',
              f'{r["p99_step_us"]:.0f}', f'{r["build_ms"]:.1f}',
              f'{r.get("zones", "-")} ({r.get("merged_zones", "-")})',
              _fmt(100 * r['inside_zone_share'] if 'inside_zone_share' in r else None, '.0f')
              + ' %', _fmt(r.get('loop_sim_s_per_wall_s'), '.0f')] for r in rows]
    lines = [markdown_table(header, cells), '']
    for m in dict.fromkeys(r['method'] for r in rows):
        mine = {r['obstacles']: r for r in rows if r['method'] == m}
        if 10 in mine and 1000 in mine:
            growth = mine[1000]['mean_step_us'] / mine[10]['mean_step_us']
            loop = mine[10].get('loop_sim_s_per_wall_s')
            lines.append(f'- `{m}`: {mine[10]["mean_step_us"]:.0f} us at 10 obstacles (target '
                         f'<= 100: {_verdict(mine[10]["mean_step_us"] <= 100.0)}); 1000 / 10 '
                         f'obstacles = {growth:.0f}x the time for 100x the obstacles (linear: '
                         f'{_verdict(growth <= 100.0)}); offline loop {_fmt(loop, ".0f")}x real '
                         f'time (target >= 500: {_verdict(loop is not None and loop >= 500)}).')
    return lines


def _read_revision(directory: str) -> str:
    """Return the source revision ``make results`` measured (``revision.txt``), or ''."""
    path = os.path.join(directory, 'revision.txt')
    if not os.path.exists(path):
        return ''
    with open(path, encoding='utf-8') as f:
        return f.read().strip()


def results_report(directory: str, *, mc_seeds: int, mc_seed0: int = 0,
                   revision: Optional[str] = None) -> str:
    """
    Return docs/RESULTS.md from the files ``docs/make_results.sh`` wrote into ``directory``.

    Every number and verdict is computed from those files; nothing is typed in by hand.
    ``revision`` defaults to the directory's ``revision.txt``.
    """
    if revision is None:
        revision = _read_revision(directory)
    paper = _read_json(directory, 'paper.json')
    library = _read_json(directory, 'library.json')
    axis = _read_json(directory, 'axis.json')
    mc = _read_json(directory, 'montecarlo.json')
    perf = _read_json(directory, 'perf.json')
    timing = {}
    path = os.path.join(directory, 'timing.txt')
    if os.path.exists(path):
        with open(path, encoding='utf-8') as f:
            for line in f:
                name, seconds = line.split()
                timing[name] = float(seconds)
    n_mc = len({r['scenario'] for r in mc})
    sym = [r for r in library + paper if r['scenario'] == 'symmetric_axis']
    out = [
        '# Results', '',
        'Generated by `make results` (`docs/make_results.sh`); every number below is measured by '
        'that run (offline closed loop `benchmark`: the same `GuidanceSession` as '
        '`guidance_node`, the vehicle and sonar models of `sim_vehicle`, guidance at 10 Hz, '
        'simulation step 0.05 s). Turn rates are the published turn-rate setpoints r [rad/s]; '
        'paths in m; `failure` says why a run did not succeed. Raw rows: `docs/results/*.json`.'
        + (f' Source revision: `{revision}` (`-dirty`: uncommitted changes were measured).'
           if revision else ''),
        '',
        "## The paper's comparison (§3), scenario library at 0.5 rad/s", '',
        'All scenario files with `--vehicle-turn-rate 0.5`: vehicle limit and guidance '
        '`max_turn_rate` 0.5 rad/s, so the saturation at 0.1 rad/s hides no peak; the '
        '`geometric` zones stay shaped for 0.1 rad/s (`design_turn_rate_radps`).', '',
        _rows_table(paper), '',
    ]
    out += paper_section(paper)
    out += ['', '### Paper-like scenario (`paper_course`, 0.5 rad/s)', '',
            _rows_table([r for r in paper if r['scenario'] == 'paper_course']), '',
            '![paths, Fig. 11 style](results/paper_course.png)', '',
            '![turn-rate setpoints, Fig. 12 style](results/paper_course_turn_rate.png)', '',
            '### Approaches near the symmetry axis (0.5 rad/s)', '',
            '`symmetric_axis` (goal straight behind a rock) with the vehicle started 0-20 m off '
            'the axis.', '']
    out += axis_section(axis)
    out += ['', 'Symmetric case (`symmetric_axis`, vehicle on the axis): passing-side '
            'switches ' + ', '.join(f'{r["method"]} {r["side_switches"]} '
                                    f'({r["max_turn_rate"]:g} rad/s)' for r in sym) + '.',
            '', "## Scenario library at the scenarios' own limits (DeepC-like 0.1 rad/s)", '',
            _rows_table(library), '', markdown_table(*summary_cells(summarize(library))), '',
            'Failures:'] + [f'- {x}' for x in failure_lines(library)] + ['']
    mc_time = timing.get('montecarlo')
    out += [f'## Monte Carlo: {n_mc} random scenarios (seeds {mc_seed0}-{mc_seed0 + n_mc - 1})',
            '',
            f'`benchmark --random {mc_seeds} --seed {mc_seed0}` (all methods, '
            f'{len(mc)} runs' + (f', {mc_time / 60:.1f} min wall on 2 workers' if mc_time
                                 else '') + '). Scenarios from `deepc_avoidance.scenario_gen`: '
            '2-8 static and moving circles and ellipses, overlapping zones, current up to '
            '0.3 m/s, sonar noise and dropouts in some; start and goal outside every zone by '
            'construction. A failing seed K is rerun alone by `benchmark --random 1 --seed K`.',
            '']
    out += montecarlo_section(mc)
    out += ['## Compute cost (`benchmark --perf`)', '',
            f'Timed: `Guidance.set_world` + `Guidance.step` per step, {PERF_STEPS} steps, best '
            f'(lowest mean) of {PERF_REPEATS} flights, random static obstacles at constant '
            f'density ({PERF_SPACING_M:.0f} m mean spacing, placed so that no safety zones '
            'overlap; the vehicle flies among them, a fresh list of equal obstacles each '
            'step); the cold zone build (merging included) once. Offline loop: `run_offline` on '
            f'`{LOOP_SCENARIO}`, simulated seconds per wall second.', '']
    out += perf_section(perf)
    return '\n'.join(out) + '\n'


README_BEGIN = '<!-- results:begin (written by make results; do not edit by hand) -->'
README_END = '<!-- results:end -->'


def readme_results(directory: str) -> str:
    """
    Return the README's results block (between ``README_BEGIN`` and ``README_END``).

    Built from the same files as ``results_report`` (and ``revision.txt``, the source revision
    ``make results`` measured): the paper-like scenario's table and its two pictures, the
    verdicts of the issue-6 targets, the Monte Carlo summary and the ``geometric`` compute
    cost. Links point into ``docs/``.
    """
    paper = _read_json(directory, 'paper.json')
    axis = _read_json(directory, 'axis.json')
    mc = _read_json(directory, 'montecarlo.json')
    perf = _read_json(directory, 'perf.json')
    revision = _read_revision(directory)
    n_mc = len({r['scenario'] for r in mc})
    seeds = [r['seed'] for r in mc if r.get('seed') is not None]
    mc_seed0 = min(seeds, default=0)
    course = [r for r in paper if r['scenario'] == LOOP_SCENARIO]
    header = ['method', 'reached', 'collision', 'min clearance [m]', 'path [m]',
              'peak r [rad/s]']
    cells = [[r['method'], 'yes' if r['reached'] else 'no', 'yes' if r['collision'] else 'no',
              _fmt(r['min_clearance'], '.1f'), _fmt(r['path_length'], '.1f'),
              _fmt(r['max_abs_turn_rate'], '.3f')] for r in course]
    axis_lines = axis_section(axis)
    out = [README_BEGIN,
           f'Paper-like course (`{LOOP_SCENARIO}`, vehicle and saturation at 0.5 rad/s so '
           'nothing is hidden; `geometric` zones shaped for 0.1 rad/s)'
           + (f', source revision `{revision}`' if revision else '') + ':', '',
           markdown_table(header, cells), '',
           '![paths, Fig. 11 style](docs/results/paper_course.png)',
           '![turn-rate setpoints, Fig. 12 style](docs/results/paper_course_turn_rate.png)', '',
           'Targets of the benchmark issue, judged on the scenario library at 0.5 rad/s (every '
           'row in [docs/RESULTS.md](docs/RESULTS.md)):', '']
    out += paper_section(paper)
    sym = [r for r in paper if r['scenario'] == 'symmetric_axis']
    out += ['- Symmetry axis (`symmetric_axis` started 0-20 m off the axis): '
            + axis_lines[-2][0].lower() + axis_lines[-2][1:], '- ' + axis_lines[-1],
            '- Symmetric case (vehicle on the axis), passing-side switches: '
            + ', '.join(f'{r["method"]} {r["side_switches"]}' for r in sym) + '.', '',
            f'Monte Carlo, {n_mc} random scenarios (`benchmark --random {n_mc} --seed '
            f'{mc_seed0}`, DeepC-like 0.1 rad/s; start and goal outside every zone):', '']
    mc_lines = montecarlo_section(mc, max_listed=0)
    out += [mc_lines[0], ''] + [line for line in mc_lines if line.startswith('Target')]
    out += ['', 'Compute (`benchmark --perf`, µs per guidance step):', '']
    geo = [r for r in perf if r.get('method', 'geometric') == 'geometric']
    out.append('- `geometric` mean / p99 per step: ' + ', '.join(
        f'{r["mean_step_us"]:.0f} / {r["p99_step_us"]:.0f} µs at {r["obstacles"]}'
        for r in geo) + ' obstacles.')
    out += [line for line in perf_section(perf)[2:] if line.startswith('- `geometric`')]
    out.append(README_END)
    return '\n'.join(out) + '\n'


def splice_readme(text: str, block: str) -> str:
    """Return README ``text`` with the part from ``README_BEGIN`` to ``README_END`` replaced."""
    begin, end = text.find(README_BEGIN), text.find(README_END)
    if begin < 0 or end < begin:
        raise ValueError(f'README has no results markers ({README_BEGIN} ... {README_END})')
    return text[:begin] + block.rstrip('\n') + text[end + len(README_END):]


# --------------------------------------------------------------------------- main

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


def _main(argv: Optional[Sequence[str]]) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:        # --help (0) or a bad argument (2, message already printed)
        return int(e.code or 0)
    methods = list(dict.fromkeys(args.method)) or list(BENCHMARK_METHODS)
    for path in (args.json, args.markdown, args.plot):
        if path and os.path.isdir(path):
            raise UsageError(f'output path {path} is a directory')
    if args.plot and args.perf:
        raise UsageError('--plot and --perf cannot be combined')
    if args.random is None and args.seed != 0 and not args.perf:
        raise UsageError('--seed needs --random N')
    if args.traps and args.random is None:
        raise UsageError('--traps needs --random N')
    files = list(args.scenario)
    if not files and args.random is None:
        files = library_files()
        if not files:
            raise UsageError('no --scenario or --random given and no scenario library found')
    scenarios = [with_turn_rate(s, args.vehicle_turn_rate) for s in _load(files)]

    if args.perf:
        loop_sc = _find_loop_scenario(scenarios)
        rows, loops = run_perf(methods, loop_sc, progress=not args.no_progress)
        header = ['method', 'obstacles', 'mean step [us]', 'p99 step [us]', 'cold build [ms]',
                  'zones (merged)', 'inside zone']
        cells = [[r['method'], str(r['obstacles']), f'{r["mean_step_us"]:.0f}',
                  f'{r["p99_step_us"]:.0f}', f'{r["build_ms"]:.1f}',
                  f'{r["zones"]} ({r["merged_zones"]})', f'{100 * r["inside_zone_share"]:.0f} %']
                 for r in rows]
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
        if args.json:
            write_json_atomic(args.json, rows)
        if args.markdown:
            text = markdown_table(header, cells)
            if loops:
                text += '\n\n' + markdown_table(loop_header, loop_cells)
            write_text(args.markdown, text + '\n')
        return 0

    sources: List[Any] = list(scenarios)
    if args.random is not None:
        seeds = range(args.seed, args.seed + args.random)
        sources += [('trap', k) for k in seeds] if args.traps else list(seeds)
    plotted = set(range(min(len(sources), MAX_PLOTTED_SCENARIOS))) if args.plot else set()
    tasks = []
    for si, src in enumerate(sources):
        for m in methods:
            tasks.append((len(tasks), src, m, args.vehicle_turn_rate, args.max_time,
                          si in plotted))
    results = run_tasks(tasks, args.workers, progress=not args.no_progress)
    rows = [r for r, _ in results]
    trajectories = [tr for _, tr in results if tr is not None]

    header, cells = table_cells(rows)
    print(text_table(header, cells))
    summary = summarize(rows)
    s_header, s_cells = summary_cells(summary)
    print(f'\nsummary per method ({len(sources)} scenarios)')
    print(text_table(s_header, s_cells))
    failures = failure_lines(rows)
    print(f'\nfailures: {len(failures)}')
    for line in failures:
        print('  ' + line)
    if args.json:
        write_json_atomic(args.json, rows)
    if args.markdown:
        text = (markdown_table(header, cells) + '\n\n' + markdown_table(s_header, s_cells)
                + f'\n\nFailures: {len(failures)}\n' + ''.join(f'\n- {x}' for x in failures))
        write_text(args.markdown, text + '\n')
    if args.plot:
        for f in write_plots(args.plot, trajectories):
            print(f'plot: {f}', file=sys.stderr)
    errors = sum(1 for r in rows if (r['failure'] or '').startswith('error'))
    if errors:
        print(f'benchmark: {errors} run(s) raised an error (see failures)', file=sys.stderr)
        return 1
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``benchmark`` (see the module docstring); returns the exit status."""
    try:
        code = _main(argv)
    except UsageError as e:
        print(f'benchmark: error: {e}', file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        print('benchmark: interrupted', file=sys.stderr)
        code = 130
    except OSError as e:
        print(f'benchmark: error: {e.filename or ""}: {e.strerror or e}', file=sys.stderr)
        code = 2
    return code


if __name__ == '__main__':
    sys.exit(main())
