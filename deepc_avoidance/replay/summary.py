"""The ``replay --summary`` JSON and the ``--plot`` picture of a replay."""

from __future__ import annotations

from collections import Counter
import math
from typing import Any, Dict, Optional

from deepc_avoidance.params import SessionParams
from deepc_avoidance.replay.player import ReplayResult


def _finite(value: Optional[float]) -> Optional[float]:
    """Return ``value`` if finite, else None (JSON has no NaN)."""
    return value if value is not None and math.isfinite(value) else None


def summary(result: ReplayResult, params: SessionParams, bag_path: str,
            wall_s: Optional[float] = None) -> Dict[str, Any]:
    """
    Build the ``--summary`` JSON object of a replay.

    Keys: ``bag, method, rate_hz, duration_s, ticks, setpoints, states, min_clearance,
    min_clearance_truth, max_abs_turn_rate, mean_abs_turn_rate, sector_occupancy,
    time_inside_safety_zone_s, time_goal_in_zone_s, path_length, distance_to_goal_end_m,
    rejected, wall_time_s, speed_x``. ``min_clearance`` is to the obstacles as the guidance
    saw them (tracked sonar obstacles, physical boundaries) [m]; ``min_clearance_truth`` to the
    true obstacles of ``sim/truth`` (closed_loop bags; None without), both at the setpoint
    ticks; times are bag (simulated) seconds.
    """
    steps = result.steps
    period_s = 1.0 / params.rate_hz
    rates = [abs(s.output.turn_rate_radps) for s in steps]
    clearances = [s.clearance_m for s in steps if s.clearance_m is not None]
    truths = [s.truth_clearance_m for s in steps if s.truth_clearance_m is not None]
    sectors = Counter(s.output.sector for s in steps)
    path_m = 0.0
    for (_, x0, y0), (_, x1, y1) in zip(result.path, result.path[1:]):
        path_m += math.hypot(x1 - x0, y1 - y0)
    duration_s = max(0.0, (result.end_ns - result.start_ns) * 1e-9)
    out: Dict[str, Any] = {
        'bag': bag_path,
        'method': params.guidance.method,
        'rate_hz': params.rate_hz,
        'duration_s': duration_s,
        'ticks': result.ticks,
        'setpoints': len(steps),
        'states': dict(sorted(result.states.items())),
        'min_clearance': _finite(min(clearances)) if clearances else None,
        'min_clearance_truth': _finite(min(truths)) if truths else None,
        'max_abs_turn_rate': _finite(max(rates)) if rates else None,
        'mean_abs_turn_rate': _finite(sum(rates) / len(rates)) if rates else None,
        'sector_occupancy': {str(k): (sectors.get(k, 0) / len(steps) if steps else 0.0)
                             for k in (0, 1, 2, 3)},
        'time_inside_safety_zone_s': sum(1 for s in steps if s.output.inside_zone) * period_s,
        'time_goal_in_zone_s': sum(1 for s in steps if s.output.goal_in_zone) * period_s,
        'path_length': path_m,
        'distance_to_goal_end_m': _finite(steps[-1].output.distance_to_goal_m) if steps else None,
        'rejected': dict(sorted(result.rejected.items())),
    }
    if wall_s is not None:
        out['wall_time_s'] = wall_s
        out['speed_x'] = _finite(duration_s / wall_s) if wall_s > 0.0 else None
    return out


def plot(result: ReplayResult, params: SessionParams, path: str, title: str) -> None:
    """Draw the path, the safety zones and obstacles as seen, and the turn rate, to a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    fig, (ax, ax_r) = plt.subplots(1, 2, figsize=(13, 5.5),
                                   gridspec_kw={'width_ratios': [1.4, 1.0]})
    for i, (_, zones, obstacles) in enumerate(result.snapshots):
        last = i == len(result.snapshots) - 1
        for z in zones:
            ax.add_patch(Ellipse((z.cx_m, z.cy_m), 2 * z.a_m, 2 * z.b_m,
                                 angle=math.degrees(z.theta_rad), fill=False,
                                 color='tab:red' if z.merged else 'tab:orange',
                                 alpha=0.9 if last else 0.15, lw=1.2 if last else 0.6))
        for ob in obstacles:
            ax.add_patch(Ellipse((ob.x_m, ob.y_m), 2 * ob.a_m, 2 * ob.b_m,
                                 angle=math.degrees(ob.yaw_rad), color='0.3',
                                 alpha=0.8 if last else 0.08))
    if result.path:
        ax.plot([p[1] for p in result.path], [p[2] for p in result.path], color='tab:blue',
                lw=1.2, label='vehicle (odom)')
    inside = [s for s in result.steps if s.output.inside_zone]
    if inside:
        ax.plot([s.x_m for s in inside], [s.y_m for s in inside], '.', color='tab:red', ms=3,
                label='inside a safety zone')
    if result.goal_xy is not None:
        ax.plot(*result.goal_xy, marker='*', color='tab:green', ms=14, ls='', label='goal')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x east [m]')
    ax.set_ylabel('y north [m]')
    ax.set_title(title, fontsize=10)
    ax.legend(loc='best', fontsize=8)
    ax.grid(alpha=0.3)
    t0 = result.start_ns
    ts = [(s.t_ns - t0) * 1e-9 for s in result.steps]
    ax_r.plot(ts, [s.output.turn_rate_radps for s in result.steps], lw=1.0,
              label='guidance/turn_rate')
    ax_r.plot(ts, [s.cmd_wz_radps for s in result.steps], lw=0.8, alpha=0.7,
              label='guidance/cmd_vel angular.z')
    lim = params.guidance.max_turn_rate_radps
    ax_r.axhline(lim, color='0.5', ls='--', lw=0.8)
    ax_r.axhline(-lim, color='0.5', ls='--', lw=0.8)
    ax_r.set_xlabel('bag time [s]')
    ax_r.set_ylabel('turn rate [rad/s]')
    ax_r.legend(loc='best', fontsize=8)
    ax_r.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format='png')
    plt.close(fig)
