"""Tests of deepc_avoidance.evaluation.perf (the obstacles of benchmark --perf)."""

import math

from deepc_avoidance.evaluation import perf
import numpy as np
import pytest


def test_perf_obstacles_are_clear_of_start_and_goal():
    obs = perf.perf_obstacles(100, np.random.default_rng(1), 1000.0, [(-500.0, 0.0)])
    assert len(obs) == 100 and len({o.key for o in obs}) == 100
    assert all(math.hypot(o.x_m + 500.0, o.y_m) >= o.a_m + 40.0 for o in obs)
    margin = perf.PERF_ZONE_RADIUS_M
    for i, p in enumerate(obs):
        for q in obs[:i]:
            assert math.hypot(p.x_m - q.x_m, p.y_m - q.y_m) > p.a_m + q.a_m + 2 * margin
    with pytest.raises(ValueError):
        perf.perf_obstacles(100, np.random.default_rng(1), 100.0, [])
