"""
docs/RESULTS.md and the README's results block, computed from the files ``make results`` wrote.

Every number and verdict is computed from those files (``docs/results/*.json``,
``revision.txt``, ``timing.txt``); nothing is typed in by hand.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.evaluation.perf import (extraction_table, guidance_rows, LOOP_SCENARIO,
                                             PERF_REPEATS, PERF_SPACING_M, PERF_STEPS)
from deepc_avoidance.evaluation.tables import (failure_lines, fmt, markdown_table,
                                               summarize, summary_cells, table_cells)
from deepc_avoidance.types import BENCHMARK_METHODS
import numpy as np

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
            return fmt(ms[m]['max_abs_turn_rate'], '.3f') if m in ms else '-'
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
                      peak('apf'), fmt(ratio, '.2f'), sides])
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
    """Return the Markdown perf table and verdicts (and the sonar extraction row, if any)."""
    extraction = extraction_table(rows)
    rows = guidance_rows(rows)
    header = ['method', 'obstacles', 'mean step [us]', 'p99 step [us]', 'cold build [ms]',
              'zones (merged)', 'inside zone', 'offline loop [sim s / wall s]']
    cells = [[r['method'], str(r['obstacles']), f'{r["mean_step_us"]:.0f}',
              f'{r["p99_step_us"]:.0f}', f'{r["build_ms"]:.1f}',
              f'{r.get("zones", "-")} ({r.get("merged_zones", "-")})',
              fmt(100 * r['inside_zone_share'] if 'inside_zone_share' in r else None, '.0f')
              + ' %', fmt(r.get('loop_sim_s_per_wall_s'), '.0f')] for r in rows]
    lines = [markdown_table(header, cells), '']
    for m in dict.fromkeys(r['method'] for r in rows):
        mine = {r['obstacles']: r for r in rows if r['method'] == m}
        if 10 in mine and 1000 in mine:
            growth = mine[1000]['mean_step_us'] / mine[10]['mean_step_us']
            loop = mine[10].get('loop_sim_s_per_wall_s')
            lines.append(f'- `{m}`: {mine[10]["mean_step_us"]:.0f} us at 10 obstacles (target '
                         f'<= 100: {_verdict(mine[10]["mean_step_us"] <= 100.0)}); 1000 / 10 '
                         f'obstacles = {growth:.0f}x the time for 100x the obstacles (linear: '
                         f'{_verdict(growth <= 100.0)}); offline loop {fmt(loop, ".0f")}x real '
                         f'time (target >= 500: {_verdict(loop is not None and loop >= 500)}).')
    if extraction[1]:
        lines += ['', 'sonar_obstacles core per raw scan (`kind` `sonar_extraction`):', '',
                  markdown_table(*extraction)]
    return lines


def _read_revision(directory: str) -> str:
    """Return the source revision ``make results`` measured (``revision.txt``), or ''."""
    path = os.path.join(directory, 'revision.txt')
    if not os.path.exists(path):
        return ''
    with open(path, encoding='utf-8') as f:
        return f.read().strip()


def _read_timing(directory: str) -> Dict[str, float]:
    """Return step name -> wall seconds of ``timing.txt`` (empty without the file)."""
    timing = {}
    path = os.path.join(directory, 'timing.txt')
    if os.path.exists(path):
        with open(path, encoding='utf-8') as f:
            for line in f:
                name, seconds = line.split()
                timing[name] = float(seconds)
    return timing


def _paper_part(paper: Sequence[Dict[str, Any]], axis: Sequence[Dict[str, Any]],
                library: Sequence[Dict[str, Any]], revision: str) -> List[str]:
    """Return the head of RESULTS.md: the paper's comparison, the axis approaches, the library."""
    sym = [r for r in list(library) + list(paper) if r['scenario'] == 'symmetric_axis']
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
    return out


def _montecarlo_part(mc: Sequence[Dict[str, Any]], mc_seeds: int, mc_seed0: int,
                     mc_time: Optional[float]) -> List[str]:
    """Return the Monte Carlo section of RESULTS.md."""
    n_mc = len({r['scenario'] for r in mc})
    out = [f'## Monte Carlo: {n_mc} random scenarios (seeds {mc_seed0}-{mc_seed0 + n_mc - 1})',
           '',
           f'`benchmark --random {mc_seeds} --seed {mc_seed0}` (all methods, '
           f'{len(mc)} runs' + (f', {mc_time / 60:.1f} min wall on 2 workers' if mc_time
                                else '') + '). Scenarios from `deepc_avoidance.scenario_gen`: '
           '2-8 static and moving circles and ellipses, overlapping zones, current up to '
           '0.3 m/s, sonar noise and dropouts in some; start and goal outside every zone by '
           'construction. A failing seed K is rerun alone by `benchmark --random 1 --seed K`.',
           '']
    return out + montecarlo_section(mc)


def results_report(directory: str, *, mc_seeds: int, mc_seed0: int = 0,
                   revision: Optional[str] = None) -> str:
    """
    Return docs/RESULTS.md from the files ``docs/make_results.sh`` wrote into ``directory``.

    Every number and verdict is computed from those files; nothing is typed in by hand.
    ``revision`` defaults to the directory's ``revision.txt``.
    """
    if revision is None:
        revision = _read_revision(directory)
    out = _paper_part(_read_json(directory, 'paper.json'), _read_json(directory, 'axis.json'),
                      _read_json(directory, 'library.json'), revision)
    out += _montecarlo_part(_read_json(directory, 'montecarlo.json'), mc_seeds, mc_seed0,
                            _read_timing(directory).get('montecarlo'))
    out += ['## Compute cost (`benchmark --perf`)', '',
            f'Timed: `Guidance.set_world` + `Guidance.step` per step, {PERF_STEPS} steps, best '
            f'(lowest mean) of {PERF_REPEATS} flights, random static obstacles at constant '
            f'density ({PERF_SPACING_M:.0f} m mean spacing, placed so that no safety zones '
            'overlap; the vehicle flies among them, a fresh list of equal obstacles each '
            'step); the cold zone build (merging included) once. Offline loop: `run_offline` on '
            f'`{LOOP_SCENARIO}`, simulated seconds per wall second.', '']
    out += perf_section(_read_json(directory, 'perf.json'))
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
    perf = guidance_rows(_read_json(directory, 'perf.json'))
    revision = _read_revision(directory)
    n_mc = len({r['scenario'] for r in mc})
    seeds = [r['seed'] for r in mc if r.get('seed') is not None]
    mc_seed0 = min(seeds, default=0)
    course = [r for r in paper if r['scenario'] == LOOP_SCENARIO]
    header = ['method', 'reached', 'collision', 'min clearance [m]', 'path [m]',
              'peak r [rad/s]']
    cells = [[r['method'], 'yes' if r['reached'] else 'no', 'yes' if r['collision'] else 'no',
              fmt(r['min_clearance'], '.1f'), fmt(r['path_length'], '.1f'),
              fmt(r['max_abs_turn_rate'], '.3f')] for r in course]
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
