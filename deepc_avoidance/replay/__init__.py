"""
Offline, deterministic replay of a recorded bag through the guidance (no DDS): the library.

- ``player``: ``replay`` feeds the bag's inputs to a fresh ``GuidanceSession`` at fixed rate;
- ``compare``: ``compare`` ticks once per recorded node tick and measures the deviations;
- ``pairing``: the recorded node ticks (gradient + course/turn_rate/cmd_vel of one tick);
- ``summary``: the ``--summary`` JSON and the ``--plot`` picture;
- ``params``: guidance_node parameters files (``--params``);
- ``inputs``: what replay and compare share (feeding, stamps, ground truth).

The ``replay`` command (``cli/replay.py``) only parses its arguments and calls these.
"""

from deepc_avoidance.replay.compare import compare, CompareResult, DEFAULT_TOLERANCE, Deviation
from deepc_avoidance.replay.params import (NODE_PARAMETERS, parameters_from_yaml, ReplayError,
                                           session_params)
from deepc_avoidance.replay.player import replay, ReplayResult, ReplayStep
from deepc_avoidance.replay.summary import plot, summary

__all__ = ['CompareResult', 'compare', 'DEFAULT_TOLERANCE', 'Deviation', 'NODE_PARAMETERS',
           'parameters_from_yaml', 'ReplayError', 'session_params', 'replay', 'ReplayResult',
           'ReplayStep', 'plot', 'summary']
