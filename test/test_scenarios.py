"""Scenario files: the library loads, is feasible, and validation names the offending key."""

import glob
import math
import os

from deepc_avoidance.sim.scenario import load_scenario, parse_scenario, ScenarioError
import pytest
import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO_DIR = os.path.join(os.path.dirname(HERE), 'config', 'scenarios')
FILES = sorted(glob.glob(os.path.join(SCENARIO_DIR, '*.yaml')))
REQUIRED = ('single_circle', 'single_ellipse', 'head_on_mover', 'crossing_mover',
            'overtaking_mover', 'strong_cross_current', 'two_overlapping', 'three_overlapping',
            'narrow_passage', 'symmetric_axis', 'start_inside_zone', 'goal_inside_zone',
            'paper_course')
BASE = {'vehicle': {'x': 0.0, 'y': 0.0}, 'goal': {'x': 100.0, 'y': 0.0}}


def test_library_is_complete():
    names = {load_scenario(p).name for p in FILES}
    assert set(REQUIRED) <= names
    assert len(FILES) >= 13


@pytest.mark.parametrize('path', FILES, ids=[os.path.basename(p) for p in FILES])
def test_every_scenario_loads_and_start_goal_feasibility_is_as_declared(path):
    s = load_scenario(path)
    assert s.name == os.path.splitext(os.path.basename(path))[0]
    margin = 2.0 * s.vehicle.length
    start_in = goal_in = False
    for o in s.obstacles:
        start_in |= math.hypot(s.vehicle.x - o.x, s.vehicle.y - o.y) < o.a + margin
        goal_in |= math.hypot(s.goal[0] - o.x, s.goal[1] - o.y) < o.a + margin
    # (trap_closed_box starts inside the walls' bounding circles, not inside a zone: the box
    # is 120 m wide; no way out exists, so the goal is not expected to be reached.)
    assert start_in == (s.name in ('start_inside_zone', 'trap_closed_box'))
    assert goal_in == (s.name == 'goal_inside_zone')
    assert s.expect.reached == (s.name not in ('goal_inside_zone', 'trap_closed_box'))
    assert s.vehicle.max_turn_rate == pytest.approx(0.1)
    # dead ends are left by their mouth and flown around: up to 900 s
    assert s.max_time <= (900.0 if 'trap_' in s.name else 600.0)


def test_defaults_for_missing_optional_keys():
    s = parse_scenario(BASE, default_name='x')
    assert s.name == 'x'
    assert (s.vehicle.length, s.vehicle.cruise_speed, s.vehicle.max_turn_rate) == \
        (5.8, 2.0, 0.1)
    assert (s.sonar.range_m, s.sonar.fov_deg, s.sonar.rate_hz) == (150.0, 120.0, 2.0)
    assert s.current.at(123.0) == (0.0, 0.0)
    assert s.goal_tolerance == 5.0 and s.max_time == 600.0 and s.obstacles == ()


def test_ellipse_is_normalised_and_time_varying_current():
    raw = dict(BASE, obstacles=[{'x': 1.0, 'y': 2.0, 'a': 5.0, 'b': 9.0, 'yaw': 0.0}],
               current={'vx': 0.0, 'vy': -0.4, 'amplitude': 0.5, 'period': 100.0})
    s = parse_scenario(raw)
    o = s.obstacles[0]
    assert (o.obstacle_id, o.a, o.b) == (1, 9.0, 5.0)
    assert o.yaw == pytest.approx(math.pi / 2.0)
    assert s.current.at(25.0)[1] == pytest.approx(-0.6)
    assert s.current.at(75.0)[1] == pytest.approx(-0.2)
    assert s.obstacles_at(0.0)[0].key == '1'


@pytest.mark.parametrize('patch, key', [
    ({'colour': 'red'}, 'colour'),
    ({'vehicle': {'x': 0.0, 'speed': 2.0}}, 'vehicle.speed'),
    ({'vehicle': {'length': -1.0}}, 'vehicle.length'),
    ({'vehicle': {'max_turn_rate': 0.0}}, 'vehicle.max_turn_rate'),
    ({'vehicle': {'yaw': '.nan'}}, 'vehicle.yaw'),
    ({'goal': {'x': 1.0}}, 'goal.y'),
    ({'goal': {'x': float('inf'), 'y': 0.0}}, 'goal.x'),
    ({'current': {'vx': 0.1, 'direction': 2}}, 'current.direction'),
    ({'current': {'amplitude': 2.0}}, 'current.amplitude'),
    ({'obstacles': [{'x': 1.0, 'y': 1.0}]}, 'obstacles[0].radius'),
    ({'obstacles': [{'x': 1.0, 'y': 1.0, 'radius': 0.0}]}, 'obstacles[0].radius'),
    ({'obstacles': [{'x': 1.0, 'y': 1.0, 'a': 3.0}]}, 'obstacles[0].b'),
    ({'obstacles': [{'x': 1.0, 'radius': 3.0}]}, 'obstacles[0].y'),
    ({'obstacles': [{'x': 1, 'y': 1, 'radius': 3, 'kind': 'rock'}]}, 'obstacles[0].kind'),
    ({'obstacles': [{'id': 4, 'x': 1, 'y': 1, 'radius': 3},
                    {'id': 4, 'x': 9, 'y': 1, 'radius': 3}]}, 'obstacles[1].id'),
    ({'obstacles': {'x': 1}}, 'obstacles'),
    ({'sonar': {'fov_deg': 400.0}}, 'sonar.fov_deg'),
    ({'sonar': {'dropout': 1.0}}, 'sonar.dropout'),
    ({'sonar': {'rate': 2.0}}, 'sonar.rate'),
    ({'sonar': {'list_style': 'replace'}}, 'sonar.list_style'),
    ({'sonar': {'memory': 0.0}}, 'sonar.memory'),
    ({'max_time': 0}, 'max_time'),
    ({'expect': {'reached': 'yes'}}, 'expect.reached'),
])
def test_bad_values_and_unknown_keys_name_the_key(patch, key):
    raw = {**BASE, **patch}
    if isinstance(patch.get('vehicle', {}).get('yaw'), str):
        raw['vehicle'] = {'yaw': float('nan')}
    with pytest.raises(ScenarioError, match=key.replace('[', r'\[').replace(']', r'\]')):
        parse_scenario(raw)


def test_missing_required_sections_and_unreadable_files(tmp_path):
    with pytest.raises(ScenarioError, match='vehicle'):
        parse_scenario({'goal': {'x': 1.0, 'y': 2.0}})
    with pytest.raises(ScenarioError, match='goal'):
        parse_scenario({'vehicle': {}})
    with pytest.raises(ScenarioError, match='cannot read'):
        load_scenario(str(tmp_path / 'missing.yaml'))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('vehicle: {x: [1, 2\n')
    with pytest.raises(ScenarioError, match='not valid YAML'):
        load_scenario(str(bad))
    listy = tmp_path / 'list.yaml'
    listy.write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(ScenarioError, match='mapping'):
        load_scenario(str(listy))
