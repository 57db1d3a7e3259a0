"""The rclpy executor a node spins in (guidance_node's ``executor`` parameter, node_load)."""

from __future__ import annotations

from typing import Any

from rclpy.executors import SingleThreadedExecutor


def make_executor(name: str) -> Any:
    """
    Return the rclpy executor ``name`` (``deepc_avoidance.params.EXECUTORS``).

    ``events``: ``rclpy.experimental.EventsExecutor`` (waits and dispatches in C++; the
    SingleThreadedExecutor rebuilds its wait set in Python on every wake-up, which under the
    issue-11 load costs more than the guidance itself); ``single_threaded`` or an rclpy
    without the events executor: ``SingleThreadedExecutor``.
    """
    if name == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor()
        return EventsExecutor()
    return SingleThreadedExecutor()
