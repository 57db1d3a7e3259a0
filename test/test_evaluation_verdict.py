"""Verdicts on a run (evaluation/verdict.py), shared by benchmark and closed_loop."""

from deepc_avoidance.evaluation.verdict import as_expected, expectation_problems
from deepc_avoidance.sim.scenario import parse_scenario


def _scenario(**expect):
    doc = {'name': 's', 'vehicle': {}, 'goal': {'x': 100.0, 'y': 0.0}, 'max_time': 50.0}
    if expect:
        doc['expect'] = expect
    return parse_scenario(doc)


def test_default_expectation_is_goal_reached_without_collision():
    s = _scenario()
    assert as_expected({'reached': True, 'collision': False}, s)
    assert expectation_problems({'reached': False, 'collision': False}, s) == [
        'goal not reached within 50 s']
    problems = expectation_problems({'reached': True, 'collision': True,
                                     'min_clearance': 1.25}, s)
    assert problems == ['collision (min_clearance 1.25 m < 2.9 m)']


def test_a_scenario_may_not_require_the_goal():
    s = _scenario(reached=False)
    assert as_expected({'reached': False, 'collision': False}, s)
    assert not as_expected({'reached': False, 'collision': True, 'min_clearance': 0.0}, s)
