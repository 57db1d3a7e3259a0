"""Raw-scan sonar model (sim/beams.py) and the raw-scan scenario keys."""

import glob
import math
import os

from deepc_avoidance.perception.pipeline import perceive, PerceptionParams, SonarPerception
from deepc_avoidance.perception.returns import Mount
from deepc_avoidance.sim.beams import BeamSonar, RANGE_MIN_M, ray_ranges
from deepc_avoidance.sim.scenario import (load_scenario, ObstacleSpec, parse_scenario,
                                          ScenarioError, SonarMount, SonarSpec)
import numpy as np
from perception_helpers import circle
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCAN_SCENARIOS = sorted(glob.glob(os.path.join(os.path.dirname(HERE), 'config', 'scenarios',
                                               'scan_*.yaml')))
BASE = {'vehicle': {'x': 0.0, 'y': 0.0}, 'goal': {'x': 100.0, 'y': 0.0}}


def exact(**kwargs) -> SonarSpec:
    """Return a sonar spec without noise, dropouts or clutter."""
    values = {'range_noise_std_m': 0.0, 'beam_dropout': 0.0, 'clutter_per_scan': 0.0,
              'mount': SonarMount(0.0, 0.0, 0.0)}
    values.update(kwargs)
    return SonarSpec(**values)


def test_rays_hit_the_first_true_boundary():
    one = [circle(1, 50.0, 0.0, 10.0)]
    theta = math.asin(0.12)                              # passes 6 m from the centre
    r = ray_ranges(np.zeros(3), np.zeros(3), np.array([0.0, theta, 0.5]), one, 150.0)
    assert r[0] == pytest.approx(40.0)
    assert r[1] == pytest.approx(50.0 * math.cos(theta) - 8.0)
    assert r[2] == math.inf
    # the nearer of two, an ellipse along its axes, a ray from inside (0), out of range (+inf)
    two = one + [ObstacleSpec(2, 20.0, 0.0, 3.0, 1.0, math.pi / 2)]
    assert ray_ranges(np.zeros(1), np.zeros(1), np.zeros(1), two, 150.0)[0] == pytest.approx(19.0)
    assert ray_ranges(np.array([50.0]), np.zeros(1), np.zeros(1), one, 150.0)[0] == 0.0
    assert ray_ranges(np.zeros(1), np.zeros(1), np.zeros(1), one, 30.0)[0] == math.inf


def test_sector_scan_has_laser_scan_fields_in_the_sonar_frame_at_the_mount():
    spec = exact(beams=121, fov_deg=120.0, mount=SonarMount(2.5, 1.0, 0.5))
    sonar = BeamSonar(spec)
    (scan,) = sonar.ping(3.0, lambda t: [], lambda t: (10.0, 0.0, 0.0))
    assert (scan.stamp_s, scan.time_increment) == (3.0, 0.0)
    assert scan.angle_min == pytest.approx(-math.pi / 3)
    assert scan.angle_max == pytest.approx(math.pi / 3)
    assert scan.angle_increment == pytest.approx(math.radians(1.0))
    assert len(scan.ranges) == len(scan.intensities) == 121
    assert (scan.range_min, scan.range_max) == (RANGE_MIN_M, 150.0)
    assert np.all(np.isinf(scan.ranges))                     # REP-117: no return
    # a rock straight ahead of the sonar (which looks 0.5 rad to port of the heading)
    rock = circle(1, 2.5 + 30.0 * math.cos(0.5), 1.0 + 30.0 * math.sin(0.5), 5.0)
    (scan,) = BeamSonar(spec).ping(0.0, lambda t: [rock], lambda t: (0.0, 0.0, 0.0))
    assert scan.ranges[60] == pytest.approx(25.0)


def test_noise_dropout_and_clutter_follow_the_spec():
    rock = [circle(1, 60.0, 0.0, 30.0)]
    spec = SonarSpec(beams=256, range_noise_std_m=0.5, beam_dropout=0.1, clutter_per_scan=4.0,
                     mount=SonarMount(0.0, 0.0, 0.0))
    sonar = BeamSonar(spec, seed=2)
    truth = BeamSonar(exact(beams=256)).ping(0.0, lambda t: rock, lambda t: (0, 0, 0))[0].ranges
    hit = np.isfinite(truth)
    errors, lost, clutter = [], 0, 0
    for k in range(200):
        (scan,) = sonar.ping(0.5 * k, lambda t: rock, lambda t: (0.0, 0.0, 0.0))
        ok = hit & np.isfinite(scan.ranges) & (scan.intensities == 1.0)
        errors.extend(scan.ranges[ok] - truth[ok])
        lost += int(np.sum(hit & np.isinf(scan.ranges)))
        clutter += int(np.sum(~hit & np.isfinite(scan.ranges)))
    assert np.std(errors) == pytest.approx(0.5, rel=0.05)
    assert lost / (200 * hit.sum()) == pytest.approx(0.1, abs=0.02)
    # clutter lands on the empty beams in proportion (~ empty / all of 4 per scan)
    assert clutter / 200 == pytest.approx(4.0 * (~hit).sum() / 256, rel=0.15)
    # reproducible
    a = BeamSonar(spec, seed=7).ping(0.0, lambda t: rock, lambda t: (0, 0, 0))[0].ranges
    b = BeamSonar(spec, seed=7).ping(0.0, lambda t: rock, lambda t: (0, 0, 0))[0].ranges
    assert np.array_equal(a, b)


def test_scanning_mode_sweeps_with_time_increment_and_splits_at_the_fly_back():
    spec = exact(beams=100, fov_deg=120.0, mode='scanning', sweep_period_s=4.0, rate_hz=2.0)
    sonar = BeamSonar(spec)
    beams, angles, times = 0, [], []
    for k in range(20):                                     # 10 s: 2.5 sweeps
        for scan in sonar.ping(0.5 * k, lambda t: [], lambda t: (0.0, 0.0, 0.0)):
            assert scan.time_increment == pytest.approx(0.04)
            assert scan.angle_increment == pytest.approx(math.radians(1.2))
            n = len(scan.ranges)
            angles.extend(scan.angle_min + scan.angle_increment * np.arange(n))
            times.extend(scan.stamp_s + scan.time_increment * np.arange(n))
            beams += n
    assert beams == pytest.approx(10.0 / 0.04, abs=2)
    assert np.all(np.diff(times) > 0)
    assert min(angles) >= -math.pi / 3 and max(angles) <= math.pi / 3
    assert np.sum(np.diff(angles) < 0) == 2                 # two fly-backs in 10 s


def test_scanning_beams_see_a_mover_at_their_own_time():
    mover = circle(1, 40.0, -100.0, 3.0, vy=10.0)           # crosses y = 0 at t = 10 s
    spec = exact(beams=400, fov_deg=360.0, mode='scanning', sweep_period_s=40.0, rate_hz=1.0)
    sonar = BeamSonar(spec)
    hits = []
    for k in range(40):
        for scan in sonar.ping(float(k), lambda t: [mover.at(t)], lambda t: (0.0, 0.0, 0.0)):
            n = len(scan.ranges)
            t = scan.stamp_s + scan.time_increment * np.arange(n)
            a = scan.angle_min + scan.angle_increment * np.arange(n)
            hits.extend(zip(t[np.isfinite(scan.ranges)], a[np.isfinite(scan.ranges)]))
    # seen where the beam pointed when it was at the mover: bearing atan2(y(t), 40)
    for t, a in hits:
        assert abs(math.atan2(-100.0 + 10.0 * t, 40.0) - a) < 0.1


def test_raw_scan_scenario_keys_defaults_and_errors_name_the_key():
    s = parse_scenario(BASE).sonar
    assert (s.output, s.beams, s.range_noise_std_m, s.beam_dropout, s.clutter_per_scan,
            s.mode, s.sweep_period_s) == ('markers', 128, 0.2, 0.02, 2.0, 'sector', 4.0)
    assert (s.mount.x, s.mount.y, s.mount.yaw) == (2.5, 0.0, 0.0)
    assert (s.list_style, s.memory_s) == ('add', 60.0)       # the other keys stay
    full = parse_scenario(dict(BASE, sonar={
        'output': 'both', 'beams': 64, 'range_noise_std': 0.1, 'beam_dropout': 0.0,
        'clutter_per_scan': 0.0, 'mode': 'scanning', 'sweep_period_s': 2.0,
        'mount': {'x': 1.0, 'y': -0.5, 'yaw': 0.1}, 'list_style': 'deleteall'})).sonar
    assert (full.output, full.beams, full.mode, full.mount.y) == ('both', 64, 'scanning', -0.5)
    for sonar, key in (({'output': 'laser'}, 'sonar.output'), ({'beams': 0}, 'sonar.beams'),
                       ({'beams': 2.5}, 'sonar.beams'), ({'mode': 'spin'}, 'sonar.mode'),
                       ({'range_noise_std': -1.0}, 'sonar.range_noise_std'),
                       ({'beam_dropout': 1.0}, 'sonar.beam_dropout'),
                       ({'clutter_per_scan': -2.0}, 'sonar.clutter_per_scan'),
                       ({'sweep_period_s': 0.0}, 'sonar.sweep_period_s'),
                       ({'mount': {'z': 1.0}}, 'sonar.mount.z'),
                       ({'mount': {'yaw': 4.0}}, 'sonar.mount.yaw'),
                       ({'mount': 3}, 'sonar.mount')):
        with pytest.raises(ScenarioError) as info:
            parse_scenario(dict(BASE, sonar=sonar))
        assert key in str(info.value)


def test_scan_scenarios_exist_and_use_the_raw_scan_sonar():
    names = {load_scenario(p).name for p in SCAN_SCENARIOS}
    assert {'scan_rock_edge_on', 'scan_crossing_mover', 'scan_cluttered_field',
            'scan_scanning_sonar'} <= names
    for path in SCAN_SCENARIOS:
        s = load_scenario(path)
        assert s.sonar.output == 'scan'
    assert load_scenario([p for p in SCAN_SCENARIOS if 'scanning' in p][0]).sonar.mode == \
        'scanning'


@pytest.mark.parametrize('path', SCAN_SCENARIOS, ids=[os.path.basename(p) for p in
                                                      SCAN_SCENARIOS])
def test_perception_finds_the_true_obstacles_of_each_scan_scenario(path):
    """Drive the vehicle straight toward the goal; every true obstacle seen gets a track."""
    s = load_scenario(path)
    sonar = BeamSonar(s.sonar, seed=0)
    m = s.sonar.mount
    perception = SonarPerception(PerceptionParams(mount=Mount(m.x, m.y, m.yaw)))
    heading = math.atan2(s.goal[1] - s.vehicle.y, s.goal[0] - s.vehicle.x)

    def pose_at(t):
        d = s.vehicle.cruise_speed * t
        return s.vehicle.x + d * math.cos(heading), s.vehicle.y + d * math.sin(heading), heading

    found = set()
    extent_ok = True
    t = 0.0
    stop = min(40.0, s.max_time)
    while t <= stop:
        x, y, yaw = pose_at(t)
        perception.poses.push(t, x, y, yaw)
        if sonar.due(t):
            scans = sonar.ping(t, lambda tt: [o.at(tt) for o in s.obstacles], pose_at)
            for u in perceive(perception, scans):
                if u.action != 'add':
                    continue
                near = [o for o in (o.at(u.stamp_s) for o in s.obstacles)
                        if math.hypot(o.x - u.x_m, o.y - u.y_m) < o.a + 3.0]
                assert near, f'a confirmed track matches no true obstacle: {u}'
                found.add(near[0].obstacle_id)
                extent_ok &= max(u.a_m, u.b_m) >= near[0].b
        t = round(t + 0.1, 9)
    assert found, 'no obstacle confirmed'
    assert extent_ok


def test_pieces_of_a_scanning_sweep_are_joined_into_one_cluster_per_obstacle():
    # 100 beams per 4 s sweep, 8 pieces a second: a 20 m rock at 60 m spans ~20 beams, so
    # it straddles piece boundaries in every sweep
    rock = circle(1, 60.0, 0.0, 10.0)
    spec = exact(beams=100, fov_deg=120.0, mode='scanning', sweep_period_s=4.0, rate_hz=8.0)
    sonar = BeamSonar(spec)
    perception = SonarPerception(PerceptionParams(mount=Mount()))
    perception.poses.push(-10.0, 0.0, 0.0, 0.0)
    perception.poses.push(100.0, 0.0, 0.0, 0.0)
    sizes = []
    for k in range(8 * 20):
        for fields in sonar.ping(k / 8.0, lambda t: [rock], lambda t: (0.0, 0.0, 0.0)):
            perceive(perception, [fields])
            sizes.extend(s.points for s in perception.last.clusters)
    assert len(perception.confirmed()) == 1
    (track,) = perception.confirmed()
    assert math.hypot(track.x_m - 60.0, track.y_m) < 0.5 and track.a_m >= 10.0
    assert min(sizes) >= 0.9 * max(sizes)        # never half a rock
    assert perception.tracker.counters['created'] == 1
