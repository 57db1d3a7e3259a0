"""
The soak's figures (pure, no rclpy): process samples from /proc, RSS growth, step-time drift.

``soak`` (``deepc_avoidance.ros.soak``) flies random scenarios back to back through the real
nodes and collects three kinds of samples; this module reads and reduces them:

- process samples (``read_proc``): resident set size [KiB] and CPU time [s] of one process,
  from ``/proc/<pid>/status`` (``VmRSS``) and ``/proc/<pid>/stat`` (utime + stime);
- step times: the guidance's 'compute time per step [us]' from ``/diagnostics`` (the last step
  at each diagnostics period), with the soak's cumulative simulated time;
- ERROR diagnostics (level 2) with their message and when in a run they came.

``memory_figures`` gives the RSS growth after the warm-up (last sample minus the first sample
after the warm-up, the largest excursion above it, and a least-squares slope per simulated hour);
``drift_figures`` the p50 / p99 step time in the first and the last window of simulated time and
the relative p99 drift; ``cycle_drift_figures`` the same between the first and the last cycle of
the same scenarios (``--cycle``).
"""

from __future__ import annotations

import math
import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

KIB_PER_MIB = 1024.0
"""KiB in a MiB."""


def read_proc(pid: int, proc_root: str = '/proc') -> Optional[Tuple[float, float]]:
    """
    Return (RSS [KiB], CPU time user + system [s]) of a process, None when it is gone.

    :param pid: the process id.
    :param proc_root: the proc file system (tests give a fake one).
    """
    try:
        with open(os.path.join(proc_root, str(pid), 'status'), 'r', encoding='ascii',
                  errors='replace') as f:
            status = f.read()
        with open(os.path.join(proc_root, str(pid), 'stat'), 'r', encoding='ascii',
                  errors='replace') as f:
            stat = f.read()
    except OSError:
        return None
    rss_kib = math.nan
    for line in status.splitlines():
        if line.startswith('VmRSS:'):
            rss_kib = float(line.split()[1])        # "VmRSS:   123456 kB"
            break
    # the command name (field 2) may hold spaces: the fields after it start at the last ')'
    fields = stat[stat.rfind(')') + 2:].split()
    try:
        ticks = float(fields[11]) + float(fields[12])  # utime, stime (fields 14, 15)
    except (IndexError, ValueError):
        return None
    return rss_kib, ticks / float(os.sysconf('SC_CLK_TCK'))


def memory_figures(sim_h: Sequence[float], rss_kib: Sequence[float],
                   warmup_h: float) -> Dict[str, Any]:
    """
    Return the RSS figures of one long-lived process.

    :param sim_h: simulated time of each sample [h] (non-decreasing).
    :param rss_kib: RSS of each sample [KiB].
    :param warmup_h: samples before this simulated time are the warm-up [h].
    :return: ``start_mib`` (first sample), ``after_warmup_mib`` (first sample at or after the
        warm-up), ``end_mib`` (last), ``max_mib``, ``growth_after_warmup_mib`` (end minus after
        warm-up), ``max_growth_after_warmup_mib`` (max after the warm-up minus after warm-up),
        ``slope_mib_per_h`` (least-squares over the samples after the warm-up), ``samples``;
        None values when there is no sample after the warm-up.
    """
    t = np.asarray(sim_h, dtype=float)
    rss = np.asarray(rss_kib, dtype=float) / KIB_PER_MIB
    ok = np.isfinite(rss)
    t, rss = t[ok], rss[ok]
    out: Dict[str, Any] = dict.fromkeys(('start_mib', 'after_warmup_mib', 'end_mib', 'max_mib',
                                         'growth_after_warmup_mib',
                                         'max_growth_after_warmup_mib', 'slope_mib_per_h'))
    out['samples'] = int(rss.size)
    if rss.size == 0:
        return out
    out.update(start_mib=float(rss[0]), end_mib=float(rss[-1]), max_mib=float(rss.max()))
    after = t >= warmup_h
    if not after.any():
        return out
    ta, ra = t[after], rss[after]
    out.update(after_warmup_mib=float(ra[0]), growth_after_warmup_mib=float(ra[-1] - ra[0]),
               max_growth_after_warmup_mib=float(ra.max() - ra[0]))
    if ta.size >= 2 and ta[-1] > ta[0]:
        out['slope_mib_per_h'] = float(np.polyfit(ta, ra, 1)[0])
    return out


def _window(t: np.ndarray, us: np.ndarray, lo: float, hi: float) -> Dict[str, Any]:
    sel = us[(t >= lo) & (t <= hi)]
    row: Dict[str, Any] = {'from_h': lo, 'to_h': hi, 'samples': int(sel.size),
                           'p50_us': None, 'p99_us': None}
    if sel.size:
        row.update(p50_us=float(np.percentile(sel, 50)), p99_us=float(np.percentile(sel, 99)))
    return row


def drift_figures(sim_h: Sequence[float], step_us: Sequence[float],
                  window_h: float = 1.0) -> Dict[str, Any]:
    """
    Return the step-time drift: the first against the last window of simulated time.

    The window is ``window_h`` [h], shortened to a third of the simulated span when the soak is
    shorter than three windows (the two windows never overlap).

    :return: ``first``, ``last`` (each ``from_h, to_h, samples, p50_us, p99_us``), ``window_h``
        (the one used) and ``p99_drift`` ((last p99 - first p99) / first p99; None without
        samples).
    """
    t = np.asarray(sim_h, dtype=float)
    us = np.asarray(step_us, dtype=float)
    ok = np.isfinite(t) & np.isfinite(us)
    t, us = t[ok], us[ok]
    if t.size == 0:
        return {'window_h': None, 'first': None, 'last': None, 'p99_drift': None}
    t0, t1 = float(t.min()), float(t.max())
    window = min(float(window_h), (t1 - t0) / 3.0)
    first = _window(t, us, t0, t0 + window)
    last = _window(t, us, t1 - window, t1)
    drift = None
    if first['p99_us'] and last['p99_us'] is not None:
        drift = (last['p99_us'] - first['p99_us']) / first['p99_us']
    return {'window_h': window, 'first': first, 'last': last, 'p99_drift': drift}


def cycle_drift_figures(step_run: Sequence[int], step_us: Sequence[float], cycle: int,
                        runs: int) -> Dict[str, Any]:
    """
    Return the step-time drift between the first and the last complete cycle of scenarios.

    With ``--cycle N`` the soak flies the same N scenarios over and over, so the two cycles
    compared hold the same encounters: a drift is the node's (memory, caches, fragmentation),
    not a different mix of scenarios, as it may be between two windows of simulated time.

    :param step_run: index of the run of each step-time sample (0, 1, ...).
    :param step_us: the samples [us].
    :param cycle: scenarios per cycle (N >= 1).
    :param runs: runs completed; only complete cycles are compared.
    :return: ``cycles`` (complete ones), ``first``, ``last`` (each ``runs`` [from, to),
        ``samples``, ``p50_us``, ``p99_us``), ``p99_drift``, ``per_cycle`` (the same row
        for every complete cycle, the trend between the two) and ``p99_trend``
        (:func:`cycle_trend` of the cycles' p99); None figures (``per_cycle`` empty, no
        ``p99_trend``) with fewer than two complete cycles.
    """
    complete = runs // cycle if cycle >= 1 else 0
    out: Dict[str, Any] = {'cycle': cycle, 'cycles': complete, 'first': None, 'last': None,
                           'p99_drift': None, 'per_cycle': []}
    if complete < 2:
        return out
    run = np.asarray(step_run, dtype=int)
    us = np.asarray(step_us, dtype=float)
    ok = np.isfinite(us)
    run, us = run[ok], us[ok]

    def rows(lo: int) -> Dict[str, Any]:
        sel = us[(run >= lo) & (run < lo + cycle)]
        row: Dict[str, Any] = {'runs': [lo, lo + cycle], 'samples': int(sel.size),
                               'p50_us': None, 'p99_us': None}
        if sel.size:
            row.update(p50_us=float(np.percentile(sel, 50)),
                       p99_us=float(np.percentile(sel, 99)))
        return row

    out['per_cycle'] = [rows(k * cycle) for k in range(complete)]
    out['first'], out['last'] = out['per_cycle'][0], out['per_cycle'][-1]
    out['p99_trend'] = cycle_trend(out['per_cycle'])
    if out['first']['p99_us'] and out['last']['p99_us'] is not None:
        out['p99_drift'] = (out['last']['p99_us'] - out['first']['p99_us']) \
            / out['first']['p99_us']
    return out


def cycle_trend(per_cycle: Sequence[Mapping[str, Any]], key: str = 'p99_us') -> Dict[str, Any]:
    """
    Return the least-squares trend of one per-cycle figure over the soak.

    The p99 of one cycle rests on its slowest 1 % of samples (about 36 of 3600 at one sample
    per simulated second), so two single cycles differ by several per cent by chance; a line
    through every cycle separates a drift from that scatter.

    :param per_cycle: rows of :func:`cycle_drift_figures` ``per_cycle``.
    :param key: the figure (``p99_us`` or ``p50_us``).
    :return: ``cycles``, ``slope_us_per_cycle``, ``fitted_first_us``, ``fitted_last_us``,
        ``fitted_drift`` (fitted last / fitted first - 1), ``scatter`` (RMS residual / mean) and
        ``slope_se_us`` (its standard error); None figures with fewer than three cycles.
    """
    y = np.asarray([row[key] for row in per_cycle if row.get(key) is not None], dtype=float)
    out: Dict[str, Any] = dict.fromkeys(('slope_us_per_cycle', 'fitted_first_us',
                                         'fitted_last_us', 'fitted_drift', 'scatter',
                                         'slope_se_us'))
    out['cycles'] = int(y.size)
    if y.size < 3:
        return out
    x = np.arange(y.size, dtype=float)
    slope, icept = np.polyfit(x, y, 1)
    fit = icept + slope * x
    res = y - fit
    se = math.sqrt(float(res @ res) / (y.size - 2) / float(((x - x.mean()) ** 2).sum()))
    out.update(slope_us_per_cycle=float(slope), fitted_first_us=float(fit[0]),
               fitted_last_us=float(fit[-1]),
               fitted_drift=float(fit[-1] / fit[0] - 1.0) if fit[0] > 0.0 else None,
               scatter=float(np.sqrt(np.mean(res * res)) / np.mean(y)), slope_se_us=se)
    return out


def cpu_figures(wall_s: Sequence[float], cpu_s: Sequence[float],
                sim_h: Sequence[float]) -> Dict[str, Any]:
    """
    Return the CPU use of one process: share of one core and CPU seconds per simulated hour.

    :param wall_s: wall time of each sample [s]; ``cpu_s`` its CPU time [s]; ``sim_h`` its
        simulated time [h].
    """
    if len(wall_s) < 2 or wall_s[-1] <= wall_s[0]:
        return {'cpu_percent': None, 'cpu_s_per_sim_h': None}
    cpu = cpu_s[-1] - cpu_s[0]
    sim = sim_h[-1] - sim_h[0]
    return {'cpu_percent': 100.0 * cpu / (wall_s[-1] - wall_s[0]),
            'cpu_s_per_sim_h': cpu / sim if sim > 0.0 else None}


def error_summary(errors: Sequence[Tuple[float, float, str]],
                  start_s: float = 1.0) -> List[Dict[str, Any]]:
    """
    Group ERROR diagnostics by message.

    :param errors: (soak simulated time [h], time into its run [s], message) of each.
    :param start_s: errors in the first ``start_s`` [s] of a run count as ``at_run_start``
        (before the first odometry of a fresh run; the soak gives 0 s to those of the reset
        before a run).
    :return: per message: ``message``, ``count``, ``at_run_start``, ``first_h``, ``last_h``.
    """
    groups: Dict[str, Dict[str, Any]] = {}
    for t_h, run_s, message in errors:
        g = groups.setdefault(message, {'message': message, 'count': 0, 'at_run_start': 0,
                                        'first_h': t_h, 'last_h': t_h})
        g['count'] += 1
        g['at_run_start'] += run_s < start_s
        g['first_h'] = min(g['first_h'], t_h)
        g['last_h'] = max(g['last_h'], t_h)
    return sorted(groups.values(), key=lambda g: -g['count'])
