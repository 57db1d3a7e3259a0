"""Tests of the seeded random scenario generator (deepc_avoidance.scenario_gen)."""

import math

from deepc_avoidance import scenario_gen
from deepc_avoidance.guidance import Guidance
from deepc_avoidance.sim.collision import signed_distance
from deepc_avoidance.sim.scenario import load_scenario
from deepc_avoidance.types import GuidanceParams
import numpy as np
import pytest
import yaml

SEEDS = range(30)
MARGIN_M = scenario_gen.SAFETY_FACTOR * scenario_gen.VEHICLE_LENGTH_M


@pytest.fixture(scope='module')
def suite():
    return scenario_gen.generate_suite(len(SEEDS), 0)


def test_same_seed_identical_scenario():
    assert scenario_gen.generate_dict(7) == scenario_gen.generate_dict(7)
    assert scenario_gen.generate_scenario(7) == scenario_gen.generate_scenario(7)
    assert scenario_gen.generate_dict(7) != scenario_gen.generate_dict(8)


def test_suite_is_seed_offset(suite):
    assert [s.name for s in suite] == [f'random_{i}' for i in SEEDS]
    assert scenario_gen.generate_suite(3, 5)[1] == scenario_gen.generate_scenario(6)
    assert suite[4] == scenario_gen.generate_scenario(4)


def test_yaml_round_trip_gives_the_same_scenario(tmp_path):
    doc = scenario_gen.generate_dict(11)
    path = tmp_path / 'random_11.yaml'
    path.write_text(yaml.safe_dump(doc))
    loaded = load_scenario(str(path))
    generated = scenario_gen.generate_scenario(11)
    assert loaded.obstacles == generated.obstacles
    assert loaded.goal == generated.goal and loaded.vehicle == generated.vehicle
    assert loaded.current == generated.current and loaded.sonar == generated.sonar


def test_start_and_goal_outside_every_safety_zone_over_the_run(suite):
    # Independent of the generator's own bound: exact distance to the true shape at 5 s steps.
    for sc in suite:
        points = [(sc.vehicle.x, sc.vehicle.y), sc.goal]
        for t in np.arange(0.0, sc.max_time + 1e-9, 5.0):
            for o in sc.obstacles:
                p = o.at(float(t))
                for x, y in points:
                    d = signed_distance(p.a, p.b, p.x, p.y, p.yaw, x, y)
                    assert d > MARGIN_M, (sc.name, o.obstacle_id, t, d)


def test_start_and_goal_outside_merged_and_deformed_zones(suite):
    for sc in suite[:10]:
        cur = sc.current
        peak = (cur.vx * (1 + cur.amplitude), cur.vy * (1 + cur.amplitude))
        for method in ('geometric', 'geometric_2005'):
            g = Guidance(GuidanceParams(method=method))
            for t in np.arange(0.0, sc.max_time + 1e-9, 60.0):
                g.set_world(sc.obstacles_at(float(t)), current_xy=peak)
                assert g.goal_in_zone(sc.goal) is None, (sc.name, method, t)
                assert g.goal_in_zone((sc.vehicle.x, sc.vehicle.y)) is None, (sc.name, t)


def test_movers_slower_than_half_cruise_speed(suite):
    movers = 0
    for sc in suite:
        for o in sc.obstacles:
            speed = math.hypot(o.vx, o.vy)
            if speed > 0.0:
                movers += 1
                assert speed < 0.5 * sc.vehicle.cruise_speed
        assert math.hypot(sc.current.vx, sc.current.vy) * (1 + sc.current.amplitude) \
            <= 0.5 * sc.vehicle.cruise_speed
    assert movers >= 5


def test_suite_has_the_promised_variety(suite):
    circles = sum(o.is_circle for sc in suite for o in sc.obstacles)
    ellipses = sum(not o.is_circle for sc in suite for o in sc.obstacles)
    currents = sum(sc.current.vx != 0.0 or sc.current.vy != 0.0 for sc in suite)
    merged = 0
    for sc in suite:
        g = Guidance(GuidanceParams(method='geometric_2005'))
        g.set_world(sc.obstacles_at(0.0))
        merged += any(z.merged for z in g.zones)
    assert circles >= 20 and ellipses >= 10
    assert 5 <= currents <= 25
    assert merged >= 3
    assert all(1 <= len(sc.obstacles) <= 8 for sc in suite)
    bearings = [math.atan2(sc.goal[1], sc.goal[0]) for sc in suite]
    assert max(bearings) - min(bearings) > math.pi


def test_obstacles_lie_between_start_and_goal(suite):
    for sc in suite:
        gx, gy = sc.goal
        dist = math.hypot(gx, gy)
        for o in sc.obstacles:
            along = (o.x * gx + o.y * gy) / dist
            assert -100.0 < along < dist + 100.0


@pytest.mark.parametrize('bad', [-1, 1.5, 'x', True])
def test_bad_seed_rejected(bad):
    with pytest.raises(ValueError):
        scenario_gen.generate_dict(bad)


def test_bad_count_rejected():
    with pytest.raises(ValueError):
        scenario_gen.generate_suite(-1)
