"""Dead ends (issue 19): the way out of a U of walls, never through a seam; trapped reported."""

import glob
import os

from deepc_avoidance import scenario_gen
from deepc_avoidance.guidance import Guidance
from deepc_avoidance.sim.runner import run_offline
from deepc_avoidance.sim.scenario import load_scenario
from deepc_avoidance.types import GuidanceParams, VehicleState
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIOS = os.path.join(os.path.dirname(HERE), 'config', 'scenarios')
TRAPS = sorted(glob.glob(os.path.join(SCENARIOS, 'trap_*.yaml')))


def test_the_trap_library_is_there():
    names = {os.path.basename(p)[:-5] for p in TRAPS}
    assert {'trap_u140', 'trap_u200', 'trap_shallow', 'trap_late', 'trap_rock_cup',
            'trap_closed_box'} <= names


@pytest.mark.parametrize('path', TRAPS, ids=[os.path.basename(p) for p in TRAPS])
def test_every_trap_is_left_without_collision_as_the_scenario_expects(path):
    """Before the fix every method hit the corner seams of trap_u140/u200 (-1.5 / -1.6 m)."""
    s = load_scenario(path)
    r = run_offline(s, 'geometric')
    row = r.row
    assert not row['collision'] and row['min_clearance'] > s.vehicle.length / 2.0, row
    assert row['reached'] == s.expect.reached, row
    if s.expect.reached:
        assert not r.trapped_t_s                 # an outside route exists: never "trapped"


def test_a_closed_box_is_reported_trapped_within_30_s_and_the_vehicle_loiters_safely():
    s = load_scenario(os.path.join(SCENARIOS, 'trap_closed_box.yaml'))
    r = run_offline(s, 'geometric')
    # three of the walls are in view at t = 0, the fourth once the vehicle has turned
    assert r.trapped_t_s and r.trapped_t_s[0] <= 30.0
    # the loiter keeps out of the safety margin n L = 11.6 m of every wall (measured: 16.6 m)
    assert not r.row['collision'] and r.row['min_clearance'] > 11.6
    late = [t for t in r.tick_t_s if t > 100.0]
    assert set(late) <= set(r.trapped_t_s)      # still trapped, still loitering, afterwards
    assert max(abs(v) for v in r.turn_rate_radps) <= s.vehicle.max_turn_rate + 1e-12


def test_inside_an_opened_u_the_course_points_out_of_the_mouth_not_at_the_seams():
    s = load_scenario(os.path.join(SCENARIOS, 'trap_u140.yaml'))
    g = Guidance(GuidanceParams())
    # the vehicle is in the channel when the back wall appears: the common zone forms around it
    g.set_world([o for o in s.obstacles_at(0.0) if o.key in ('1', '2')])
    g.step(VehicleState(260.0, 0.0, 0.0, 2.0, 0.0), s.goal)
    g.set_world(s.obstacles_at(0.0))
    out = g.step(VehicleState(262.0, 0.0, 0.0, 2.0, 0.0), s.goal)
    assert g.open_zones == ('merged:1+2+3',) and g.trapped is None
    # the way out is behind (west), the turn latched: never toward the corners ahead
    assert abs(out.gradient_xy[0]) > 0.0 and out.gradient_xy[0] < 0.0
    # leaving it away from the goal makes it a remembered dead end: the walls are kept when
    # the sonar forgets the back wall, so the vehicle does not fly back into the U
    for x in range(240, 100, -4):
        g.step(VehicleState(float(x), 0.0, 3.14159, -2.0, 0.0), s.goal)
    assert g.dead_ends == ('merged:1+2+3',)
    g.set_world([o for o in s.obstacles_at(0.0) if o.key in ('1', '2')])   # back wall forgotten
    assert len(g.zones) == 1 and g.zones[0].merged                          # still a U
    # once around it (line of sight to the goal clear), the memory is released
    g.step(VehicleState(450.0, 150.0, 0.0, 2.0, 0.0), s.goal)
    assert g.dead_ends == () and not any(z.merged for z in g.zones)


def test_trap_generator_is_seeded_and_valid():
    a, b = scenario_gen.generate_trap_dict(7), scenario_gen.generate_trap_dict(7)
    assert a == b and a['name'] == 'trap_7'
    assert scenario_gen.generate_trap_scenario(7).obstacles
    kinds = {len(scenario_gen.generate_trap_dict(k)['obstacles']) == 3 for k in range(20)}
    assert kinds == {True, False}                       # U of three walls and cups of rocks
    with pytest.raises(ValueError, match='seed'):
        scenario_gen.generate_trap_dict(-1)


@pytest.mark.parametrize('seed', [0, 3, 10, 11])
def test_generated_traps_are_flown_without_collision(seed):
    s = scenario_gen.generate_trap_scenario(seed)
    row = run_offline(s, 'geometric', seed=seed).row
    assert row['reached'] and not row['collision'], row


def test_the_u_seen_by_raw_scans_is_left_without_collision():
    # Collided (-3.0 m, through a corner seam) until the raw-scan tracks were stamped with
    # their latest hit (perception/tracks.py) on top of the walls kept for every opened group:
    # measured at the merge, clearance 27.2 m, turned back by the mouth (path 1202 m). The
    # perception still gives the long walls spurious speeds (issue 17); geometric_2005 and the
    # dipole still leave through the seam (test_scenario_library_flights KNOWN_MISSES).
    s = load_scenario(os.path.join(SCENARIOS, 'scan_trap_u140.yaml'))
    row = run_offline(s, 'geometric').row
    assert not row['collision'] and row['reached'], row


def test_a_latched_turn_is_reversed_when_its_circle_comes_to_cut_a_zone():
    # Trap seed 799 (trap_cup_turn_reversed): the turn back was decided for the course of the
    # moment and kept while the cup came into view. The turn still to go is checked again: a
    # rock appearing on the right-hand turning circle (radius cruise / max rate = 20 m, centre
    # (0, -20)) while the left-hand one (centre (0, 20)) stays clear reverses the latch.
    import math
    from deepc_avoidance.types import Obstacle
    params = GuidanceParams()
    g = Guidance(params)
    g.set_world([], (0.0, 0.0))
    state = VehicleState(0.0, 0.0, 0.0, 2.0, 0.0)
    goal = (-100.0, -1.0)                                # just right of behind: turn right
    assert g.step(state, goal).course_rad == pytest.approx(-0.75 * math.pi)
    rock = Obstacle.circle('r', 20.0, -25.0, 3.0)       # its zone on the right-hand circle
    g.set_world([rock], (0.0, 0.0))
    assert g.step(state, goal).course_rad == pytest.approx(0.75 * math.pi)    # now left
    # Hysteresis: with both circles clear again the reversed turn is kept, not flipped back.
    g.set_world([], (0.0, 0.0))
    assert g.step(state, goal).course_rad == pytest.approx(0.75 * math.pi)


def test_a_latched_turn_is_not_reversed_into_a_worse_circle():
    # Rocks on both turning circles, the left one deeper: the right turn stays latched.
    import math
    from deepc_avoidance.types import Obstacle
    g = Guidance(GuidanceParams())
    g.set_world([], (0.0, 0.0))
    state = VehicleState(0.0, 0.0, 0.0, 2.0, 0.0)
    goal = (-100.0, -1.0)
    assert g.step(state, goal).course_rad == pytest.approx(-0.75 * math.pi)
    g.set_world([Obstacle.circle('r', 20.0, -30.0, 3.0),      # grazes the right-hand circle
                 Obstacle.circle('l', 0.0, 40.0, 3.0)], (0.0, 0.0))   # on the left-hand one
    assert g.step(state, goal).course_rad == pytest.approx(-0.75 * math.pi)


def test_the_way_out_is_predicted_with_the_turn_the_vehicle_has_latched():
    # Trap seed 789 (trap_cup_inner_seams): the way out was predicted turning the shorter way
    # while the vehicle flew its latched turn the other way, deeper into a cup. The prediction
    # turns the way TurnLatch does. Heading east, target behind and a little to the right, a
    # rock on the left-hand turning circle (radius 20 m, centre (0, 20)): latched left the
    # predicted path runs through its zone; latched right, or free (the shorter turn, right),
    # it stays outside every zone.
    import math
    from deepc_avoidance.guidance.evaluator import FieldEvaluator
    from deepc_avoidance.guidance.opening import predict_clearance
    from deepc_avoidance.types import Obstacle, SafetyZone
    params = GuidanceParams()
    g = Guidance(params)
    g.set_world([Obstacle.circle('r', 20.0, 40.0, 3.0)], (0.0, 0.0))
    leaves = g.zones
    ev = FieldEvaluator(params, leaves)
    group = SafetyZone('merged:test', 0.0, 0.0, 500.0, 500.0, 0.0, ('a', 'b'))  # around it
    merged = [(group, (0.0, 0.0, 500.0, 500.0, 1.0, 0.0))]

    def clearance(latch_side):
        return predict_clearance(0.0, 0.0, 0.0, (-300.0, -10.0), frozenset({group.key}), merged,
                                 [], leaves, ev.za, ev, params, use_exit=False,
                                 horizon_s=60.0, latch_side=latch_side)

    assert clearance(1.0) < 0.0                     # left: through the rock's zone
    assert clearance(-1.0) > 0.0 and clearance(None) == clearance(-1.0)
    assert math.isfinite(clearance(None))


def test_a_long_way_turn_is_not_released_into_the_circle_it_avoided():
    # Scan Monte Carlo seed 12: the gradient was 91 deg right of the heading, the right-hand
    # turning circle cut a zone, so the turn was latched left (the long way). The gradient then
    # swung back to 89 deg right: the latch was released ("within 90 deg either way") and the
    # vehicle, 2.4 s into its left turn, turned right into that zone (-2.7 m). Released that
    # way only when the shorter turn would now be chosen.
    import math
    from deepc_avoidance.geometry.zones import ZoneArrays
    from deepc_avoidance.guidance.latch import turn_direction, TurnLatch
    from deepc_avoidance.types import Obstacle
    params = GuidanceParams()
    g = Guidance(params)
    g.set_world([Obstacle.circle('r', 20.0, -25.0, 3.0)], (0.0, 0.0))   # on the right circle
    leaves = ZoneArrays.of(g.zones)
    latch = TurnLatch()
    assert latch.course(math.radians(-91.0), 0.0, 0.0, 0.0, leaves, params) == \
        pytest.approx(0.75 * math.pi)                          # heading + 135 deg
    assert latch.side == 1.0                                   # left: the long way
    back = math.radians(-89.0)                                 # within 90 deg, on the right
    assert turn_direction(back, 0.0, 0.0, 0.0, leaves, params) == 1.0
    assert latch.course(back, 0.0, 0.0, 0.0, leaves, params) == pytest.approx(0.75 * math.pi)
    assert latch.side == 1.0                                   # still latched left
    # with the zone gone the shorter turn is clear: released, the gradient published
    empty = ZoneArrays.of([])
    assert latch.course(back, 0.0, 0.0, 0.0, empty, params) == pytest.approx(back)
    assert latch.side is None


@pytest.mark.parametrize('via_goal, via_exit, go_on', [
    (-12.0, 16.0, False),      # going on now leads into a member zone, the exit is clear
    (-12.0, -1.0, True),       # both lead into one: the way chosen is kept (seed 38)
    (-12.0, 3.5, True),        # an exit within a vehicle length of a zone is no better (590)
    (-2.0, 16.0, True),        # a graze (< half a vehicle length) is not a reason to turn
])
def test_going_on_through_a_group_beside_a_mover_is_predicted_again(monkeypatch, via_goal,
                                                                    via_exit, go_on):
    # Scan Monte Carlo seed 663: a rock field with a mover beside it opened around the vehicle
    # at t = 33.5 s; going on was predicted clear (2.1 m) and, the group having a mover, never
    # checked again. The tracks grew and closed in, and at t = 49 s going on was predicted
    # 13 m into a member zone and the exit 16 m clear; it went on into the seam of two members
    # and collided (-6.2 m). Now going on is predicted again every ROUTE_RECHECK_M and given up
    # for the exit when it leads deeper than ROUTE_DEPTH_FACTOR vehicle lengths into a member
    # zone and the exit stays a vehicle length clear (flown clear by 18.0 m).
    from deepc_avoidance.guidance import opening
    from deepc_avoidance.guidance.evaluator import FieldEvaluator
    from deepc_avoidance.types import Obstacle, SafetyZone
    params = GuidanceParams()
    g = Guidance(params)
    g.set_world([Obstacle.circle('a', 60.0, 40.0, 5.0),
                 Obstacle.circle('mover', 60.0, -60.0, 5.0, 0.0, 1.0)], (0.0, 0.0))
    leaves = g.zones
    ev = FieldEvaluator(params, leaves)
    group = SafetyZone('merged:a+b', 50.0, 0.0, 200.0, 100.0, 0.0, ('a', 'b'))
    merged = [(group, (50.0, 0.0, 200.0, 100.0, 1.0, 0.0))]
    calls = []

    def scripted(*args, use_exit, horizon_s=None, latch_side=None):
        calls.append((args[0], use_exit))
        if len(calls) <= 2:                    # when the group opens: going on is clear
            return 5.0 if not use_exit else 1.0
        return via_exit if use_exit else via_goal

    monkeypatch.setattr(opening, 'predict_clearance', scripted)
    zones = opening.OpenedZones()
    zones.set_open(frozenset({group.key}))
    obstacles = list(g._cache.obstacles)
    step = params.vehicle_length_m
    for x in (0.0, 0.5 * opening.ROUTE_RECHECK_M):      # opened; then not yet due again
        zones.decide(x, 0.0, 0.0, (400.0, 0.0), merged, obstacles, leaves, ev.za, ev, params)
        assert zones._go_on[group.key] is True
    assert len(calls) == 2
    zones.decide(opening.ROUTE_RECHECK_M + step, 0.0, 0.0, (400.0, 0.0), merged, obstacles,
                 leaves, ev.za, ev, params)
    assert zones._go_on[group.key] is go_on
    deep = via_goal < -opening.ROUTE_DEPTH_FACTOR * params.vehicle_length_m
    assert [u for _, u in calls[2:]] == ([False, True] if deep else [False])
