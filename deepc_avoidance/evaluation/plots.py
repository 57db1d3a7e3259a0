"""The benchmark's pictures: paths (Fig. 11 style) and turn rates (Fig. 12 style) per scenario."""

from __future__ import annotations

from typing import Any, Dict, List, Sequence, Tuple

MAX_PLOTTED_SCENARIOS = 20
"""``--plot`` draws at most this many scenarios (the first ones)."""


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
    from deepc_avoidance.evaluation.tables import params_label
    by_scenario: Dict[str, List[Dict[str, Any]]] = {}
    for tr in trajectories:
        by_scenario.setdefault(tr['scenario'].name, []).append(tr)
    names = plot_names(path, list(by_scenario))
    written = []
    for name, runs in by_scenario.items():
        scenario = runs[0]['scenario']
        zone_run = next((r for r in runs if r['method'] == 'geometric'), runs[0])
        paths_png, rate_png = names[name]

        def label(r: Dict[str, Any]) -> str:
            return (f'{r["method"]} {params_label(r["params"])}' if r.get('params')
                    else r['method'])
        written.append(plotting.plot_paths(
            paths_png, {label(r): (r['x_m'], r['y_m']) for r in runs}, scenario=scenario,
            zones=zone_run['zones'],
            title=f'{name}: paths (dotted: {zone_run["method"]} zones at its last tick)'))
        written.append(plotting.plot_turn_rates(
            rate_png, {label(r): (r['tick_t_s'], r['turn_rate_radps']) for r in runs},
            max_turn_rate_radps=scenario.vehicle.max_turn_rate,
            title=f'{name}: turn-rate setpoint r'))
    return written


def write_pareto(path: str, entries: Sequence[Dict[str, Any]]) -> str:
    """
    Draw the Pareto picture of a campaign's configurations (``tables.configurations``).

    One point per (configuration, method): path / shortest path (x) against the peak
    turn-rate setpoint |r| (y), coloured by the smallest clearance; the Pareto-optimal points
    (shorter, calmer and farther at once than no other) ringed and labelled. Returns the file.
    """
    from deepc_avoidance import plotting
    from matplotlib.figure import Figure
    shown = [e for e in entries if e['path_ratio'] is not None and e['peak_turn_rate'] is not None
             and e['min_clearance'] is not None]
    methods = list(dict.fromkeys(e['method'] for e in entries))
    fig = Figure(figsize=(8.0, 6.0))
    ax = fig.add_subplot(1, 1, 1)
    if shown:
        points = ax.scatter([e['path_ratio'] for e in shown],
                            [e['peak_turn_rate'] for e in shown],
                            c=[e['min_clearance'] for e in shown], cmap='viridis', s=60,
                            edgecolors=['black' if e['pareto'] else 'none' for e in shown],
                            linewidths=1.5, zorder=3)
        fig.colorbar(points, ax=ax, label='min clearance [m]')
        labels: Dict[Tuple[float, float], List[str]] = {}     # equal points share a label
        for e in shown:
            if e['pareto'] or len(shown) <= 12:
                text = e['config'] + (f' [{e["method"]}]' if len(methods) > 1 else '')
                labels.setdefault((e['path_ratio'], e['peak_turn_rate']), []).append(text)
        for xy, texts in labels.items():
            more = f'\n(+{len(texts) - 3} more)' if len(texts) > 3 else ''
            ax.annotate('\n'.join(texts[:3]) + more, xy, fontsize=7, xytext=(4, 4),
                        textcoords='offset points', clip_on=True)
        ax.margins(x=0.25, y=0.15)
    else:
        ax.text(0.5, 0.5, 'no configuration solved a scenario', ha='center',
                transform=ax.transAxes)
    ax.set_xlabel('path / shortest path of the campaign on the same scenario (solved runs)')
    ax.set_ylabel('peak turn-rate setpoint |r| [rad/s]')
    ax.set_title(f'{len(entries)} configurations x methods; ringed: Pareto-optimal '
                 '(path, peak |r|, clearance)')
    ax.grid(True, alpha=0.3)
    return plotting.save_figure(fig, path)
