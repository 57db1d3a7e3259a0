#!/usr/bin/env python3
"""
Measure the raw-sonar perception (issue 17); prints the figures, not a test.

    python docs/measure_sonar_perception.py [--seeds N] [--json FILE]

(docs/sonar_perception_figures.json: one run on the shared 2-core machine at load ~0.3, session
21, tracking 2.32 ms CPU per scan against 2.16-2.18 ms for session 20's code measured beside
it; the timings vary by a factor ~2 with the load, the CPU ones less than the wall ones.)

1. A static rock (circle, r = 10 m, 8 m beside the track) seen for 10 s from a vehicle at
   2 m/s, the scenario sonar (128 beams, 0.2 m range noise, 2 % lost beams, 2 clutter
   returns per scan, 2 Hz): centre error p95 and the smallest published radius vs the truth.
2. Extraction cost of a 256-beam scan with 20 obstacles in view: returns -> shapes (the
   ``extraction`` of the diagnostics) and shapes -> tracks, mean per scan, wall and CPU time.
3. An obstacle that starts moving from rest (1 m/s after 2 s at rest): the guidance's tracker
   with exact detections at 10 Hz and 2 Hz, and the perception tracks on raw scans.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from deepc_avoidance.adapters import MarkerUpdate  # noqa: E402
from deepc_avoidance.perception.pipeline import (perceive, PerceptionParams,  # noqa: E402
                                                 SonarPerception)
from deepc_avoidance.perception.returns import Mount  # noqa: E402
from deepc_avoidance.sim.beams import BeamSonar  # noqa: E402
from deepc_avoidance.sim.scenario import ObstacleSpec, SonarMount, SonarSpec  # noqa: E402
from deepc_avoidance.tracking import ObstacleTracker  # noqa: E402
import numpy as np  # noqa: E402


def run(obstacles, spec, duration_s, pose_at, seed, *, clock=time.perf_counter):
    """Run the beam sonar and the pipeline; yield (t, perception) after every ping."""
    sonar = BeamSonar(spec, seed=seed)
    m = spec.mount
    perception = SonarPerception(PerceptionParams(mount=Mount(m.x, m.y, m.yaw)), clock=clock)
    t = 0.0
    while t <= duration_s + 1e-9:
        perception.poses.push(t, *pose_at(t))
        if sonar.due(t):
            scans = sonar.ping(t, lambda tt: [o.at(tt) for o in obstacles], pose_at)
            perceive(perception, scans)
            yield t, perception
        t = round(t + 0.05, 9)


def static_rock(seeds):
    """Centre error p95 [m] and smallest published radius [m] of a 10 m rock seen for 10 s."""
    rock = ObstacleSpec(1, 90.0, 8.0, 10.0, 10.0)
    errors, radii, first = [], [], []
    for seed in seeds:
        seen = None
        for t, p in run([rock], SonarSpec(), 10.0, lambda t: (2.0 * t, 0.0, 0.0), seed):
            for r in p.confirmed():
                seen = t if seen is None else seen
                errors.append(math.hypot(r.x_m - rock.x, r.y_m - rock.y))
                radii.append(min(r.a_m, r.b_m))
        first.append(seen)
    errors.sort()
    return {'scans_with_track': len(errors), 'centre_error_p95_m': errors[int(0.95 * len(errors))],
            'centre_error_max_m': errors[-1], 'min_radius_m': min(radii), 'true_radius_m': 10.0,
            'max_radius_m': max(radii), 'confirmed_after_s_max': max(first)}


def extraction_cost(scans=200):
    """Mean cost per 256-beam scan with 20 obstacles in view [us]."""
    rng = np.random.default_rng(0)
    obstacles = []
    for i in range(20):
        bearing = -0.95 + 1.9 * i / 19
        r = 40.0 + 100.0 * rng.random()
        obstacles.append(ObstacleSpec(i + 1, r * math.cos(bearing), r * math.sin(bearing),
                                      2.0 + 2.0 * rng.random(), 2.0 + 2.0 * rng.random()))
    spec = SonarSpec(beams=256, mount=SonarMount(0.0, 0.0, 0.0))
    out = {}
    for name, clock in (('wall', time.perf_counter), ('cpu', time.process_time)):
        extraction, tracking, confirmed = [], [], 0
        for t, p in run(obstacles, spec, scans / 2.0, lambda t: (0.0, 0.0, 0.0), 1,
                        clock=clock):
            extraction.append(p.last.extraction_us)
            confirmed = len(p.confirmed())
        tracking = list(p._tracking_us)
        out[f'extraction_mean_us_{name}'] = float(np.mean(extraction[5:]))
        out[f'extraction_p99_us_{name}'] = float(np.percentile(extraction[5:], 99))
        out[f'tracking_mean_us_{name}'] = float(np.mean(tracking))
    out['returns_per_scan'] = p.counters['returns'] / p.counters['scans']
    out['confirmed_tracks'] = confirmed
    return out


def mover_from_rest():
    """Speed estimates after the start of a 1 m/s mover that was at rest 2 s (10 s raw)."""
    out = {}
    for rate in (10.0, 2.0):
        for label, window in (('now', 2.0), ('before', 0.0)):
            tracker = ObstacleTracker(recent_velocity_window_s=window)
            got = {}
            for k in range(int(6 * rate) + 1):
                t = k / rate
                x = 0.0 if t <= 2.0 else t - 2.0
                tracker.apply([MarkerUpdate('s/1', 'add', t, 'world', x, 0.0, 0.0, 5.0, 5.0)], t)
                got[round(t - 2.0, 6)] = tracker.obstacles(t)[0].vx_mps
            out[f'tracker_{rate:g}hz_{label}'] = {f'{d:g}s': round(got[d], 3)
                                                  for d in (1.0, 2.0, 3.0)}

    class Starter(ObstacleSpec):
        def at(self, t_s):
            return ObstacleSpec(1, 70.0, max(0.0, t_s - 10.0), 5.0, 5.0)

    reached = []
    for seed in range(10):
        first = None
        for t, p in run([Starter(1, 70.0, 0.0, 5.0, 5.0)], SonarSpec(beams=256), 16.0,
                        lambda t: (0.0, 0.0, 0.0), seed):
            vy = [r.vy_mps for r in p.confirmed()]
            if t > 10.0 and vy and vy[0] >= 0.8 and first is None:
                first = t - 10.0
        reached.append(first)
    out['perception_2hz_seconds_to_0.8'] = reached
    return out


def main(argv=None) -> int:
    """Print the measurements (and write them as JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--json', help='write the figures to this file')
    args = parser.parse_args(argv)
    figures = {'static_rock': static_rock(range(args.seeds)),
               'extraction_256_beams_20_obstacles': extraction_cost(),
               'mover_from_rest': mover_from_rest()}
    text = json.dumps(figures, indent=2)
    print(text)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as f:
            f.write(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
