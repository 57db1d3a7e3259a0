"""
``benchmark --perf``: the compute cost of the guidance step and the offline loop speed.

For 1, 10, 100 and 1000 random static obstacles (circles and ellipses at constant density,
placed so that no safety zones overlap) the vehicle moves among them at cruise speed along the
guidance's course (dt 0.1 s, ``PERF_STEPS`` steps) and every ``Guidance.set_world`` +
``Guidance.step`` call is timed (the obstacle list is rebuilt each step as the tracker does,
the zones stay cached because nothing moved; the cold zone build, merging included, is timed
once as ``build_ms``). The offline loop is run on the paper-like scenario and its simulated
seconds per wall second measured.
"""

from __future__ import annotations

import math
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.guidance import Guidance
from deepc_avoidance.progress import bar, ProgressFactory
from deepc_avoidance.sim.runner import guidance_params, run_offline
from deepc_avoidance.sim.scenario import parse_scenario, Scenario
from deepc_avoidance.types import Obstacle, VehicleState
import numpy as np

PERF_FIELDS = ('obstacles', 'mean_step_us', 'p99_step_us')
"""Fields every ``--perf`` row has (INTERFACE.md)."""

PERF_OBSTACLES = (1, 10, 100, 1000)
"""Obstacle counts of ``--perf``."""

PERF_STEPS = 600
"""Timed guidance steps per obstacle count and method."""

PERF_REPEATS = 3
"""Repeats of each ``--perf`` flight; the least disturbed (lowest mean) is reported."""

PERF_SPACING_M = 100.0
"""Mean spacing of the ``--perf`` obstacles [m] (constant density)."""

PERF_ZONE_RADIUS_M = 11.6
"""n L of the ``--perf`` zones [m] (DeepC defaults), for keeping the zones apart."""

LOOP_SCENARIO = 'paper_course'
"""Scenario of the offline-loop speed measurement (the paper-like course)."""


def perf_obstacles(count: int, rng: np.random.Generator, side_m: float,
                   keep_clear: Sequence[Tuple[float, float]],
                   zone_radius_m: float = PERF_ZONE_RADIUS_M) -> List[Obstacle]:
    """
    Return ``count`` random static obstacles in a square of side_m whose safety zones are apart.

    Circles and ellipses (semi-axis a 3-12 m); every obstacle keeps ``a + 40 m`` from the
    ``keep_clear`` points, and the bounding circles of radius ``max(a + zone_radius_m, 20 m)``
    (the zone after enlargement and ``geometric``'s shaping) plus 10 m of two obstacles do not
    touch, so no zones merge: the step cost measured is that of ``count`` separate zones (with
    overlapping zones at this density the iterated merging of §2.6 swallows the whole field into
    one common zone). Raises ValueError when the square cannot hold them (1000 draws per
    obstacle).
    """
    out: List[Obstacle] = []
    xs, ys, rs = np.empty(count), np.empty(count), np.empty(count)
    draws = 0
    while len(out) < count:
        draws += 1
        if draws > 1000 * count:
            raise ValueError(f'cannot place {count} separate obstacles in {side_m:.0f} m')
        x, y = (float(v) for v in rng.uniform(-side_m / 2.0, side_m / 2.0, 2))
        a = float(rng.uniform(3.0, 12.0))
        r = max(a + zone_radius_m, 20.0) + 5.0
        if any(math.hypot(x - px, y - py) < a + 40.0 for px, py in keep_clear):
            continue
        n = len(out)
        if n and np.any(np.hypot(xs[:n] - x, ys[:n] - y) < rs[:n] + r):
            continue
        xs[n], ys[n], rs[n] = x, y, r
        if rng.random() < 0.3:
            out.append(Obstacle(f'p/{n}', x, y, a, float(rng.uniform(0.3, 1.0)) * a,
                                float(rng.uniform(-3.0, 3.0))))
        else:
            out.append(Obstacle.circle(f'p/{n}', x, y, a))
    return out


def perf_row(count: int, method: str, *, steps: int = PERF_STEPS, seed: int = 0,
             repeats: int = PERF_REPEATS) -> Dict[str, Any]:
    """
    Time ``Guidance.set_world`` + ``Guidance.step`` among ``count`` random static obstacles.

    The vehicle starts at the west edge of a square holding the obstacles at constant density
    (side max(300 m, sqrt(count) * PERF_SPACING_M)) and flies at 2 m/s along the guidance's
    course toward the east edge, dt = 0.1 s. Each step passes a freshly built list of equal
    obstacles (new objects, as the tracker delivers them; built outside the timer) and is timed
    with ``time.perf_counter``. The flight is repeated ``repeats`` times (side memory reset) and
    the repeat with the lowest mean is reported (the machine is shared: the least disturbed
    run). The first (cold) call that builds and merges the zones is timed once (``build_ms``).
    Context fields: ``zones`` and ``merged_zones`` after merging, ``inside_zone_share`` of the
    steps (of the last flight) with the vehicle inside a safety zone.
    """
    rng = np.random.default_rng(seed + count)
    side = max(300.0, math.sqrt(count) * PERF_SPACING_M)
    start, goal = (-side / 2.0, 0.0), (side / 2.0, 0.0)
    obstacles = perf_obstacles(count, rng, side, (start, goal))
    g = Guidance(guidance_params(_perf_scenario(), method))
    t0 = time.perf_counter()
    g.set_world(list(obstacles))
    g.step(VehicleState(start[0], start[1], 0.0, 2.0, 0.0), goal)
    build_ms = (time.perf_counter() - t0) * 1e3
    speed, dt = 2.0, 0.1
    best: Optional[np.ndarray] = None
    inside = 0
    for _ in range(max(1, repeats)):
        g.reset()
        x, y, yaw = start[0], start[1], 0.0
        times = np.empty(steps)
        inside = 0
        for k in range(steps):
            world = [Obstacle(o.key, o.x_m, o.y_m, o.a_m, o.b_m, o.yaw_rad) for o in obstacles]
            state = VehicleState(x, y, yaw, speed * math.cos(yaw), speed * math.sin(yaw))
            t0 = time.perf_counter()
            g.set_world(world)
            out = g.step(state, goal)
            times[k] = time.perf_counter() - t0
            inside += bool(out.inside_zone)
            yaw = out.course_rad
            x += speed * math.cos(yaw) * dt
            y += speed * math.sin(yaw) * dt
        if best is None or float(np.mean(times)) < float(np.mean(best)):
            best = times
    us = best * 1e6
    return {'obstacles': count, 'mean_step_us': float(np.mean(us)),
            'p99_step_us': float(np.percentile(us, 99)), 'method': method, 'steps': steps,
            'repeats': max(1, repeats), 'build_ms': build_ms, 'zones': len(g.zones),
            'merged_zones': sum(1 for z in g.zones if z.merged),
            'inside_zone_share': inside / steps, 'timed': 'Guidance.set_world+Guidance.step'}


def _perf_scenario() -> Scenario:
    return parse_scenario({'name': 'perf', 'vehicle': {}, 'goal': {'x': 1.0, 'y': 0.0}})


def loop_speed(scenario: Scenario, method: str, repeats: int = PERF_REPEATS
               ) -> Dict[str, Any]:
    """Run the offline loop ``repeats`` times; return the fastest: sim s per wall s, split."""
    best: Optional[Dict[str, Any]] = None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        result = run_offline(scenario, method)
        wall = time.perf_counter() - t0
        sim = result.t_s[-1] if result.t_s else 0.0
        guidance_s = sum(result.step_us) * 1e-6
        row = {'method': method, 'scenario': scenario.name, 'sim_s': sim, 'wall_s': wall,
               'sim_s_per_wall_s': sim / wall if wall > 0 else None,
               'guidance_share': guidance_s / wall if wall > 0 else None}
        if best is None or wall < best['wall_s']:
            best = row
    return best


def run_perf(methods: Sequence[str], loop_scenario: Optional[Scenario], *,
             progress: Optional[ProgressFactory] = None
             ) -> Tuple[List[Dict[str, Any]], List[Dict[str, Any]]]:
    """Return (perf rows, offline-loop rows), sequentially in this process (clean timings)."""
    rows = []
    loops = []
    total = len(methods) * (len(PERF_OBSTACLES) + (1 if loop_scenario else 0))
    shown = bar(progress, total, 'perf')
    try:
        for m in methods:
            loop: Optional[Dict[str, Any]] = None
            if loop_scenario is not None:
                loop = loop_speed(loop_scenario, m)
                loops.append(loop)
                shown.update(1)
            for n in PERF_OBSTACLES:
                row = perf_row(n, m, steps=PERF_STEPS)
                row['loop_sim_s_per_wall_s'] = loop['sim_s_per_wall_s'] if loop else None
                rows.append(row)
                shown.update(1)
    finally:
        shown.close()
    return rows, loops
