"""
The benchmark as a library: tasks and the suite runner, verdicts, tables, perf, the report.

- ``tasks``: ``Task``, ``run_task``, ``run_tasks`` (on Dask: in-process, a ``LocalCluster`` or
  a scheduler), ``task_id``, the scenario library;
- ``rows_file``: the streamed rows of ``--rows`` and ``--resume``;
- ``sweep``: the configurations of ``--sweep``;
- ``verdict``: ``failure_reason`` and ``as_expected`` (shared with ``closed_loop``);
- ``tables``: text and Markdown tables, the per-method summary, failure lines;
- ``plots``: the paths and turn-rate pictures per scenario;
- ``perf``: ``benchmark --perf`` (guidance step cost, offline loop speed);
- ``report``: docs/RESULTS.md and the README's results block;
- ``make_results``: the entry point of the report steps of ``make results``.

The ``benchmark`` command (``cli/benchmark.py``) only parses its arguments, calls these and
prints.
"""
