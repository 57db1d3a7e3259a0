"""Tests of deepc_avoidance.replay.params: guidance_node parameters files for --params."""

from deepc_avoidance import replay as R
from deepc_avoidance.cli import replay as C
from deepc_avoidance.session import SessionParams
from replay_helpers import params_file, REPO, run_cli, straight_run, write_bag


def test_params_file_forms_and_errors(tmp_path, capsys):
    ns_file = params_file(tmp_path / 'ns.yaml', '/auv1/guidance_node', safety_factor=1.5,
                          rate_hz=5, world_frame='map', use_sim_time=True)
    values = R.parameters_from_yaml(str(ns_file))
    assert values == {'safety_factor': 1.5, 'rate_hz': 5, 'world_frame': 'map'}
    params = R.session_params(values)
    assert params.rate_hz == 5.0 and params.guidance.safety_factor == 1.5
    both = tmp_path / 'both.yaml'
    both.write_text('/**:\n  ros__parameters:\n    safety_factor: 1.0\n    rate_hz: 4.0\n'
                    'guidance_node:\n  ros__parameters:\n    safety_factor: 3.0\n')
    assert R.parameters_from_yaml(str(both)) == {'safety_factor': 3.0, 'rate_hz': 4.0}
    bag = write_bag(tmp_path / 'in', straight_run(n=10))
    cases = [
        (params_file(tmp_path / 'u.yaml', 'guidance_node', safty_factor=1.0),
         "unknown guidance_node parameter 'safty_factor'"),
        (params_file(tmp_path / 'v.yaml', 'guidance_node', rate_hz=-1.0), 'rate_hz'),
        (params_file(tmp_path / 't.yaml', 'guidance_node', method=3), 'method must be str'),
        (params_file(tmp_path / 'o.yaml', 'other_node', rate_hz=1.0), 'no "guidance_node:"'),
        (tmp_path / 'missing.yaml', 'no such file'),
    ]
    (tmp_path / 'bad.yaml').write_text('guidance_node: [\n')
    cases.append((tmp_path / 'bad.yaml', 'invalid YAML'))
    for path, reason in cases:
        rc, out, err = run_cli(capsys, bag, '--params', path)
        assert rc == C.EXIT_ERROR and reason in err, err
        assert len(err.strip().splitlines()) == 1


def test_the_nodes_own_params_file_is_understood_completely():
    """config/guidance.yaml lists every node parameter: replay must know each one (no drift)."""
    values = R.parameters_from_yaml(str(REPO / 'config' / 'guidance.yaml'))
    assert set(values) == set(R.NODE_PARAMETERS)
    assert R.session_params(values) == SessionParams()  # the file holds the node's defaults
