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


def test_extraction_row_times_the_sonar_core_on_scans_of_20_obstacles():
    row = perf.extraction_row(scans=12, repeats=1)
    assert row['kind'] == perf.EXTRACTION_KIND and row['beams'] == 256 and row['scans'] == 12
    assert row['obstacles'] == 20 and row['confirmed_tracks'] == 20   # all in view, tracked
    # 20 bodies of 2-4 m at 40-140 m fill a few beams each (plus clutter), not the whole fan
    assert 40 < row['returns_per_scan'] < 256
    assert 0.0 < row['mean_us'] <= row['p99_us'] and row['mean_us'] <= row['core_mean_us']
    assert row['mean_cpu_us'] > 0.0
    # the guidance rows are told apart by kind (rows of older files have none)
    rows = [{'obstacles': 1, 'mean_step_us': 1.0, 'p99_step_us': 2.0},
            {'kind': perf.GUIDANCE_KIND, 'obstacles': 10}, row]
    assert perf.guidance_rows(rows) == rows[:2]
    header, cells = perf.extraction_table(rows)
    assert len(cells) == 1 and len(cells[0]) == len(header) and cells[0][1] == '20'
