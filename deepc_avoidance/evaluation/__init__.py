"""
The benchmark as a library: tasks and the suite runner, verdicts, tables, perf, the report.

- ``tasks``: ``Task``, ``run_task``, ``run_tasks`` (worker processes), the scenario library;
- ``verdict``: ``failure_reason`` and ``as_expected`` (shared with ``closed_loop``);
- ``tables``: text and Markdown tables, the per-method summary, failure lines;
- ``plots``: the paths and turn-rate pictures per scenario;
- ``perf``: ``benchmark --perf`` (guidance step cost, offline loop speed);
- ``report``: docs/RESULTS.md and the README's results block;
- ``make_results``: the entry point of the report steps of ``make results``.

The ``benchmark`` command (``cli/benchmark.py``) only parses its arguments, calls these and
prints.
"""
