"""Exact point-to-ellipse signed distance against a dense sampling of the boundary."""

import math

from deepc_avoidance.sim.collision import closest_point, closest_point_local, \
    obstacle_signed_distance, signed_distance
from deepc_avoidance.types import Obstacle
import numpy as np
import pytest


def _dense_distance(a, b, cx, cy, yaw, px, py, n=200001):
    th = np.linspace(0.0, 2.0 * np.pi, n)
    c, s = math.cos(yaw), math.sin(yaw)
    bx = cx + c * a * np.cos(th) - s * b * np.sin(th)
    by = cy + s * a * np.cos(th) + c * b * np.sin(th)
    return float(np.min(np.hypot(bx - px, by - py)))


def test_signed_distance_matches_dense_sampling_inside_and_outside():
    rng = np.random.default_rng(7)
    for k in range(60):
        a, b = rng.uniform(0.5, 40.0, 2)
        cx, cy = rng.uniform(-50.0, 50.0, 2)
        yaw = rng.uniform(-4.0, 4.0)
        if k % 2:
            px, py = rng.uniform(-120.0, 120.0, 2)
        else:   # inside, near the centre and close to the major axis (the hard cases)
            c, s = math.cos(yaw), math.sin(yaw)
            u, w = rng.uniform(-0.95, 0.95) * a, rng.uniform(-0.3, 0.3) * b
            px, py = cx + c * u - s * w, cy + s * u + c * w
        d = signed_distance(a, b, cx, cy, yaw, px, py)
        dense = _dense_distance(a, b, cx, cy, yaw, px, py)
        inside = ((math.cos(yaw) * (px - cx) + math.sin(yaw) * (py - cy)) / a) ** 2 + \
            ((-math.sin(yaw) * (px - cx) + math.cos(yaw) * (py - cy)) / b) ** 2 < 1.0
        assert abs(d) == pytest.approx(dense, abs=1e-4)
        assert (d < 0.0) == inside


def test_closest_point_lies_on_the_boundary_and_on_the_normal():
    a, b, cx, cy, yaw = 30.0, 10.0, 5.0, -3.0, 0.6
    for px, py in ((60.0, 20.0), (5.0, -3.0), (10.0, 0.0), (-40.0, -40.0)):
        qx, qy, d = closest_point(a, b, cx, cy, yaw, px, py)
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * (qx - cx) + s * (qy - cy), -s * (qx - cx) + c * (qy - cy)
        assert (lx / a) ** 2 + (ly / b) ** 2 == pytest.approx(1.0, abs=1e-9)
        assert math.hypot(px - qx, py - qy) == pytest.approx(abs(d), abs=1e-9)


def test_centre_of_an_ellipse_is_minus_b_and_circle_is_closed_form():
    assert signed_distance(30.0, 10.0, 0.0, 0.0, 0.3, 0.0, 0.0) == pytest.approx(-10.0)
    assert signed_distance(10.0, 30.0, 0.0, 0.0, 0.3, 0.0, 0.0) == pytest.approx(-10.0)
    circle = Obstacle.circle('1', 100.0, 0.0, 12.0)
    assert obstacle_signed_distance(circle, 0.0, 0.0) == pytest.approx(88.0)
    assert obstacle_signed_distance(circle, 100.0, 2.0) == pytest.approx(-10.0)


@pytest.mark.parametrize('a, b, px, py', [
    (24.615, 9.404, 1.4208655631777726e-14, 2.499937481820828e-16),   # Monte Carlo seed 0
    (12.0, 12.0, 1e-15, 3e-15), (30.0, 10.0, 1e-300, 1e-300), (10.0, 30.0, 2e-16, 1e-16)])
def test_a_point_at_the_centre_to_rounding_is_minus_b_without_error(a, b, px, py):
    # The audit of the obstacle velocities compares the obstacle list's centres with the true
    # bodies: at an ellipse's centre to rounding, Eberly's root rounded to -1 and divided by
    # zero (random seed 0's exact list: a centre 1.4e-14 m off in the body's frame).
    qx, qy, inside = closest_point_local(a, b, px, py)
    assert inside and math.hypot(qx - px, qy - py) == pytest.approx(min(a, b))
    assert (qx / a) ** 2 + (qy / b) ** 2 == pytest.approx(1.0)
