"""Tests of the benchmark CLI (deepc_avoidance.cli.benchmark), offline, no DDS."""

import json
import math
import os

from deepc_avoidance import types
from deepc_avoidance.cli import benchmark
from deepc_avoidance.evaluation import perf, tasks
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIOS = os.path.join(HERE, '..', 'config', 'scenarios')
FILES = [os.path.join(SCENARIOS, 'single_circle.yaml'),
         os.path.join(SCENARIOS, 'symmetric_axis.yaml')]
RANDOM_N = 20


def _run(args, capsys):
    code = benchmark.main(list(args) + ['--no-progress'])
    out, err = capsys.readouterr()
    return code, out, err


def _check_schema(row):
    for key in tasks.CONTRACT_FIELDS + tasks.EXTRA_FIELDS:
        assert key in row, key
    assert isinstance(row['scenario'], str) and row['method'] in types.BENCHMARK_METHODS
    assert isinstance(row['reached'], bool) and isinstance(row['collision'], bool)
    assert isinstance(row['steps'], int) and row['steps'] > 0
    for key in ('min_clearance', 'path_length', 'max_abs_turn_rate', 'mean_abs_turn_rate',
                'mean_step_us', 'p99_step_us', 'chatter_per_min', 'duration'):
        assert isinstance(row[key], float) and math.isfinite(row[key]), key
    assert row['time_to_goal'] is None if not row['reached'] else row['time_to_goal'] > 0.0
    assert isinstance(row['side_switches'], int) and isinstance(row['near_misses'], int)
    assert row['failure'] is None or isinstance(row['failure'], str)
    assert (row['failure'] is None) == (row['reached'] and not row['collision'])
    assert isinstance(row['as_expected'], bool) and isinstance(row['goal_required'], bool)
    assert 0.0 <= row['max_abs_turn_rate'] <= row['max_turn_rate'] + 1e-9
    assert row['mean_abs_turn_rate'] <= row['max_abs_turn_rate'] + 1e-12
    assert row['path_length'] > 0.0


def _strip(row):
    return {k: v for k, v in row.items() if k not in tasks.TIMING_FIELDS}


@pytest.fixture(scope='module')
def random_rows(tmp_path_factory):
    path = tmp_path_factory.mktemp('bench') / 'random.json'
    code = benchmark.main(['--random', str(RANDOM_N), '--seed', '0', '--method', 'geometric',
                           '--json', str(path), '--no-progress', '--workers', '2'])
    assert code == 0
    return json.loads(path.read_text())


def test_two_scenario_files_all_rows_and_schema(tmp_path, capsys):
    path = tmp_path / 'out' / 'rows.json'
    md = tmp_path / 'rows.md'
    png = tmp_path / 'plots' / 'p.png'
    code, out, _ = _run(['--scenario', FILES[0], '--scenario', FILES[1],
                         '--method', 'geometric', 'dipole', '--method', 'geometric_2005',
                         '--json', str(path), '--markdown', str(md), '--plot', str(png)],
                        capsys)
    assert code == 0
    assert sorted(os.listdir(png.parent)) == [
        'p_single_circle.png', 'p_single_circle_turn_rate.png', 'p_symmetric_axis.png',
        'p_symmetric_axis_turn_rate.png']
    assert all((png.parent / f).read_bytes()[:4] == b'\x89PNG' for f in os.listdir(png.parent))
    rows = json.loads(path.read_text())
    assert [(r['scenario'], r['method']) for r in rows] == [
        (s, m) for s in ('single_circle', 'symmetric_axis')
        for m in ('geometric', 'dipole', 'geometric_2005')]
    for r in rows:
        _check_schema(r)
        assert r['seed'] is None and r['max_turn_rate'] == 0.1
    geo = {r['scenario']: r for r in rows if r['method'] == 'geometric'}
    assert all(r['reached'] and not r['collision'] for r in geo.values())
    assert geo['symmetric_axis']['side_switches'] == 0
    assert 'symmetric_axis' in out and 'summary per method' in out
    assert md.read_text().startswith('| scenario |')
    assert not [f for f in os.listdir(path.parent) if f.startswith('.')]   # no temp files


def test_random_suite_schema_and_geometric_collision_free(random_rows):
    assert [r['scenario'] for r in random_rows] == [f'random_{i}' for i in range(RANDOM_N)]
    assert [r['seed'] for r in random_rows] == list(range(RANDOM_N))
    for r in random_rows:
        _check_schema(r)
        assert not r['collision'], (r['scenario'], r['failure'])


def test_identical_seeds_give_identical_rows(random_rows, tmp_path, capsys):
    path = tmp_path / 'again.json'
    code, _, _ = _run(['--random', '3', '--seed', '4', '--method', 'geometric',
                       '--json', str(path), '--workers', '1'], capsys)
    assert code == 0
    again = json.loads(path.read_text())
    assert [_strip(r) for r in again] == [_strip(r) for r in random_rows[4:7]]


def test_vehicle_turn_rate_override(tmp_path, capsys):
    path = tmp_path / 'fast.json'
    code, _, _ = _run(['--scenario', FILES[1], '--method', 'dipole', '--vehicle-turn-rate',
                       '0.5', '--json', str(path)], capsys)
    assert code == 0
    (row,) = json.loads(path.read_text())
    assert row['max_turn_rate'] == 0.5
    # on the symmetry axis the dipole asks for more than the default limit of 0.1 rad/s
    assert 0.1 < row['max_abs_turn_rate'] <= 0.5


def test_failure_reason_for_an_unreachable_run(tmp_path, capsys):
    path = tmp_path / 'short.json'
    code, out, _ = _run(['--scenario', FILES[0], '--method', 'geometric', '--max-time', '20',
                         '--json', str(path)], capsys)
    assert code == 0
    (row,) = json.loads(path.read_text())
    assert not row['reached'] and row['failure'].startswith('goal not reached')
    assert row['as_expected'] is False
    assert 'failures: 1' in out


@pytest.mark.parametrize('args, words', [
    (['--method', 'nope'], 'invalid choice'),
    (['--scenario', 'does/not/exist.yaml'], 'does/not/exist.yaml'),
    (['--random', '0'], '--random'),
    (['--seed', '3'], '--seed needs --random'),
    (['--vehicle-turn-rate', '-1', '--random', '1'], '--vehicle-turn-rate'),
    (['--faults', 'lose=0.3', '--random', '1'], 'faults.odom.lose'),
    (['--faults', 'drop=1.0', '--random', '1'], 'faults.odom.drop'),
    (['--faults', 'odom.jitter=-0.2', '--random', '1'], 'faults.odom.jitter'),
    (['--faults', 'drop', '--random', '1'], 'KEY=VALUE'),
    (['--faults', 'drop=0.1', '--perf'], '--perf'),
])
def test_bad_arguments_exit_2_with_one_line(args, words, tmp_path, capsys):
    path = tmp_path / 'never.json'
    code, out, err = _run(args + ['--json', str(path)], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and words in err
    assert not path.exists()


def test_bad_scenario_file_names_the_key(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('vehicle: {}\ngoal: {x: 1.0, y: 0.0}\nwrong_key: 1\n')
    code, _, err = _run(['--scenario', str(bad)], capsys)
    assert code == 2 and 'wrong_key' in err and len(err.strip().splitlines()) == 1


def test_perf_rows(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(perf, 'PERF_OBSTACLES', (1, 10))
    monkeypatch.setattr(perf, 'PERF_STEPS', 50)
    monkeypatch.setattr(perf, 'EXTRACTION_SCANS', 20)
    path = tmp_path / 'perf.json'
    code, out, _ = _run(['--perf', '--method', 'geometric', '--scenario', FILES[0],
                         '--json', str(path)], capsys)
    assert code == 0
    rows = json.loads(path.read_text())
    assert [(r['kind'], r['obstacles']) for r in rows] == [
        ('guidance_step', 1), ('guidance_step', 10), ('sonar_extraction', 20)]
    extraction = rows.pop()
    assert extraction['beams'] == 256 and extraction['scans'] == 20
    assert 0.0 < extraction['mean_us'] <= extraction['core_mean_us']
    assert 'extraction mean [us]' in out and 'sonar_obstacles core' in out
    for r in rows:
        for key in perf.PERF_FIELDS:
            assert isinstance(r[key], (int, float)) and r[key] > 0
        # numpy's linear p99 of n = 50 samples is x48 + 0.51 (x49 - x48) (sorted, 0-based)
        # and the mean is at most (49 x48 + x49) / 50: p99 - mean >= 0.49 (x49 - x48) >= 0.
        assert r['p99_step_us'] >= r['mean_step_us'] * (1.0 - 1e-12) and r['steps'] == 50
        assert r['loop_sim_s_per_wall_s'] > 0.0
        assert r['zones'] == r['obstacles'] and r['merged_zones'] == 0   # zones kept apart
        assert 0.0 <= r['inside_zone_share'] <= 1.0
    assert 'sim s / wall s' in out


def test_faults_option_flies_the_same_run_as_the_scenario_with_those_faults(tmp_path, capsys):
    """--faults over crossing_mover == the library's crossing_mover_faults (same links, seed)."""
    path = tmp_path / 'rows.json'
    code, out, _ = _run(['--scenario', os.path.join(SCENARIOS, 'crossing_mover.yaml'),
                         os.path.join(SCENARIOS, 'crossing_mover_faults.yaml'),
                         '--method', 'geometric', '--workers', '1', '--json', str(path),
                         '--faults', 'drop=0.3,jitter=0.2,duplicate=0.05,reorder=0.05'], capsys)
    assert code == 0
    over, own = json.loads(path.read_text())
    assert (over['scenario'], own['scenario']) == ('crossing_mover', 'crossing_mover_faults')
    assert _strip(dict(over, scenario=None)) == _strip(dict(own, scenario=None))
    clean = tasks.run_task(tasks.Task(0, over_scenario(), 'geometric'))[1]
    assert clean['path_length'] != over['path_length']     # the faults changed the run


def over_scenario():
    """Return the library's crossing_mover (no faults)."""
    from deepc_avoidance.sim.scenario import load_scenario
    return load_scenario(os.path.join(SCENARIOS, 'crossing_mover.yaml'))
