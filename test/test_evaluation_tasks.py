"""Benchmark tasks and the suite runner (evaluation/tasks.py)."""

import pickle

from deepc_avoidance.evaluation.tasks import (CONTRACT_FIELDS, EXTRA_FIELDS, run_task,
                                              run_tasks, suite_tasks, Task, with_turn_rate)
from deepc_avoidance.sim.scenario import parse_scenario

FREE = parse_scenario({'name': 'free', 'vehicle': {}, 'goal': {'x': 40.0, 'y': 0.0},
                       'max_time': 60.0})


def test_suite_tasks_pair_every_source_with_every_method_and_keep_the_first_paths():
    tasks = suite_tasks([FREE, 3], ['geometric', 'dipole'], turn_rate_radps=0.5, plotted=1)
    assert [(t.index, t.method, t.keep_trajectory) for t in tasks] == [
        (0, 'geometric', True), (1, 'dipole', True), (2, 'geometric', False),
        (3, 'dipole', False)]
    assert tasks[2].source == 3 and all(t.turn_rate_radps == 0.5 for t in tasks)
    assert pickle.loads(pickle.dumps(tasks[0])) == tasks[0]      # goes to worker processes


def test_run_task_gives_a_full_row_and_the_trajectory_when_asked():
    index, row, traj = run_task(Task(4, FREE, 'geometric', keep_trajectory=True))
    assert index == 4 and set(CONTRACT_FIELDS + EXTRA_FIELDS) <= set(row)
    assert row['reached'] and row['failure'] is None and row['as_expected']
    assert row['seed'] is None and traj['method'] == 'geometric' and traj['x_m']
    _, row2, traj2 = run_task(Task(0, FREE, 'geometric', turn_rate_radps=0.5))
    assert row2['max_turn_rate'] == 0.5 and traj2 is None


def test_run_tasks_keeps_task_order_in_one_or_two_processes():
    tasks = suite_tasks([FREE], ['geometric', 'apf'])
    one = [row for row, _ in run_tasks(tasks, 1)]
    two = [row for row, _ in run_tasks(tasks, 2)]
    strip = [{k: v for k, v in r.items() if not k.endswith('_us')} for r in one]
    assert [r['method'] for r in one] == ['geometric', 'apf']
    assert strip == [{k: v for k, v in r.items() if not k.endswith('_us')} for r in two]
    assert with_turn_rate(FREE, None) is FREE


def test_on_a_cluster_each_seed_is_generated_once_for_all_its_methods(monkeypatch):
    from distributed import Client, LocalCluster

    from deepc_avoidance.evaluation import tasks as tasks_mod
    calls = []
    real = tasks_mod._generated.__wrapped__             # the generator, without the cache

    def counted(seed, traps, currents=False):
        calls.append(seed)
        return real(seed, traps, currents)

    monkeypatch.setattr(tasks_mod, '_generated', counted)
    tasks = suite_tasks([FREE, 5, 6], ['geometric', 'geometric_2005', 'dipole'],
                        max_time_s=2.0)
    # Worker threads in this process, so the counter sees every generation.
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        rows = [row for row, _ in run_tasks(tasks, client=client)]
    assert sorted(calls) == [5, 6]
    assert [(r['scenario'], r['method']) for r in rows] == [
        (s, m) for s in ('free', 'random_5', 'random_6')
        for m in ('geometric', 'geometric_2005', 'dipole')]
    alone = [run_task(t)[1] for t in tasks]              # the same rows without the engine
    strip = [{k: v for k, v in r.items() if not k.endswith('_us')} for r in rows]
    assert strip == [{k: v for k, v in r.items() if not k.endswith('_us')} for r in alone]
