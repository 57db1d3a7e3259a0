"""
The benchmark's tasks and suite runner: (scenario, method) runs of the offline closed loop.

A ``Task`` is one run: a scenario (or the seed of a random one, ``scenario_gen``), a method and
the overrides of the command line. ``run_task`` flies it (``sim.runner.run_offline``: world +
sonar -> the same ``GuidanceSession`` as ``guidance_node`` -> the vehicle model of
``sim_vehicle``) and returns its result row; ``run_tasks`` spreads tasks over worker
processes. The sonar's noise and dropouts are seeded with the random scenario's seed (0 for
files), so the same tasks give the same rows (apart from ``TIMING_FIELDS``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import glob
import multiprocessing
import os
import sys
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from deepc_avoidance import scenario_gen
from deepc_avoidance.evaluation.verdict import as_expected, failure_reason
from deepc_avoidance.progress import bar, ProgressFactory
from deepc_avoidance.sim.faults import overlay_faults
from deepc_avoidance.sim.runner import run_offline
from deepc_avoidance.sim.scenario import Scenario

CONTRACT_FIELDS = ('scenario', 'method', 'reached', 'collision', 'min_clearance', 'path_length',
                   'max_abs_turn_rate', 'mean_abs_turn_rate', 'time_to_goal', 'steps',
                   'mean_step_us', 'p99_step_us')
"""Fields every row has (INTERFACE.md "Run results")."""

EXTRA_FIELDS = ('chatter_per_min', 'side_switches', 'near_misses', 'duration', 'seed',
                'max_abs_turn_rate_outside', 'max_abs_yaw_rate', 'max_course_step',
                'max_turn_rate', 'failure', 'as_expected', 'goal_required')
"""Fields the benchmark adds."""

TIMING_FIELDS = ('mean_step_us', 'p99_step_us')
"""Fields that differ between identical runs (wall-clock timing)."""


@dataclass(frozen=True)
class Task:
    """
    One benchmark run.

    :ivar index: position of the task (rows come back in task order).
    :ivar source: the scenario, or the seed of a random scenario (``scenario_gen``).
    :ivar method: guidance method.
    :ivar turn_rate_radps: override of ``vehicle.max_turn_rate`` [rad/s] (None: the scenario's).
    :ivar max_time_s: override of the scenario's ``max_time`` [s] (None: the scenario's).
    :ivar keep_trajectory: return the trajectory too (for the plots).
    :ivar traps: a seed draws a dead end (``scenario_gen.generate_trap_scenario``).
    :ivar sensor: ``markers`` or ``scan`` (raw scans through the ``sonar_obstacles`` core);
        None: the scenario's own (``sim.runner.sensor_of``).
    :ivar currents: a seed draws from the currents suite
        (``scenario_gen.generate_current_scenario``).
    :ivar faults: a ``faults`` mapping put over the scenario's own (``sim.faults.overlay_faults``;
        ``benchmark --faults``); None: the scenario's faults only.
    """

    index: int
    source: Union[Scenario, int]
    method: str
    turn_rate_radps: Optional[float] = None
    max_time_s: Optional[float] = None
    keep_trajectory: bool = False
    traps: bool = False
    sensor: Optional[str] = None
    currents: bool = False
    faults: Optional[Mapping[str, Any]] = None


Outcome = Tuple[Dict[str, Any], Optional[Dict[str, Any]]]
"""(result row, trajectory for plots or None) of one task."""


def library_files() -> List[str]:
    """Return the scenario library: the installed share directory, else the source tree."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(os.path.join(get_package_share_directory('deepc_avoidance'),
                                       'config', 'scenarios'))
    except Exception:  # noqa: B902 (not installed / no ament index: use the source tree)
        pass
    here = os.path.dirname(os.path.abspath(__file__))  # deepc_avoidance/evaluation
    candidates.append(os.path.join(here, '..', '..', 'config', 'scenarios'))
    for d in candidates:
        files = sorted(glob.glob(os.path.join(d, '*.yaml')))
        if files:
            return files
    return []


def with_turn_rate(scenario: Scenario, max_turn_rate_radps: Optional[float]) -> Scenario:
    """Return the scenario with vehicle.max_turn_rate replaced (None: unchanged)."""
    if max_turn_rate_radps is None:
        return scenario
    return replace(scenario, vehicle=replace(scenario.vehicle,
                                             max_turn_rate=float(max_turn_rate_radps)))


def _empty_row(scenario: Scenario, method: str) -> Dict[str, Any]:
    row: Dict[str, Any] = dict.fromkeys(CONTRACT_FIELDS + EXTRA_FIELDS)
    row.update(scenario=scenario.name, method=method, reached=False, collision=False, steps=0)
    return row


def run_task(task: Task) -> Tuple[int, Dict[str, Any], Optional[Dict[str, Any]]]:
    """
    Run one task (in a worker process).

    Returns:
        (task index, row, trajectory for plots or None).
    """
    seed: Optional[int] = None
    if isinstance(task.source, int):
        seed = task.source
        if task.traps:
            scenario = scenario_gen.generate_trap_scenario(seed)
        elif task.currents:
            scenario = scenario_gen.generate_current_scenario(seed)
        else:
            scenario = scenario_gen.generate_scenario(seed)
    else:
        scenario = task.source
    scenario = with_turn_rate(scenario, task.turn_rate_radps)
    if task.faults:
        scenario = replace(scenario, faults=overlay_faults(scenario.faults, task.faults))
    method = task.method
    try:
        result = run_offline(scenario, method, seed=seed or 0, max_time_s=task.max_time_s,
                             sensor=task.sensor)
    except Exception as e:  # noqa: B902 (a crashing run is a result: listed, exit status 1)
        row = _empty_row(scenario, method)
        row.update(seed=seed, max_turn_rate=scenario.vehicle.max_turn_rate, as_expected=False,
                   goal_required=scenario.expect.reached,
                   failure=f'error: {type(e).__name__}: {e}'.splitlines()[0])
        return task.index, row, None
    row = dict(result.row)
    row.update(seed=seed, max_turn_rate=scenario.vehicle.max_turn_rate,
               failure=failure_reason(row, scenario, result),
               as_expected=as_expected(row, scenario),
               goal_required=scenario.expect.reached)
    traj = None
    if task.keep_trajectory:
        traj = {'scenario': scenario, 'method': method, 't_s': result.t_s, 'x_m': result.x_m,
                'y_m': result.y_m, 'tick_t_s': result.tick_t_s,
                'turn_rate_radps': result.turn_rate_radps, 'zones': result.zones}
    return task.index, row, traj


def run_tasks(tasks: Sequence[Task], workers: int, *,
              progress: Optional[ProgressFactory] = None) -> List[Outcome]:
    """Run tasks over ``workers`` processes; return (row, trajectory) in task order."""
    out: List[Optional[Outcome]] = [None] * len(tasks)
    shown = bar(progress, len(tasks), 'benchmark')
    try:
        if workers <= 1 or len(tasks) <= 1:
            for t in tasks:
                i, row, traj = run_task(t)
                out[i] = (row, traj)
                shown.update(1)
        else:
            ctx = multiprocessing.get_context('fork' if sys.platform != 'win32' else 'spawn')
            with ctx.Pool(min(workers, len(tasks))) as pool:
                for i, row, traj in pool.imap_unordered(run_task, tasks, chunksize=1):
                    out[i] = (row, traj)
                    shown.update(1)
    finally:
        shown.close()
    return [o for o in out if o is not None]


def suite_tasks(sources: Sequence[Union[Scenario, int]], methods: Sequence[str], *,
                turn_rate_radps: Optional[float] = None, max_time_s: Optional[float] = None,
                plotted: int = 0, traps: bool = False,
                sensor: Optional[str] = None, currents: bool = False,
                faults: Optional[Mapping[str, Any]] = None) -> List[Task]:
    """Return the tasks of every (source, method) pair; the first ``plotted`` keep paths.

    ``traps``: the seeds among the sources draw dead ends instead of ordinary scenarios;
    ``currents``: they draw from the currents suite; ``faults``: put over every scenario's.
    """
    tasks: List[Task] = []
    for si, src in enumerate(sources):
        for m in methods:
            tasks.append(Task(len(tasks), src, m, turn_rate_radps, max_time_s, si < plotted,
                              traps, sensor, currents, faults))
    return tasks
