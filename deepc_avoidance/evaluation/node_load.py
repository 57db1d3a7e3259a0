"""
``node_load``: the load of the CPU measurement and the maths of the measurement (no rclpy).

The load (issue 11): odometry at 20 Hz of a vehicle running east along y = 0 at 2 m/s (back to
the start after each lap, so it stays beside the obstacles), 50 static obstacles (circles of
10 m diameter, two rows of 25 north of the track) as one MarkerArray at 2 Hz, a goal far ahead
and a sea current at 1 Hz. Two layouts: ``apart`` (100 m between neighbours: every safety zone
stands alone) and ``touching`` (30 m: with the default zone radius 5 + 2 x 5.8 = 16.6 m
neighbouring zones overlap and merge into common zones, paper §2.6).

The CPU share of a process is read from ``/proc/<pid>/stat`` (utime + stime, clock ticks) over
a wall-clock window, its resident set from ``/proc/<pid>/statm``; psutil is not a dependency.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from typing import Any, Dict, List, Optional, Sequence, Tuple

LAYOUTS = ('apart', 'touching')
"""Obstacle layouts of the load."""

SPACING_M = {'apart': 100.0, 'touching': 30.0}
"""Distance between neighbouring obstacle centres per layout [m]."""

OBSTACLE_COUNT = 50
"""Obstacles of the load (two rows of 25)."""

OBSTACLE_DIAMETER_M = 10.0
"""Full extent (``scale.x == scale.y``) of each obstacle [m]."""

FIRST_ROW_Y_M = 60.0
"""North of the vehicle's track (y = 0) where the first obstacle row stands [m]."""

SPEED_MPS = 2.0
"""Speed of the vehicle along its track (east) [m/s]."""

GOAL_XY_M = (1.0e4, 0.0)
"""The goal, far ahead on the track [m]."""

CURRENT_XY_MPS = (0.1, 0.05)
"""The sea current of the load [m/s]."""

ODOM_HZ = 20.0
OBSTACLES_HZ = 2.0
GOAL_HZ = 1.0
CURRENT_HZ = 1.0
"""Publication rates of the load [Hz]."""

MIB = 1024.0 * 1024.0


def obstacle_positions(layout: str) -> List[Tuple[float, float]]:
    """
    Return the centres (x, y) [m] of the load's obstacles for ``layout``.

    Two rows of ``OBSTACLE_COUNT // 2``, ``SPACING_M[layout]`` apart in x and in y, the first
    row at y = ``FIRST_ROW_Y_M``, starting at x = 0.

    :raises ValueError: for an unknown layout.
    """
    if layout not in SPACING_M:
        raise ValueError(f'unknown layout {layout!r} (one of: {", ".join(LAYOUTS)})')
    d = SPACING_M[layout]
    per_row = OBSTACLE_COUNT // 2
    return [(i * d, FIRST_ROW_Y_M + row * d) for row in range(2) for i in range(per_row)]


def lap_length_m(layout: str) -> float:
    """Return the length of the vehicle's lap beside the obstacle rows [m]."""
    return (OBSTACLE_COUNT // 2 - 1) * SPACING_M[layout]


def vehicle_pose(t_s: float, layout: str) -> Tuple[float, float, float]:
    """
    Return the vehicle's (x, y, yaw) at ``t_s`` seconds after the load started [m, m, rad].

    East along y = 0 at ``SPEED_MPS``; after each lap (``lap_length_m``) back to x = 0.
    """
    lap = lap_length_m(layout)
    return (SPEED_MPS * max(0.0, t_s)) % lap, 0.0, 0.0


# -- /proc --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ProcSample:
    """
    One reading of a process.

    :ivar wall_s: monotonic wall clock of the reading [s].
    :ivar cpu_s: user + system CPU time the process used so far [s].
    :ivar rss_bytes: resident set size [bytes].
    """

    wall_s: float
    cpu_s: float
    rss_bytes: int


def cpu_ticks_from_stat(text: str) -> int:
    """
    Return utime + stime [clock ticks] from the text of ``/proc/<pid>/stat``.

    The command name (field 2) is in parentheses and may hold spaces and parentheses, so the
    fields are counted after its LAST ``)``: utime and stime are fields 14 and 15.

    :raises ValueError: when the text is not a stat line.
    """
    end = text.rfind(')')
    if end < 0:
        raise ValueError('not a /proc/<pid>/stat line (no command name)')
    fields = text[end + 1:].split()
    # fields[0] is field 3 (state): utime = field 14 -> fields[11], stime -> fields[12]
    if len(fields) < 13:
        raise ValueError('not a /proc/<pid>/stat line (too few fields)')
    return int(fields[11]) + int(fields[12])


def rss_pages_from_statm(text: str) -> int:
    """Return the resident pages (second field) of ``/proc/<pid>/statm``."""
    fields = text.split()
    if len(fields) < 2:
        raise ValueError('not a /proc/<pid>/statm line')
    return int(fields[1])


def read_proc(pid: int, wall_s: float) -> ProcSample:
    """
    Read the CPU time and the RSS of process ``pid`` now (``wall_s`` = the caller's clock).

    :raises OSError: when the process is gone (or /proc is not there).
    """
    with open(f'/proc/{pid}/stat', 'r', encoding='ascii', errors='replace') as f:
        ticks = cpu_ticks_from_stat(f.read())
    with open(f'/proc/{pid}/statm', 'r', encoding='ascii') as f:
        pages = rss_pages_from_statm(f.read())
    return ProcSample(wall_s=wall_s, cpu_s=ticks / float(os.sysconf('SC_CLK_TCK')),
                      rss_bytes=pages * os.sysconf('SC_PAGE_SIZE'))


def cpu_percent(first: ProcSample, last: ProcSample) -> float:
    """
    Return the CPU share [% of one core] between two readings of one process.

    :raises ValueError: when the window is empty or runs backwards.
    """
    wall_s = last.wall_s - first.wall_s
    if not wall_s > 0.0:
        raise ValueError(f'empty measurement window ({wall_s:g} s)')
    return 100.0 * max(0.0, last.cpu_s - first.cpu_s) / wall_s


def process_figures(samples: Sequence[ProcSample]) -> Dict[str, float]:
    """
    Return the figures of one process over a window of readings (first .. last).

    ``cpu_percent`` [% of one core], ``rss_mib`` (at the end), ``rss_start_mib``,
    ``rss_max_mib`` and ``rss_growth_mib`` (end - start) [MiB].

    :raises ValueError: with fewer than two readings.
    """
    if len(samples) < 2:
        raise ValueError('a window needs at least two readings')
    first, last = samples[0], samples[-1]
    return {
        'cpu_percent': cpu_percent(first, last),
        'rss_mib': last.rss_bytes / MIB,
        'rss_start_mib': first.rss_bytes / MIB,
        'rss_max_mib': max(s.rss_bytes for s in samples) / MIB,
        'rss_growth_mib': (last.rss_bytes - first.rss_bytes) / MIB,
    }


def ratio(numerator: float, denominator: float) -> Optional[float]:
    """Return numerator / denominator, None when the denominator is not > 0."""
    if not denominator > 0.0 or not math.isfinite(numerator):
        return None
    return numerator / denominator


# -- the report ---------------------------------------------------------------------------------

def summary(runs: Sequence[Dict[str, Any]]) -> Dict[str, Dict[str, Any]]:
    """
    Return per layout the figures over all its runs.

    ``ratios`` (guidance / bare CPU of each run), ``ratio_median``, ``ratio_max``,
    ``guidance_cpu_percent`` and ``bare_cpu_percent`` (per run), ``rss_growth_mib_max``
    (largest growth of guidance_node).
    """
    out: Dict[str, Dict[str, Any]] = {}
    for layout in LAYOUTS:
        rows = [r for r in runs if r['layout'] == layout]
        if not rows:
            continue
        ratios = [r['ratio'] for r in rows if r['ratio'] is not None]
        ordered = sorted(ratios)
        median = None
        if ordered:
            mid = len(ordered) // 2
            median = ordered[mid] if len(ordered) % 2 else 0.5 * (ordered[mid - 1] + ordered[mid])
        out[layout] = {
            'ratios': ratios,
            'ratio_median': median,
            'ratio_max': max(ratios) if ratios else None,
            'guidance_cpu_percent': [r['guidance']['cpu_percent'] for r in rows],
            'bare_cpu_percent': [r['bare']['cpu_percent'] for r in rows],
            'rss_growth_mib_max': max(r['guidance']['rss_growth_mib'] for r in rows),
        }
    return out


TABLE_HEADER = ('layout', 'run', 'guidance CPU %', 'bare CPU %', 'ratio',
                'guidance RSS MiB', 'RSS growth MiB', 'bare RSS MiB', 'setpoints Hz g/b',
                'load CPU %')


def _fmt(value: Optional[float], digits: int = 2) -> str:
    return 'n/a' if value is None or not math.isfinite(value) else f'{value:.{digits}f}'


def table_rows(runs: Sequence[Dict[str, Any]]) -> List[Tuple[str, ...]]:
    """Return the printed table rows of ``runs`` (strings, one row per run)."""
    rows = []
    for r in runs:
        g, b = r['guidance'], r['bare']
        rows.append((r['layout'], str(r['run']), _fmt(g['cpu_percent']),
                     _fmt(b['cpu_percent']), _fmt(r['ratio']), _fmt(g['rss_mib'], 1),
                     _fmt(g['rss_growth_mib'], 3), _fmt(b['rss_mib'], 1),
                     f'{_fmt(g["setpoint_hz"], 1)}/{_fmt(b["setpoint_hz"], 1)}',
                     _fmt(r['load']['cpu_percent'])))
    return rows


def format_table(runs: Sequence[Dict[str, Any]]) -> str:
    """Return the table of ``runs`` as aligned text (header first)."""
    rows = [TABLE_HEADER] + table_rows(runs)
    widths = [max(len(row[i]) for row in rows) for i in range(len(TABLE_HEADER))]
    return '\n'.join('  '.join(cell.rjust(w) if i else cell.ljust(w)
                               for i, (cell, w) in enumerate(zip(row, widths)))
                     for row in rows)
