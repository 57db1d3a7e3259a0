"""The report steps of make results (evaluation/make_results.py), on the committed results."""

import os

from deepc_avoidance.evaluation import make_results, report
from deepc_avoidance.sim.scenario import load_scenario

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')


def test_axis_scenarios_offset_the_vehicle_from_the_symmetry_axis(tmp_path):
    base = os.path.join(ROOT, 'config', 'scenarios', 'symmetric_axis.yaml')
    written = make_results.write_axis_scenarios(base, str(tmp_path))
    assert [os.path.basename(p) for p in written] == [
        f'axis_{off:05.1f}.yaml' for off in make_results.AXIS_OFFSETS_M]
    scenarios = [load_scenario(p) for p in written]
    assert [s.vehicle.y for s in scenarios] == list(make_results.AXIS_OFFSETS_M)
    assert scenarios[3].name == 'axis_offset_2m'
    assert scenarios[0].obstacles == load_scenario(base).obstacles


def test_report_step_prints_the_results_report(capsys):
    results = os.path.join(ROOT, 'docs', 'results')
    assert make_results.main(['report', results, '1000', '0']) == 0
    assert capsys.readouterr().out == report.results_report(results, mc_seeds=1000)
    assert make_results.main(['readme', results, os.path.join(ROOT, 'README.md')]) == 0
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as f:
        assert capsys.readouterr().out == f.read()     # the committed block is current
