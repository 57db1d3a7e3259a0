"""Velocity of an obstacle that starts moving from rest (tracking.fit_velocity, issue 17).

One estimator serves the guidance's obstacle memory and the perception tracks.
"""

import math
import random

from deepc_avoidance.adapters import MarkerUpdate
from deepc_avoidance.perception.pipeline import PerceptionParams
from deepc_avoidance.perception.returns import Mount
from deepc_avoidance.tracking import fit_velocity, ObstacleTracker, t_quantile_975
from perception_helpers import simulate
import pytest


def add(t, x, y=0.0):
    """Return an ADD of a circle at (x, y)."""
    return MarkerUpdate('s/1', 'add', t, 'world', x, y, 0.0, 5.0, 5.0, 0.0)


def starting_mover(tracker, rate_hz, rest_s=2.0, speed=1.0, duration_s=6.0):
    """Exact detections: at rest for rest_s, then speed m/s east; return {t after start: vx}."""
    out = {}
    for k in range(int(duration_s * rate_hz) + 1):
        t = k / rate_hz
        tracker.apply([add(t, 0.0 if t <= rest_s else speed * (t - rest_s))], t)
        out[round(t - rest_s, 6)] = tracker.obstacles(t)[0].vx_mps
    return out


@pytest.mark.parametrize('rate_hz', [10.0, 2.0])
def test_an_obstacle_starting_from_rest_is_recognised_within_two_seconds(rate_hz):
    v = starting_mover(ObstacleTracker(), rate_hz)
    assert v[2.0] >= 0.8 and v[2.0] == pytest.approx(1.0, abs=1e-9)
    assert all(v[t] == pytest.approx(1.0, abs=1e-9) for t in v if t >= 2.0)
    # without the recent fit it is not (measured: 0.70 at 10 Hz, 0.44 at 2 Hz after 2 s)
    old = starting_mover(ObstacleTracker(recent_velocity_window_s=0.0), rate_hz)
    assert old[2.0] < 0.75


def rock_speeds(rate_hz, sigma_m, dropout, seeds, duration_s=60.0, **kwargs):
    """Speeds of a static rock seen with noise and dropouts, after 5 s, all seeds pooled."""
    speeds = []
    for seed in seeds:
        rng = random.Random(seed)
        tracker = ObstacleTracker(**kwargs)
        for k in range(int(duration_s * rate_hz)):
            t = k / rate_hz
            if rng.random() >= dropout:
                tracker.apply([add(t, 140.0 + rng.gauss(0.0, sigma_m),
                                   -4.0 + rng.gauss(0.0, sigma_m))], t)
            if t >= 5.0 and len(tracker):
                o = tracker.obstacles(t)[0]
                speeds.append(math.hypot(o.vx_mps, o.vy_mps))
    speeds.sort()
    return speeds


def test_a_noisy_rock_still_does_not_seem_to_move():
    # 1 m noise, 20 % dropouts, 2 Hz (the noisy_sonar sonar): p95 0.061 m/s, as before
    speeds = rock_speeds(2.0, 1.0, 0.2, range(20))
    assert speeds[int(0.95 * len(speeds))] <= 0.1
    same = rock_speeds(2.0, 1.0, 0.2, range(20), recent_velocity_window_s=0.0)
    # the misfit test costs a little at the far tail: p99 0.127 -> 0.141 m/s
    assert speeds[int(0.99 * len(speeds))] <= same[int(0.99 * len(same))] + 0.02
    # 10 Hz with a history as long as the 16 s window (the default 32 detections are 3.2 s)
    fast = rock_speeds(10.0, 1.0, 0.0, range(4), duration_s=30.0, max_history=200)
    assert fast[int(0.95 * len(fast))] <= 0.1


def test_the_recent_fit_is_penalised_by_its_few_degrees_of_freedom():
    assert t_quantile_975(3) == pytest.approx(3.18, abs=0.1)
    assert t_quantile_975(18) == pytest.approx(2.10, abs=0.02)
    assert t_quantile_975(1000) == pytest.approx(1.96, abs=0.01)
    # a line through 2 s of rest and 2 s of motion: the recent fit wins and is exact
    history = [(0.1 * k, 0.0 if k <= 20 else 0.1 * (k - 20), 0.0) for k in range(41)]
    vx, vy, raw, x, y = fit_velocity(history)
    assert (vx, x) == (pytest.approx(1.0), pytest.approx(2.0))


def test_perception_tracks_recognise_a_mover_from_rest_too():
    # a 2 Hz raw-scan sonar (0.2 m range noise): at rest 10 s, then 1 m/s north
    from deepc_avoidance.sim.scenario import ObstacleSpec

    class Starter(ObstacleSpec):
        def at(self, t_s):
            return ObstacleSpec(1, 70.0, max(0.0, t_s - 10.0), 5.0, 5.0)

    speeds = {}
    simulate([Starter(1, 70.0, 0.0, 5.0, 5.0)], duration_s=14.0,
             params=PerceptionParams(mount=Mount()),
             every=lambda t, p, u: speeds.update({t: [r.vy_mps for r in p.confirmed()]}))
    assert max(abs(v) for t, vs in speeds.items() if 3.0 < t <= 10.0 for v in vs) < 0.1
    assert speeds[12.0][0] >= 0.8
