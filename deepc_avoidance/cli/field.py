"""``field``: draw the gradient lines of a scenario, methods side by side (Figs. 2, 4, 5, 10).

Usage::

    field --scenario config/scenarios/two_overlapping.yaml --out out/field.png
    field --scenario FILE --method geometric dipole --out FILE.png [--grid 160]

The field is evaluated on a grid with the vectorised core (``Guidance.field``, no side
memory: every point passes each zone on the side of the symmetry axis it lies on) and drawn as
stream lines over the true obstacles (grey), the safety zones the guidance uses after
deformation (§2.3), flyable shaping and merging (§2.6) (solid), the blending rings (dashed),
the vehicle start and the goal. The scenario's obstacles are taken at t = 0, with their
velocities and the current, exactly as the guidance would see them with perfect knowledge.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import List, Optional, Sequence

from deepc_avoidance.guidance import Guidance
from deepc_avoidance.params import scenario_session_params
from deepc_avoidance.plotting import save_figure
from deepc_avoidance.sim.scenario import load_scenario, Scenario, ScenarioError
from deepc_avoidance.types import METHODS

import matplotlib
matplotlib.use('Agg')
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402
import numpy as np  # noqa: E402

ALL_METHODS = METHODS + ('apf',)


def guidance_for(scenario: Scenario, method: str) -> Guidance:
    """Return a Guidance configured from the scenario's vehicle, with its obstacles at t = 0."""
    g = Guidance(scenario_session_params(scenario, method).guidance)
    g.set_world(scenario.obstacles_at(0.0), scenario.current.at(0.0))
    return g


def _extent(scenario: Scenario, guidances: Sequence[Guidance]):
    xs = [scenario.vehicle.x, scenario.goal[0]]
    ys = [scenario.vehicle.y, scenario.goal[1]]
    for g in guidances:
        for z in g.zones:
            xs += [z.cx_m - z.a_m, z.cx_m + z.a_m]
            ys += [z.cy_m - z.a_m, z.cy_m + z.a_m]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    pad = 0.08 * max(x1 - x0, y1 - y0, 50.0)
    x0, x1, y0, y1 = x0 - pad, x1 + pad, y0 - pad, y1 + pad
    # Show at least half as much across as along, so the lines around the zones are visible.
    grow = 0.5 * max(0.5 * (x1 - x0) - (y1 - y0), 0.0)
    grow_x = 0.5 * max(0.5 * (y1 - y0) - (x1 - x0), 0.0)
    return x0 - grow_x, x1 + grow_x, y0 - grow, y1 + grow


def draw(scenario: Scenario, methods: Sequence[str], out_path: str, grid: int = 160) -> str:
    """Draw the gradient lines of ``methods`` side by side to ``out_path`` (PNG, atomic)."""
    guidances = [guidance_for(scenario, m) for m in methods]
    x0, x1, y0, y1 = _extent(scenario, guidances)
    span = max(x1 - x0, y1 - y0)
    nx = max(int(grid * (x1 - x0) / span), 20)
    ny = max(int(grid * (y1 - y0) / span), 20)
    xs, ys = np.linspace(x0, x1, nx), np.linspace(y0, y1, ny)
    xx, yy = np.meshgrid(xs, ys)
    pts = np.stack([xx.ravel(), yy.ravel()], axis=-1)
    width = 5.2 * len(methods)
    height = 5.2 * (y1 - y0) / (x1 - x0) + 1.0
    fig = Figure(figsize=(min(width, 24.0), min(height, 14.0)), constrained_layout=True)
    axes = fig.subplots(1, len(methods), squeeze=False)[0]
    for ax, method, g in zip(axes, methods, guidances):
        field = g.field(pts, scenario.goal).reshape(ny, nx, 2)
        ax.streamplot(xs, ys, field[..., 0], field[..., 1], density=1.4, linewidth=0.6,
                      color='tab:blue', arrowsize=0.7)
        for o in scenario.obstacles_at(0.0):
            ax.add_patch(Ellipse((o.x_m, o.y_m), 2 * o.a_m, 2 * o.b_m,
                                 angle=math.degrees(o.yaw_rad), color='0.45', zorder=3))
        ring = g.params.inner_ring_m if method == 'geometric' else g.params.ring_width_m
        for z in g.zones:
            ax.add_patch(Ellipse((z.cx_m, z.cy_m), 2 * z.a_m, 2 * z.b_m,
                                 angle=math.degrees(z.theta_rad), fill=False,
                                 color='tab:red' if z.merged else 'k', lw=1.2, zorder=4))
            if method in ('geometric', 'geometric_2005') and ring > 0.0:
                k = (z.b_m - ring) / z.b_m if method == 'geometric' else (z.b_m + ring) / z.b_m
                if k > 0.0:
                    ax.add_patch(Ellipse((z.cx_m, z.cy_m), 2 * z.a_m * k, 2 * z.b_m * k,
                                         angle=math.degrees(z.theta_rad), fill=False,
                                         color='k', lw=0.6, ls='--', zorder=4))
        ax.plot([scenario.vehicle.x], [scenario.vehicle.y], marker='^', color='tab:green',
                ms=9, zorder=5, label='start')
        ax.plot([scenario.goal[0]], [scenario.goal[1]], marker='*', color='gold', mec='k',
                ms=14, zorder=5, label='goal')
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect('equal')
        ax.set_title(method)
        ax.set_xlabel('x (east) [m]')
    axes[0].set_ylabel('y (north) [m]')
    axes[0].legend(loc='lower left', fontsize=8)
    fig.suptitle(f'{scenario.name}: gradient lines (zones solid, rings dashed, merged red)')
    return save_figure(fig, out_path, dpi=110)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='field', description='Draw the gradient lines of a scenario file to a PNG, one '
        'panel per method (like Figs. 2, 4, 5 and 10 of the paper).')
    p.add_argument('--scenario', required=True, help='scenario YAML (see INTERFACE.md)')
    p.add_argument('--method', nargs='+', action='extend', choices=ALL_METHODS,
                   help='methods to draw (default: geometric geometric_2005 dipole)')
    p.add_argument('--out', required=True, help='output PNG file')
    p.add_argument('--grid', type=int, default=160,
                   help='grid points along the longer side (default 160)')
    return p


def main(argv: Optional[List[str]] = None) -> int:
    """Run the ``field`` command; return the exit status."""
    args = _parser().parse_args(argv)
    try:
        if not args.out.lower().endswith('.png'):
            raise ValueError(f'--out must name a .png file, got {args.out!r}')
        if not 20 <= args.grid <= 2000:
            raise ValueError(f'--grid must be between 20 and 2000, got {args.grid}')
        scenario = load_scenario(args.scenario)
        methods = list(dict.fromkeys(args.method or METHODS))
        path = draw(scenario, methods, args.out, args.grid)
    except (ScenarioError, ValueError, OSError) as e:
        print(f'field: error: {e}', file=sys.stderr)
        return 2
    print(f'field: wrote {path} ({", ".join(methods)})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
