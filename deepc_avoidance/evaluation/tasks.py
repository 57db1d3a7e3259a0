"""
The benchmark's tasks and suite runner: (scenario, method) runs of the offline closed loop.

A ``Task`` is one run: a scenario (or the seed of a random one, ``scenario_gen``), a method and
the overrides of the command line. ``run_task`` flies it (``sim.runner.run_offline``: world +
sonar -> the same ``GuidanceSession`` as ``guidance_node`` -> the vehicle model of
``sim_vehicle``) and returns its result row; ``run_tasks`` runs tasks on Dask: in-process on
Dask's synchronous scheduler (one worker), or on a Dask distributed cluster (a ``LocalCluster``
of worker processes on 127.0.0.1, or an existing scheduler) and streams each finished row to a
callback as it arrives. The sonar's noise and dropouts are seeded with the random scenario's
seed (0 for files), so the same tasks give the same rows (apart from ``TIMING_FIELDS``)
whatever the executor, the worker count or the order of completion.

A task is identified across runs (``--rows`` / ``--resume``) by ``task_id``: scenario name (or
seed and generator), method, guidance parameter overrides, sensor, turn-rate and time caps.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, replace
import functools
import glob
import logging
import os
from typing import (Any, Callable, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple,
                    Union)

from deepc_avoidance import scenario_gen
from deepc_avoidance.evaluation.verdict import as_expected, failure_reason
from deepc_avoidance.progress import bar, ProgressFactory
from deepc_avoidance.sim.faults import overlay_faults
from deepc_avoidance.sim.runner import run_offline, sensor_of
from deepc_avoidance.sim.scenario import Scenario

CONTRACT_FIELDS = ('scenario', 'method', 'reached', 'collision', 'min_clearance', 'path_length',
                   'max_abs_turn_rate', 'mean_abs_turn_rate', 'time_to_goal', 'steps',
                   'mean_step_us', 'p99_step_us')
"""Fields every row has (INTERFACE.md "Run results")."""

EXTRA_FIELDS = ('chatter_per_min', 'side_switches', 'near_misses', 'duration', 'seed',
                'max_abs_turn_rate_outside', 'max_abs_yaw_rate', 'max_course_step',
                'max_turn_rate', 'failure', 'as_expected', 'goal_required', 'params', 'sensor')
"""Fields the benchmark adds (``params``: the guidance_node parameter overrides of the run, by
name, ``{}`` for none; ``sensor``: ``markers`` or ``scan``, the sensor the run used)."""

ENGINE_ERROR = 'error: engine: '
"""Start of the ``failure`` of a task the Dask engine lost (e.g. it killed every worker that
ran it): such rows are not streamed (a resumed campaign runs the task again)."""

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
    :ivar params: guidance_node parameter values by name (``sim.runner.run_offline``
        ``params``), as sorted (name, value) pairs; () for none.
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
    params: Tuple[Tuple[str, Any], ...] = ()
    faults: Optional[Mapping[str, Any]] = None


def task_id(task: Task) -> Dict[str, Any]:
    """
    Return what identifies a task across runs (JSON-ready; the ``task`` of a ``--rows`` line).

    Scenario name (files) or seed and generator (random scenarios, ``scenario``: None),
    method, parameter overrides, and the sensor, turn-rate and time caps and the faults as
    requested (None: the scenario's own).
    """
    seed = task.source if isinstance(task.source, int) else None
    return {'scenario': None if seed is not None else task.source.name, 'seed': seed,
            'traps': bool(task.traps) if seed is not None else False,
            **({'currents': True} if seed is not None and task.currents else {}),
            **({'faults': dict(task.faults)} if task.faults else {}),
            'method': task.method,
            'params': dict(task.params), 'sensor': task.sensor,
            'turn_rate': task.turn_rate_radps, 'max_time': task.max_time_s}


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


@functools.lru_cache(maxsize=16)
def _generated(seed: int, traps: bool, currents: bool = False) -> Scenario:
    """Return the scenario of a seed, kept for the worker's next tasks.

    Generating one takes ~80 ms, and the next tasks are often the other methods of the same
    seed (a ``Scenario`` is immutable).
    """
    if traps:
        return scenario_gen.generate_trap_scenario(seed)
    if currents:
        return scenario_gen.generate_current_scenario(seed)
    return scenario_gen.generate_scenario(seed)


def _generator_of(task: Task) -> Tuple[int, bool, bool]:
    """Return what generates a seeded task's scenario: (seed, traps, currents)."""
    return int(task.source), bool(task.traps), bool(task.currents)


def generated_scenario(task: Task) -> Scenario:
    """Return the generated scenario of a task with a seed (a Dask task of its own)."""
    return _generated(*_generator_of(task))


def _scenario_of(task: Task) -> Tuple[Scenario, Optional[int]]:
    """Return the scenario of a task (generated for a seed) and its seed (None for files)."""
    if isinstance(task.source, int):
        return generated_scenario(task), task.source
    return task.source, None


def run_task(task: Task, scenario: Optional[Scenario] = None
             ) -> Tuple[int, Dict[str, Any], Optional[Dict[str, Any]]]:
    """
    Run one task (in a worker process).

    ``scenario``: the task's generated scenario when the engine made it already
    (``generated_scenario``); None: made here.

    Returns:
        (task index, row, trajectory for plots or None).
    """
    if scenario is None:
        scenario, seed = _scenario_of(task)
    else:
        seed = int(task.source)
    scenario = with_turn_rate(scenario, task.turn_rate_radps)
    if task.faults:
        scenario = replace(scenario, faults=overlay_faults(scenario.faults, task.faults))
    method = task.method
    params = dict(task.params)
    try:
        sensor = sensor_of(scenario, task.sensor)
        result = run_offline(scenario, method, seed=seed or 0, max_time_s=task.max_time_s,
                             sensor=sensor, params=params)
    except Exception as e:  # noqa: B902 (a crashing run is a result: listed, exit status 1)
        row = _empty_row(scenario, method)
        row.update(seed=seed, max_turn_rate=scenario.vehicle.max_turn_rate, as_expected=False,
                   goal_required=scenario.expect.reached, params=params, sensor=task.sensor,
                   failure=f'error: {type(e).__name__}: {e}'.splitlines()[0])
        return task.index, row, None
    row = dict(result.row)
    row.update(seed=seed, max_turn_rate=scenario.vehicle.max_turn_rate,
               failure=failure_reason(row, scenario, result),
               as_expected=as_expected(row, scenario),
               goal_required=scenario.expect.reached, params=params, sensor=sensor)
    traj = None
    if task.keep_trajectory:
        traj = {'scenario': scenario, 'method': method, 't_s': result.t_s, 'x_m': result.x_m,
                'y_m': result.y_m, 'tick_t_s': result.tick_t_s,
                'turn_rate_radps': result.turn_rate_radps, 'zones': result.zones,
                'params': params}
    return task.index, row, traj


def engine_error_row(task: Task, error: BaseException) -> Dict[str, Any]:
    """Return the row of a task the engine lost (``failure`` starts with ``ENGINE_ERROR``)."""
    seed = task.source if isinstance(task.source, int) else None
    name = (task.source.name if seed is None
            else f'{"trap" if task.traps else "current" if task.currents else "random"}_{seed}')
    row: Dict[str, Any] = dict.fromkeys(CONTRACT_FIELDS + EXTRA_FIELDS)
    row.update(scenario=name, method=task.method, reached=False, collision=False, steps=0,
               seed=seed, as_expected=False, params=dict(task.params), sensor=task.sensor,
               failure=f'{ENGINE_ERROR}{type(error).__name__}: {error}'.splitlines()[0])
    return row


SCHEDULER_TIMEOUT_S = 20.0
"""How long ``dask_client`` tries to reach a scheduler (or start a local one) [s]."""

RowCallback = Callable[[Task, Dict[str, Any]], None]
"""``on_row(task, row)``: called in the calling process as each task's row arrives."""


@contextmanager
def dask_client(workers: int, scheduler: Optional[str] = None,
                timeout_s: Optional[float] = None) -> Iterator[Any]:
    """
    Yield a Dask distributed ``Client``, closed on exit.

    The client of ``scheduler`` (an address such as ``tcp://host:8786``), else of a quiet
    ``LocalCluster`` of ``workers`` single-threaded worker processes on 127.0.0.1 (no
    dashboard).

    :raises OSError: the scheduler cannot be reached within ``timeout_s`` (default
        ``SCHEDULER_TIMEOUT_S``).
    """
    from distributed import Client, LocalCluster
    timeout_s = SCHEDULER_TIMEOUT_S if timeout_s is None else timeout_s
    if scheduler:
        try:
            client = Client(scheduler, timeout=f'{timeout_s}s')
        except (OSError, TimeoutError) as e:
            raise OSError(f'cannot reach the Dask scheduler {scheduler}: '
                          f'{str(e).splitlines()[0] if str(e) else type(e).__name__}') from e
        try:
            yield client
        finally:
            client.close()
        return
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      host='127.0.0.1', dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        with Client(cluster, timeout=f'{timeout_s}s') as client:
            yield client


def _run_synchronous(tasks: Sequence[Task], arrive: Callable[[Task, Any], None]) -> None:
    """Run the tasks in this process on Dask's synchronous scheduler, each result to arrive."""
    import dask
    from dask.callbacks import Callback
    by_key = {f'deepc-task-{t.index}': t for t in tasks}
    graph = {key: (run_task, t) for key, t in by_key.items()}

    def posttask(key: Any, result: Any, dsk: Any, state: Any, worker_id: Any) -> None:
        if key in by_key:
            arrive(by_key[key], result)

    with Callback(posttask=posttask):
        dask.get(graph, list(by_key))      # dask.local.get_sync: the synchronous scheduler


def _run_distributed(tasks: Sequence[Task], client: Any,
                     arrive: Callable[[Task, Any], None]) -> None:
    """Run the tasks on a Dask distributed cluster, each result to arrive as it completes."""
    from distributed import as_completed
    # A seed's scenario is generated once, as a task of its own that the runs of every
    # method and configuration of that seed depend on (~60 ms each; otherwise each worker
    # that gets a run of the seed would generate it again).
    seeded = [t for t in tasks if isinstance(t.source, int)]
    files = [t for t in tasks if not isinstance(t.source, int)]
    first: Dict[Tuple[int, bool, bool], Task] = {}
    for t in seeded:
        first.setdefault(_generator_of(t), t)
    made = dict(zip(first, client.map(generated_scenario, list(first.values()), pure=False)))
    scenarios = [made[_generator_of(t)] for t in seeded]
    futures = (client.map(run_task, seeded, scenarios, pure=False)
               + client.map(run_task, files, pure=False))
    tasks = seeded + files
    del made, scenarios   # the runs keep the scenarios they need until they finish
    by_key = {f.key: t for f, t in zip(futures, tasks)}
    for future in as_completed(futures):
        task = by_key[future.key]
        if future.status == 'error':
            arrive(task, future.exception())
        else:
            arrive(task, future.result())
        future.release()


def run_tasks(tasks: Sequence[Task], workers: int = 1, *, scheduler: Optional[str] = None,
              client: Any = None, progress: Optional[ProgressFactory] = None,
              on_row: Optional[RowCallback] = None) -> List[Outcome]:
    """
    Run tasks on Dask; return (row, trajectory) in task order.

    ``client``: a Dask distributed ``Client`` to use; else ``scheduler`` (an address) or a
    ``LocalCluster`` of ``workers`` processes (``dask_client``); ``workers`` 1 without either:
    in this process on Dask's synchronous scheduler. ``on_row(task, row)`` is called as each
    task finishes (not for tasks the engine lost: those get an ``ENGINE_ERROR`` row).
    """
    out: Dict[int, Outcome] = {}
    shown = bar(progress, len(tasks), 'benchmark')

    def arrive(task: Task, result: Any) -> None:
        if isinstance(result, BaseException):
            out[task.index] = (engine_error_row(task, result), None)
        else:
            _, row, traj = result
            out[task.index] = (row, traj)
            if on_row is not None:
                on_row(task, row)
        shown.update(1)

    try:
        if not tasks:
            pass
        elif client is not None:
            _run_distributed(tasks, client, arrive)
        elif scheduler is None and workers <= 1:
            _run_synchronous(tasks, arrive)
        else:
            with dask_client(workers, scheduler) as own:
                _run_distributed(tasks, own, arrive)
    finally:
        shown.close()
    return [out[t.index] for t in sorted(tasks, key=lambda t: t.index) if t.index in out]


def suite_tasks(sources: Sequence[Union[Scenario, int]], methods: Sequence[str], *,
                turn_rate_radps: Optional[float] = None, max_time_s: Optional[float] = None,
                plotted: int = 0, traps: bool = False, sensor: Optional[str] = None,
                configurations: Sequence[Dict[str, Any]] = ({},),
                currents: bool = False,
                faults: Optional[Mapping[str, Any]] = None) -> List[Task]:
    """Return the tasks of every (source, configuration, method).

    The first ``plotted`` sources keep their paths.

    ``traps``: the seeds among the sources draw dead ends instead of ordinary scenarios;
    ``currents``: they draw from the currents suite; ``faults``: put over every scenario's.
    ``configurations``: guidance_node parameter overrides (by name) to run each pair with.
    """
    tasks: List[Task] = []
    for si, src in enumerate(sources):
        for config in configurations:
            params = tuple(sorted(config.items()))
            for m in methods:
                tasks.append(Task(len(tasks), src, m, turn_rate_radps, max_time_s,
                                  si < plotted, traps, sensor, currents, params, faults))
    return tasks
