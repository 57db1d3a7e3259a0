"""
Parameter sweeps of the benchmark (``--sweep NAME=V1,V2,...``): every combination of values.

Names are guidance_node parameters (``deepc_avoidance.params.GUIDANCE_NODE``) that shape the
setpoints and that neither the scenario nor another flag sets (``SWEEP_PARAMETERS``). Each
value is parsed as the parameter's type, checked against its range (the node's descriptor)
and every configuration against the node's rules (``SessionParams.problems``: the guidance
core's ``validate_params`` and the session's rules), so a sweep the node would refuse is
refused before anything runs.
"""

from __future__ import annotations

import itertools
import math
from typing import Any, Dict, List, Sequence, Tuple

from deepc_avoidance.evaluation.tables import params_label
from deepc_avoidance.params import (GUIDANCE_NODE, GUIDANCE_NODE_BY_NAME, Param, session_params,
                                    SessionParams)

_SET_ELSEWHERE = ('method', 'vehicle_length', 'cruise_speed', 'max_turn_rate')
"""Guidance fields set by ``--method``, the scenario's vehicle or ``--vehicle-turn-rate``."""

_OBSTACLE_MODEL = ('obstacle_memory', 'velocity_window', 'max_obstacle_speed')
"""Session parameters that shape the setpoints through the obstacle list and velocities."""

SWEEP_PARAMETERS: Tuple[str, ...] = tuple(
    p.name for p in GUIDANCE_NODE
    if p.target and ((p.target.startswith('guidance.') and p.name not in _SET_ELSEWHERE)
                     or p.name in _OBSTACLE_MODEL))
"""guidance_node parameters ``--sweep`` accepts, in the node's table order."""


class SweepError(ValueError):
    """A bad ``--sweep``; the message is one line naming the problem."""


def _value(param: Param, text: str) -> Any:
    """Return ``text`` as the parameter's value; raise SweepError naming the problem."""
    kind = type(param.default)
    try:
        value = kind(text)
    except ValueError:
        raise SweepError(f'--sweep {param.name}: {text!r} is not a {kind.__name__}') from None
    if kind is float and not math.isfinite(value):
        raise SweepError(f'--sweep {param.name}: {text!r} is not finite')
    if param.bounds is not None:
        low, high = param.bounds
        if not low <= value <= high:
            raise SweepError(f'--sweep {param.name}={text}: out of range [{low:g} .. {high:g}]'
                             f'{" " + param.unit if param.unit else ""}')
        if kind is int and (value - int(low)) % param.int_step:
            raise SweepError(f'--sweep {param.name}={text}: not a multiple of '
                             f'{param.int_step}')
    return value


def parse_sweep(specs: Sequence[str], methods: Sequence[str] = ('geometric',)
                ) -> List[Dict[str, Any]]:
    """
    Return the configurations of ``--sweep`` specs: every combination, in the given order.

    :param specs: ``NAME=V1,V2,...`` each (a name at most once).
    :param methods: the methods the configurations will run (each is checked with each).
    :return: ``[{}]`` for no specs, else one name -> value dict per combination.
    :raises SweepError: an unknown or repeated name, a bad value, a configuration the node
        refuses.
    """
    axes: List[Tuple[str, List[Any]]] = []
    for spec in specs:
        name, sep, values = spec.partition('=')
        name = name.strip()
        if not sep or not name:
            raise SweepError(f'--sweep {spec!r}: expected NAME=V1,V2,...')
        if name not in SWEEP_PARAMETERS:
            raise SweepError(f'--sweep: {name!r} is not a guidance parameter that can be swept '
                             f'(one of {", ".join(SWEEP_PARAMETERS)})')
        if name in dict(axes):
            raise SweepError(f'--sweep: {name} given twice')
        items = [v.strip() for v in values.split(',')]
        if not any(items) or not all(items):
            raise SweepError(f'--sweep {name}: empty value in {values!r}')
        parsed = [_value(GUIDANCE_NODE_BY_NAME[name], v) for v in items]
        if len(set(parsed)) != len(parsed):
            raise SweepError(f'--sweep {name}: a value given twice in {values!r}')
        axes.append((name, parsed))
    configs = [dict(zip([n for n, _ in axes], combo))
               for combo in itertools.product(*[v for _, v in axes])]
    for config in configs:
        for method in methods:
            problems = session_params({**config, 'method': method},
                                      SessionParams()).problems()
            if problems:
                raise SweepError(f'--sweep {params_label(config)} ({method}): {problems[0]}')
    return configs
