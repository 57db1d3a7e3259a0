"""
guidance_node parameters files for ``replay --params``: read, apply, validate (no rclpy).

The file is a ROS 2 params file; the sections that apply to guidance_node are flattened into
dotted names (the ROS 2 rule) and applied to ``SessionParams`` through the node's parameter
table (``deepc_avoidance.params``), so a replay runs with exactly the node's settings.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional

from deepc_avoidance.params import GUIDANCE_NODE, SessionParams, SETPOINT_PARAMETERS
from deepc_avoidance.params import session_params as _apply
from deepc_avoidance.text import one_line
from deepc_avoidance.types import METHODS

NODE_NAME = 'guidance_node'

NODE_PARAMETERS = SETPOINT_PARAMETERS
"""Parameters of guidance_node (``deepc_avoidance.params``) that shape the setpoints."""

IGNORED_PARAMETERS = ('use_sim_time', 'qos_overrides') + tuple(
    p.name for p in GUIDANCE_NODE if p.target is None)
"""Node parameters (and prefixes) of a params file that do not affect the guidance."""


class ReplayError(Exception):
    """A problem with the command line or a parameters file (one-line message)."""

    def __init__(self, message: str) -> None:
        """Create the error with its message on one line."""
        super().__init__(one_line(message))


def _flatten(prefix: str, raw: Mapping[str, Any], out: Dict[str, Any]) -> None:
    """Flatten nested parameter dicts into dotted names (the ROS 2 params-file rule)."""
    for key, value in raw.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            _flatten(name, value, out)
        else:
            out[name] = value


def _node_sections(doc: Mapping[str, Any]) -> List[Mapping[str, Any]]:
    """Return the ``ros__parameters`` dicts that apply to guidance_node, wildcards first."""
    wildcard, specific = [], []
    for key, section in doc.items():
        name = str(key)
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            continue
        params = section['ros__parameters']
        if not isinstance(params, Mapping):
            raise ReplayError(f'ros__parameters of {name!r} is not a mapping')
        if name in ('/**', '**'):
            wildcard.append(params)
        elif name.strip('/').split('/')[-1] == NODE_NAME or name.endswith('/**/' + NODE_NAME):
            specific.append(params)
    return wildcard + specific


def parameters_from_yaml(path: str) -> Dict[str, Any]:
    """
    Read the guidance_node parameters of a ROS 2 params file.

    Sections ``guidance_node:``, ``/guidance_node:``, ``/<ns>/guidance_node:`` and ``/**:``
    (each with ``ros__parameters:``) apply, the node's own over the wildcard.

    :raises ReplayError: unreadable file, bad YAML, no section for guidance_node, unknown
        parameter.
    """
    import yaml
    try:
        with open(path, encoding='utf-8') as stream:
            doc = yaml.safe_load(stream)
    except FileNotFoundError:
        raise ReplayError(f'--params {path}: no such file') from None
    except OSError as err:
        raise ReplayError(f'--params {path}: cannot read: {err.strerror or err}') from None
    except yaml.YAMLError as err:
        raise ReplayError(f'--params {path}: invalid YAML: {err}') from None
    if not isinstance(doc, Mapping):
        raise ReplayError(f'--params {path}: expected "guidance_node: ros__parameters: ..."')
    sections = _node_sections(doc)
    if not sections:
        raise ReplayError(f'--params {path}: no "{NODE_NAME}:" or "/**:" section with '
                          f'ros__parameters')
    values: Dict[str, Any] = {}
    for section in sections:
        _flatten('', section, values)
    for name in list(values):
        if name.split('.')[0] in IGNORED_PARAMETERS:
            del values[name]
        elif name not in NODE_PARAMETERS:
            raise ReplayError(f'--params {path}: unknown guidance_node parameter {name!r}')
    return values


def session_params(values: Mapping[str, Any], base: Optional[SessionParams] = None
                   ) -> SessionParams:
    """
    Apply node parameter values (``NODE_PARAMETERS`` names) to ``base`` and validate them.

    :raises ReplayError: a value of the wrong type or one that breaks a rule of the session.
    """
    try:
        params = _apply(values, base)
    except TypeError as err:
        raise ReplayError(str(err)) from None
    problems = params.problems(METHODS)
    if problems:
        raise ReplayError('invalid parameters: ' + '; '.join(problems))
    return params
