"""The parameter tables (deepc_avoidance.params): defaults, targets, rules, scenario mapping."""

from dataclasses import fields, replace
import math
from pathlib import Path

from deepc_avoidance import params as P
from deepc_avoidance.guidance import validate_params
from deepc_avoidance.sim.scenario import load_scenario
from deepc_avoidance.types import GuidanceParams, METHODS
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = ROOT / 'config' / 'guidance.yaml'


def test_parameters_file_lists_every_parameter_with_its_default():
    values = yaml.safe_load(PARAMS_FILE.read_text())['/**']['ros__parameters']
    assert set(values) == {p.name for p in P.GUIDANCE_NODE}
    for p in P.GUIDANCE_NODE:
        assert values[p.name] == p.default and type(values[p.name]) is type(p.default), p.name


def test_every_target_names_a_field_and_the_defaults_are_the_dataclass_defaults():
    session = {f.name for f in fields(P.SessionParams)}
    guidance = {f.name for f in fields(GuidanceParams)}
    built = P.session_params(P.defaults(P.GUIDANCE_NODE))
    for p in P.GUIDANCE_NODE:
        if p.target is None:
            continue
        owner, attr = p.target.split('.')
        assert attr in (session if owner == 'session' else guidance), p.name
        value = getattr(built if owner == 'session' else built.guidance, attr)
        assert value == p.default, p.name
    assert built == P.SessionParams()     # the node's defaults are the library's defaults
    assert 'markers_rate_hz' not in P.SETPOINT_PARAMETERS


def test_session_params_applies_names_and_refuses_wrong_types():
    sp = P.session_params({'rate_hz': 5, 'method': 'dipole', 'polygon_vertices': 8})
    assert sp.rate_hz == 5.0 and type(sp.rate_hz) is float
    assert sp.guidance.method == 'dipole' and sp.guidance.polygon_vertices == 8
    with pytest.raises(TypeError, match='parameter rate_hz must be float'):
        P.session_params({'rate_hz': 'fast'})
    with pytest.raises(TypeError, match='polygon_vertices must be int'):
        P.session_params({'polygon_vertices': 8.0})
    with pytest.raises(KeyError):
        P.session_params({'no_such_parameter': 1.0})


def test_usage_lists_every_parameter_with_default_unit_and_range():
    text = P.usage('header', P.GUIDANCE_NODE)
    lines = text.splitlines()
    assert lines[0] == 'header' and len(lines) == 1 + len(P.GUIDANCE_NODE)
    assert '  rate_hz (default 10.0 Hz) [0.1 .. 100]: fixed guidance rate' in lines


def test_scenario_values_set_what_the_scenario_vehicle_says():
    sc = load_scenario(str(ROOT / 'config' / 'scenarios' / 'paper_course.yaml'))
    values = P.scenario_values(sc)
    assert list(values) == ['vehicle_length', 'cruise_speed', 'max_turn_rate', 'heading_gain',
                            'goal_tolerance']
    sp = P.scenario_session_params(sc, 'apf', rate_hz=20.0)
    assert sp.guidance.method == 'apf' and sp.rate_hz == 20.0
    assert sp.guidance.vehicle_length_m == sc.vehicle.length
    assert sp.guidance.max_turn_rate_radps == sc.vehicle.max_turn_rate
    assert sp.heading_gain_per_s == sc.vehicle.heading_gain
    assert sp.goal_tolerance_m == sc.goal_tolerance


BAD_GUIDANCE = [
    {'vehicle_length_m': 0.0}, {'cruise_speed_mps': -1.0}, {'max_turn_rate_radps': float('nan')},
    {'design_turn_rate_radps': 0.0}, {'safety_factor': -0.1}, {'ring_width_m': -1.0},
    {'inner_ring_m': float('inf')}, {'d_line_max_m': -2.0}, {'side_hysteresis_m': -1.0},
    {'polygon_vertices': 6}, {'polygon_vertices': 0}, {'apf_influence_m': 0.0},
]


@pytest.mark.parametrize('change', BAD_GUIDANCE)
def test_problems_reports_every_guidance_params_that_validate_params_refuses(change):
    g = replace(GuidanceParams(), **change)
    with pytest.raises(ValueError) as refused:
        validate_params(g)
    problems = P.SessionParams(guidance=g).problems(METHODS)
    assert problems and str(refused.value) in problems


def test_validate_params_and_problems_agree_on_the_curvature_rule():
    # geometric shapes every zone to cruise / min(design, max) turn rate: 2 km is a typo, and
    # the core refuses it with the same text the node's parameter check gives.
    g = replace(GuidanceParams(), cruise_speed_mps=20.0, design_turn_rate_radps=0.01)
    with pytest.raises(ValueError, match='exceeds 1000 m') as err:
        validate_params(g)
    assert P.SessionParams(guidance=g).problems() == [str(err.value)]
    validate_params(replace(g, design_turn_rate_radps=0.02))       # exactly 1000 m: accepted


def test_problems_of_single_values_and_of_the_method():
    assert P.SessionParams(guidance=GuidanceParams(method='apf')).problems(('geometric',))
    assert P.SessionParams(guidance=GuidanceParams(cruise_speed_mps=50.0,
                                                   design_turn_rate_radps=0.01)).problems()
    assert P.SessionParams(goal_tolerance_m=math.nan).problems()
    assert P.SessionParams(guidance=GuidanceParams(polygon_vertices=6)).problems()
    assert P.SessionParams(world_frame='map', base_frame='/map').problems() == [
        "world_frame and base_frame must differ (both 'map')"]
    assert P.SessionParams().problems() == []
