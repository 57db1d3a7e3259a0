"""The guidance core: safety zones, gradient field and setpoints (no ROS, no I/O).

``Guidance`` (``core``) orchestrates the parts; the method and every design choice are in
docs/METHOD.md, the paper's equations in ``deepc_avoidance.geometry.equations``.
"""

from .core import Guidance
from .validation import validate_params

__all__ = ['Guidance', 'validate_params']
