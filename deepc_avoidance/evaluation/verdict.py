"""
Verdicts on a run: why it failed, and whether it went as the scenario expects.

Shared by ``benchmark`` (the ``failure`` and ``as_expected`` fields) and ``closed_loop`` (its
exit status 3 and the line naming the problems).
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional

from deepc_avoidance.sim.metrics import clearance_series
from deepc_avoidance.sim.scenario import Scenario
import numpy as np


def failure_reason(row: Dict[str, Any], scenario: Scenario, result: Any) -> Optional[str]:
    """Return why a run failed (collision first, then goal not reached), or None."""
    if row.get('collision'):
        clear = clearance_series(scenario, result.t_s, result.x_m, result.y_m)
        k = int(np.argmin(clear))
        return (f'collision: clearance {clear[k]:.1f} m < L/2 = {scenario.vehicle.length / 2:.1f}'
                f' m at t = {result.t_s[k]:.1f} s')
    if not row.get('reached'):
        gx, gy = scenario.goal
        left = math.hypot(gx - result.x_m[-1], gy - result.y_m[-1])
        why = f'goal not reached in {result.t_s[-1]:.0f} s ({left:.0f} m left'
        if result.goal_in_zone and result.goal_in_zone[-1]:
            why += ', goal inside a safety zone'
        if result.inside_zone and result.inside_zone[-1]:
            why += ', vehicle inside a safety zone'
        why += ')'
        if not scenario.expect.reached:
            why += '; expected: the scenario does not require reaching the goal'
        return why
    return None


def expectation_problems(row: Dict[str, Any], scenario: Scenario) -> List[str]:
    """
    Return what of the scenario's ``expect`` a run's result row did not meet (empty: as expected).

    ``expect.collision`` false (the default): a collision is a problem; ``expect.reached`` true
    (the default): not reaching the goal within ``max_time`` is one.
    """
    problems = []
    if row.get('collision') and not scenario.expect.collision:
        problems.append(f'collision (min_clearance {row.get("min_clearance", 0.0):.2f} m < '
                        f'{scenario.vehicle.length / 2.0:g} m)')
    if scenario.expect.reached and not row.get('reached'):
        problems.append(f'goal not reached within {scenario.max_time:g} s')
    return problems


def as_expected(row: Dict[str, Any], scenario: Scenario) -> bool:
    """Tell whether a run's result agrees with the scenario's ``expect``."""
    return not expectation_problems(row, scenario)
