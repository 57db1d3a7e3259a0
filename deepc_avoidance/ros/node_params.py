"""Parameter tables shared by the two nodes: descriptors with units and ranges, and --help.

A node describes its parameters as ``{name: (default, description, unit, bounds)}``; bounds
``(low, high)`` become the descriptor's floating-point or integer range (enforced by rclpy,
also for YAML overrides at start), None means unbounded.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)

ParameterTable = Dict[str, Tuple[Any, str, str, Optional[Tuple[float, float]]]]


def descriptor(name: str, default: Any, description: str, unit: str,
               bounds: Optional[Tuple[float, float]], *, int_step: int = 1,
               choices: Sequence[str] = ()) -> ParameterDescriptor:
    """Return the ParameterDescriptor of one table entry (type from the default)."""
    text = f'{description} [{unit}]' if unit else description
    d = ParameterDescriptor(name=name, description=text)
    if isinstance(default, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(default, int):
        d.type = ParameterType.PARAMETER_INTEGER
        if bounds is not None:
            d.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]),
                                            step=int_step)]
    elif isinstance(default, float):
        d.type = ParameterType.PARAMETER_DOUBLE
        if bounds is not None:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(bounds[0]), to_value=float(bounds[1]), step=0.0)]
    else:
        d.type = ParameterType.PARAMETER_STRING
        if choices:
            d.additional_constraints = 'one of: ' + ', '.join(choices)
    return d


def usage(header: str, table: ParameterTable) -> str:
    """Return --help text: the header, then every parameter with its default, unit, range."""
    lines = [header]
    for name, (default, description, unit, bounds) in table.items():
        limits = f' [{bounds[0]:g} .. {bounds[1]:g}]' if bounds else ''
        unit_text = f' {unit}' if unit else ''
        lines.append(f'  {name} (default {default!r}{unit_text}){limits}: {description}')
    return '\n'.join(lines)


def wants_help(argv: List[str]) -> bool:
    """Return True when -h/--help stands before any --ros-args in argv (argv[0] = program)."""
    user_args = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    return '-h' in user_args or '--help' in user_args
