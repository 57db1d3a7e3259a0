"""Offline closed loop (run_offline): the guidance session flies the vehicle model."""

from dataclasses import replace
import math
import os

from deepc_avoidance.evaluation.tasks import with_turn_rate
from deepc_avoidance.plotting import plot_paths, plot_turn_rates
from deepc_avoidance.sim.runner import run_offline
from deepc_avoidance.sim.scenario import load_scenario, parse_scenario
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIOS = os.path.join(os.path.dirname(HERE), 'config', 'scenarios')


def _load(name):
    return load_scenario(os.path.join(SCENARIOS, name + '.yaml'))


def test_free_water_flies_straight_to_the_goal():
    s = parse_scenario({'name': 'free', 'vehicle': {'x': 0.0, 'y': 0.0, 'yaw': 1.0},
                        'goal': {'x': 200.0, 'y': 0.0}, 'max_time': 200.0})
    r = run_offline(s, 'geometric')
    assert r.reached
    # a turn of 1 rad at <= 0.1 rad/s, then straight: barely longer than the direct line
    assert 195.0 <= r.row['path_length'] <= 215.0
    assert r.row['min_clearance'] is None and not r.row['collision']


@pytest.mark.parametrize('name, method, ground_truth', [
    ('single_circle', 'geometric', False),
    ('crossing_mover', 'geometric', False),
    ('two_overlapping', 'geometric', True),
    ('strong_cross_current', 'dipole', False),
])
def test_avoids_and_reaches_goal_within_the_turn_rate_limit(name, method, ground_truth):
    # geometric flies a vehicle (and saturation) of 0.5 rad/s: its zones are shaped for the
    # design rate 0.1 rad/s, so the setpoints stay within 0.1 by construction, not by the
    # clamp. The dipole has no such bound: for it the 0.1 rad/s clamp itself is checked.
    s = _load(name)
    if method == 'geometric':
        s = with_turn_rate(s, 0.5)
    bound = 0.1                                   # design_turn_rate (geometric) / the clamp
    r = run_offline(s, method, ground_truth=ground_truth)
    row = r.row
    assert row['reached'], row
    assert not row['collision'], row
    assert row['min_clearance'] > s.vehicle.length / 2.0
    assert row['max_abs_turn_rate'] <= bound + 1e-9
    assert max(abs(v) for v in r.turn_rate_radps) <= bound + 1e-9      # every setpoint
    # The vehicle's own rate adds the heading feedback: within its limit (the vehicle model).
    assert max(abs(v) for v in r.r_radps) <= s.vehicle.max_turn_rate + 1e-9
    assert row['steps'] == len(r.step_us) > 0
    # the obstacle was really in the way: the path is longer than the straight line
    straight = math.hypot(s.goal[0] - s.vehicle.x, s.goal[1] - s.vehicle.y)
    assert row['path_length'] > straight + 1.0 - s.goal_tolerance


def test_a_blind_sonar_hits_the_rock():
    """The scenario is a real test: when the sonar sees nothing, the vehicle collides."""
    s = _load('single_circle')
    blind = replace(s, sonar=replace(s.sonar, range_m=1e-3))
    r = run_offline(blind, 'geometric', max_time_s=120.0)
    assert r.detections > 0          # only once the vehicle is inside the rock
    assert r.row['collision'] and r.row['min_clearance'] < 0.0


def test_seeded_runs_are_reproducible_and_plots_are_written(tmp_path):
    s = _load('noisy_sonar')
    a = run_offline(s, 'geometric', seed=3, max_time_s=60.0)
    b = run_offline(s, 'geometric', seed=3, max_time_s=60.0)
    assert a.x_m == b.x_m and a.turn_rate_radps == b.turn_rate_radps
    assert a.detections > 0
    p = plot_paths(str(tmp_path / 'sub' / 'paths.png'), {'a': (a.x_m, a.y_m)}, scenario=s,
                   zones=a.zones)
    q = plot_turn_rates(str(tmp_path / 'r.png'), {'a': (a.tick_t_s, a.turn_rate_radps)},
                        max_turn_rate_radps=0.1)
    for path in (p, q):
        with open(path, 'rb') as f:
            assert f.read(8) == b'\x89PNG\r\n\x1a\n'
    assert [n for n in os.listdir(tmp_path) if n.startswith('.plot-')] == []


def test_bad_arguments_are_refused():
    s = _load('single_circle')
    with pytest.raises(ValueError, match='dt_s'):
        run_offline(s, 'geometric', dt_s=0.0)
    with pytest.raises(ValueError, match='no_such_field'):
        run_offline(s, 'geometric', guidance_overrides={'no_such_field': 1.0})


@pytest.mark.parametrize('name, frame', [
    ('crossing_mover', 'world'), ('crossing_mover', 'body'), ('noisy_sonar', 'body'),
    ('overtaking_mover', 'world')])
def test_deleteall_and_add_only_publishers_fly_the_same_run(name, frame):
    """The same detections published as ADD only or as DELETEALL + complete list: same run."""
    s = _load(name)
    relisted = replace(s, sonar=replace(s.sonar, list_style='deleteall'))
    a = run_offline(s, 'geometric', sonar_frame=frame)
    b = run_offline(relisted, 'geometric', sonar_frame=frame)
    assert a.detections == b.detections > 0
    assert len(a.x_m) == len(b.x_m)
    assert max(abs(p - q) for p, q in zip(a.x_m + a.y_m, b.x_m + b.y_m)) < 1e-6
    assert (a.row['reached'], a.row['collision']) == (b.row['reached'], b.row['collision'])
    assert b.row['min_clearance'] == pytest.approx(a.row['min_clearance'], abs=1e-6)


def test_raw_scans_through_the_perception_core_fly_the_crossing_mover():
    """--sensor scan: beam casting + sonar_obstacles core in the loop, same guidance."""
    s = _load('scan_crossing_mover')
    r = run_offline(s, 'geometric', sensor='scan')
    assert r.row['reached'] and not r.row['collision'], r.row
    assert r.row['min_clearance'] > s.vehicle.length / 2.0 + 2.0 * s.vehicle.length / 2.0
    assert r.detections > 100                 # confirmed tracks re-sent every scan
    markers = run_offline(s, 'geometric', sensor='markers')
    assert markers.detections != r.detections  # a different sensor really was in the loop
    with pytest.raises(ValueError, match='sensor'):
        run_offline(s, 'geometric', sensor='sonar')
