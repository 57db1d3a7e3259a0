"""The parameter tables of ``deepc_avoidance.params`` as rclpy ParameterDescriptors.

Bounds ``(low, high)`` become the descriptor's floating-point or integer range (enforced by
rclpy, also for YAML overrides at start), None means unbounded; a string parameter with
``choices`` names them in ``additional_constraints``.
"""

from __future__ import annotations

from typing import List

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)

from ..params import Param


def descriptor(param: Param) -> ParameterDescriptor:
    """Return the ParameterDescriptor of one table entry (type from the default)."""
    default, bounds = param.default, param.bounds
    text = f'{param.description} [{param.unit}]' if param.unit else param.description
    d = ParameterDescriptor(name=param.name, description=text)
    if isinstance(default, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(default, int):
        d.type = ParameterType.PARAMETER_INTEGER
        if bounds is not None:
            d.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]),
                                            step=int(param.int_step))]
    elif isinstance(default, float):
        d.type = ParameterType.PARAMETER_DOUBLE
        if bounds is not None:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(bounds[0]), to_value=float(bounds[1]), step=0.0)]
    else:
        d.type = ParameterType.PARAMETER_STRING
        if param.choices:
            d.additional_constraints = 'one of: ' + ', '.join(param.choices)
    return d


def wants_help(argv: List[str]) -> bool:
    """Return True when -h/--help stands before any --ros-args in argv (argv[0] = program)."""
    user_args = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    return '-h' in user_args or '--help' in user_args
