"""Tests of the paper's equations, the zone pipeline and the enclosing ellipse."""

import math

from deepc_avoidance.geometry import equations as eq
from deepc_avoidance.geometry.ellipse_fit import convex_hull, Ellipse, min_enclosing_ellipse
from deepc_avoidance.geometry.zones import (deform, enlarge, MAX_V_REL, overlap_groups,
                                            shape_flyable, zone_polygon, ZoneBuilder,
                                            zones_overlap)
from deepc_avoidance.types import GuidanceParams, Obstacle, SafetyZone
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest


finite = st.floats(-500.0, 500.0, allow_nan=False)
positive = st.floats(0.5, 80.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


def test_dipole_charge_eq1():
    assert eq.dipole_charge(10.0, 90.0) == pytest.approx(0.1)


def test_dipole_stagnation_point_lies_on_the_circle():
    # With q = R / (R + D) the field vanishes at distance R behind the obstacle (§2.1).
    r, d = 20.0, 100.0
    q = eq.dipole_charge(r, d)
    x_obst, x_goal = np.array([0.0, 0.0]), np.array([d, 0.0])
    e = eq.dipole_gradient(np.array([-r, 0.0]), x_obst, x_goal, np.array(q))
    assert np.linalg.norm(e) < 1e-12
    e_in = eq.dipole_gradient(np.array([-0.9 * r, 0.0]), x_obst, x_goal, np.array(q))
    assert e_in[0] < 0.0          # inside the stagnation point the line leaves backwards


def test_goal_gradient_points_to_goal_eq4_sign_corrected():
    g = eq.goal_gradient(np.array([0.0, 0.0]), np.array([3.0, 4.0]))
    assert np.allclose(g, [0.6, 0.8])


@given(st.floats(1.01, 50.0), angle, st.sampled_from([-1.0, 1.0]))
def test_tangent_gradient_touches_unit_circle(rho, phi, circ):
    x = rho * np.array([math.cos(phi), math.sin(phi)])
    g = eq.tangent_gradient(x, np.array(circ))
    # The ray x + t g touches the unit circle: its closest distance to the origin is 1.
    t = -np.dot(x, g)
    closest = x + t * g
    assert t > 0.0
    assert np.linalg.norm(closest) == pytest.approx(1.0, abs=1e-9)
    # Circulation: counter-clockwise (+1) passes with the centre on the left.
    assert np.sign(eq.cross(g, -x)) == circ


def test_tangent_gradient_is_continuous_at_the_boundary():
    x = np.array([1.0 + 1e-9, 0.0])
    assert np.allclose(eq.tangent_gradient(x, np.array(1.0)), [0.0, 1.0], atol=1e-4)
    assert np.allclose(eq.tangent_gradient(x, np.array(-1.0)), [0.0, -1.0], atol=1e-4)


@given(finite, finite, finite, finite, angle, positive, positive)
def test_display_space_round_trip_is_identity(x, y, cx, cy, theta, a, b):
    p = np.array([x, y])
    c = np.array([cx, cy])
    pt = eq.to_display_space(p, c, theta, a, b)
    assert np.allclose(eq.point_from_display_space(pt, c, theta, a, b), p, atol=1e-9)


@given(angle, positive, positive, st.floats(1.2, 10.0), angle, st.sampled_from([-1.0, 1.0]))
def test_affine_map_keeps_tangency_for_ellipses(theta, a, b, rho, phi, circ):
    # A tangent to the unit circle maps (eqs. 13-14) to a tangent of the ellipse.
    c = np.array([10.0, -5.0])
    x_t = rho * np.array([math.cos(phi), math.sin(phi)])
    g_t = eq.tangent_gradient(x_t, np.array(circ))
    x = eq.point_from_display_space(x_t, c, theta, a, b)
    g = eq.from_display_space(g_t, theta, a, b)
    ts = np.linspace(0.0, 4.0 * rho * max(a, b), 4000)
    ray = x[None, :] + ts[:, None] * g[None, :]
    r = np.linalg.norm(eq.to_display_space(ray, c, theta, a, b), axis=-1)
    assert r.min() == pytest.approx(1.0, abs=2e-3)      # touches, never crosses
    assert r.min() > 1.0 - 2e-3


def test_ring_weight_eq5_and_zero_width():
    rho = np.array([0.5, 1.0, 1.5, 2.0, 3.0])
    assert np.allclose(eq.ring_weight(rho, 1.0, 2.0), [0.0, 0.0, 0.5, 1.0, 1.0])
    assert np.allclose(eq.ring_weight(rho, 1.0, 1.0), [0.0, 1.0, 1.0, 1.0, 1.0])


def test_switching_weight_eqs16_17():
    dl = np.array([-20.0, -10.0, 0.0, 5.0, 10.0, 30.0])
    assert np.allclose(eq.switching_weight(dl, 10.0), [0.0, 0.0, 0.5, 0.75, 1.0, 1.0])


def test_d_line_is_signed_distance_to_bisector_for_centre_distances():
    # Eq. (15) with centre distances is exactly the distance to the perpendicular bisector.
    m, n = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    for x in (np.array([2.0, 7.0]), np.array([6.0, -3.0]), np.array([5.0, 100.0])):
        dl = eq.d_line(np.linalg.norm(x - m), np.linalg.norm(x - n), 10.0)
        assert dl == pytest.approx(5.0 - x[0])


@pytest.mark.parametrize('n', [4, 8, 16, 32])
def test_circumscribing_polygon_edges_touch_unit_circle(n):
    s = eq.circumscribing_polygon(n)
    assert np.allclose(np.linalg.norm(s, axis=1), 1.0 / math.cos(math.pi / n))
    mids = 0.5 * (s + np.roll(s, -1, axis=0))
    assert np.allclose(np.linalg.norm(mids, axis=1), 1.0)        # edges tangent at midpoints
    with pytest.raises(ValueError):
        eq.circumscribing_polygon(6)


def test_enlarge_and_deform_a_circle_follow_eqs_7_and_9():
    ob = Obstacle.circle('1', 100.0, 50.0, 8.4, vx_mps=0.0, vy_mps=-1.0)
    z = enlarge(ob, 11.6)
    assert (z.a_m, z.b_m) == (20.0, 20.0)
    zd = deform(z, (ob.vx_mps, ob.vy_mps), (0.0, 0.0), 2.0)
    v_rel = 0.5
    assert zd.a_m == pytest.approx(20.0 * (1 + v_rel))
    assert zd.b_m == pytest.approx(20.0 * math.sqrt(1 + v_rel))
    assert abs(math.cos(zd.theta_rad)) == pytest.approx(0.0, abs=1e-9)   # along -y
    assert (zd.cx_m, zd.cy_m) == pytest.approx((100.0, 50.0 - 20.0 * v_rel))


def test_current_stretches_the_zone_against_the_flow_eq6():
    z = enlarge(Obstacle.circle('1', 0.0, 0.0, 10.0), 10.0)
    zd = deform(z, (0.0, 0.0), (1.0, 0.0), 2.0)      # v_res = -v_current = (-1, 0)
    assert zd.cx_m == pytest.approx(-10.0)
    assert zd.a_m == pytest.approx(30.0)


@given(st.floats(1.0, 30.0), st.floats(0.2, 1.0), angle, angle, st.floats(0.05, 3.0))
def test_deformed_ellipse_contains_the_static_zone(a, ratio, yaw, vdir, speed):
    ob = Obstacle('e', 0.0, 0.0, a, a * ratio, yaw)
    z = enlarge(ob, 5.0)
    zd = deform(z, (speed * math.cos(vdir), speed * math.sin(vdir)), (0.0, 0.0), 2.0)
    t = np.linspace(0, 2 * math.pi, 200, endpoint=False)
    ring = eq.point_from_display_space(np.stack([np.cos(t), np.sin(t)], -1) * 0.999,
                                       np.array([z.cx_m, z.cy_m]), z.theta_rad, z.a_m, z.b_m)
    inside = np.linalg.norm(eq.to_display_space(ring, np.array([zd.cx_m, zd.cy_m]),
                                                zd.theta_rad, zd.a_m, zd.b_m), axis=-1)
    assert np.all(inside <= 1.0 + 1e-9)


@given(st.floats(1.0, 30.0), st.floats(0.1, 1.0), angle, angle, st.floats(0.01, 8.0))
def test_deform_is_eq7_s_stretch_of_the_shape_matrix(a, ratio, yaw, vdir, speed):
    # deform's closed form against the matrix statement: E' = M E M^T with
    # M = (1 + v_rel) u u^T + sqrt(1 + v_rel) (I - u u^T), E = R diag(a^2, b^2) R^T.
    z = enlarge(Obstacle('e', 3.0, -2.0, a, a * ratio, yaw), 5.0)
    v = np.array([math.cos(vdir), math.sin(vdir)]) * speed
    zd = deform(z, tuple(v), (0.0, 0.0), 2.0)
    v_rel = min(speed / 2.0, MAX_V_REL)
    u = v / speed
    rot = np.array([[math.cos(z.theta_rad), -math.sin(z.theta_rad)],
                    [math.sin(z.theta_rad), math.cos(z.theta_rad)]])
    e = rot @ np.diag([z.a_m ** 2, z.b_m ** 2]) @ rot.T
    m = (1 + v_rel) * np.outer(u, u) + math.sqrt(1 + v_rel) * (np.eye(2) - np.outer(u, u))
    centre = np.array([z.cx_m, z.cy_m]) + math.sqrt(u @ e @ u) * v_rel * u      # eq. (9)
    assert (zd.cx_m, zd.cy_m) == pytest.approx(tuple(centre), abs=1e-9 * z.a_m)
    rot_d = np.array([[math.cos(zd.theta_rad), -math.sin(zd.theta_rad)],
                      [math.sin(zd.theta_rad), math.cos(zd.theta_rad)]])
    e_d = rot_d @ np.diag([zd.a_m ** 2, zd.b_m ** 2]) @ rot_d.T
    expected = m @ e @ m.T
    grown = e_d[0, 0] / expected[0, 0]          # the containment growth scales E' uniformly
    assert grown >= 1.0 - 1e-9
    assert e_d == pytest.approx(expected * grown, rel=1e-9, abs=1e-9 * zd.a_m ** 2)


def test_enlarged_ellipse_keeps_the_safety_margin():
    # The zone (a + m, b + m) keeps every boundary point at least m from the obstacle.
    ob = Obstacle('e', 0.0, 0.0, 40.0, 8.0, 0.3)
    z = enlarge(ob, 11.6)
    t = np.linspace(0, 2 * math.pi, 2000, endpoint=False)
    circle = np.stack([np.cos(t), np.sin(t)], -1)
    zone_pts = eq.point_from_display_space(circle, np.zeros(2), z.theta_rad, z.a_m, z.b_m)
    ob_pts = eq.point_from_display_space(circle, np.zeros(2), ob.yaw_rad, ob.a_m, ob.b_m)
    dmin = np.min(np.linalg.norm(zone_pts[:, None, :] - ob_pts[None, :, :], axis=-1))
    assert dmin >= 11.6 - 1e-2


def test_flyable_shaping_reaches_the_curvature_radius():
    rho_min = 20.0
    small = shape_flyable(SafetyZone('s', 0, 0, 12.0, 12.0, 0.0), rho_min)
    assert (small.a_m, small.b_m) == (20.0, 20.0)
    thin = shape_flyable(SafetyZone('t', 0, 0, 60.0, 10.0, 0.2), rho_min)
    assert thin.b_m ** 2 / thin.a_m == pytest.approx(rho_min)
    assert thin.a_m == 60.0 and thin.b_m > 10.0
    big = SafetyZone('b', 0, 0, 40.0, 35.0, 0.0)
    assert shape_flyable(big, rho_min) is big


def test_overlap_groups_are_transitive():
    zones = [SafetyZone(str(i), 30.0 * i, 0.0, 20.0, 20.0, 0.0) for i in range(3)]
    zones.append(SafetyZone('far', 500.0, 0.0, 20.0, 20.0, 0.0))
    groups = overlap_groups(zones)
    assert sorted(map(len, groups)) == [1, 3]
    assert not zones_overlap(zones[0], zones[3])


def test_merged_zone_contains_every_member_zone():
    params = GuidanceParams(method='geometric_2005')
    obs = [Obstacle.circle('a', 0.0, 0.0, 10.0), Obstacle.circle('b', 30.0, 5.0, 8.0),
           Obstacle('c', 55.0, 0.0, 15.0, 5.0, 0.7)]
    zones = ZoneBuilder().build(obs, (0.0, 0.0), params)
    assert len(zones) == 1 and zones[0].merged
    common = zones[0]
    assert set(common.members) == {'a', 'b', 'c'}
    ell = Ellipse(common.cx_m, common.cy_m, common.a_m, common.b_m, common.theta_rad)
    for member in common.member_zones:
        assert np.all(ell.contains(zone_polygon(member, 16)))      # polygon, hence the zone


def test_flyable_merging_repeats_until_no_overlap():
    params = GuidanceParams(method='geometric')
    obs = [Obstacle.circle(str(i), 35.0 * i, 0.0, 4.0) for i in range(4)]
    obs.append(Obstacle.circle('x', 70.0, 60.0, 4.0))
    zones = ZoneBuilder().build(obs, (0.0, 0.0), params)
    for i in range(len(zones)):
        assert zones[i].b_m ** 2 / zones[i].a_m >= params.min_curvature_radius_m - 1e-9
        for j in range(i + 1, len(zones)):
            assert not zones_overlap(zones[i], zones[j])


def test_min_enclosing_ellipse_analytic_cases():
    # Rectangle corners: the affine image of the square's circumcircle, semi-axes p*sqrt(2).
    rect = np.array([[-3.0, -1.0], [3.0, -1.0], [3.0, 1.0], [-3.0, 1.0]])
    ell, _, _ = min_enclosing_ellipse(rect, tol=1e-7)
    assert (ell.a, ell.b) == pytest.approx((3.0 * math.sqrt(2), math.sqrt(2)), rel=1e-4)
    # Regular polygon: its circumscribed circle.
    poly = eq.circumscribing_polygon(16)
    ell, _, _ = min_enclosing_ellipse(poly, tol=1e-7)
    assert (ell.a, ell.b) == pytest.approx((1 / math.cos(math.pi / 16),) * 2, rel=1e-4)
    with pytest.raises(ValueError):
        min_enclosing_ellipse(np.array([[0.0, math.nan]]))


@settings(max_examples=60)
@given(st.integers(3, 120), st.integers(0, 10_000), st.booleans())
def test_convex_hull_is_scipy_qhull_s_counter_clockwise(n, seed, on_grid):
    from scipy.spatial import ConvexHull
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 2)) * [40.0, 7.0] + [300.0, -120.0]
    if on_grid:                              # duplicates and collinear points
        pts = np.round(pts / 10.0) * 10.0
    hull = convex_hull(pts)
    try:
        qhull = ConvexHull(pts)
    except Exception:                        # noqa: B902 (qhull refuses flat sets)
        return
    assert sorted(map(tuple, hull)) == sorted(map(tuple, pts[qhull.vertices]))
    edges = np.roll(hull, -1, axis=0) - hull
    assert np.all(eq.cross(edges, np.roll(edges, -1, axis=0)) > 0.0)   # strictly convex, ccw


@settings(max_examples=40)
@given(st.integers(4, 7), st.integers(0, 10_000))
def test_min_enclosing_ellipse_against_brute_force_search(n, seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 2)) * [10.0, 3.0]
    ell, _, _ = min_enclosing_ellipse(pts, tol=1e-6)
    assert np.all(ell.contains(pts))
    # Brute force: no enclosing ellipse in a dense neighbourhood search has a smaller area.
    best = ell.area
    for _ in range(400):
        cand = Ellipse(ell.cx + rng.normal() * 0.05 * ell.b, ell.cy + rng.normal() * 0.05 * ell.b,
                       ell.a * (1 + rng.normal() * 0.03), ell.b * (1 + rng.normal() * 0.03),
                       ell.theta + rng.normal() * 0.03)
        if np.all(cand.contains(pts)):
            best = min(best, cand.area)
    assert best >= ell.area * (1 - 1e-3)


def _khachiyan_numpy(q: np.ndarray, u: np.ndarray, d: int, tol: float,
                     max_iter: int) -> np.ndarray:
    """Run Khachiyan's iteration on numpy arrays (ellipse_fit's code of before: the reference)."""
    x_inv = np.linalg.inv((q * u) @ q.T)
    m = np.einsum('in,ij,jn->n', q, x_inv, q)
    for _ in range(max_iter):
        j = int(np.argmax(m))
        m_max = m[j]
        support = np.flatnonzero(u > 0.0)
        k = int(support[np.argmin(m[support])])
        m_min = m[k]
        if m_max <= (1.0 + tol) * (d + 1):
            break
        if (d + 1) - m_min > m_max - (d + 1) and u[k] < 1.0:
            beta = -min((d + 1 - m_min) / ((d + 1) * (m_min - 1.0)) if m_min > 1.0 else 1.0,
                        u[k] / (1.0 - u[k]))
            i = k
        else:
            beta = (m_max - d - 1) / ((d + 1) * (m_max - 1.0))
            i = j
        u *= (1.0 - beta)
        u[i] += beta
        u = np.maximum(u, 0.0)
        xq = x_inv @ q[:, i]
        cross_m = q.T @ xq
        denom = (1.0 - beta) + beta * m[i]
        x_inv = (x_inv - beta * np.outer(xq, xq) / denom) / (1.0 - beta)
        m = (m - beta * cross_m * cross_m / denom) / (1.0 - beta)
    return u


def test_khachiyan_on_floats_is_the_numpy_iteration_bit_for_bit():
    # The float iteration must give the weights of the numpy one exactly (the Monte Carlo rows
    # may not change), for the lifted points laid out as min_enclosing_ellipse lays them out
    # (column-major: its BLAS products differ) and row-major, with and without away steps.
    from deepc_avoidance.geometry.ellipse_fit import _khachiyan, _kumar_yildirim_start
    rng = np.random.default_rng(7)
    away = 0
    for case in range(300):
        n = int(rng.integers(3, 40))
        pts = rng.normal(size=(n, 2)) * [rng.uniform(5, 80), rng.uniform(2, 30)]
        pts = pts @ np.array([[math.cos(case), -math.sin(case)],
                              [math.sin(case), math.cos(case)]]) + rng.normal(size=2) * 300
        hull = convex_hull(pts)
        if len(hull) < 3:
            continue
        q = np.vstack([hull.T, np.ones(len(hull))])
        u0 = _kumar_yildirim_start(hull)
        for lifted in (q, np.ascontiguousarray(q)):
            tol = (1e-2, 1e-6)[case % 2]
            floats = _khachiyan(lifted, u0.copy(), 2, tol, 2000)
            reference = _khachiyan_numpy(lifted, u0.copy(), 2, tol, 2000)
            assert floats.tobytes() == reference.tobytes()
        away += bool(np.any((u0 > 0.0) & (reference == 0.0)))   # a start point dropped
    assert away >= 10


def test_a_merge_is_remembered_across_builders_and_is_the_same_zone():
    from deepc_avoidance.geometry.zones import MERGE_MEMO_SIZE
    params = GuidanceParams(method='geometric_2005')
    obs = [Obstacle.circle(str(i), 25.0 * i, 3.0 * (-1) ** i, 6.0) for i in range(5)]
    ZoneBuilder._merge.cache_clear()
    first = ZoneBuilder().build(obs, (0.0, 0.0), params)
    assert ZoneBuilder._merge.cache_info().misses == 1
    second = ZoneBuilder().build(obs, (0.0, 0.0), params)       # another builder: remembered
    assert ZoneBuilder._merge.cache_info().hits == 1 and second == first
    ZoneBuilder._merge.cache_clear()
    assert ZoneBuilder().build(obs, (0.0, 0.0), params) == first    # solved again: equal
    assert ZoneBuilder._merge.cache_info().maxsize == MERGE_MEMO_SIZE <= 1024   # bounded


def test_merging_the_same_group_again_reuses_the_common_zone():
    # Not a timed assertion: an unchanged group is taken from the cache, identical.
    params = GuidanceParams(method='geometric_2005')
    obs = [Obstacle.circle(str(i), 25.0 * i, 3.0 * (-1) ** i, 6.0) for i in range(5)]
    builder = ZoneBuilder()
    first = builder.build(obs, (0.0, 0.0), params)
    again = builder.build(obs, (0.0, 0.0), params)
    assert len(first) == 1
    assert again[0] is first[0]
    moved = builder.build(obs[:4] + [Obstacle.circle('4', 100.0, 4.0, 6.0)], (0.0, 0.0), params)
    assert moved[0] is not first[0] and moved[0].members == first[0].members


def test_merging_has_hysteresis_so_touching_zones_do_not_merge_and_split_on_every_ping():
    from deepc_avoidance.geometry.zones import MERGE_HYSTERESIS_M, ZoneBuilder
    params = GuidanceParams()                  # geometric: both zones are circles of 20 m

    def pair(half_gap_m):
        return [Obstacle.circle('a', 0.0, 20.0 + half_gap_m, 8.0),
                Obstacle.circle('b', 0.0, -20.0 - half_gap_m, 8.0)]

    builder = ZoneBuilder()
    assert [z.merged for z in builder.build(pair(-1.0), (0.0, 0.0), params)] == [True]
    # 2 m and 5 m apart (< MERGE_HYSTERESIS_M): a fresh builder keeps them apart, this one
    # keeps them merged.
    assert 5.0 < MERGE_HYSTERESIS_M < 7.0
    assert len(ZoneBuilder().build(pair(1.0), (0.0, 0.0), params)) == 2
    assert [z.merged for z in builder.build(pair(1.0), (0.0, 0.0), params)] == [True]
    assert [z.merged for z in builder.build(pair(2.5), (0.0, 0.0), params)] == [True]
    # Farther apart than the hysteresis: split, and they merge again only when they overlap.
    assert len(builder.build(pair(3.5), (0.0, 0.0), params)) == 2
    assert len(builder.build(pair(1.0), (0.0, 0.0), params)) == 2
    assert len(builder.build(pair(-0.5), (0.0, 0.0), params)) == 1
    builder.forget()
    assert len(builder.build(pair(1.0), (0.0, 0.0), params)) == 2
