"""The offline entry points: ScanSensor (beams + perception) into the guidance's tracker."""

import math

from deepc_avoidance.perception.pipeline import PerceptionParams, SonarPerception
from deepc_avoidance.ros.scan_messages import laser_scan_msg
from deepc_avoidance.sim.scan_sensor import ScanSensor
from deepc_avoidance.sim.scenario import SonarMount, SonarSpec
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
