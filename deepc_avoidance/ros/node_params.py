"""
What the two nodes share: their parameter tables as ParameterDescriptors, and ``main``.

The tables are ``deepc_avoidance.params``. Bounds ``(low, high)`` become the descriptor's
floating-point or integer range (enforced by rclpy, also for YAML overrides at start), None
means unbounded; a string parameter with ``choices`` names them in ``additional_constraints``.
"""

from __future__ import annotations

import sys
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Type

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
import rclpy
from rclpy.executors import ExternalShutdownException

from ..params import Param, usage
from ..text import one_line


class ConfigError(Exception):
    """A parameter set or scenario the node cannot start with (one-line message)."""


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


def parameter_values(node: Any, names: Iterable[str],
                     overrides: Optional[Iterable[Any]] = None) -> Dict[str, Any]:
    """Return the node's values of ``names``, with ``overrides`` (rclpy Parameters) applied."""
    values = {name: node.get_parameter(name).value for name in names}
    for parameter in overrides or ():
        if parameter.name in values:
            values[parameter.name] = parameter.value
    return values


def declare(node: Any, table: Iterable[Param], *,
            errors: Tuple[Type[BaseException], ...] = (Exception,)) -> Dict[str, Any]:
    """
    Declare every parameter of ``table`` on ``node`` (with its descriptor); return the values.

    :raises ConfigError: rclpy refused a value (one of ``errors``: out of range, wrong type).
    """
    names = []
    for param in table:
        try:
            node.declare_parameter(param.name, param.default, descriptor(param))
        except errors as exc:
            text = one_line(exc, max_chars=None, empty=type(exc).__name__)
            raise ConfigError(f'parameter {param.name}: {text}') from None
        names.append(param.name)
    return {name: node.get_parameter(name).value for name in names}


Failure = Tuple[Type[BaseException], int, Callable[[BaseException], str]]
"""(exception class, exit status, message printed after ``<prog>: ``)."""


def node_main(prog: str, header: str, table: Sequence[Param], args: Optional[List[str]],
              make_node: Callable[[], Any], spin: Callable[[Any], int], *,
              interrupted: int = 0, failures: Sequence[Failure] = ()) -> int:
    """
    Run a node: ``--help`` from its table, else rclpy around ``spin(make_node())``.

    Returns the exit code: ``spin``'s; ``interrupted`` after Ctrl-C or an external shutdown;
    2 after ``ConfigError`` (``<prog>: <message>`` on stderr); each of ``failures`` likewise
    with its own status and message. The node is destroyed and rclpy shut down in any case.
    """
    if wants_help(list(sys.argv if args is None else args)):
        print(usage(header, table))
        return 0
    rclpy.init(args=args)
    node: Any = None
    try:
        node = make_node()
        code = spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = interrupted
    except (ConfigError,) + tuple(kind for kind, _, _ in failures) as exc:
        for kind, status, text in ((ConfigError, 2, str),) + tuple(failures):
            if isinstance(exc, kind):
                print(f'{prog}: {text(exc)}', file=sys.stderr)
                code = status
                break
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
