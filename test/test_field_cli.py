"""Tests of the ``field`` command (gradient-line pictures of scenario files)."""

import glob
import os

from deepc_avoidance.cli import field
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIOS = sorted(glob.glob(os.path.join(HERE, '..', 'config', 'scenarios', '*.yaml')))


def test_scenario_library_exists_with_the_paper_cases():
    names = {os.path.splitext(os.path.basename(p))[0] for p in SCENARIOS}
    assert {'single_circle', 'single_ellipse', 'crossing_mover', 'two_overlapping'} <= names


@pytest.mark.parametrize('name', ['single_circle', 'single_ellipse', 'head_on_mover',
                                  'three_overlapping'])
def test_field_draws_a_png(tmp_path, name, capsys):
    out = tmp_path / f'{name}.png'
    scenario = os.path.join(HERE, '..', 'config', 'scenarios', f'{name}.yaml')
    assert field.main(['--scenario', scenario, '--out', str(out), '--grid', '60']) == 0
    with open(out, 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'
    assert os.path.getsize(out) > 10_000
    assert 'wrote' in capsys.readouterr().out


def test_field_all_methods_side_by_side(tmp_path):
    out = tmp_path / 'all.png'
    args = ['--scenario', SCENARIOS[0], '--method', 'geometric', 'geometric_2005', 'dipole',
            '--method', 'apf', '--out', str(out), '--grid', '40']
    assert field.main(args) == 0 and out.exists()


@pytest.mark.parametrize('args, message', [
    (['--scenario', 'missing.yaml'], 'cannot read scenario'),
    (['--scenario', SCENARIOS[0], '--grid', '5'], '--grid'),
])
def test_field_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / 'x.png'
    assert field.main(args + ['--out', str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists() and os.listdir(tmp_path) == []


def test_field_rejects_non_png_output(tmp_path, capsys):
    assert field.main(['--scenario', SCENARIOS[0], '--out', str(tmp_path / 'x.jpg')]) == 2
    assert '.png' in capsys.readouterr().err
