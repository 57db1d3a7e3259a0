"""Tests of the guidance step and field: analytic oracles, properties and a closed loop."""

import math

from deepc_avoidance.geometry import equations as eq
from deepc_avoidance.geometry.zones import radial_distance, ZoneArrays
from deepc_avoidance.guidance import Guidance
from deepc_avoidance.guidance.evaluator import FieldEvaluator, member_rows, nearest_member
from deepc_avoidance.sim.vehicle import Vehicle, VehicleParams
from deepc_avoidance.types import GuidanceParams, METHODS, Obstacle, SafetyZone, VehicleState
from hypothesis import assume, given, settings, strategies as st
import numpy as np
import pytest


GOAL = (300.0, 0.0)


def make(method='geometric', obstacles=(), current=(0.0, 0.0), **kw):
    g = Guidance(GuidanceParams(method=method, **kw))
    g.set_world(list(obstacles), current)
    return g


def analytic_tangent(p, c, radius, side):
    """Return the unit tangent from p to the circle (c, radius), passing on `side` (+1 left)."""
    d = np.asarray(c, float) - np.asarray(p, float)
    beta = math.asin(radius / np.linalg.norm(d))
    # Passing with the obstacle on the right (vehicle left of the axis) turns the course left.
    return eq.rotate(eq.unit(d), np.array(side * beta))


@pytest.mark.parametrize('method', METHODS + ('apf',))
def test_free_space_goes_straight_to_goal(method):
    out = make(method).step(VehicleState(10.0, 20.0, 1.0, 2.0, 0.0), (110.0, 20.0))
    assert out.gradient_xy == pytest.approx((1.0, 0.0))
    assert out.course_rad == pytest.approx(0.0)
    assert out.turn_rate_radps == pytest.approx(0.0, abs=1e-12)
    assert out.sector == 0 and out.active_zone is None


@pytest.mark.parametrize('method', ['geometric', 'geometric_2005'])
@pytest.mark.parametrize('y0', [3.0, -3.0, 12.0])
def test_tangent_to_a_blocking_circle(method, y0):
    # r + n L = 12 + 11.6 = 23.6 m >= 20 m (the flyable radius), so both methods use R = 23.6.
    g = make(method, [Obstacle.circle('1', 150.0, 0.0, 12.0)])
    out = g.step(VehicleState(0.0, y0, 0.0, 2.0, 0.0), GOAL)
    assert out.sector == 1 and g.zones[0].a_m == pytest.approx(23.6)
    expect = analytic_tangent((0.0, y0), (150.0, 0.0), 23.6, math.copysign(1.0, y0))
    assert out.gradient_xy == pytest.approx(tuple(expect), abs=1e-9)


def test_tangent_to_an_ellipse_touches_it():
    ob = Obstacle('e', 150.0, 10.0, 40.0, 15.0, 0.5)
    g = make('geometric_2005', [ob])
    z = g.zones[0]
    out = g.step(VehicleState(0.0, 0.0, 0.0, 2.0, 0.0), GOAL)
    assert out.sector == 1
    ts = np.linspace(0.0, 400.0, 40001)
    ray = np.array([0.0, 0.0]) + ts[:, None] * np.array(out.gradient_xy)[None, :]
    rho = np.linalg.norm(eq.to_display_space(ray, np.array([z.cx_m, z.cy_m]), z.theta_rad,
                                             z.a_m, z.b_m), axis=-1)
    assert rho.min() == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize('method', METHODS)
def test_radial_escape_inside_the_zone(method):
    g = make(method, [Obstacle.circle('1', 100.0, 50.0, 20.0)])
    out = g.step(VehicleState(100.0 + 3.0, 50.0 + 4.0, 0.0, 2.0, 0.0), (100.0, 400.0))
    assert out.inside_zone and out.sector == 3
    if method != 'dipole':      # deep inside: exactly radial (eq. 2)
        assert out.gradient_xy == pytest.approx((0.6, 0.8), abs=1e-9)
    else:                       # the dipole's charge pushes outward as well
        assert np.dot(out.gradient_xy, (0.6, 0.8)) > 0.5


@pytest.mark.parametrize('method', ['geometric', 'geometric_2005'])
def test_moving_obstacle_and_current_block_a_line_the_static_zone_leaves_clear(method):
    vehicle = VehicleState(0.0, 0.0, 0.0, 2.0, 0.0)
    static = make(method, [Obstacle.circle('1', 150.0, 30.0, 5.0)])
    assert static.step(vehicle, GOAL).sector == 2
    mover = make(method, [Obstacle.circle('1', 150.0, 30.0, 5.0, vx_mps=0.0, vy_mps=-1.0)])
    assert mover.step(vehicle, GOAL).sector == 1
    drift = make(method, [Obstacle.circle('1', 150.0, 30.0, 5.0)], current=(0.0, 1.0))
    assert drift.step(vehicle, GOAL).sector == 1


def test_d_line_switching_is_continuous_across_the_boundary_line():
    obs = [Obstacle.circle('a', 100.0, -40.0, 8.0), Obstacle.circle('b', 100.0, 40.0, 8.0)]
    g = make('geometric', obs)
    xs = np.linspace(20.0, 200.0, 1801)
    for y in (-10.0, 0.0, 7.0):
        pts = np.stack([xs, np.full_like(xs, y)], -1)
        gg = g.field(pts, GOAL)
        jumps = np.linalg.norm(np.diff(gg, axis=0), axis=-1)
        assert jumps.max() < 0.02, f'field jumps by {jumps.max()} at y={y}'
        cross_bisector = g.field(np.array([[60.0, -0.01], [60.0, 0.01]]), GOAL)
        assert np.linalg.norm(cross_bisector[0] - cross_bisector[1]) < 1e-3


def _zone_points(g, rng, n):
    """Random points plus points exactly on zone boundaries, ring edges and centres."""
    pts = [rng.uniform(-100.0, 400.0, size=(n, 2))]
    p = g.params
    for z in g.zones:
        t = rng.uniform(0, 2 * np.pi, 16)
        circle = np.stack([np.cos(t), np.sin(t)], -1)
        for scale in (0.0, 1e-9, 1.0 - p.inner_ring_m / z.b_m, 1.0, 1.0 + p.ring_width_m / z.b_m):
            pts.append(eq.point_from_display_space(circle * scale, np.array([z.cx_m, z.cy_m]),
                                                   z.theta_rad, z.a_m, z.b_m))
    return np.vstack(pts)


obstacle_st = st.builds(
    lambda x, y, a, r, yaw, vx, vy: Obstacle(f'{x:.3f}', x, y, a, a * r, yaw, vx, vy),
    st.floats(0.0, 300.0), st.floats(-100.0, 100.0), st.floats(0.5, 40.0), st.floats(0.1, 1.0),
    st.floats(-3.2, 3.2), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))


@settings(max_examples=40)
@given(st.lists(obstacle_st, max_size=5), st.sampled_from(METHODS + ('apf',)),
       st.integers(0, 1000))
def test_gradient_is_a_finite_unit_vector_everywhere(obstacles, method, seed):
    g = make(method, obstacles, current=(0.2, -0.3))
    pts = _zone_points(g, np.random.default_rng(seed), 200)
    gg = g.field(pts, GOAL)
    assert np.all(np.isfinite(gg))
    assert np.allclose(np.linalg.norm(gg, axis=-1), 1.0, atol=1e-9)
    for x, y in pts[::25]:
        out = g.step(VehicleState(float(x), float(y), 0.3, 1.5, 0.5), GOAL)
        assert all(map(math.isfinite, (*out.gradient_xy, out.course_rad, out.turn_rate_radps)))
        assert math.hypot(*out.gradient_xy) == pytest.approx(1.0)


@settings(max_examples=25)
@given(st.lists(obstacle_st, min_size=1, max_size=4), st.sampled_from(METHODS + ('apf',)),
       st.integers(0, 1000))
def test_scalar_step_path_equals_vectorised_field(obstacles, method, seed):
    g = make(method, obstacles)
    pts = np.random.default_rng(seed).uniform(-50.0, 350.0, size=(60, 2))
    goal = np.array(GOAL)
    vec = g.field(pts, GOAL)
    ev = FieldEvaluator(g.params, g.zones)            # the same zones, one point at a time

    def free_side(i, p):
        c = ev.za.centre[i]
        return 1.0 if eq.cross(eq.unit(goal - c), p - c) >= 0.0 else -1.0

    for k, p in enumerate(pts):
        gx, gy, _, _, _ = ev.field_point(p[0], p[1], GOAL, lambda i: free_side(i, p))
        assert (gx, gy) == pytest.approx(tuple(vec[k]), abs=1e-9)


zone_st = st.tuples(st.floats(-40.0, 40.0), st.floats(-40.0, 40.0), st.floats(12.0, 60.0),
                    st.floats(0.3, 1.0), st.floats(-math.pi, math.pi))


def _outward_normal(za, k, p):
    """Return the outward normal at p of zone k's ellipse scaled through p (eqs. 10-12)."""
    xt = eq.to_display_space(p[None, :], za.centre[k], za.theta[k], za.a[k], za.b[k])[0]
    return eq.unit(eq.rotate(np.array([xt[0] / za.a[k], xt[1] / za.b[k]]), za.theta[k]))


@settings(max_examples=40)
@given(zone_st, zone_st, st.integers(0, 1000))
def test_inside_overlapping_zones_the_field_never_leads_deeper_into_either(z1, z2, seed):
    # Two overlapping single zones, as the members of an opened common zone are: G at a point
    # inside one or both, SLIDE_DEPTH_M deep or more, has no component against the outward
    # normal of either (it leads out, or slides along the zone it would have entered), at
    # single points and on grids alike. Without the rule, n's field blended in by eqs.
    # (15)-(17) points into m, and inside both the two escapes can (scan Monte Carlo seeds 425
    # and 960). The depth keeps the corner this puts in a gradient line out of reach of the
    # turn rate's central difference from outside the zones.
    from deepc_avoidance.guidance.core import FD_STEP_M
    from deepc_avoidance.guidance.evaluator import SLIDE_DEPTH_M
    assert SLIDE_DEPTH_M >= FD_STEP_M
    from deepc_avoidance.types import SafetyZone
    zones = tuple(SafetyZone(str(k), x, y, a, max(f * a, 6.0), th)
                  for k, (x, y, a, f, th) in enumerate((z1, z2)))
    ev = FieldEvaluator(GuidanceParams(method='geometric'), zones)
    pts = np.random.default_rng(seed).uniform(-100.0, 100.0, size=(400, 2))
    d = radial_distance(pts, ev.za)
    pts = pts[np.min(d, axis=1) < 0.0]
    assume(len(pts) > 0)
    goal = np.array(GOAL)
    vec = ev.field(pts, goal)
    for k, p in enumerate(pts):
        sides = {i: 1.0 if eq.cross(eq.unit(goal - ev.za.centre[i]), p - ev.za.centre[i]) >= 0.0
                 else -1.0 for i in range(2)}
        gx, gy, _, _, _ = ev.field_point(p[0], p[1], GOAL, lambda i: sides[i])
        assert (gx, gy) == pytest.approx(tuple(vec[k]), abs=1e-9)
        for i in range(2):
            if radial_distance(p[None, :], ev.za)[0, i] < -SLIDE_DEPTH_M:
                assert float(np.dot((gx, gy), _outward_normal(ev.za, i, p))) >= -1e-9


def _escape_from_the_equations(ev, k, p):
    """§2.6 escape at point p inside merged zone k, from the equations in numpy (reference)."""
    za, members = ev.za, ev.members(k)
    pt = p[None, :]
    xt = eq.to_display_space(pt, za.centre[k], za.theta[k], za.a[k], za.b[k])[0]
    normal = eq.unit(eq.rotate(np.array([xt[0] / za.a[k], xt[1] / za.b[k]]), za.theta[k]))
    dm = radial_distance(pt, members)[0]
    j = int(np.argmin(dm))
    away = eq.unit(p - members.centre[j])
    w = float(np.clip(1.0 - dm[j] / max(ev.params.inner_ring_m, 1e-6), 0.0, 1.0))
    direction = eq.unit(w * away + (1.0 - w) * normal)
    direction = direction if np.linalg.norm(direction) > 0.5 else (
        normal if np.linalg.norm(normal) > 0.5 else np.array([1.0, 0.0]))
    return direction, bool(dm[j] < 0.0)


@settings(max_examples=25)
@given(st.integers(0, 10_000))
def test_merged_escape_at_one_point_equals_the_array_version_bit_for_bit(seed):
    # The step's one-point escape (float arithmetic) and the paper's equations in numpy are the
    # same operations in the same order: the same bits, so flights do not depend on which ran.
    rng = np.random.default_rng(seed)
    obstacles = [Obstacle.circle(str(i), 100.0 + 18.0 * i + rng.uniform(-3, 3),
                                 rng.uniform(-6, 6), rng.uniform(5, 12)) for i in range(4)]
    g = make('geometric', obstacles)
    ev = FieldEvaluator(g.params, g.zones)
    merged = [k for k, z in enumerate(ev.zones) if z.merged]
    assert merged                                    # the four zones overlap into one
    k = merged[0]
    members = ev.members(k)
    ring_m = g.params.inner_ring_m
    # Points around the members' boundaries: inside a member (its escape alone) and in the
    # band where the escape blends into the common zone's normal.
    j = rng.integers(0, len(members), 400)
    angle = rng.uniform(-math.pi, math.pi, 400)
    reach = members.a[j] + rng.uniform(-3.0, ring_m + 3.0, 400)
    pts = members.centre[j] + reach[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    d = radial_distance(pts, ev.za)[:, k]
    pts, d = pts[d < 0.0], d[d < 0.0]
    d_member = radial_distance(pts, members).min(axis=1)
    assert (d_member < 0.0).sum() > 10 and ((d_member > 0.0) & (d_member < ring_m)).sum() > 10
    directions, in_member = ev.merged_escape(pts, np.full(len(pts), k), d)
    reference = [_escape_from_the_equations(ev, k, p) for p in pts]
    assert directions.tolist() == [r[0].tolist() for r in reference]
    assert in_member.tolist() == [r[1] for r in reference]
    for p, direction, inside in zip(pts, directions, in_member):
        assert ev.merged_escape_point(float(p[0]), float(p[1]), k) == (
            (float(direction[0]), float(direction[1])), bool(inside))


@pytest.mark.parametrize('seed', range(4))
def test_nearest_member_is_radial_distance_and_argmin_bit_for_bit(seed):
    """The bounded float search finds the member and distance the array call finds."""
    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, 60))
    zones = tuple(SafetyZone(f'z{i}', float(x), float(y), float(a), float(a / ratio), float(th))
                  for i, (x, y, a, ratio, th) in enumerate(zip(
                      rng.uniform(0.0, 300.0, count), rng.uniform(0.0, 60.0, count),
                      rng.uniform(5.0, 40.0, count), rng.uniform(1.0, 4.0, count),
                      rng.uniform(-math.pi, math.pi, count))))
    za = ZoneArrays.of(zones)
    rows = member_rows(za)
    pts = np.concatenate([rng.uniform([-50.0, -50.0], [350.0, 110.0], (3000, 2)),
                          za.centre,                        # at a centre: rho = 0
                          za.centre + [[1e-13, 0.0]]])
    inside = 0
    for px, py in pts.tolist():
        d = radial_distance(np.array([[px, py]]), za)[0]
        j = int(np.argmin(d))
        assert nearest_member(rows, px, py) == (j, float(d[j]))
        inside += float(d[j]) < 0.0
    assert inside > 2 * count                               # inside members, not only outside


def _integrate(g, start, goal, step_m=0.25, max_len_m=700.0):
    """Follow a gradient line (midpoint rule) with side memory, as a vehicle would."""
    p = np.array(start, float)
    pts = [p.copy()]
    for _ in range(int(max_len_m / step_m)):
        if np.hypot(*(np.array(goal) - p)) < 2.0:
            break
        g1 = g.step(VehicleState(p[0], p[1], 0.0, 0.0, 0.0), goal).gradient_xy
        mid = p + 0.5 * step_m * np.array(g1)
        g2 = g.step(VehicleState(mid[0], mid[1], 0.0, 0.0, 0.0), goal).gradient_xy
        p = p + step_m * np.array(g2)
        pts.append(p.copy())
    return np.array(pts)


@settings(max_examples=30)
@given(st.sampled_from(METHODS), st.floats(-60.0, 60.0), st.floats(-150.0, 60.0),
       st.floats(8.0, 30.0))
def test_gradient_lines_from_outside_never_enter_the_zone(method, y0, x0, radius):
    g = make(method, [Obstacle.circle('1', 100.0, 0.0, radius)])
    zone_r = g.zones[0].a_m
    assume(math.hypot(x0 - 100.0, y0) > zone_r + 0.5)       # a start outside the zone
    # The dipole's stagnation point lies on the axis, at R behind the zone's front (§2.1,
    # test_geometry.py): a line started on the axis ends in it, 0.35 m inside the zone, and
    # one started 1e-6 m off it passes 0.35 m inside (1e-3 m off: 0.03 m outside; measured).
    # The symmetric case is the dipole's known defect (symmetric_axis collides, see
    # test_scenario_library_flights.py), not part of this property.
    assume(method != 'dipole' or abs(y0) >= 1e-3)
    line = _integrate(g, (x0, y0), GOAL)
    dist = np.hypot(line[:, 0] - 100.0, line[:, 1])
    # Every method keeps the safety circle R = r + n L; the line may graze the zone it follows.
    assert dist.min() >= radius + g.params.safety_margin_m - 0.05
    assert np.hypot(*(line[-1] - GOAL)) < 2.0


def test_no_side_flip_near_the_symmetry_axis():
    g = make('geometric', [Obstacle.circle('1', 150.0, 0.0, 12.0)])
    left = g.step(VehicleState(40.0, 0.4, 0.0, 2.0, 0.0), GOAL)
    assert left.gradient_xy[1] > 0.0                       # passes on the left (north)
    for y in (-0.4, -2.0, -5.0, 1.0, -5.5):                 # jitter within the hysteresis
        assert g.step(VehicleState(45.0, y, 0.0, 2.0, 0.0), GOAL).gradient_xy[1] > 0.0
    far = g.step(VehicleState(50.0, -7.0, 0.0, 2.0, 0.0), GOAL)   # 7 m > 5.8 m beyond the axis
    assert far.gradient_xy[1] < 0.0
    g.reset()
    on_axis = g.step(VehicleState(40.0, 0.0, 0.0, 2.0, -0.1), GOAL)
    assert on_axis.gradient_xy[1] < 0.0                     # from the velocity when e == 0


def test_corners_stay_finite():
    ob = Obstacle.circle('1', 100.0, 0.0, 10.0)
    for method in METHODS + ('apf',):
        g = make(method, [ob, Obstacle.circle('2', 100.0, 0.0, 10.0)])   # coincident
        assert len(g.zones) == 1 and g.zones[0].merged
        for state in (VehicleState(100.0, 0.0, 0.0, 2.0, 0.0),           # at the centre
                      VehicleState(300.0, 0.0, 0.5, 2.0, 0.0)):          # at the goal
            out = g.step(state, GOAL)
            assert all(map(math.isfinite, (*out.gradient_xy, out.course_rad,
                                           out.turn_rate_radps)))
        zero_ring = make(method, [ob], ring_width_m=0.0)
        out = zero_ring.step(VehicleState(100.0, 21.6, 0.0, 2.0, 0.0), GOAL)   # on R
        assert math.hypot(*out.gradient_xy) == pytest.approx(1.0)


def test_thousand_obstacles():
    rng = np.random.default_rng(7)
    obs = [Obstacle.circle(str(i), rng.uniform(0, 30000), rng.uniform(-15000, 15000),
                           rng.uniform(1.0, 10.0)) for i in range(1000)]
    g = make('geometric', obs)
    assert len(g.zones) > 900
    out = g.step(VehicleState(-10.0, 0.0, 0.0, 2.0, 0.0), (30010.0, 0.0))
    assert math.hypot(*out.gradient_xy) == pytest.approx(1.0)


def _loiter_flight(method, obstacles, goal, t_s=900.0):
    g = make(method, obstacles)
    v = Vehicle(VehicleParams(max_turn_rate_radps=0.5), x_m=0.0, y_m=3.0)
    rates, xy = [], []
    for _ in range(int(t_s / 0.1)):
        s = v.state
        out = g.step(VehicleState(s.x_m, s.y_m, s.yaw_rad, s.vx_mps, s.vy_mps), goal)
        assert out.goal_in_zone
        v.step(0.1, course_rad=out.course_rad, turn_rate_ff_radps=out.turn_rate_radps)
        rates.append(out.turn_rate_radps)
        xy.append((s.x_m, s.y_m))
    return g, np.array(rates), np.array(xy)


def test_goal_inside_a_zone_is_reported_and_the_vehicle_loiters_on_a_circle_beside_it():
    rock = Obstacle.circle('1', 200.0, 0.0, 10.0)         # zone radius 10 + 2 * 5.8 = 21.6 m
    goal = (205.0, 0.0)                                   # 5 m from the rock: inside the zone
    g, rates, xy = _loiter_flight('geometric', [rock], goal)
    # The circle: radius rho = 2 m/s / 0.1 rad/s = 20 m, L = 5.8 m outside the zone at the
    # boundary point nearest the goal, P = (221.6, 0): S = P + (20 + 5.8) (1, 0).
    sx, sy, radius, circulation = g.loiter_circle
    assert (sx, sy, radius) == pytest.approx((247.4, 0.0, 20.0))
    late = xy[-3000:]
    to_s = np.hypot(late[:, 0] - sx, late[:, 1] - sy)
    assert to_s.min() > 18.0 and to_s.max() < 22.0        # on the circle, bounded
    to_rock = np.hypot(xy[:, 0] - 200.0, xy[:, 1])
    assert to_rock.min() > 21.6 - 0.05                    # around the zone on the way, never in
    assert np.hypot(late[:, 0] - 200.0, late[:, 1]).min() > 21.6 + 2.9   # loiter: L/2 clear
    late_r = rates[-3000:]
    # No oscillation: one sign; flown at the design rate v / rho = 0.1 rad/s.
    assert np.all(late_r * circulation >= -1e-9)
    assert np.abs(late_r).max() <= 0.1 + 1e-3 and np.abs(late_r).mean() > 0.09
    assert np.abs(rates).max() <= 0.1 + 1e-3              # the way in is flyable as well


def test_goal_zone_loiter_falls_back_to_the_zone_boundary_when_the_circle_is_not_clear():
    # A second rock 60 m beside S: its zone comes within 2.5 loiter radii of S, so there is
    # no circle; the vehicle is led around the goal's zone as the field alone does (the
    # field line is the zone boundary itself), never enters the second zone and stays near
    # the goal. Following the boundary line the vehicle cuts into the goal's zone by its
    # tracking lag (README "Goal inside a safety zone"): measured 0.42 m, at (217.8, -11.5),
    # on the side away from the second rock. The run is deterministic (no DDS, fixed step),
    # so 0.5 m only leaves room for floating-point differences between platforms.
    rocks = [Obstacle.circle('1', 200.0, 0.0, 10.0), Obstacle.circle('2', 247.4, 60.0, 5.0)]
    goal = (205.0, 0.0)
    g, rates, xy = _loiter_flight('geometric', rocks, goal)
    assert g.loiter_circle is None
    assert np.hypot(xy[:, 0] - 200.0, xy[:, 1]).min() > 21.6 - 0.5
    assert np.hypot(xy[:, 0] - 247.4, xy[:, 1] - 60.0).min() > 20.0 - 0.05
    late = xy[-3000:]
    assert np.hypot(late[:, 0] - goal[0], late[:, 1] - goal[1]).max() < 80.0
    assert np.all(np.isfinite(rates))


def fly(method, obstacles, start, goal, *, vehicle_rate=0.5, dt=0.1, t_max=800.0):
    """Fly the closed loop: guidance max_turn_rate = vehicle_rate, DeepC-like vehicle."""
    g = make(method, obstacles, max_turn_rate_radps=vehicle_rate)
    v = Vehicle(VehicleParams(max_turn_rate_radps=vehicle_rate), x_m=start[0], y_m=start[1],
                yaw_rad=start[2])
    length, rates, clearance = 0.0, [], math.inf
    for _ in range(int(t_max / dt)):
        s = v.state
        if math.hypot(goal[0] - s.x_m, goal[1] - s.y_m) < 5.0:
            return {'reached': True, 'length': length, 'peak': max(map(abs, rates)),
                    'clear': clearance}
        out = g.step(VehicleState(s.x_m, s.y_m, s.yaw_rad, s.vx_mps, s.vy_mps), goal)
        rates.append(out.turn_rate_radps)
        n = v.step(dt, course_rad=out.course_rad, turn_rate_ff_radps=out.turn_rate_radps)
        length += math.hypot(n.x_m - s.x_m, n.y_m - s.y_m)
        clearance = min([clearance] + [math.hypot(n.x_m - o.x_m, n.y_m - o.y_m) - o.a_m
                                       for o in obstacles])
    return {'reached': False, 'length': length, 'peak': max(map(abs, rates)), 'clear': clearance}


CLOSED_LOOP_CASES = {
    'oblique_circle': ([Obstacle.circle('1', 150.0, 10.0, 12.0)], (0.0, 0.0, 0.0), (300.0, 0.0)),
    'near_axis': ([Obstacle.circle('1', 150.0, 1.0, 12.0)], (0.0, 0.0, 0.0), (300.0, 0.0)),
    'two_rocks': ([Obstacle.circle('1', 120.0, 8.0, 10.0),
                   Obstacle.circle('2', 250.0, -10.0, 15.0)], (0.0, 0.0, 0.0), (400.0, 0.0)),
}


@pytest.mark.parametrize('case', sorted(CLOSED_LOOP_CASES))
def test_closed_loop_geometric_is_flyable_and_not_longer_than_dipole(case):
    obstacles, start, goal = CLOSED_LOOP_CASES[case]
    runs = {m: fly(m, obstacles, start, goal) for m in METHODS}
    print(case, {m: {k: round(v, 3) for k, v in r.items()} for m, r in runs.items()})
    geo = runs['geometric']
    assert all(r['reached'] for r in runs.values())
    # The vehicle could turn at 0.5 rad/s; geometric never asks for more than 0.1 rad/s.
    assert geo['peak'] <= 0.1 + 1e-9
    assert geo['clear'] >= 11.6 - 0.5
    assert geo['length'] <= runs['dipole']['length']


@pytest.mark.parametrize('method', ['geometric', 'geometric_2005'])
def test_inside_a_merged_zone_the_vehicle_is_led_out_away_from_its_members(method):
    obs = [Obstacle.circle(str(i), 100.0 + 30.0 * i, 0.0, 8.0) for i in range(3)]
    g = make(method, obs)
    (common,) = g.zones
    assert common.merged and len(common.members) == 3
    members = ZoneArrays.of(common.member_zones)
    for start in ((130.0, 25.0), (115.0, -22.0), (160.0, 21.0)):
        p = np.array(start)
        assert radial_distance(p[None, :], ZoneArrays.of([common]))[0, 0] < 0.0
        assert radial_distance(p[None, :], members)[0].min() > 0.0
        line = _integrate(g, start, (130.0, 400.0), max_len_m=600.0)
        d_members = radial_distance(line, members).min(axis=1)
        d_common = radial_distance(line, ZoneArrays.of([common]))[:, 0]
        assert d_members.min() > 0.0, 'the escape entered a member zone'
        assert d_common[-1] > 0.0 and np.hypot(*(line[-1] - (130.0, 400.0))) < 2.0


def _two_rocks(half_gap_m):
    """Two rocks of 8 m whose 20 m zones (geometric) are 2 * half_gap_m apart across y = 0."""
    return [Obstacle.circle('a', 100.0, 20.0 + half_gap_m, 8.0),
            Obstacle.circle('b', 100.0, -20.0 - half_gap_m, 8.0)]


def test_a_common_zone_that_forms_around_the_vehicle_is_opened_until_the_vehicle_is_out():
    inside = VehicleState(85.0, 0.0, 0.0, 2.0, 0.0)      # between the rocks, outside both zones
    g = make(obstacles=_two_rocks(1.0))
    assert len(g.zones) == 2 and g.open_zones == ()
    g.step(inside, GOAL)
    g.set_world(_two_rocks(-1.0))                        # the gap closes: one common zone
    (common,) = g.zones
    assert common.merged
    assert radial_distance(np.array([[85.0, 0.0]]), ZoneArrays.of(g.zones))[0, 0] < 0.0
    out = g.step(inside, GOAL)
    assert g.open_zones == (common.key,)
    assert out.active_zone in ('a', 'b') and not out.inside_zone
    # Outside its ellipse the common zone closes and is passed as one zone.
    out = g.step(VehicleState(20.0, 0.0, 0.0, 2.0, 0.0), GOAL)
    assert g.open_zones == () and out.active_zone == common.key


def test_a_vehicle_that_enters_an_existing_common_zone_gets_its_escape_not_the_members():
    g = make(obstacles=_two_rocks(-1.0))
    (common,) = g.zones
    assert g.step(VehicleState(20.0, 0.0, 0.0, 2.0, 0.0), GOAL).active_zone == common.key
    out = g.step(VehicleState(85.0, 0.0, 0.0, 2.0, 0.0), GOAL)
    assert g.open_zones == ()
    assert out.active_zone == common.key and out.inside_zone and out.sector == 3


def test_course_through_a_reversal_keeps_one_turn_direction():
    g = make()
    yaw = 0.0
    out = g.step(VehicleState(0.0, 0.0, yaw, 2.0, 0.0), (-100.0, 1.0))   # goal just left of behind
    assert out.course_rad == pytest.approx(0.75 * math.pi)              # heading + 135 deg, left
    out = g.step(VehicleState(0.0, 0.0, yaw, 2.0, 0.0), (-100.0, -1.0))  # now just right of behind
    assert math.atan2(out.gradient_xy[1], out.gradient_xy[0]) < -0.9 * math.pi
    assert out.course_rad == pytest.approx(0.75 * math.pi)              # still turning left
    # Within 90 deg of the heading the latch is released and the course is the gradient's.
    out = g.step(VehicleState(0.0, 0.0, math.radians(100.0), 2.0, 0.0), (-100.0, -1.0))
    assert out.course_rad == pytest.approx(math.atan2(out.gradient_xy[1], out.gradient_xy[0]))
    # Without memory (a new guidance) the same geometry turns the short way, to the right.
    out = make().step(VehicleState(0.0, 0.0, 0.0, 2.0, 0.0), (-100.0, -1.0))
    assert out.course_rad == pytest.approx(-0.75 * math.pi)


def test_a_reversal_turns_the_long_way_when_the_short_turning_circle_cuts_a_zone():
    rock = Obstacle.circle('r', 20.0, -25.0, 3.0)         # zone of 20 m on the right-turn circle
    goal = (-200.0, -5.0)                                 # behind, slightly to the right
    state = VehicleState(0.0, 0.0, 0.0, 2.0, 0.0)
    free = make().step(state, goal)
    assert free.course_rad == pytest.approx(-0.75 * math.pi)   # short way: right
    g = make(obstacles=[rock])
    assert radial_distance(np.array([[0.0, 0.0]]), ZoneArrays.of(g.zones))[0, 0] > 0.0
    out = g.step(state, goal)
    assert out.sector == 2                                 # the rock does not block the goal
    assert out.course_rad == pytest.approx(0.75 * math.pi)     # long way: left, clear of it


def test_the_reversal_latch_releases_exactly_when_the_gradient_is_within_90_deg():
    from deepc_avoidance.guidance.latch import TurnLatch
    params = GuidanceParams()
    leaves = ZoneArrays.of([])
    latch = TurnLatch()
    gradient = math.radians(-170.0)                       # behind, to the right
    latch.side = 1.0                                      # latched left (the long way)
    # 190 deg to go on the left: published at heading + 135 deg
    assert latch.course(gradient, 0.0, 0.0, 0.0, leaves, params) == \
        pytest.approx(0.75 * math.pi)
    # The vehicle turns left; 90.5 deg still to go on the latched side: latched, the gradient
    # (within 135 deg) is published as it is.
    yaw = gradient - math.radians(90.5) + 2.0 * math.pi
    assert latch.course(gradient, yaw, 0.0, 0.0, leaves, params) == pytest.approx(gradient)
    assert latch.side == 1.0
    # 89.5 deg to go: released.
    yaw = gradient - math.radians(89.5) + 2.0 * math.pi
    assert latch.course(gradient, yaw, 0.0, 0.0, leaves, params) == pytest.approx(gradient)
    assert latch.side is None
    # Released, a gradient 100 deg to the right latches the short way (right), not the old one.
    latch.course(yaw - math.radians(100.0), yaw, 0.0, 0.0, leaves, params)
    assert latch.side == -1.0
    # "Either way": within 90 deg on the other side of the heading releases it too.
    assert latch.course(yaw + math.radians(89.5), yaw, 0.0, 0.0, leaves, params) == \
        pytest.approx(yaw + math.radians(89.5))
    assert latch.side is None


def _escape_toward(method, gap_m):
    """Place a vehicle 15 m deeper than the inner ring in rock a's zone, on its ray to rock b.

    Rock b's zone lies ``gap_m`` beyond a's boundary on that ray (the zones do not overlap), the
    goal is on the other side of a: a's radial escape (eq. 2) points straight at b.
    """
    g = make(method, [Obstacle.circle('a', 100.0, 0.0, 20.0)])
    (za,) = g.zones
    ring = g.params.inner_ring_m
    rb = 8.0
    gb = make(method, [Obstacle.circle('b', 0.0, 0.0, rb)])
    zb_r = gb.zones[0].a_m                                  # b's zone radius
    bx = 100.0 - za.a_m - gap_m - zb_r
    g = make(method, [Obstacle.circle('a', 100.0, 0.0, 20.0), Obstacle.circle('b', bx, 0.0, rb)])
    assert len(g.zones) == 2 and not any(z.merged for z in g.zones)
    p = (100.0 - (za.a_m - ring - 15.0), 0.5)
    return g, p, [z for z in g.zones if z.key == 'b'][0]


def _ray_depth_in(p, direction, zone):
    """Return how deep [m] the ray from p along ``direction`` cuts ``zone`` (< 0: it does)."""
    ray = np.array(p) + np.linspace(0.0, 300.0, 601)[:, None] * np.asarray(direction)
    return float(radial_distance(ray, ZoneArrays.of([zone]))[:, 0].min())


def test_inside_a_zone_the_escape_goes_round_the_next_zone_it_would_lead_into():
    # Inside zone a its field leads out radially (eq. 2), here straight at zone b 6 m beyond:
    # a vehicle turning at 0.1 rad/s (20 m radius) cannot turn away in 6 m (scan Monte Carlo
    # seeds 12 and 88: into a rock it had tracked for 40-60 s). The escape takes b's tangent
    # (eq. 3) toward a far target along it: the ray along G passes b's zone, it does not cut it.
    g, p, zb = _escape_toward('geometric', 6.0)
    out = g.step(VehicleState(p[0], p[1], math.pi, 2.0, 0.0), GOAL)
    assert out.inside_zone
    radial = eq.unit(np.array(p) - (100.0, 0.0))
    assert _ray_depth_in(p, radial, zb) < -5.0              # the radial escape cuts b's zone
    assert _ray_depth_in(p, out.gradient_xy, zb) > -1e-6    # G passes it
    # Still away from a: the escape does not lead back in.
    assert float(np.dot(out.gradient_xy, radial)) > 0.0
    # The many-point field (pictures) steers it the same way.
    assert g.field(np.array([p]), GOAL)[0] == pytest.approx(out.gradient_xy, abs=1e-9)


@pytest.mark.parametrize('method', ('geometric', 'geometric_2005'))
def test_inside_a_zone_an_escape_that_misses_the_next_zone_is_the_radial_one(method):
    g, p, zb = _escape_toward(method, 6.0)
    q = (200.0 - p[0], p[1])                                # the mirror point: escape away from b
    out = g.step(VehicleState(q[0], q[1], 0.0, 2.0, 0.0), GOAL)
    radial = eq.unit(np.array(q) - (100.0, 0.0))
    assert out.gradient_xy == pytest.approx(tuple(radial), abs=1e-9)


def test_the_literal_2005_construction_keeps_the_radial_escape():
    # geometric_2005 is the paper's construction as printed: eq. (2) inside the zone, whatever
    # lies beyond (the steering round the next zone belongs to geometric only).
    g, p, zb = _escape_toward('geometric_2005', 6.0)
    out = g.step(VehicleState(p[0], p[1], math.pi, 2.0, 0.0), GOAL)
    assert _ray_depth_in(p, out.gradient_xy, zb) < -5.0


def test_an_escape_is_not_steered_round_a_member_of_the_same_opened_zone():
    # Members of an opened common zone overlap: the way round one leads into the other (trap
    # Monte Carlo seed 500, a V of two walls: -2.4 m when the escape from one wall's zone was
    # steered round the other's). Inside member a and outside member b, on a's ray to b, the
    # field is a's own (beyond the switching band: d_line = 60^2 / 260 > d_line_max = 10 m);
    # the same two zones apart from a common zone are steered round.
    from deepc_avoidance.types import SafetyZone
    params = GuidanceParams()
    za = SafetyZone('a', 0.0, 0.0, 100.0, 100.0, 0.0)
    zb = SafetyZone('b', 130.0, 0.0, 40.0, 40.0, 0.0)           # overlaps a by 10 m
    common = SafetyZone('merged:a+b', 55.0, 0.0, 120.0, 100.0, 0.0, members=('a', 'b'),
                        member_zones=(za, zb))
    p = (30.0, 1.0)                          # 70 m deep in a, 60 m outside b, escape at b
    goal = (-300.0, 0.0)

    def g_at(ev):
        return ev.field_point(p[0], p[1], goal, lambda i: 1.0)[:2]

    opened = FieldEvaluator(params, (za, zb), opened=(common,))
    alone = FieldEvaluator(params, (za,))
    apart = FieldEvaluator(params, (za, zb))
    assert _ray_depth_in(p, g_at(alone), zb) < -5.0
    assert g_at(opened) == pytest.approx(g_at(alone), abs=1e-12)
    assert g_at(apart) != pytest.approx(g_at(alone), abs=1e-3)
    assert opened.field(np.array([p]), np.array(goal))[0] == pytest.approx(g_at(alone))


def _bisect(f, lo, hi, target, steps=60):
    """Return x in [lo, hi] with f(x) = target for f monotone on it."""
    up = f(hi) > f(lo)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if (f(mid) < target) == up:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.mark.parametrize('depth_m, opens', ((0.3, False), (1.0, True)))
def test_a_common_zone_opens_only_when_it_grows_deeper_than_jitter_over_the_vehicle(
        depth_m, opens):
    # A vehicle riding a common zone's tangent 0.1 m outside it; a rebuild moves the boundary
    # depth_m over it (the members' tracks shifted toward it). Less than GROWN_OVER_M (0.5 m)
    # is jitter of noisy tracks and the zone stays closed (its inner ring carries the vehicle
    # on round it: currents Monte Carlo seed 137 collided when 0.11 m opened it); more is a
    # zone that grew over the vehicle.
    from deepc_avoidance.guidance.opening import GROWN_OVER_M

    def world(dx):                   # the two rocks moved dx [m] along x (the zone with them)
        return [Obstacle.circle('a', 100.0 + dx, 19.0, 8.0),
                Obstacle.circle('b', 100.0 + dx, -19.0, 8.0)]

    def depth(x, dx):
        return float(radial_distance(np.array([[x, 0.0]]), ZoneArrays.of(make(
            obstacles=world(dx)).zones))[0, 0])

    x = _bisect(lambda v: depth(v, 0.0), 0.0, 100.0, 0.1)
    dx = _bisect(lambda d: depth(x, d), -5.0, 0.0, -depth_m)
    assert depth(x, dx) == pytest.approx(-depth_m, abs=1e-6)
    assert (depth_m > GROWN_OVER_M) == opens
    g = make(obstacles=world(0.0))
    (common,) = g.zones
    state = VehicleState(x, 0.0, 0.0, 2.0, 0.0)
    g.step(state, GOAL)
    g.set_world(world(dx))
    assert g.zones[0].key == common.key
    g.step(state, GOAL)
    assert g.open_zones == ((common.key,) if opens else ())


def test_a_common_zone_that_grows_over_the_vehicle_is_opened():
    # The zones of a raw sonar's tracks grow as more of a body is seen: a common zone whose
    # members stay the same can grow over the vehicle (scan Monte Carlo seeds 53 and 189). Like
    # one that forms around it, it is opened; one the vehicle itself drives into is not
    # (test_a_vehicle_that_enters_an_existing_common_zone_gets_its_escape_not_the_members).
    small = [Obstacle.circle('a', 100.0, 19.0, 8.0), Obstacle.circle('b', 100.0, -19.0, 8.0)]
    grown = [Obstacle.circle('a', 100.0, 19.0, 8.0), Obstacle.circle('b', 100.0, -19.0, 30.0)]
    state = VehicleState(60.0, 0.0, 0.0, 2.0, 0.0)
    g = make(obstacles=small)
    (common,) = g.zones
    assert common.merged
    assert radial_distance(np.array([[60.0, 0.0]]), ZoneArrays.of(g.zones))[0, 0] > 0.0
    g.step(state, GOAL)
    g.set_world(grown)
    (bigger,) = g.zones
    assert bigger.key == common.key
    assert radial_distance(np.array([[60.0, 0.0]]), ZoneArrays.of(g.zones))[0, 0] < 0.0
    g.step(state, GOAL)
    assert g.open_zones == (common.key,)
