"""Monte Carlo seeds that once collided: each began with the zones changing under the vehicle."""

from deepc_avoidance.scenario_gen import generate_scenario
from deepc_avoidance.sim.runner import run_offline
import pytest

# Seeds 46-926 collided before the four measures of docs/METHOD.md ("When the zones change
# around the vehicle"); 33, 336, 725 and 38, 612, 855 collided with only one of the two ways out
# of an opened common zone (always on toward the goal / always out by the exit point).
SEEDS = (33, 38, 46, 140, 302, 311, 312, 336, 449, 612, 725, 855, 926)


@pytest.mark.parametrize('seed', SEEDS)
def test_former_collision_seed_is_flown_clear(seed):
    scenario = generate_scenario(seed)
    row = run_offline(scenario, 'geometric', seed=seed).row
    assert row['reached']
    assert not row['collision']
    assert row['min_clearance'] > scenario.vehicle.length / 2.0
