"""Flyable by construction under current (issue 18): the drift-corrected course, the radius."""

import math
import os

from deepc_avoidance.evaluation.tasks import with_turn_rate
from deepc_avoidance.geometry.zones import flyable_radius_m
from deepc_avoidance.guidance import Guidance
from deepc_avoidance.sim.metrics import flyability
from deepc_avoidance.sim.runner import run_offline
from deepc_avoidance.sim.scenario import load_scenario
from deepc_avoidance.types import GuidanceParams, VehicleState
import numpy as np
import pytest

SCENARIOS = os.path.join(os.path.dirname(__file__), '..', 'config', 'scenarios')


@pytest.mark.parametrize('current', [(0.0, 0.5), (-0.4, 0.3), (0.5, 0.0), (-0.5, 0.0)])
def test_the_course_holds_the_track_over_ground_on_g(current):
    # Free water, goal due east: G = (1, 0). The heading psi must make the water velocity
    # v (cos psi, sin psi) plus the current point along G: v sin psi + c_y = 0, i.e.
    # psi = -asin(c_y / v), and the track speed v cos psi + c_x > 0.
    g = Guidance(GuidanceParams())
    g.set_world([], current)
    out = g.step(VehicleState(0.0, 0.0, 0.0, 2.0, 0.0), (500.0, 0.0))
    assert out.gradient_xy == pytest.approx((1.0, 0.0))
    psi = out.course_rad
    assert psi == pytest.approx(-math.asin(current[1] / 2.0), abs=1e-12)
    ground = (2.0 * math.cos(psi) + current[0], 2.0 * math.sin(psi) + current[1])
    assert ground[1] == pytest.approx(0.0, abs=1e-12) and ground[0] > 0.0


@pytest.mark.parametrize('method', ['geometric_2005', 'dipole'])
def test_the_published_methods_keep_the_course_of_g(method):
    g = Guidance(GuidanceParams(method=method))
    g.set_world([], (0.0, 0.5))
    out = g.step(VehicleState(0.0, 0.0, 0.0, 2.0, 0.0), (500.0, 0.0))
    assert out.course_rad == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('c', [0.0, 0.1, 0.3, 0.5])
def test_the_flyable_radius_grows_with_the_current_as_derived(c):
    # rho >= (v + |c|)^2 / (v r_design): the worst case of |v_g| d psi / d gamma, current along
    # the track (docs/METHOD.md, "Flyable in a current").
    p = GuidanceParams()
    v, r = p.cruise_speed_mps, p.design_turn_rate_radps
    assert flyable_radius_m(p, (c * 0.6, -c * 0.8)) == pytest.approx((v + c) ** 2 / (v * r))


def test_the_drift_rate_bound_is_the_worst_case_over_directions():
    # |v_g| d psi / d gamma over every direction gamma of the track, current c fixed: the
    # maximum is (v + c)^2 / v, reached with the current along the track.
    v, c = 2.0, 0.5
    gamma = np.linspace(-math.pi, math.pi, 20001)
    s = (c / v) * np.sin(-gamma)                         # current along +x: G x c / v
    psi = gamma - np.arcsin(s)
    dpsi = np.gradient(np.unwrap(psi), gamma)
    v_g = v * np.cos(psi - gamma) + c * np.cos(gamma)
    assert float(np.max(v_g * dpsi)) == pytest.approx((v + c) ** 2 / v, rel=1e-4)


def test_cross_current_rock_and_ellipse_stay_within_the_design_rate():
    s = with_turn_rate(load_scenario(os.path.join(SCENARIOS, 'cross_current_rock_ellipse.yaml')),
                       0.5)                               # saturation hides nothing
    result = run_offline(s, 'geometric')
    row = result.row
    assert row['reached'] and not row['collision']
    design = GuidanceParams().design_turn_rate_radps
    assert row['max_abs_turn_rate_outside'] <= design + 1e-9
    assert row['max_abs_turn_rate'] <= design + 1e-9     # measured 0.060 (inside: 0.039 out)
    dipole = run_offline(s, 'dipole').row
    assert row['path_length'] < dipole['path_length']


def test_flyability_fields_count_only_the_ticks_outside():
    f = flyability([0.05, 0.3, -0.08], [False, True, False], [0.0, 0.1, 0.7], [0.02, -0.09])
    assert f['max_abs_turn_rate_outside'] == pytest.approx(0.08)
    assert f['max_abs_yaw_rate'] == pytest.approx(0.09)
    assert f['max_course_step'] == pytest.approx(0.6)
    assert flyability([], [], [], [])['max_abs_turn_rate_outside'] == 0.0
