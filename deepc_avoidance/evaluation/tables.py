"""Tables of benchmark rows: plain text, Markdown, the per-method summary, failure lines."""

from __future__ import annotations

import math
from typing import Any, Dict, Iterable, List, Sequence, Tuple

from deepc_avoidance.types import GuidanceParams
import numpy as np

DESIGN_TURN_RATE_RADPS = GuidanceParams().design_turn_rate_radps
"""The default design turn rate [rad/s] the flyability columns compare with."""


def fmt(value: Any, spec: str) -> str:
    """Format a cell: ``-`` for None, yes/no for booleans, else ``format(value, spec)``."""
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    return format(value, spec)


TABLE_COLUMNS = (
    ('scenario', 'scenario', 's'), ('method', 'method', 's'), ('reached', 'reached', ''),
    ('collision', 'coll.', ''), ('min_clearance', 'min clr [m]', '.1f'),
    ('path_length', 'path [m]', '.1f'), ('max_abs_turn_rate', 'max|r| [rad/s]', '.3f'),
    ('mean_abs_turn_rate', 'mean|r| [rad/s]', '.4f'), ('time_to_goal', 't goal [s]', '.1f'),
    ('chatter_per_min', 'chatter [1/min]', '.2f'), ('side_switches', 'side sw.', 'd'),
    ('near_misses', 'near miss', 'd'), ('mean_step_us', 'step mean [us]', '.0f'),
    ('p99_step_us', 'step p99 [us]', '.0f'))


def _cells(items: Iterable[Dict[str, Any]], columns: Sequence[Tuple[str, str, str]]
           ) -> Tuple[List[str], List[List[str]]]:
    """Return the header and cells of ``items`` in ``columns`` (key, heading, format)."""
    header = [h for _, h, _ in columns]
    cells = [[fmt(r.get(k), f) if f != 's' else str(r.get(k)) for k, _, f in columns]
             for r in items]
    return header, cells


def table_cells(rows: Iterable[Dict[str, Any]]) -> Tuple[List[str], List[List[str]]]:
    """Return the table header and cells of the rows (with their configuration, if any)."""
    rows = list(rows)
    if not swept(rows):
        return _cells(rows, TABLE_COLUMNS)
    labelled = [{**r, 'config': params_label(r.get('params'))} for r in rows]
    return _cells(labelled, TABLE_COLUMNS[:2] + (('config', 'configuration', 's'),)
                  + TABLE_COLUMNS[2:])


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


def params_label(params: Any) -> str:
    """Return ``name=value ...`` of a row's ``params`` (``default`` for none)."""
    return ' '.join(f'{k}={v:g}' if isinstance(v, float) else f'{k}={v}'
                    for k, v in (params or {}).items()) or 'default'


def swept(rows: Iterable[Dict[str, Any]]) -> bool:
    """Return whether any row carries parameter overrides (a ``--sweep`` campaign)."""
    return any(r.get('params') for r in rows)


def summarize(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """
    Return one summary per method (per configuration and method for a sweep) over all scenarios.

    With rows that carry ``params`` each summary has ``config``, the ``params_label``.

    Fields: method, runs, reached, collisions, failures, unexpected (runs whose result
    contradicts the scenario's ``expect``), errors, near_misses (sum),
    side_switches (sum), max_abs_turn_rate (max), mean of the per-run peaks, and
    ``path_vs_dipole``: the mean ratio path / dipole path over the scenarios both solved
    (reached, no collision; the dipole of the same configuration), with ``shorter_or_equal``
    of those and their count ``paired``; flyability: ``max_r_outside`` (max over the runs of
    the peak |r| outside every zone) and ``over_design`` (runs whose peak |r| outside every
    zone exceeds the design rate min(DESIGN_TURN_RATE_RADPS, the run's max_turn_rate)); with
    raw scans (``--sensor scan``) ``false_tracks`` (sum over the runs: confirmed tracks never
    near a true obstacle, ``sim.scan_sensor.TrackAudit``) and ``false_tracks_per_hour`` of
    simulated time (the runs' ``duration``); None without raw scans; ``still_fast_share``: the
    mean over the runs of the share of the guidance's samples of bodies at rest given a speed
    above 0.3 m/s (``sim.metrics.VelocityAudit``), None without such samples.
    """
    groups: Dict[Tuple[str, str], List[Dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((params_label(r.get('params')), r['method']), []).append(r)
    dipole = {(r['scenario'], params_label(r.get('params'))): r for r in rows
              if r['method'] == 'dipole' and r['reached'] and not r['collision']}
    by_config = swept(rows)
    out = []
    for (config, m), mine in groups.items():
        ok = [r for r in mine if r['reached'] and not r['collision']]
        peaks = [r['max_abs_turn_rate'] for r in mine if r['max_abs_turn_rate'] is not None]
        outside = [r['max_abs_turn_rate_outside'] for r in mine
                   if r.get('max_abs_turn_rate_outside') is not None]
        over = sum(1 for r in mine if r.get('max_abs_turn_rate_outside') is not None
                   and r['max_abs_turn_rate_outside'] > min(
                       DESIGN_TURN_RATE_RADPS, r.get('max_turn_rate') or math.inf) + 1e-9)
        pairs = [(r, dipole.get((r['scenario'], config))) for r in ok]
        ratios = [r['path_length'] / d['path_length'] for r, d in pairs
                  if d is not None and d['path_length'] > 0.0]
        scanned = [r for r in mine if r.get('false_tracks') is not None
                   and r.get('duration') is not None]
        scanned_s = sum(r['duration'] for r in scanned)
        still = [r['still_fast_share'] for r in mine if r.get('still_fast_share') is not None]
        out.append({
            **({'config': config} if by_config else {}),
            'method': m, 'runs': len(mine), 'reached': sum(bool(r['reached']) for r in mine),
            'collisions': sum(bool(r['collision']) for r in mine),
            'failures': len(mine) - len(ok),
            'unexpected': sum(1 for r in mine if not r.get('as_expected', True)),
            'errors': sum(1 for r in mine if (r['failure'] or '').startswith('error')),
            'near_misses': sum(r['near_misses'] or 0 for r in mine),
            'side_switches': sum(r['side_switches'] or 0 for r in mine),
            'max_abs_turn_rate': max(peaks) if peaks else None,
            'mean_peak_turn_rate': float(np.mean(peaks)) if peaks else None,
            'max_r_outside': max(outside) if outside else None,
            'over_design': over if outside else None,
            'path_vs_dipole': float(np.mean(ratios)) if ratios else None,
            'shorter_or_equal': sum(1 for x in ratios if x <= 1.0 + 1e-9),
            'paired': len(ratios),
            'false_tracks': sum(r['false_tracks'] for r in scanned) if scanned else None,
            'false_tracks_per_hour': (3600.0 * sum(r['false_tracks'] for r in scanned)
                                      / scanned_s if scanned and scanned_s > 0.0 else None),
            'still_fast_share': float(np.mean(still)) if still else None,
        })
    return out


SUMMARY_COLUMNS = (
    ('method', 'method', 's'), ('runs', 'runs', 'd'), ('reached', 'reached', 'd'),
    ('collisions', 'collisions', 'd'), ('failures', 'failures', 'd'),
    ('unexpected', 'not as expected', 'd'), ('errors', 'errors', 'd'),
    ('near_misses', 'near misses', 'd'), ('side_switches', 'side sw.', 'd'),
    ('max_abs_turn_rate', 'max peak |r|', '.3f'),
    ('mean_peak_turn_rate', 'mean peak |r|', '.3f'),
    ('max_r_outside', 'max |r| out', '.3f'), ('over_design', '> design out', 'd'),
    ('path_vs_dipole', 'path / dipole', '.3f'), ('shorter_or_equal', '<= dipole', 'd'),
    ('paired', 'paired', 'd'))

SCAN_SUMMARY_COLUMNS = (
    ('false_tracks', 'false tracks', 'd'), ('false_tracks_per_hour', 'false tracks / h', '.2f'),
    ('still_fast_share', 'still v > 0.3', '.3f'))
"""Summary columns of runs with raw scans (``--sensor scan``), shown when there are some."""


def summary_cells(summary: Iterable[Dict[str, Any]]) -> Tuple[List[str], List[List[str]]]:
    """Return the header and cells of the per-method summary.

    The configuration comes first when there is one; the false tracks are added with raw scans.
    """
    summary = list(summary)
    scanned = any(s.get('false_tracks') is not None for s in summary)
    columns = SUMMARY_COLUMNS + (SCAN_SUMMARY_COLUMNS if scanned else ())
    if any('config' in s for s in summary):
        columns = (('config', 'configuration', 's'),) + columns
    return _cells(summary, columns)


def configurations(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """
    Return one entry per (configuration, method): the three axes of the Pareto picture.

    ``path_ratio``: mean over the runs it solved (reached, no collision) of path / the
    shortest path any configuration and method of the campaign solved the same scenario with;
    ``peak_turn_rate``: the largest peak |r| of its runs [rad/s]; ``min_clearance``: its
    smallest clearance [m]; ``solved`` / ``runs``; ``pareto``: no other entry is at least as
    good on all three (shorter, calmer, farther) and better on one.
    """
    def ok(r: Dict[str, Any]) -> bool:
        return bool(r['reached']) and not r['collision'] and bool(r['path_length'])

    best: Dict[str, float] = {}
    for r in rows:
        if ok(r):
            best[r['scenario']] = min(best.get(r['scenario'], float('inf')), r['path_length'])
    groups: Dict[Tuple[str, str], List[Dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((params_label(r.get('params')), r['method']), []).append(r)
    out = []
    for (config, method), mine in groups.items():
        ratios = [r['path_length'] / best[r['scenario']] for r in mine if ok(r)]
        peaks = [r['max_abs_turn_rate'] for r in mine if r['max_abs_turn_rate'] is not None]
        clear = [r['min_clearance'] for r in mine if r['min_clearance'] is not None]
        out.append({'config': config, 'method': method, 'runs': len(mine),
                    'solved': len(ratios),
                    'path_ratio': float(np.mean(ratios)) if ratios else None,
                    'peak_turn_rate': max(peaks) if peaks else None,
                    'min_clearance': min(clear) if clear else None})
    for e in out:
        e['pareto'] = e['path_ratio'] is not None and not any(
            _dominates(o, e) for o in out if o is not e and o['path_ratio'] is not None)
    return out


def _dominates(a: Dict[str, Any], b: Dict[str, Any]) -> bool:
    """Whether ``a`` is no worse than ``b`` on all three axes and better on one."""
    worse = (a['path_ratio'] - b['path_ratio'], a['peak_turn_rate'] - b['peak_turn_rate'],
             b['min_clearance'] - a['min_clearance'])
    return all(x <= 0.0 for x in worse) and any(x < 0.0 for x in worse)


CONFIG_COLUMNS = (
    ('config', 'configuration', 's'), ('method', 'method', 's'), ('runs', 'runs', 'd'),
    ('solved', 'solved', 'd'), ('path_ratio', 'path / shortest', '.3f'),
    ('peak_turn_rate', 'peak |r| [rad/s]', '.3f'), ('min_clearance', 'min clr [m]', '.1f'),
    ('pareto', 'Pareto', ''))


def configuration_cells(entries: Iterable[Dict[str, Any]]
                        ) -> Tuple[List[str], List[List[str]]]:
    """Return the header and cells of the per-configuration lines (``configurations``)."""
    return _cells(entries, CONFIG_COLUMNS)


def failure_lines(rows: Iterable[Dict[str, Any]]) -> List[str]:
    """Return one line per failed run: scenario (seed), method, reason."""
    lines = []
    for r in rows:
        if r['failure']:
            seed = f' (seed {r["seed"]})' if r.get('seed') is not None else ''
            config = f' {{{params_label(r["params"])}}}' if r.get('params') else ''
            lines.append(f'{r["scenario"]}{seed} [{r["method"]}]{config}: {r["failure"]}')
    return lines
