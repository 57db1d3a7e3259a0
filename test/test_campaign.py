"""Benchmark campaigns on Dask: LocalCluster vs in-process rows, a lost worker, resume, sweeps."""

import json
import os
import signal
import subprocess
import sys
import time

from deepc_avoidance.cli import benchmark
from deepc_avoidance.evaluation import rows_file, sweep, tables, tasks
from deepc_avoidance.sim.scenario import parse_scenario
import pytest

SEEDS = 20
MAX_TIME_S = 30.0
"""Short runs: 20 random scenarios flown for 30 simulated seconds (the first encounters)."""

FREE = parse_scenario({'name': 'free', 'vehicle': {}, 'goal': {'x': 40.0, 'y': 0.0},
                       'max_time': 60.0})


def _strip(rows):
    """Rows without the wall-clock timing fields."""
    return [{k: v for k, v in r.items() if not k.endswith('_us')} for r in rows]


def _seed_tasks(methods=('geometric',), seeds=SEEDS, max_time_s=MAX_TIME_S):
    return tasks.suite_tasks(list(range(seeds)), list(methods), max_time_s=max_time_s)


@pytest.fixture(scope='module')
def in_process_rows():
    """Return the 20-seed rows of the in-process run (Dask's synchronous scheduler)."""
    return [row for row, _ in tasks.run_tasks(_seed_tasks(), 1)]


def test_local_cluster_of_two_workers_gives_the_in_process_rows(in_process_rows):
    arrived = []
    with tasks.dask_client(2) as client:
        info = client.scheduler_info()
        assert len(info['workers']) == 2
        assert all(addr.startswith('tcp://127.0.0.1:') for addr in info['workers'])
        pids = set(client.run(os.getpid).values())
        results = tasks.run_tasks(_seed_tasks(), client=client,
                                  on_row=lambda t, r: arrived.append(t.index))
    assert os.getpid() not in pids and len(pids) == 2       # worker processes, not threads
    rows = [row for row, _ in results]
    assert len(rows) == SEEDS and sorted(arrived) == list(range(SEEDS))
    assert [r['scenario'] for r in rows] == [f'random_{s}' for s in range(SEEDS)]
    assert _strip(rows) == _strip(in_process_rows)
    assert all(r['failure'] is None or not r['failure'].startswith('error') for r in rows)


def test_a_worker_killed_mid_run_loses_no_task(in_process_rows):
    killed = []
    with tasks.dask_client(2) as client:
        pids = client.run(os.getpid)                   # worker address -> process id

        def kill_a_busy_worker(task, row):
            if killed:
                return
            busy = [w for w, keys in client.processing().items() if keys and w in pids]
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append((busy[0], len(client.processing()[busy[0]])))

        results = tasks.run_tasks(_seed_tasks(), client=client, on_row=kill_a_busy_worker)
        after = set(client.run(os.getpid).values())
    assert killed and killed[0][1] >= 1              # it was running a task when it died
    assert pids[killed[0][0]] not in after          # that process is gone (the nanny restarted)
    rows = [row for row, _ in results]
    assert not [r for r in rows if (r['failure'] or '').startswith(tasks.ENGINE_ERROR)]
    assert _strip(rows) == _strip(in_process_rows)


def _bench_args(rows_path, extra=()):
    return ['--random', '8', '--seed', '3', '--method', 'geometric', 'dipole', '--max-time',
            str(MAX_TIME_S), '--rows', str(rows_path), '--workers', '1'] + list(extra)


def test_a_killed_rows_run_resumes_to_the_rows_of_an_uninterrupted_run(tmp_path, capsys):
    whole = tmp_path / 'whole.json'
    assert benchmark.main(_bench_args(tmp_path / 'whole.jsonl', ['--json', str(whole),
                                                                 '--no-progress'])) == 0
    capsys.readouterr()
    expected = json.loads(whole.read_text())
    assert len(expected) == 16
    assert len((tmp_path / 'whole.jsonl').read_text().splitlines()) == 16

    part = tmp_path / 'part.jsonl'
    proc = subprocess.Popen([sys.executable, '-m', 'deepc_avoidance.cli.benchmark']
                            + _bench_args(part, ['--no-progress']),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and proc.poll() is None:
        if part.exists() and part.read_bytes().count(b'\n') >= 5:
            break
        time.sleep(0.02)
    assert proc.poll() is None, 'the run ended before it could be killed'
    proc.kill()
    proc.wait()
    lines = part.read_bytes().count(b'\n')
    assert 5 <= lines < 16
    with open(part, 'ab') as f:                      # a write cut by the kill: a torn line
        f.write(b'{"scenario": "random_9", "meth')
    resumed = tmp_path / 'resumed.json'
    assert benchmark.main(_bench_args(part, ['--json', str(resumed), '--resume'])) == 0
    err = capsys.readouterr().err
    assert f'{lines}/16' in err                      # the bar starts at the rows already done
    assert _strip(json.loads(resumed.read_text())) == _strip(expected)
    text = part.read_text()
    assert text.endswith('\n') and len(text.splitlines()) == 16     # nothing run twice
    assert _strip(rows_file.rows_of(str(part))) != []
    # Resuming a finished campaign runs nothing and gives the same rows again.
    again = tmp_path / 'again.json'
    assert benchmark.main(_bench_args(part, ['--json', str(again), '--resume',
                                             '--no-progress'])) == 0
    assert json.loads(again.read_text()) == json.loads(resumed.read_text())


def test_rows_file_refuses_an_existing_campaign_and_a_bad_line(tmp_path, capsys):
    path = tmp_path / 'rows.jsonl'
    path.write_text('{"scenario": "x"}\n')
    code = benchmark.main(_bench_args(path, ['--no-progress']))
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1 and '--resume' in err
    code = benchmark.main(_bench_args(path, ['--no-progress', '--resume']))
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1 and 'line 1' in err
    assert path.read_text() == '{"scenario": "x"}\n'          # left as it was


def test_rows_file_writes_whole_lines_with_the_task_identity(tmp_path):
    path = str(tmp_path / 'r.jsonl')
    task = tasks.Task(0, FREE, 'geometric', params=(('safety_factor', 3.0),))
    _, row, _ = tasks.run_task(task)
    with rows_file.RowsFile(path, resume=False) as f:
        f.append(tasks.task_id(task), row)
    line = open(path).read()
    assert line.endswith('\n') and line.count('\n') == 1
    obj = json.loads(line)
    assert obj['task'] == {'scenario': 'free', 'seed': None, 'traps': False,
                           'method': 'geometric', 'params': {'safety_factor': 3.0},
                           'sensor': None, 'turn_rate': None, 'max_time': None}
    done, _ = rows_file.read_rows(path)
    assert done == {rows_file.key_of(tasks.task_id(task)): row}


def test_a_sweep_runs_every_combination_and_rows_carry_params(tmp_path, capsys):
    out = tmp_path / 'sweep.json'
    png = tmp_path / 'pareto.png'
    code = benchmark.main(['--scenario', os.path.join(os.path.dirname(__file__), '..', 'config',
                                                      'scenarios', 'single_circle.yaml'),
                           '--method', 'geometric', '--sweep', 'safety_factor=1.5,3',
                           '--sweep', 'side_hysteresis=0,5.8', '--json', str(out),
                           '--pareto', str(png), '--workers', '1', '--no-progress'])
    stdout = capsys.readouterr().out
    assert code == 0
    rows = json.loads(out.read_text())
    assert [r['params'] for r in rows] == [
        {'safety_factor': 1.5, 'side_hysteresis': 0.0},
        {'safety_factor': 1.5, 'side_hysteresis': 5.8},
        {'safety_factor': 3.0, 'side_hysteresis': 0.0},
        {'safety_factor': 3.0, 'side_hysteresis': 5.8}]
    # A bigger safety factor keeps the vehicle farther from the rock (zone = n L around it).
    clear = {r['params']['safety_factor']: r['min_clearance'] for r in rows}
    assert clear[3.0] > clear[1.5] + 5.0
    summary = stdout.split('summary per configuration and method')[1]
    for label in ('safety_factor=1.5 side_hysteresis=0', 'safety_factor=3 side_hysteresis=5.8'):
        assert summary.count(label) == 2                # its summary line and its Pareto line
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    entries = tables.configurations(rows)
    assert len(entries) == 4 and any(e['pareto'] for e in entries)


@pytest.mark.parametrize('spec, word', [
    ('foo=1', "'foo'"), ('safety_factor=-1', 'out of range'), ('safety_factor=x', 'float'),
    ('polygon_vertices=6', 'multiple of 4'), ('safety_factor', 'NAME='),
    ('design_turn_rate=0.001', 'exceeds'), ('method=dipole', "'method'"),
    ('safety_factor=2,2', 'twice')])
def test_a_bad_sweep_is_refused_with_one_line(spec, word, capsys):
    code = benchmark.main(['--random', '1', '--sweep', spec, '--no-progress'])
    out, err = capsys.readouterr()
    assert code == 2 and out == ''
    assert err.count('\n') == 1 and err.startswith('benchmark: error: --sweep') and word in err


def test_sweep_parameters_are_guidance_parameters_of_the_node_table():
    assert {'safety_factor', 'design_turn_rate', 'side_hysteresis'} <= set(
        sweep.SWEEP_PARAMETERS)
    assert 'method' not in sweep.SWEEP_PARAMETERS
    assert sweep.parse_sweep([]) == [{}]
    assert sweep.parse_sweep(['polygon_vertices=8,16']) == [{'polygon_vertices': 8},
                                                            {'polygon_vertices': 16}]


def test_an_unreachable_scheduler_is_one_line(capsys, monkeypatch):
    monkeypatch.setattr(tasks, 'SCHEDULER_TIMEOUT_S', 2.0)
    code = benchmark.main(['--random', '1', '--scheduler', 'tcp://127.0.0.1:9',
                           '--no-progress'])
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1 and 'Dask scheduler' in err
