"""Perception stages 2-3: clustering with a range-dependent link, a shape per cluster."""

import math

from deepc_avoidance.perception.clusters import cluster_returns, GRAZING_BEAM_FACTOR
from deepc_avoidance.perception.pipeline import PerceptionParams, SonarPerception
from deepc_avoidance.perception.returns import gate_returns, Mount, scan_to_world
from deepc_avoidance.perception.shapes import (cluster_shape, cluster_shapes, fit_circle,
                                               min_enclosing_ellipse)
from deepc_avoidance.sim.scenario import ObstacleSpec
from hypothesis import given, settings, strategies as st
import numpy as np
from perception_helpers import circle, fan_scan, inside, outline
import pytest

ORIGIN = np.zeros(2)


def returns_of(obstacles, **kwargs):
    """World returns of an exact fan from the origin."""
    scan = fan_scan(obstacles, **kwargs)
    return scan, scan_to_world(scan, gate_returns(scan), None, Mount())


def test_a_circle_seen_by_a_fan_gives_its_centre_and_radius():
    _, ret = returns_of([circle(1, 50.0, 5.0, 10.0)])
    cx, cy, r, rms = fit_circle(ret.xy)
    assert (cx, cy, r) == (pytest.approx(50.0, abs=1e-6), pytest.approx(5.0, abs=1e-6),
                           pytest.approx(10.0, abs=1e-6))
    assert rms < 1e-6
    shape = cluster_shape(ret.xy, ORIGIN, min_radius_m=0.5)
    assert shape.kind == 'circle'
    assert (shape.x_m, shape.y_m, shape.a_m) == (pytest.approx(50.0, abs=1e-6),
                                                 pytest.approx(5.0, abs=1e-6),
                                                 pytest.approx(10.0, abs=1e-6))


def test_a_noisy_arc_gives_the_circle_within_the_noise_and_never_smaller():
    errors = []
    for seed in range(20):
        scan, ret = returns_of([circle(1, 60.0, -10.0, 8.0)], noise_std=0.2, seed=seed)
        shape = cluster_shape(ret.xy, ORIGIN, min_radius_m=0.5)
        assert shape.kind == 'circle'
        errors.append(math.hypot(shape.x_m - 60.0, shape.y_m + 10.0))
        assert shape.a_m >= 8.0                         # radius + rms covers the noise
        assert shape.a_m < 8.0 + 1.0
    assert max(errors) < 0.6


@pytest.mark.parametrize('truth', [
    ObstacleSpec(1, 80.0, 0.0, 30.0, 5.0, math.pi / 2),      # broadside: long side faces us
    ObstacleSpec(2, 70.0, 10.0, 20.0, 6.0, math.pi / 4),     # oblique
    ObstacleSpec(3, 40.0, -5.0, 12.0, 12.0, 0.0),            # circle, near
    ObstacleSpec(4, 120.0, 30.0, 25.0, 10.0, 1.2),
])
def test_a_one_sided_view_gets_an_extent_that_covers_the_unseen_back(truth):
    _, ret = returns_of([truth], beams=512)
    shape = cluster_shape(ret.xy, ORIGIN, min_radius_m=0.5)
    # only the near side was seen: the shape still contains the whole true outline
    assert inside(shape, outline(truth), slack_m=0.05).all()
    assert shape.a_m * shape.b_m < 4.0 * truth.a * truth.b     # ... without absurd growth
    exact = cluster_shape(ret.xy, ORIGIN, min_radius_m=0.5, exact=True)
    assert inside(exact, outline(truth), slack_m=0.05).all()


@pytest.mark.parametrize('truth', [
    circle(2, 30.0, 5.0, 10.0), circle(3, 100.0, 0.0, 10.0),
    ObstacleSpec(5, 60.0, -20.0, 20.0, 6.0, 2.0), ObstacleSpec(6, 80.0, 0.0, 30.0, 5.0, 1.5),
])
def test_the_reflection_rule_finds_the_centre_of_circles_and_ellipses(truth):
    # the chord of contact lies d^2 / D in front of the centre on the line of sight
    from deepc_avoidance.perception.shapes import silhouette_centres
    for beams in (256, 4096):
        _, ret = returns_of([truth], beams=beams)
        c, h = silhouette_centres(ret.xy, ORIGIN[None, :], np.array([0]),
                                  np.array([len(ret.xy)]))
        # on the line of sight through the centre; the margins err away from the sonar
        los = np.array([truth.x, truth.y]) / math.hypot(truth.x, truth.y)
        error = c[0] - (truth.x, truth.y)
        along = float(np.dot(error, los))
        across = abs(float(error[0] * los[1] - error[1] * los[0]))
        assert across < 0.05 * truth.a + 0.1
        assert -0.05 * truth.b < along < max(truth.a, 2.0 * truth.b)


def test_an_arc_cut_by_the_field_of_view_is_fitted_as_a_circle():
    truth = circle(1, 60.0, 40.0, 15.0)         # partly outside the 120 deg fan
    _, ret = returns_of([truth], fov_deg=80.0)
    shape = cluster_shape(ret.xy, ORIGIN, min_radius_m=0.5)
    assert shape.kind == 'circle'
    assert inside(shape, outline(truth), slack_m=0.05).all()


def test_a_flat_face_gets_a_quarter_of_its_width_of_depth():
    pts = np.column_stack([np.full(20, 30.0), np.linspace(-5.0, 5.0, 20)])
    shape = cluster_shape(pts, ORIGIN, min_radius_m=0.7)
    assert 1.25 < shape.b_m < 5.0                  # a quarter of its width of depth, + margins
    assert shape.a_m >= 5.0
    assert shape.x_m > 30.0
    single = cluster_shape(pts[:1], ORIGIN, min_radius_m=0.7)
    assert (single.a_m, single.b_m) == (0.7, 0.7)


def test_vectorised_shapes_equal_the_shape_of_each_cluster():
    _, ret = returns_of([circle(1, 50.0, -30.0, 6.0), ObstacleSpec(2, 70.0, 20.0, 15.0, 4.0,
                                                                   0.4)])
    groups = cluster_returns(ret.xy, ret.ranges, ret.beam, 0.01, cluster_distance_m=2.0,
                             min_points=3)
    assert len(groups) == 2
    order = np.concatenate(groups)
    counts = np.array([len(g) for g in groups])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    together = cluster_shapes(ret.xy[order], np.zeros((2, 2)), starts, counts,
                              min_radius_m=0.5)
    for g, shape in zip(groups, together):
        assert shape == cluster_shape(ret.xy[g], ORIGIN, min_radius_m=0.5)
    assert min_enclosing_ellipse is not None    # the exact option reuses geometry.ellipse_fit


def test_linking_distance_grows_with_range_times_beam_width():
    beam_width = math.radians(0.5)
    # two returns 2 beams apart at 150 m: 2.6 m apart, more than cluster_distance 2 m
    r = 150.0
    assert GRAZING_BEAM_FACTOR >= 1.0 / math.sin(math.radians(12.0))   # grazing surfaces
    xy = np.array([[r, 0.0], [r * math.cos(2 * beam_width), r * math.sin(2 * beam_width)]])
    args = (np.array([r, r]), np.array([10, 12]))
    assert len(cluster_returns(xy, *args, beam_width, cluster_distance_m=2.0)) == 1
    assert len(cluster_returns(xy, *args, 0.0, cluster_distance_m=2.0)) == 2   # fixed: split
    # near: 4 m apart at 10 m range is a real gap
    near = np.array([[10.0, 0.0], [10.0, 4.0]])
    assert len(cluster_returns(near, np.array([10.0, 10.4]), np.array([10, 11]), beam_width,
                               cluster_distance_m=2.0)) == 2
    # a face seen at grazing incidence: adjacent returns 7 m apart at 100 m (1 beam = 0.9 m)
    face = np.array([[100.0, 0.0], [107.0, 0.94]])
    assert len(cluster_returns(face, np.hypot(*face.T), np.array([5, 6]), beam_width,
                               cluster_distance_m=2.0)) == 1
    apart = np.array([[100.0, 0.0], [112.0, 0.94]])           # 12 m: two obstacles
    assert len(cluster_returns(apart, np.hypot(*apart.T), np.array([5, 6]), beam_width,
                               cluster_distance_m=2.0)) == 2
    # ... and an empty sector between two obstacles is never bridged by its width
    far = np.array([[r, 0.0], [r, 1.0]])
    assert len(cluster_returns(far, np.array([r, r]), np.array([0, 40]), beam_width,
                               cluster_distance_m=2.0)) == 2


def test_isolated_clutter_between_the_beams_of_an_obstacle_is_taken_out():
    scan = fan_scan([circle(1, 50.0, 0.0, 10.0)])
    hit = np.flatnonzero(np.isfinite(scan.ranges))
    scan.ranges[hit[len(hit) // 2]] = 20.0          # a clutter return in front of the rock
    ret = scan_to_world(scan, gate_returns(scan), None, Mount())
    groups = cluster_returns(ret.xy, ret.ranges, ret.beam, scan.angle_increment,
                             cluster_distance_m=2.0, min_points=3)
    assert len(groups) == 1 and len(groups[0]) == len(hit) - 1
    shape = cluster_shape(ret.xy[groups[0]], ORIGIN, min_radius_m=0.5)
    assert shape.a_m == pytest.approx(10.0, abs=1e-6)


def test_point_clouds_are_clustered_by_distance():
    rng = np.random.default_rng(0)
    a = rng.normal((30.0, 0.0), 0.5, (20, 2))
    b = rng.normal((30.0, 20.0), 0.5, (15, 2))
    lone = np.array([[60.0, -30.0]])
    xy = np.vstack([a, b, lone])
    groups = cluster_returns(xy, np.hypot(*xy.T), np.full(len(xy), -1), 0.0,
                             cluster_distance_m=2.0, min_points=3)
    assert sorted(len(g) for g in groups) == [15, 20]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.one_of(st.floats(-1e6, 1e6), st.sampled_from([math.inf, -math.inf,
                                                                 math.nan])),
                min_size=0, max_size=300),
       st.floats(1e-4, 0.1), st.floats(-3.0, 3.0), st.floats(0.0, 0.05))
def test_any_scan_gives_finite_shapes_and_never_crashes(ranges, inc, angle_min, time_inc):
    from deepc_avoidance.perception.returns import Scan
    perception = SonarPerception(PerceptionParams(min_cluster_points=1))
    perception.poses.push(0.0, 0.0, 0.0, 0.0)
    perception.poses.push(100.0, 10.0, 0.0, 0.5)
    scan = Scan(1.0, 'sonar', angle_min, inc, time_inc, 0.5, 1e5,
                np.array(ranges, dtype=float))
    for _ in range(4):
        result = perception.process_scan(scan)
        if result is None:
            continue
        for s in result.clusters:
            assert all(math.isfinite(v) for v in (s.x_m, s.y_m, s.a_m, s.b_m, s.yaw_rad))
            assert s.a_m >= s.b_m >= 0.5
        for u in perception.marker_updates():
            assert all(math.isfinite(v) for v in (u.x_m, u.y_m, u.a_m, u.b_m, u.yaw_rad))


def _occlusion_scan():
    """Return a scan of a rock (r 8.8 m, 24 m away) hiding part of a larger one (r 15 m, 57 m)."""
    near, far = circle(1, 11.1, -21.3, 8.8), circle(2, 41.4, -38.8, 15.0)
    scan, ret = returns_of([near, far])
    return near, far, ret, scan.angle_increment


def _clutter_at_the_occlusion_edge(ret, near):
    """Put one clutter return 4 m beyond the near rock edge, two beams past its last beam."""
    gap = np.flatnonzero(np.diff(ret.ranges) > 10.0)
    assert len(gap) == 1                        # the shadow edge: near rock, then the far one
    i = int(gap[0])
    j = i + 2                                   # a return of the far rock two beams on
    xy, ranges = ret.xy.copy(), ret.ranges.copy()
    bearing = math.atan2(xy[j, 1], xy[j, 0])
    ranges[j] = ranges[i] + 4.0
    xy[j] = ranges[j] * math.cos(bearing), ranges[j] * math.sin(bearing)
    return xy, ranges, i, j


def test_clutter_beside_an_occluding_edge_does_not_join_the_rock_behind_it():
    # The clutter return links to the near rock's edge two beams back (a grazing link) and the
    # far rock's first return lies between them in beam order: the clusters are the connected
    # components of the links, so the far rock stays a cluster of its own (Monte Carlo --sensor
    # scan seed 38: joined into one 135 m ellipse).
    near, far, ret, width = _occlusion_scan()
    xy, ranges, i, j = _clutter_at_the_occlusion_edge(ret, near)
    groups = cluster_returns(xy, ranges, ret.beam, width, cluster_distance_m=2.0, min_points=3)
    assert len(groups) == 2
    on_near = [bool(np.all(np.hypot(*(xy[g] - (near.x, near.y)).T) < near.a + 4.5))
               for g in groups]
    assert sorted(on_near) == [False, True]
    far_group = groups[on_near.index(False)]
    assert np.all(np.abs(np.hypot(*(xy[far_group] - (far.x, far.y)).T) - far.a) < 1e-6)
    assert i + 1 in far_group and j not in far_group


def test_a_rock_half_hidden_behind_a_nearer_one_is_cut_by_its_shadow():
    # The far rock's visible arc ends at the near rock's shadow, not at its own silhouette:
    # the back-side rule does not hold there, so the view is marked cut (not trusted for the
    # extent) as a view cut by the fan's edge is; the near rock and a lone rock are not cut.
    from deepc_avoidance.perception.pipeline import shadowed_edges
    near, far, ret, width = _occlusion_scan()
    groups = cluster_returns(ret.xy, ret.ranges, ret.beam, width, cluster_distance_m=2.0,
                             min_points=3)
    assert len(groups) == 2
    order = np.concatenate(groups)
    counts = np.array([len(g) for g in groups])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    cut = shadowed_edges(ret.ranges[order], ret.beam[order], starts, counts)
    far_first = [bool(np.mean(ret.ranges[g]) > 35.0) for g in groups]
    assert cut.tolist() == far_first
    _, alone = returns_of([far])
    (g,) = cluster_returns(alone.xy, alone.ranges, alone.beam, width, cluster_distance_m=2.0,
                           min_points=3)
    assert shadowed_edges(alone.ranges[g], alone.beam[g], np.array([0]),
                          np.array([len(g)])).tolist() == [False]


def test_a_rock_edge_and_a_rock_behind_it_are_not_one_grazing_surface():
    # Scan Monte Carlo seed 691: at 118-150 m the grazing link (GRAZING_BEAM_FACTOR beam
    # spacings, 29 m two beams apart at 150 m) joined a rock's edge to the face of a rock
    # 25 m behind it; the track took the pair's 60-160 m ellipse every other scan. One jump
    # between two smooth runs is an occlusion edge; a surface at grazing incidence recedes in
    # steps of similar length and stays one cluster.
    from deepc_avoidance.perception import clusters
    near, far = circle(1, 118.0, 0.0, 16.0), circle(2, 150.0, -22.0, 14.0)
    scan, ret = returns_of([near, far], beams=128)
    assert np.max(np.abs(np.diff(ret.ranges))) > 20.0            # the shadow edge
    groups = cluster_returns(ret.xy, ret.ranges, ret.beam, scan.angle_increment,
                             cluster_distance_m=2.0, min_points=3)
    assert len(groups) == 2
    for g in groups:
        on = [np.allclose(np.hypot(*(ret.xy[g] - (o.x, o.y)).T), o.a, atol=1e-6)
              for o in (near, far)]
        assert sum(on) == 1                                     # each on one rock only
    # the rule is what splits them: the grazing links alone join the two
    saved = clusters.JUMP_STEP_RATIO
    try:
        clusters.JUMP_STEP_RATIO = 0.0
        assert len(cluster_returns(ret.xy, ret.ranges, ret.beam, scan.angle_increment,
                                   cluster_distance_m=2.0, min_points=3)) == 1
    finally:
        clusters.JUMP_STEP_RATIO = saved
    # a long thin rock beside the line of sight: its side recedes in steps of 11.5, 6.1, 3.3
    # and 1 m (12.9 ... 2 m) and is one cluster
    for y in (6.0, 14.0):
        scan, ret = returns_of([ObstacleSpec(1, 100.0, y, 40.0, 3.0, 0.0)], beams=128)
        steps = np.hypot(*np.diff(ret.xy, axis=0).T)
        assert steps.max() > 11.0
        assert len(cluster_returns(ret.xy, ret.ranges, ret.beam, scan.angle_increment,
                                   cluster_distance_m=2.0, min_points=1)) == 1
