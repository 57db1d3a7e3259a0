"""Sonar model: field of view, range, any-part visibility, dropout statistics, frames, rate."""

import math

from deepc_avoidance.sim.scenario import ObstacleSpec, SonarSpec
from deepc_avoidance.sim.sonar import marker_fields, nearest_distance_in_fov, Sonar
import numpy as np
import pytest


def _circle(oid, x, y, r):
    return ObstacleSpec(oid, x, y, r, r)


def test_field_of_view_and_range_of_point_like_obstacles():
    sonar = Sonar(SonarSpec(range_m=100.0, fov_deg=120.0))
    # vehicle at the origin heading north (yaw = pi/2); small obstacles
    yaw = math.pi / 2.0
    assert sonar.visible(_circle(1, 0.0, 50.0, 0.1), 0.0, 0.0, yaw)          # dead ahead
    assert sonar.visible(_circle(2, -50.0 * math.sin(math.radians(55)),
                                 50.0 * math.cos(math.radians(55)), 0.1), 0.0, 0.0, yaw)
    assert not sonar.visible(_circle(3, -50.0 * math.sin(math.radians(65)),
                                     50.0 * math.cos(math.radians(65)), 0.1), 0.0, 0.0, yaw)
    assert not sonar.visible(_circle(4, 0.0, -50.0, 0.1), 0.0, 0.0, yaw)     # behind
    assert sonar.visible(_circle(5, 0.0, 99.5, 0.1), 0.0, 0.0, yaw)
    assert not sonar.visible(_circle(6, 0.0, 100.5, 0.1), 0.0, 0.0, yaw)     # out of range


def test_an_obstacle_counts_as_seen_when_any_part_is_in_range_and_view():
    sonar = Sonar(SonarSpec(range_m=100.0, fov_deg=60.0))
    # centre 45 deg off the heading (outside the +-30 deg view), but the rock reaches into it
    big = _circle(1, 50.0, 50.0, 30.0)
    assert sonar.visible(big, 0.0, 0.0, 0.0)
    # nearest visible part: the point where the +30 deg edge ray enters the circle
    t = nearest_distance_in_fov(big, 0.0, 0.0, 0.0, math.radians(60.0))
    ex, ey = t * math.cos(math.radians(30.0)), t * math.sin(math.radians(30.0))
    assert math.hypot(ex - 50.0, ey - 50.0) == pytest.approx(30.0, abs=1e-9)
    # a long ellipse: centre out of range (130 m ahead), one end within 100 m
    long_one = ObstacleSpec(2, 130.0, 0.0, 40.0, 5.0, 0.0)
    assert sonar.visible(long_one, 0.0, 0.0, 0.0)
    assert nearest_distance_in_fov(long_one, 0.0, 0.0, 0.0, math.radians(60.0)) == \
        pytest.approx(90.0)
    # same ellipse turned across the line of sight: 125 m away, not seen
    assert not sonar.visible(ObstacleSpec(3, 130.0, 0.0, 40.0, 5.0, math.pi / 2.0),
                             0.0, 0.0, 0.0)
    # the vehicle inside an obstacle sees it
    assert sonar.visible(_circle(4, 0.0, 0.0, 10.0), 0.0, 0.0, 2.0)


def test_wide_field_of_view_above_180_degrees():
    sonar = Sonar(SonarSpec(range_m=100.0, fov_deg=300.0))
    assert sonar.visible(_circle(1, -50.0, 40.0, 1.0), 0.0, 0.0, 0.0)   # 141 deg off: seen
    assert not sonar.visible(_circle(3, -50.0, 20.0, 1.0), 0.0, 0.0, 0.0)  # 158 deg: blind
    assert not sonar.visible(_circle(2, -50.0, 0.0, 1.0), 0.0, 0.0, 0.0)  # 180 deg: blind


def test_dropout_statistics_with_a_fixed_seed():
    sonar = Sonar(SonarSpec(range_m=200.0, fov_deg=120.0, dropout=0.3), seed=42)
    obstacles = [_circle(i, 100.0, 10.0 * (i - 5), 1.0) for i in range(10)]
    delivered = 0
    pings = 2000
    for k in range(pings):
        delivered += len(sonar.ping(k * 0.5, obstacles, 0.0, 0.0, 0.0))
    rate = delivered / (pings * len(obstacles))
    # binomial: n = 20000, sd of the rate = sqrt(0.7 * 0.3 / n) = 0.0032
    assert rate == pytest.approx(0.7, abs=0.015)
    again = Sonar(SonarSpec(range_m=200.0, fov_deg=120.0, dropout=0.3), seed=42)
    assert sum(len(again.ping(k * 0.5, obstacles, 0.0, 0.0, 0.0)) for k in range(pings)) == \
        delivered


def test_noise_identity_and_body_frame():
    spec = SonarSpec(range_m=200.0, fov_deg=120.0, noise_std_m=2.0)
    sonar = Sonar(spec, seed=1)
    rock = ObstacleSpec(7, 100.0, 50.0, 12.0, 6.0, 0.4)
    xs = []
    for k in range(500):
        (det,) = sonar.ping(k * 0.5, [rock], 10.0, 20.0, 0.3)
        assert det.key == 'sonar/7' and det.ns == 'sonar' and det.marker_id == 7
        xs.append((det.x_m, det.y_m))
    xs = np.array(xs)
    assert np.mean(xs, axis=0) == pytest.approx([100.0, 50.0], abs=0.3)
    assert np.std(xs, axis=0) == pytest.approx([2.0, 2.0], rel=0.15)
    exact = Sonar(SonarSpec(range_m=200.0), seed=1)
    (body,) = exact.ping(0.0, [rock], 10.0, 20.0, 0.3, frame='body')
    c, s = math.cos(0.3), math.sin(0.3)
    assert body.frame == 'body'
    assert body.x_m == pytest.approx(c * 90.0 + s * 30.0)
    assert body.y_m == pytest.approx(-s * 90.0 + c * 30.0)
    assert body.yaw_rad == pytest.approx(0.1)
    fields = marker_fields(body, 'base_link')
    assert fields['scale'][:2] == (24.0, 12.0) and fields['type'] == 3
    assert fields['orientation'][3] == pytest.approx(math.cos(0.05))


def test_ping_rate():
    sonar = Sonar(SonarSpec(rate_hz=2.0))
    pings = 0
    for k in range(201):            # 0 .. 10 s at 20 Hz
        t = k * 0.05
        if sonar.due(t):
            sonar.ping(t, [], 0.0, 0.0, 0.0)
            pings += 1
    assert pings == 21


def test_deleteall_list_style_publishes_deleteall_then_the_complete_list():
    """Same detections as ADD-only; out-of-view obstacles re-sent unchanged until memory."""
    add_spec = SonarSpec(range_m=200.0, fov_deg=120.0, noise_std_m=1.0, dropout=0.3,
                         memory_s=3.0)
    full_spec = SonarSpec(range_m=200.0, fov_deg=120.0, noise_std_m=1.0, dropout=0.3,
                          list_style='deleteall', memory_s=3.0)
    add_only, full = Sonar(add_spec, seed=5), Sonar(full_spec, seed=5)
    ahead = [_circle(1, 100.0, 0.0, 5.0), _circle(2, 120.0, 40.0, 5.0)]
    latest = {}
    for k in range(40):
        t = k * 0.5
        # the vehicle turns away (yaw pi) from t = 10 s: nothing is in view afterwards
        yaw = 0.0 if t < 10.0 else math.pi
        fresh = add_only.ping(t, ahead, 0.0, 0.0, yaw, frame='body')
        listed = full.ping(t, ahead, 0.0, 0.0, yaw, frame='body')
        assert listed[0].action == 'deleteall'
        assert listed[1:1 + len(fresh)] == fresh          # identical detections, same order
        for det in fresh:
            latest[det.marker_id] = (t, det)
        resent = listed[1 + len(fresh):]
        for det in resent:
            seen_t, _ = latest[det.marker_id]
            assert det.frame == 'world' and det.stamp_s == seen_t and det.action == 'add'
            assert 0.0 < t - seen_t <= 3.0
        expected = {oid for oid, (seen_t, _) in latest.items()
                    if t - seen_t <= 3.0} - {d.marker_id for d in fresh}
        assert {d.marker_id for d in resent} == expected
    assert len(listed) == 1                                # memory ran out: DELETEALL alone
    fields = marker_fields(listed[0], 'map')
    assert fields['action'] == 3
