"""Tables of benchmark rows: plain text, Markdown, the per-method summary, failure lines."""

from __future__ import annotations

from typing import Any, Dict, Iterable, List, Sequence, Tuple

import numpy as np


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
    """Return the table header and cells of the rows."""
    return _cells(rows, TABLE_COLUMNS)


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
    (reached, no collision), with ``shorter_or_equal`` of those and their count ``paired``;
    with raw scans (``--sensor scan``) ``false_tracks`` (sum over the runs: confirmed tracks
    never near a true obstacle, ``sim.scan_sensor.TrackAudit``) and ``false_tracks_per_hour``
    of simulated time (the runs' ``duration``); None without raw scans.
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
        scanned = [r for r in mine if r.get('false_tracks') is not None
                   and r.get('duration') is not None]
        scanned_s = sum(r['duration'] for r in scanned)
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
            'false_tracks': sum(r['false_tracks'] for r in scanned) if scanned else None,
            'false_tracks_per_hour': (3600.0 * sum(r['false_tracks'] for r in scanned)
                                      / scanned_s if scanned and scanned_s > 0.0 else None),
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

SCAN_SUMMARY_COLUMNS = (
    ('false_tracks', 'false tracks', 'd'), ('false_tracks_per_hour', 'false tracks / h', '.2f'))
"""Summary columns of runs with raw scans (``--sensor scan``), shown when there are some."""


def summary_cells(summary: Iterable[Dict[str, Any]]) -> Tuple[List[str], List[List[str]]]:
    """Return the header and cells of the per-method summary (false tracks with raw scans)."""
    summary = list(summary)
    scanned = any(s.get('false_tracks') is not None for s in summary)
    return _cells(summary, SUMMARY_COLUMNS + (SCAN_SUMMARY_COLUMNS if scanned else ()))


def failure_lines(rows: Iterable[Dict[str, Any]]) -> List[str]:
    """Return one line per failed run: scenario (seed), method, reason."""
    lines = []
    for r in rows:
        if r['failure']:
            seed = f' (seed {r["seed"]})' if r.get('seed') is not None else ''
            lines.append(f'{r["scenario"]}{seed} [{r["method"]}]: {r["failure"]}')
    return lines
