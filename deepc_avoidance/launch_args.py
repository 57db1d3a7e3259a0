"""Launch-argument values shared by launch/guidance.launch.py and launch/sim.launch.py.

A bad value is refused with a ValueError that names the argument (launch prints it as the one
line of its failure). No launch or rclpy import here: the launch files call these on the
strings their ``LaunchConfiguration``s evaluated to.
"""

from __future__ import annotations

from typing import Optional

from deepc_avoidance.params import GOAL_DURABILITIES

_BOOLEANS = {'true': True, '1': True, 'yes': True, 'false': False, '0': False, 'no': False}


def boolean(name: str, text: str) -> bool:
    """Return a launch argument's truth value (true/false, 1/0, yes/no, any case)."""
    value = _BOOLEANS.get(text.strip().lower())
    if value is None:
        raise ValueError(f'{name} must be true or false, got {text!r}')
    return value


def respawn(respawn_text: str, delay_text: str) -> tuple:
    """Return (respawn, respawn_delay [s]) from the ``respawn`` and ``respawn_delay`` texts."""
    on = boolean('respawn', respawn_text)
    try:
        delay = float(delay_text)
    except ValueError:
        delay = -1.0
    if not delay >= 0.0:          # also refuses nan
        raise ValueError(f'respawn_delay must be a number >= 0, got {delay_text!r}')
    return on, delay


def goal_durability(text: str, default: Optional[str] = None) -> Optional[str]:
    """Return the ``goal_durability`` value (``default`` when empty), or refuse it."""
    value = text or default
    if value is not None and value not in GOAL_DURABILITIES:
        raise ValueError(f'goal_durability must be one of {", ".join(GOAL_DURABILITIES)}, '
                         f'got {value!r}')
    return value
