"""Tests of the benchmark CLI (deepc_avoidance.cli.benchmark), offline, no DDS."""

import json
import math
import os

from deepc_avoidance.cli import benchmark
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
    for key in benchmark.CONTRACT_FIELDS + benchmark.EXTRA_FIELDS:
        assert key in row, key
    assert isinstance(row['scenario'], str) and row['method'] in benchmark.BENCHMARK_METHODS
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
    return {k: v for k, v in row.items() if k not in benchmark.TIMING_FIELDS}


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
    monkeypatch.setattr(benchmark, 'PERF_OBSTACLES', (1, 10))
    monkeypatch.setattr(benchmark, 'PERF_STEPS', 50)
    path = tmp_path / 'perf.json'
    code, out, _ = _run(['--perf', '--method', 'geometric', '--scenario', FILES[0],
                         '--json', str(path)], capsys)
    assert code == 0
    rows = json.loads(path.read_text())
    assert [r['obstacles'] for r in rows] == [1, 10]
    for r in rows:
        for key in benchmark.PERF_FIELDS:
            assert isinstance(r[key], (int, float)) and r[key] > 0
        assert r['p99_step_us'] >= r['mean_step_us'] * 0.5 and r['steps'] == 50
        assert r['loop_sim_s_per_wall_s'] > 0.0
        assert r['zones'] == r['obstacles'] and r['merged_zones'] == 0   # zones kept apart
        assert 0.0 <= r['inside_zone_share'] <= 1.0
    assert 'sim s / wall s' in out


def test_perf_obstacles_are_clear_of_start_and_goal():
    import numpy as np
    obs = benchmark.perf_obstacles(100, np.random.default_rng(1), 1000.0, [(-500.0, 0.0)])
    assert len(obs) == 100 and len({o.key for o in obs}) == 100
    assert all(math.hypot(o.x_m + 500.0, o.y_m) >= o.a_m + 40.0 for o in obs)
    margin = benchmark.PERF_ZONE_RADIUS_M
    for i, p in enumerate(obs):
        for q in obs[:i]:
            assert math.hypot(p.x_m - q.x_m, p.y_m - q.y_m) > p.a_m + q.a_m + 2 * margin
    with pytest.raises(ValueError):
        benchmark.perf_obstacles(100, np.random.default_rng(1), 100.0, [])


def test_plot_names():
    assert benchmark.plot_names('out/p.png', ['a']) == {'a': ('out/p.png',
                                                              'out/p_turn_rate.png')}
    names = benchmark.plot_names('out/p.png', ['a', 'b'])
    assert names['b'] == ('out/p_b.png', 'out/p_b_turn_rate.png')


def _row(scenario, method, path, peak, *, reached=True, collision=False, seed=None, sides=0):
    row = dict.fromkeys(benchmark.CONTRACT_FIELDS + benchmark.EXTRA_FIELDS)
    row.update(scenario=scenario, method=method, reached=reached, collision=collision,
               path_length=path, max_abs_turn_rate=peak, mean_abs_turn_rate=peak / 10,
               side_switches=sides, near_misses=0, seed=seed, max_turn_rate=0.5, steps=10,
               failure=None if reached and not collision else 'collision: test')
    return row


def _write_results(directory, paper, axis, mc):
    perf = [{'obstacles': n, 'mean_step_us': 10.0 * n, 'p99_step_us': 20.0 * n,
             'method': 'geometric', 'steps': 5, 'build_ms': 1.0, 'timed': 'x',
             'loop_sim_s_per_wall_s': 600.0} for n in (1, 10, 100, 1000)]
    for name, rows in (('paper.json', paper), ('library.json', paper), ('axis.json', axis),
                       ('montecarlo.json', mc), ('perf.json', perf)):
        (directory / name).write_text(json.dumps(rows))


def test_results_report_verdicts_follow_the_numbers(tmp_path):
    paper = [_row('a', 'geometric', 90.0, 0.08), _row('a', 'dipole', 100.0, 0.3),
             _row('c', 'geometric', 150.0, 0.08), _row('c', 'dipole', 100.0, 0.3),
             _row('b', 'geometric', 101.0, 0.2), _row('b', 'dipole', 100.0, 0.3),
             _row('a', 'geometric_2005', 95.0, 0.5), _row('b', 'geometric_2005', 99.0, 0.5)]
    axis = [_row('axis_offset_1m', 'geometric', 100.0, 0.05),
            _row('axis_offset_1m', 'dipole', 101.0, 0.25)]
    mc = [_row('random_0', 'geometric', 10.0, 0.1, seed=0),
          _row('random_1', 'geometric', 10.0, 0.1, seed=1, collision=True)]
    paper[2]['goal_required'] = paper[3]['goal_required'] = False
    _write_results(tmp_path, paper, axis, mc)
    text = benchmark.results_report(str(tmp_path), mc_seeds=2)
    assert 'longer on 2: c (1.500), b (1.010)' in text
    assert 'mean 0.955 over 2' in text
    assert 'above 0.1 rad/s on 1: b (0.200)' in text
    assert '0.6 x the dipole\'s": met' in text
    assert '1 collisions, 100.0 % reached -> **not met**' in text
    assert 'random_1 (seed 1) [geometric]: collision: test' in text
    assert 'target <= 100: met' in text and 'linear: met' in text


def test_readme_block_is_spliced_between_the_markers_and_only_there(tmp_path):
    paper = [_row('paper_course', 'geometric', 90.0, 0.08),
             _row('paper_course', 'dipole', 100.0, 0.3),
             _row('symmetric_axis', 'geometric', 50.0, 0.05, sides=0)]
    axis = [_row('axis_offset_1m', 'geometric', 100.0, 0.05),
            _row('axis_offset_1m', 'dipole', 101.0, 0.25)]
    mc = [_row('random_4', 'geometric', 10.0, 0.1, seed=4)]
    _write_results(tmp_path, paper, axis, mc)
    (tmp_path / 'revision.txt').write_text('abc1234\n')
    block = benchmark.readme_results(str(tmp_path))
    assert block.startswith(benchmark.README_BEGIN) and block.rstrip().endswith(
        benchmark.README_END)
    assert '| geometric | yes | no |' in block and '| 90.0 | 0.080 |' in block
    assert 'source revision `abc1234`' in block
    assert '`benchmark --random 1 --seed 4`' in block
    assert 'mean 0.900 (+10.0 % shorter), longer on 0' in block
    text = f'# T\n\nbefore\n{benchmark.README_BEGIN}\nold numbers\n{benchmark.README_END}\nafter\n'
    spliced = benchmark.splice_readme(text, block)
    assert 'old numbers' not in spliced
    assert spliced.startswith('# T\n\nbefore\n') and spliced.endswith('\nafter\n')
    assert benchmark.splice_readme(spliced, block) == spliced          # idempotent
    with pytest.raises(ValueError, match='results markers'):
        benchmark.splice_readme('# no markers\n', block)


def test_readme_results_block_is_what_docs_results_says():
    # The README's numbers are not typed in: they are make results' block from docs/results.
    root = os.path.join(os.path.dirname(__file__), '..')
    with open(os.path.join(root, 'README.md'), encoding='utf-8') as f:
        text = f.read()
    block = benchmark.readme_results(os.path.join(root, 'docs', 'results'))
    begin = text.index(benchmark.README_BEGIN)
    end = text.index(benchmark.README_END) + len(benchmark.README_END)
    assert text[begin:end] == block.rstrip('\n')
