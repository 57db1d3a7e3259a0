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
