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
