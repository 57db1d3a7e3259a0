"""Validation of the guidance core's parameters (``GuidanceParams``)."""

from __future__ import annotations

import math

from deepc_avoidance.types import BENCHMARK_METHODS, GuidanceParams

MAX_CURVATURE_RADIUS_M = 1000.0
"""Largest accepted cruise_speed / turn rate, the radius the zones are shaped to [m]."""


def validate_params(params: GuidanceParams) -> None:
    """Raise ValueError naming the first invalid field of ``params``."""
    if params.method not in BENCHMARK_METHODS:
        raise ValueError(f'method must be one of {", ".join(BENCHMARK_METHODS)}, '
                         f'got {params.method!r}')
    positive = ('vehicle_length_m', 'cruise_speed_mps', 'max_turn_rate_radps',
                'design_turn_rate_radps', 'apf_influence_m')
    non_negative = ('safety_factor', 'ring_width_m', 'inner_ring_m', 'd_line_max_m',
                    'side_hysteresis_m')
    for name in positive + non_negative:
        v = getattr(params, name)
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f'{name} must be a finite number, got {v!r}')
        if name in positive and v <= 0.0:
            raise ValueError(f'{name} must be > 0, got {v}')
        if v < 0.0:
            raise ValueError(f'{name} must be >= 0, got {v}')
    if params.polygon_vertices < 4 or params.polygon_vertices % 4:
        raise ValueError('polygon_vertices must be a multiple of 4 and >= 4, '
                         f'got {params.polygon_vertices}')
    if params.min_curvature_radius_m > MAX_CURVATURE_RADIUS_M:
        # geometric shapes every zone to this curvature radius: kilometres are a typo.
        raise ValueError(f'cruise_speed / min(design_turn_rate, max_turn_rate) = '
                         f'{params.min_curvature_radius_m:g} m exceeds '
                         f'{MAX_CURVATURE_RADIUS_M:g} m')
