"""
``benchmark --perf``: the compute cost of the guidance step and the offline loop speed.

For 1, 10, 100 and 1000 random static obstacles (circles and ellipses at constant density,
placed so that no safety zones overlap) the vehicle moves among them at cruise speed along the
guidance's course (dt 0.1 s, ``PERF_STEPS`` steps) and every ``Guidance.set_world`` +
``Guidance.step`` call is timed (the obstacle list is rebuilt each step as the tracker does,
the zones stay cached because nothing moved; the cold zone build, merging included, is timed
once as ``build_ms``). The offline loop is run on the paper-like scenario and its simulated
seconds per wall second measured.

One more row (``kind`` ``sonar_extraction``; the guidance rows have ``kind`` ``guidance_step``)
times the ``sonar_obstacles`` core (``perception.pipeline.SonarPerception``) on simulated
256-beam scans with 20 obstacles in view: the extraction (returns -> world points -> clusters
-> shapes, the ``extraction`` of the node's diagnostics; target <= 1 ms mean) and the whole
scan (extraction + association and tracks).
"""

from __future__ import annotations

import math
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.guidance import Guidance
from deepc_avoidance.perception.pipeline import (PerceptionParams, scan_from_fields,
                                                 SonarPerception)
from deepc_avoidance.perception.returns import Mount
from deepc_avoidance.progress import bar, ProgressFactory
from deepc_avoidance.sim.beams import BeamSonar
from deepc_avoidance.sim.runner import guidance_params, run_offline
from deepc_avoidance.sim.scenario import (ObstacleSpec, parse_scenario, Scenario, SonarMount,
                                          SonarSpec)
from deepc_avoidance.types import Obstacle, VehicleState
import numpy as np

PERF_FIELDS = ('obstacles', 'mean_step_us', 'p99_step_us')
"""Fields every ``--perf`` guidance row has (INTERFACE.md)."""

GUIDANCE_KIND = 'guidance_step'
"""``kind`` of the ``--perf`` rows of the contract (one guidance step)."""

EXTRACTION_KIND = 'sonar_extraction'
"""``kind`` of the ``--perf`` row of the sonar_obstacles core (one raw scan)."""

EXTRACTION_BEAMS = 256
"""Beams per scan of the extraction row."""

EXTRACTION_OBSTACLES = 20
"""Obstacles in view in the extraction row."""

EXTRACTION_SCANS = 200
"""Timed scans per repeat of the extraction row (2 Hz: 100 s of sonar)."""

EXTRACTION_WARMUP = 5
"""Scans before the timing starts (numpy and scipy warm, tracks confirmed)."""

EXTRACTION_TARGET_US = 1000.0
"""Target of the mean extraction cost per scan [us] (issue 17)."""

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
    return {'kind': GUIDANCE_KIND, 'obstacles': count, 'mean_step_us': float(np.mean(us)),
            'p99_step_us': float(np.percentile(us, 99)), 'method': method, 'steps': steps,
            'repeats': max(1, repeats), 'build_ms': build_ms, 'zones': len(g.zones),
            'merged_zones': sum(1 for z in g.zones if z.merged),
            'inside_zone_share': inside / steps, 'timed': 'Guidance.set_world+Guidance.step'}


def guidance_rows(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Return the guidance-step rows of ``--perf`` rows (a row without ``kind`` is one)."""
    return [r for r in rows if r.get('kind', GUIDANCE_KIND) == GUIDANCE_KIND]


def extraction_obstacles(count: int = EXTRACTION_OBSTACLES, seed: int = 0
                         ) -> List[ObstacleSpec]:
    """
    Return ``count`` still obstacles spread over the sonar's fan (120 deg, 150 m).

    Bearings evenly from -0.95 to 0.95 rad (a few beams between two neighbours), ranges
    40-140 m, ellipses of semi-axes 2-4 m: every one in view and apart from its neighbours.
    """
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        bearing = -0.95 + 1.9 * i / max(1, count - 1)
        r = 40.0 + 100.0 * rng.random()
        out.append(ObstacleSpec(i + 1, r * math.cos(bearing), r * math.sin(bearing),
                                2.0 + 2.0 * rng.random(), 2.0 + 2.0 * rng.random()))
    return out


def extraction_row(*, scans: int = EXTRACTION_SCANS, repeats: int = PERF_REPEATS,
                   beams: int = EXTRACTION_BEAMS, obstacles: int = EXTRACTION_OBSTACLES,
                   seed: int = 1) -> Dict[str, Any]:
    """
    Time the ``sonar_obstacles`` core per raw scan (``kind`` ``sonar_extraction``).

    The scenario sonar (``beams`` beams over 120 deg, 150 m, 0.2 m range noise, 2 % lost
    beams, 2 clutter returns per scan, 2 Hz) on a still vehicle at the origin looks at
    ``obstacles`` still obstacles (:func:`extraction_obstacles`); the beam casting is not timed.
    Per scan: ``mean_us`` / ``p99_us`` of the extraction (returns -> world points -> clusters
    -> shapes, what the node's diagnostics call ``extraction``) on ``time.perf_counter``,
    ``mean_cpu_us`` of it on ``time.process_time`` (less sensitive to the other processes of a
    shared machine), ``core_mean_us`` / ``core_p99_us`` of the whole ``process_scan``
    (extraction + association, confirmation, velocity). The first ``EXTRACTION_WARMUP`` scans
    are not counted; the repeat with the lowest mean extraction is reported.
    """
    spec = SonarSpec(beams=beams, mount=SonarMount(0.0, 0.0, 0.0))
    world = extraction_obstacles(obstacles)
    best: Optional[Dict[str, Any]] = None
    for _ in range(max(1, repeats)):
        sonar = BeamSonar(spec, seed=seed)
        wall = SonarPerception(PerceptionParams(mount=Mount(0.0, 0.0, 0.0),
                                                max_range_m=spec.range_m))
        cpu = SonarPerception(wall.params, clock=time.process_time)
        extraction, core, extraction_cpu = [], [], []
        returns = 0
        t = 0.0
        for k in range(EXTRACTION_WARMUP + scans):
            for p in (wall, cpu):
                p.poses.push(t - 0.05, 0.0, 0.0, 0.0)
                p.poses.push(t, 0.0, 0.0, 0.0)
            fields = sonar.ping(t, lambda _t: world, lambda _t: (0.0, 0.0, 0.0))
            for f in fields:
                scan = scan_from_fields(f)
                t0 = time.perf_counter()
                result = wall.process_scan(scan)
                elapsed = time.perf_counter() - t0
                cpu_result = cpu.process_scan(scan)
                if k >= EXTRACTION_WARMUP and result is not None and cpu_result is not None:
                    extraction.append(result.extraction_us)
                    core.append(elapsed * 1e6)
                    extraction_cpu.append(cpu_result.extraction_us)
                    returns += len(result.returns.xy) if result.returns is not None else 0
            t = round(t + 1.0 / spec.rate_hz, 9)
        if not extraction:
            raise RuntimeError('the extraction row timed no scan')
        row = {'kind': EXTRACTION_KIND, 'obstacles': obstacles, 'beams': beams,
               'scans': len(extraction), 'repeats': max(1, repeats),
               'mean_us': float(np.mean(extraction)),
               'p99_us': float(np.percentile(extraction, 99)),
               'mean_cpu_us': float(np.mean(extraction_cpu)),
               'core_mean_us': float(np.mean(core)),
               'core_p99_us': float(np.percentile(core, 99)),
               'returns_per_scan': returns / len(extraction),
               'confirmed_tracks': len(wall.confirmed()),
               'target_mean_us': EXTRACTION_TARGET_US,
               'timed': 'SonarPerception.process_scan (extraction: returns -> shapes)'}
        if best is None or row['mean_us'] < best['mean_us']:
            best = row
    return best


def extraction_table(rows: Sequence[Dict[str, Any]]) -> Tuple[List[str], List[List[str]]]:
    """Return (header, cells) of the extraction rows among ``--perf`` rows, for printing."""
    header = ['beams', 'obstacles in view', 'extraction mean [us]', 'p99 [us]',
              'mean CPU [us]', 'whole scan mean [us]', 'p99 [us]', 'tracks', 'target']
    cells = [[str(r['beams']), str(r['obstacles']), f'{r["mean_us"]:.0f}',
              f'{r["p99_us"]:.0f}', f'{r["mean_cpu_us"]:.0f}', f'{r["core_mean_us"]:.0f}',
              f'{r["core_p99_us"]:.0f}', str(r['confirmed_tracks']),
              f'mean <= {r["target_mean_us"]:.0f}: wall '
              f'{"met" if r["mean_us"] <= r["target_mean_us"] else "NOT met"}, CPU '
              f'{"met" if r["mean_cpu_us"] <= r["target_mean_us"] else "NOT met"}']
             for r in rows if r.get('kind') == EXTRACTION_KIND]
    return header, cells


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
    """
    Return (perf rows, offline-loop rows), sequentially in this process (clean timings).

    The perf rows are the guidance rows (``kind`` ``guidance_step``, per method and obstacle
    count) followed by one ``sonar_extraction`` row (:func:`extraction_row`).
    """
    rows = []
    loops = []
    total = len(methods) * (len(PERF_OBSTACLES) + (1 if loop_scenario else 0)) + 1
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
        rows.append(extraction_row(scans=EXTRACTION_SCANS))
        shown.update(1)
    finally:
        shown.close()
    return rows, loops
