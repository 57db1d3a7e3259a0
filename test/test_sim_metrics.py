"""Result-row metrics: clearance against true shapes, chatter, near misses, side switches."""

import math

from deepc_avoidance.sim.metrics import chatter_per_min, clearance_series, near_misses, \
    path_length, result_row, side_switches
from deepc_avoidance.sim.scenario import parse_scenario
import numpy as np
import pytest

ROW_KEYS = ('scenario', 'method', 'reached', 'collision', 'min_clearance', 'path_length',
            'max_abs_turn_rate', 'mean_abs_turn_rate', 'time_to_goal', 'steps', 'mean_step_us',
            'p99_step_us', 'chatter_per_min', 'near_misses', 'side_switches')


def _scenario(obstacles, goal=(200.0, 0.0)):
    return parse_scenario({'name': 'm', 'vehicle': {'x': 0.0, 'y': 0.0},
                           'goal': {'x': goal[0], 'y': goal[1]}, 'obstacles': obstacles})


def test_clearance_uses_true_ellipse_and_moving_positions():
    s = _scenario([{'id': 1, 'x': 100.0, 'y': 0.0, 'a': 20.0, 'b': 5.0, 'yaw': math.pi / 2},
                   {'id': 2, 'x': 0.0, 'y': 50.0, 'radius': 2.0, 'vx': 1.0}])
    # at (100, 30): 10 m above the tip of the upright ellipse; mover far away
    c = clearance_series(s, [0.0], [100.0], [30.0])
    assert c[0] == pytest.approx(10.0, abs=1e-9)
    # at t = 100 s the mover is at (100, 50): 18 m to its surface from (100, 30)... the
    # ellipse is still nearer (10 m); at (100, 45) the mover's surface is 3 m away
    c = clearance_series(s, [100.0], [100.0], [45.0])
    assert c[0] == pytest.approx(3.0, abs=1e-9)


def test_row_fields_collision_rule_and_no_non_finite_values():
    s = _scenario([{'id': 1, 'x': 100.0, 'y': 2.0, 'radius': 1.0}])
    x = np.linspace(0.0, 200.0, 401)
    y = np.zeros_like(x)
    t = x / 2.0
    row = result_row(s, 'geometric', t_s=t, x_m=x, y_m=y, turn_rate_setpoints_radps=[0.0, 0.05],
                     reached=True, time_to_goal_s=100.0, step_us=[100.0] * 99 + [1000.0])
    assert all(k in row for k in ROW_KEYS)
    assert row['min_clearance'] == pytest.approx(1.0)
    assert row['collision'] is True          # 1.0 m < L/2 = 2.9 m
    assert row['path_length'] == pytest.approx(200.0)
    assert row['max_abs_turn_rate'] == pytest.approx(0.05)
    assert row['mean_step_us'] == pytest.approx(109.0)
    assert row['near_misses'] == 1
    empty = result_row(_scenario([]), 'dipole', t_s=[0.0], x_m=[0.0], y_m=[0.0],
                       turn_rate_setpoints_radps=[], reached=False, time_to_goal_s=None)
    assert empty['min_clearance'] is None and empty['time_to_goal'] is None
    assert empty['collision'] is False and empty['mean_step_us'] is None
    for value in list(row.values()) + list(empty.values()):
        if isinstance(value, float):
            assert math.isfinite(value)


def test_chatter_counts_sign_changes_per_minute_ignoring_tiny_rates():
    r = [0.05, -0.05, 0.0005, -0.0005, 0.05, 0.05, -0.02]
    # signs of |r| >= 1e-3: + - + + -  -> 3 changes in 2 minutes
    assert chatter_per_min(r, 120.0) == pytest.approx(1.5)
    assert chatter_per_min([0.1, 0.1], 60.0) == 0.0


def test_near_misses_counts_separate_episodes():
    assert near_misses([10.0, 4.0, 3.0, 6.0, 7.0, 4.9, 8.0, 1.0]) == 3
    assert near_misses([4.0, 6.0]) == 1
    assert near_misses([]) == 0


def test_side_switches_counts_a_change_of_passing_side_near_an_obstacle():
    s = _scenario([{'id': 1, 'x': 100.0, 'y': 0.0, 'radius': 10.0}])
    x = np.linspace(0.0, 200.0, 201)
    north = 30.0 * np.ones_like(x)
    assert side_switches(s, x / 2.0, x, north) == 0
    weave = np.where(x < 90.0, 30.0, -30.0)        # passes north first, then south
    assert side_switches(s, x / 2.0, x, weave) == 1
    # far from the obstacle (beyond 3 zone radii) nothing counts
    far = np.where(x < 90.0, 200.0, -200.0)
    assert side_switches(s, x / 2.0, x, far) == 0
    assert path_length([0.0, 3.0], [0.0, 4.0]) == pytest.approx(5.0)


def _side_switches_sample_by_sample(scenario, t_s, x_m, y_m, safety_factor=2.0):
    """Count as first written, one sample after the other (the reference)."""
    from deepc_avoidance.sim.metrics import SIDE_DEADBAND_M, SIDE_RANGE_ZONE_RADII
    gx, gy = scenario.goal
    margin = safety_factor * scenario.vehicle.length
    total = 0
    for o in scenario.obstacles:
        reach = SIDE_RANGE_ZONE_RADII * (o.a + margin)
        last = 0
        for t, x, y in zip(t_s, x_m, y_m):
            ox, oy = o.x + o.vx * t, o.y + o.vy * t
            if math.hypot(ox - x, oy - y) > reach:
                last = 0
                continue
            dgx, dgy = gx - x, gy - y
            norm = math.hypot(dgx, dgy)
            if norm < 1e-9:
                continue
            lateral = (dgx * (oy - y) - dgy * (ox - x)) / norm
            if abs(lateral) < max(SIDE_DEADBAND_M, o.b):
                continue
            side = 1 if lateral > 0.0 else -1
            if last != 0 and side != last:
                total += 1
            last = side
    return total


def test_side_switches_skipping_far_samples_counts_as_the_sample_by_sample_loop():
    # Weaving tracks through movers and rocks, with samples on the reach circle itself (the
    # cut-off, 3 zone radii), just outside it and non-finite ones: the same count.
    rng = np.random.default_rng(3)
    s = _scenario([{'id': 1, 'x': 100.0, 'y': 0.0, 'radius': 10.0},
                   {'id': 2, 'x': 60.0, 'y': 40.0, 'radius': 4.0, 'vx': 0.4, 'vy': -0.3},
                   {'id': 3, 'x': 150.0, 'y': -20.0, 'a': 15.0, 'b': 5.0, 'yaw': 0.4}])
    reach = 3.0 * (10.0 + 2.0 * s.vehicle.length)
    weaving = 0
    for trial in range(40):
        t = np.arange(400) * 0.5
        x = np.linspace(0.0, 200.0, 400)
        y = np.cumsum(rng.normal(size=400)) * rng.uniform(0.5, 6.0)
        edge = rng.choice(400, 30, replace=False)          # on the reach circle of rock 1
        ang = rng.uniform(0, 2 * math.pi, 30)
        x[edge] = 100.0 + reach * np.cos(ang) * (1.0 + rng.choice([-1e-15, 0.0, 1e-15], 30))
        y[edge] = reach * np.sin(ang)
        if trial % 5 == 0:
            y[rng.choice(400, 3, replace=False)] = math.nan
        expected = _side_switches_sample_by_sample(s, t.tolist(), x.tolist(), y.tolist())
        assert side_switches(s, t.tolist(), x.tolist(), y.tolist()) == expected
        assert side_switches(s, t, x, y) == expected
        weaving += expected > 0
    assert weaving >= 20                                          # the tracks do weave


def test_an_obstacle_nearly_on_the_axis_defines_no_side_until_it_is_passed():
    # rock 3 m north of the straight line: the vehicle swerves north and passes with the rock
    # to starboard; the 3 m offset on the approach (rock 'to port') is no side, so no switch
    s = _scenario([{'id': 1, 'x': 100.0, 'y': 3.0, 'radius': 10.0}])
    x = np.linspace(0.0, 200.0, 201)
    y = np.clip(30.0 - np.abs(x - 100.0) * 0.5, 0.0, None)
    assert side_switches(s, x / 2.0, x, y) == 0
