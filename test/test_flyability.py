"""Flyability measured where saturation cannot hide it (issue 18): the row fields, the defect."""

import os

from deepc_avoidance.evaluation.tasks import with_turn_rate
from deepc_avoidance.sim.metrics import flyability
from deepc_avoidance.sim.runner import run_offline
from deepc_avoidance.sim.scenario import load_scenario
from deepc_avoidance.types import GuidanceParams
import pytest

SCENARIOS = os.path.join(os.path.dirname(__file__), '..', 'config', 'scenarios')


@pytest.mark.xfail(strict=True, reason=(
    'known defect (issue 18): the course is the direction of G, so a cross current carries the '
    'track across the tangent into the zone inner ring, where r is not bounded (measured '
    '0.335 rad/s). A drift-corrected course fixed this scenario (0.060) but made Monte Carlo '
    'seed 612 collide (-0.001 m) and was taken back'))
def test_cross_current_rock_and_ellipse_stay_within_the_design_rate():
    s = with_turn_rate(load_scenario(os.path.join(SCENARIOS, 'cross_current_rock_ellipse.yaml')),
                       0.5)                               # saturation hides nothing
    row = run_offline(s, 'geometric').row
    assert row['reached'] and not row['collision']
    assert row['max_abs_turn_rate'] <= GuidanceParams().design_turn_rate_radps + 1e-9


def test_flyability_fields_count_only_the_ticks_outside():
    f = flyability([0.05, 0.3, -0.08], [False, True, False], [0.0, 0.1, 0.7], [0.02, -0.09])
    assert f['max_abs_turn_rate_outside'] == pytest.approx(0.08)
    assert f['max_abs_yaw_rate'] == pytest.approx(0.09)
    assert f['max_course_step'] == pytest.approx(0.6)
    assert flyability([], [], [], [])['max_abs_turn_rate_outside'] == 0.0


def test_the_row_carries_the_flyability_fields_of_the_run():
    s = with_turn_rate(load_scenario(os.path.join(SCENARIOS, 'single_circle.yaml')), 0.5)
    result = run_offline(s, 'geometric')
    row = result.row
    inside = [abs(r) for r, i in zip(result.turn_rate_radps, result.inside_zone) if not i]
    assert row['max_abs_turn_rate_outside'] == pytest.approx(max(inside))
    assert row['max_abs_turn_rate_outside'] <= GuidanceParams().design_turn_rate_radps + 1e-9
    assert row['max_abs_yaw_rate'] == pytest.approx(max(abs(r) for r in result.r_radps))
    assert 0.0 <= row['max_course_step'] < 3.2
