"""
Pictures of runs (matplotlib, Agg backend, no display, no rclpy).

- :func:`plot_paths`: paths of one or several runs over the true obstacles and their safety zones
  (like the paper's Fig. 11).
- :func:`plot_turn_rates`: the turn-rate setpoint r over time (like the paper's Fig. 12).

Both write a PNG atomically (temporary file, then rename: never a half-written picture) and
return the path written. World frame ENU [m] (x east, y north), equal axes; times in s.

Example::

    from deepc_avoidance.plotting import plot_paths, plot_turn_rates
    plot_paths('out/paths.png', {'geometric': (xs, ys)}, scenario=scenario)
    plot_turn_rates('out/r.png', {'geometric': (ts, rs)}, max_turn_rate_radps=0.1)
"""

from __future__ import annotations

import math
from typing import Any, List, Mapping, Optional, Sequence, Tuple

import matplotlib
matplotlib.use('Agg')
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402, I100
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from deepc_avoidance.atomic import write_atomic  # noqa: E402, I100, I202
from deepc_avoidance.types import Obstacle, SafetyZone  # noqa: E402

Series = Tuple[Sequence[float], Sequence[float]]
"""Two equally long sequences: (x, y) of a path, or (t, r) of a turn-rate series."""

_COLOURS = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple', 'tab:orange', 'tab:brown',
            'tab:pink', 'tab:olive', 'tab:cyan')


def _finite_pairs(a: Sequence[float], b: Sequence[float]) -> Tuple[list, list]:
    xs, ys = [], []
    for u, v in zip(a, b):
        if math.isfinite(u) and math.isfinite(v):
            xs.append(float(u))
            ys.append(float(v))
    return xs, ys


def save_figure(fig: Figure, out_path: str, dpi: int = 110) -> str:
    """Render a figure to a PNG next to out_path, then rename it into place (atomic)."""
    FigureCanvasAgg(fig)
    return write_atomic(out_path, lambda f: fig.savefig(f, format='png', dpi=dpi), binary=True)


def _ellipse(cx: float, cy: float, a: float, b: float, yaw: float, **style) -> Ellipse:
    return Ellipse((cx, cy), 2.0 * a, 2.0 * b, angle=math.degrees(yaw), **style)


Shape = Tuple[float, float, float, float, float, bool, Optional[Tuple[float, float]]]
"""An obstacle drawn: (cx, cy, a, b, yaw, moving, start position of a mover or None)."""


def _obstacle_shapes(paths: Mapping[str, Series], scenario: Any,
                     obstacles: Sequence[Obstacle], t_end_s: Optional[float]) -> List[Shape]:
    """Return the obstacles to draw: the scenario's (movers at their end), then ``obstacles``."""
    longest = 0.0
    for x, y in paths.values():
        xs, ys = _finite_pairs(x, y)
        longest = max(longest, sum(math.hypot(xs[i + 1] - xs[i], ys[i + 1] - ys[i])
                                   for i in range(len(xs) - 1)))
    shapes: List[Shape] = []
    if scenario is not None:
        speed = scenario.vehicle.cruise_speed
        t_end = t_end_s if t_end_s is not None else longest / speed
        for o in scenario.obstacles:
            moving = o.vx != 0.0 or o.vy != 0.0
            end = o.at(t_end)
            shapes.append((end.x, end.y, o.a, o.b, o.yaw, moving, (o.x, o.y)))
    for o in obstacles:
        shapes.append((o.x_m, o.y_m, o.a_m, o.b_m, o.yaw_rad, False, None))
    return shapes


def _draw_obstacle(ax: Any, shape: Shape, margin: float) -> None:
    """Draw one obstacle (a mover with its start and track) and its safety margin."""
    cx, cy, a, b, yaw, moving, start = shape
    if moving and start is not None:
        ax.add_patch(_ellipse(start[0], start[1], a, b, yaw, fill=False, ls='--',
                              ec='0.45', lw=0.8))
        ax.plot([start[0], cx], [start[1], cy], color='0.45', lw=0.8, ls=':')
        ax.annotate('', xy=(cx, cy), xytext=(0.8 * cx + 0.2 * start[0],
                                             0.8 * cy + 0.2 * start[1]),
                    arrowprops={'arrowstyle': '->', 'color': '0.35'})
    ax.add_patch(_ellipse(cx, cy, a, b, yaw, fc='0.55', ec='0.2', lw=0.8, alpha=0.9))
    if margin > 0.0:
        ax.add_patch(_ellipse(cx, cy, a + margin, b + margin, yaw, fill=False, ec='tab:red',
                              ls='--', lw=0.9, alpha=0.7))


def plot_paths(out_path: str, paths: Mapping[str, Series], *, scenario=None,
               obstacles: Sequence[Obstacle] = (), zones: Sequence[SafetyZone] = (),
               goal_xy: Optional[Tuple[float, float]] = None,
               safety_margin_m: Optional[float] = None, t_end_s: Optional[float] = None,
               title: str = '', dpi: int = 120) -> str:
    """
    Draw the paths of runs over the true obstacles and their safety zones (paper Fig. 11).

    :param out_path: PNG file to write (directories are created).
    :param paths: label -> (x [m], y [m]) of each run's vehicle path.
    :param scenario: a ``deepc_avoidance.sim.scenario.Scenario``: its true obstacles (movers
        drawn at t = 0 dashed, their track, and at ``t_end_s`` solid), start, goal and the
        safety margin 2 * vehicle length.
    :param obstacles: further true obstacles (``Obstacle``) to draw (e.g. from a bag).
    :param zones: safety zones as the guidance built them (deformed, merged), drawn dotted.
    :param goal_xy: goal [m] (default: the scenario's).
    :param safety_margin_m: n * L of the zones drawn around the true obstacles (default: the
        scenario's 2 * vehicle length; 0 = none).
    :param t_end_s: time of the movers' final drawn position [s] (default: the longest path
        divided by the scenario's cruise speed).
    :param title: figure title (default: the scenario's name).
    :param dpi: resolution.
    :return: out_path.
    """
    fig = Figure(figsize=(10.0, 6.0))
    ax = fig.add_subplot(1, 1, 1)
    margin = safety_margin_m
    if margin is None:
        margin = 2.0 * scenario.vehicle.length if scenario is not None else 0.0
    for shape in _obstacle_shapes(paths, scenario, obstacles, t_end_s):
        _draw_obstacle(ax, shape, margin)
    for z in zones:
        ax.add_patch(_ellipse(z.cx_m, z.cy_m, z.a_m, z.b_m, z.theta_rad, fill=False,
                              ec='tab:orange', ls=':', lw=1.2))
    for i, (label, (x, y)) in enumerate(paths.items()):
        xs, ys = _finite_pairs(x, y)
        if not xs:
            continue
        colour = _COLOURS[i % len(_COLOURS)]
        ax.plot(xs, ys, color=colour, lw=1.6, label=label)
        ax.plot(xs[0], ys[0], 'o', color=colour, ms=4)
    if goal_xy is None and scenario is not None:
        goal_xy = scenario.goal
    if scenario is not None:
        ax.plot(scenario.vehicle.x, scenario.vehicle.y, 'ks', ms=6, label='start')
    if goal_xy is not None and all(math.isfinite(v) for v in goal_xy):
        ax.plot(goal_xy[0], goal_xy[1], 'k*', ms=12, label='goal')
    ax.set_aspect('equal', adjustable='datalim')
    ax.autoscale_view()
    ax.grid(True, alpha=0.3)
    ax.set_xlabel('x (east) [m]')
    ax.set_ylabel('y (north) [m]')
    if title or scenario is not None:
        ax.set_title(title or f'{scenario.name}: paths (grey: obstacles, dashed: safety zones)')
    ax.legend(loc='best', fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out_path, dpi)


def plot_turn_rates(out_path: str, series: Mapping[str, Series], *,
                    max_turn_rate_radps: Optional[float] = None, title: str = '',
                    dpi: int = 120) -> str:
    """
    Draw the turn-rate setpoint r over time of one or several runs (paper Fig. 12).

    :param out_path: PNG file to write (directories are created).
    :param series: label -> (t [s], r [rad/s]) of the published turn-rate setpoints.
    :param max_turn_rate_radps: draw the saturation limits +-r_max [rad/s].
    :param title: figure title.
    :param dpi: resolution.
    :return: out_path.
    """
    fig = Figure(figsize=(10.0, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    for i, (label, (t, r)) in enumerate(series.items()):
        ts, rs = _finite_pairs(t, r)
        if ts:
            ax.step(ts, rs, where='post', color=_COLOURS[i % len(_COLOURS)], lw=1.2,
                    label=label)
    if max_turn_rate_radps is not None and math.isfinite(max_turn_rate_radps):
        for sign in (1.0, -1.0):
            ax.axhline(sign * max_turn_rate_radps, color='k', ls='--', lw=0.8,
                       label='limit' if sign > 0 else None)
    ax.axhline(0.0, color='0.5', lw=0.5)
    ax.grid(True, alpha=0.3)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('turn-rate setpoint r [rad/s]')
    ax.set_title(title or 'reference turning rate r')
    if series or max_turn_rate_radps is not None:
        ax.legend(loc='best', fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out_path, dpi)
