"""The simulation stepper (sim/stepper.py) shared by run_offline and sim_vehicle."""

import math

from deepc_avoidance.sim.runner import run_offline
from deepc_avoidance.sim.scenario import parse_scenario
from deepc_avoidance.sim.sonar import SonarDetection
from deepc_avoidance.sim.stepper import SimStepper

ROCK = {'id': 7, 'x': 100.0, 'y': 0.0, 'radius': 10.0}


def _scenario(obstacles=(), goal=(200.0, 0.0), max_time=150.0):
    return parse_scenario({'name': 'line', 'vehicle': {'x': 0.0, 'y': 0.0, 'yaw': 0.0},
                           'goal': {'x': goal[0], 'y': goal[1]}, 'max_time': max_time,
                           'obstacles': list(obstacles)})


class _CountingSonar:
    """A sonar model of its own: reports every obstacle at every ping, 1 Hz."""

    def __init__(self):
        self.pings = []

    def due(self, t_s):
        return not self.pings or t_s >= self.pings[-1][0] + 1.0 - 1e-9

    def ping(self, t_s, obstacles, x_m, y_m, yaw_rad, *, frame='world'):
        self.pings.append((t_s, x_m, y_m, yaw_rad, frame))
        return [SonarDetection(f'beam/{o.obstacle_id}', 'beam', o.obstacle_id, 'add', t_s,
                               frame, o.x, o.y, o.yaw, o.a, o.b, 0.0) for o in obstacles]


def test_time_is_a_multiple_of_the_step_and_the_run_ends_at_max_time():
    sim = SimStepper(_scenario(goal=(1000.0, 0.0), max_time=2.0), dt_s=0.25)
    sim.record()
    while not sim.finished():
        sim.advance(0.0, 0.0)
        sim.record()
    assert sim.k == 8 and sim.t_s == 2.0 and not sim.reached
    assert sim.trajectory.t_s == [0.25 * k for k in range(9)]
    assert sim.trajectory.x_m[-1] > sim.trajectory.x_m[0]


def test_the_goal_latches_reached_and_its_time():
    sim = SimStepper(_scenario(goal=(10.0, 0.0)), dt_s=0.5)
    while not sim.finished():
        sim.advance(0.0, 0.0)
        sim.record()
    assert sim.reached and sim.time_to_goal_s == sim.t_s
    assert math.hypot(10.0 - sim.vehicle.state.x_m, sim.vehicle.state.y_m) <= 5.0
    row = sim.result_row('geometric', turn_rate_setpoints_radps=[0.0])
    assert row['reached'] and row['time_to_goal'] == sim.t_s


def test_collisions_are_watched_only_when_asked_and_reported_once():
    for watch in (False, True):
        sim = SimStepper(_scenario([ROCK]), dt_s=0.5, watch_collisions=watch)
        found = []
        while not sim.finished():
            sim.advance(0.0, 0.0)            # straight into the rock
            hit = sim.record()
            if hit is not None:
                found.append(hit)
        if not watch:
            assert found == [] and sim.collision is None
            continue
        assert len(found) == 1 and sim.collision == found[0]
        assert found[0].obstacle_id == 7 and found[0].clearance_m < 5.8 / 2
        assert 80.0 / 2.0 <= found[0].t_s <= 90.0 / 2.0    # 2 m/s, boundary at x = 90 m


def test_the_sonar_is_a_swappable_part():
    sonar = _CountingSonar()
    sim = SimStepper(_scenario([ROCK]), dt_s=0.5, sonar=sonar)
    seen = []
    for _ in range(6):
        if sim.sonar_due():
            seen += sim.ping('body')
        sim.advance(0.0, 0.0)
    assert [p[0] for p in sonar.pings] == [0.0, 1.0, 2.0]
    assert all(p[4] == 'body' for p in sonar.pings)
    assert sonar.pings[0][1] == 0.0 and sonar.pings[1][1] > 1.5    # from the vehicle's pose
    assert {d.key for d in seen} == {'beam/7'}


def test_run_offline_records_the_stepper_trajectory():
    s = _scenario(goal=(60.0, 0.0))
    r = run_offline(s, 'geometric')
    assert r.reached and r.t_s[0] == 0.0 and len(r.t_s) == len(r.x_m) == len(r.yaw_rad)
    assert all(abs(t - k * 0.05) < 1e-9 for k, t in enumerate(r.t_s))
    assert r.row['time_to_goal'] == r.time_to_goal_s == r.t_s[-1]
