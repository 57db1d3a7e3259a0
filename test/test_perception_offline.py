"""The offline entry points: ScanSensor (beams + perception) into the guidance's tracker."""

import math
import os

from deepc_avoidance.evaluation.tables import summarize, summary_cells
from deepc_avoidance.perception.pipeline import perceive, PerceptionParams, SonarPerception
from deepc_avoidance.ros.scan_messages import laser_scan_msg
from deepc_avoidance.sim.runner import run_offline
from deepc_avoidance.sim.scan_sensor import ScanSensor
from deepc_avoidance.sim.scenario import load_scenario, SonarMount, SonarSpec
from deepc_avoidance.tracking import ObstacleTracker
from perception_helpers import circle
import pytest


def test_scan_sensor_feeds_the_guidance_tracker_a_mover_with_its_velocity():
    mover = circle(1, 120.0, -60.0, 8.0, vy=1.0)
    rock = circle(2, 90.0, 30.0, 10.0)
    sensor = ScanSensor(SonarSpec(beams=256), seed=3)
    guidance = ObstacleTracker()
    keys = set()
    for k in range(0, 401):                       # 40 s at 10 Hz, vehicle at 2 m/s east
        t = 0.1 * k
        sensor.push_pose(t, 2.0 * t, 0.0, 0.0)
        if sensor.due(t):
            updates = sensor.ping(t, lambda tt: [mover.at(tt), rock.at(tt)])
            keys |= {u.key for u in updates}
            assert guidance.apply(updates, t) == []
    assert keys == {'sonar/1', 'sonar/2'}          # one stable id each
    by_key = {o.key: o for o in guidance.obstacles(40.0)}
    m = [o for o in by_key.values() if o.a_m < 9.5 and o.a_m >= 8.0]
    assert len(m) == 1
    assert m[0].vy_mps == pytest.approx(1.0, abs=0.1) and abs(m[0].vx_mps) < 0.1
    assert m[0].y_m == pytest.approx(-60.0 + 40.0, abs=1.0)
    r = [o for o in by_key.values() if o is not m[0]][0]
    assert math.hypot(r.vx_mps, r.vy_mps) < 0.05 and r.a_m >= 10.0


def test_scan_sensor_needs_poses_and_the_message_builder_keeps_rep117():
    sensor = ScanSensor(SonarSpec(beams=16, mount=SonarMount(0.0, 0.0, 0.0)))
    with pytest.raises(ValueError):
        sensor.ping(0.0, lambda t: [])
    sensor.push_pose(0.0, 0.0, 0.0, 0.0)
    sensor.ping(0.0, lambda t: [circle(1, 30.0, 0.0, 5.0)])
    (fields,) = sensor.last_scans
    msg = laser_scan_msg(fields)
    assert msg.header.frame_id == 'sonar_link' and len(msg.ranges) == 16
    assert math.inf in list(msg.ranges)
    # the node's core takes the message as it is
    core = SonarPerception(PerceptionParams(mount=sensor.perception.params.mount))
    core.poses.push(0.0, 0.0, 0.0, 0.0)
    assert core.on_scan_msg(msg) is not None and not core.rejected


def test_the_audit_counts_a_track_that_never_matched_a_true_obstacle_as_false():
    # the sonar sees a rock and a ghost (a body that is in the scans but not in the truth
    # the audit is given): the rock's track is a true one, the ghost's a false one
    rock, ghost = circle(1, 80.0, 10.0, 6.0), circle(2, 90.0, -40.0, 3.0)
    sensor = ScanSensor(SonarSpec(beams=256), seed=1)
    for k in range(0, 201):                       # 20 s at 10 Hz, vehicle still
        t = 0.1 * k
        sensor.push_pose(t, 0.0, 0.0, 0.0)
        if sensor.due(t):
            sensor.last_scans = sensor.source.scans(t, lambda tt: [rock, ghost])
            perceive(sensor.perception, sensor.last_scans)
            sensor.audit.observe(sensor.perception, lambda tt: [rock])
    fields = sensor.track_fields()
    assert fields['confirmed_tracks'] == 2 and fields['false_tracks'] == 1
    assert fields['false_tracks_2m'] == 1 and fields['false_tracks_10m'] == 1
    d = sorted(sensor.audit.closest_m.values())
    assert d[0] < 0.0                              # the rock's centre: inside the rock
    assert d[1] == pytest.approx(math.hypot(10.0, 50.0) - 6.0, abs=2.0)   # ghost to the rock


def test_offline_rows_count_false_tracks_with_raw_scans_only():
    here = os.path.dirname(os.path.abspath(__file__))
    sc = load_scenario(os.path.join(here, '..', 'config', 'scenarios',
                                    'scan_cluttered_field.yaml'))
    scan = run_offline(sc, 'geometric', max_time_s=60.0, sensor='scan').row
    assert scan['confirmed_tracks'] >= 1 and scan['false_tracks'] == 0
    assert scan == run_offline(sc, 'geometric', max_time_s=60.0, sensor='scan').row | {
        k: scan[k] for k in ('mean_step_us', 'p99_step_us')}   # same seed, same row
    markers = run_offline(sc, 'geometric', max_time_s=10.0, sensor='markers').row
    assert markers['false_tracks'] is None and markers['confirmed_tracks'] is None


def test_the_summary_gives_false_tracks_per_hour_of_simulated_time():
    def row(false, duration, scenario):
        return {'scenario': scenario, 'method': 'geometric', 'reached': True,
                'collision': False, 'failure': None, 'near_misses': 0, 'side_switches': 0,
                'max_abs_turn_rate': 0.1, 'path_length': 100.0, 'false_tracks': false,
                'duration': duration}

    (s,) = summarize([row(1, 1800.0, 'a'), row(0, 1800.0, 'b'), row(2, 3600.0, 'c')])
    assert s['false_tracks'] == 3 and s['false_tracks_per_hour'] == pytest.approx(1.5)
    assert 'false tracks / h' in summary_cells([s])[0]
    (m,) = summarize([row(None, 600.0, 'a')])                    # markers: no such figure
    assert m['false_tracks'] is None and m['false_tracks_per_hour'] is None
    assert 'false tracks / h' not in summary_cells([m])[0]
