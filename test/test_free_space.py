"""Free water in and around a common zone: distance bound, the way out, seams, traps."""

import math

from deepc_avoidance.geometry.free_space import clearance_lower_bound, escape_map
from deepc_avoidance.geometry.zones import radial_distance, ZoneArrays
from deepc_avoidance.types import SafetyZone
from hypothesis import given, strategies as st
import numpy as np
import pytest


def _zone(key, x, y, a, b, theta=0.0):
    return SafetyZone(key, x, y, a, b, theta)


def _true_distance(point, zone, n=20000):
    """Brute-force Euclidean distance from a point outside to the ellipse boundary."""
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    c, s = math.cos(zone.theta_rad), math.sin(zone.theta_rad)
    ex, ey = zone.a_m * np.cos(t), zone.b_m * np.sin(t)
    bx, by = zone.cx_m + c * ex - s * ey, zone.cy_m + s * ex + c * ey
    return float(np.min(np.hypot(bx - point[0], by - point[1])))


def test_clearance_bound_is_exact_for_circles():
    za = ZoneArrays.of((_zone('c', 10.0, -5.0, 7.0, 7.0),))
    pts = np.array([[30.0, -5.0], [10.0, 20.0], [0.0, 0.0], [10.0, -5.0]])
    d = clearance_lower_bound(pts, za)[:, 0]
    assert d[:3] == pytest.approx([13.0, 18.0, math.hypot(10.0, 5.0) - 7.0])
    assert d[3] < 0.0                                      # the centre is inside


@given(st.floats(2.0, 80.0), st.floats(0.05, 1.0), st.floats(-math.pi, math.pi),
       st.floats(-math.pi, math.pi), st.floats(1.02, 4.0))
def test_clearance_bound_never_exceeds_the_true_distance(a, ratio, theta, bearing, scale):
    zone = _zone('e', 3.0, -2.0, a, a * ratio, theta)
    # a point outside the zone, on the ray at `bearing`, `scale` times the boundary radius
    c, s = math.cos(bearing - theta), math.sin(bearing - theta)
    r = scale / math.hypot(c / zone.a_m, s / zone.b_m)
    point = (3.0 + r * math.cos(bearing), -2.0 + r * math.sin(bearing))
    bound = clearance_lower_bound(np.array([point]), ZoneArrays.of((zone,)))[0, 0]
    assert 0.0 < bound <= _true_distance(point, zone) + 1e-6


def _u_zones():
    """Three zones of a U opening to the west (members) and the common zone around them."""
    members = (_zone('n', 270.0, 70.0, 81.6, 40.4), _zone('s', 270.0, -70.0, 81.6, 40.4),
               _zone('b', 343.0, 0.0, 81.6, 40.4, math.pi / 2))
    common = _zone('merged', 271.0, 0.0, 118.0, 117.0)
    return members, ZoneArrays.of((common,)).rows[0]


def test_the_way_out_of_a_dead_end_is_its_mouth_not_the_seams():
    members, common = _u_zones()
    za = ZoneArrays.of(members)
    emap = escape_map(common, za, (500.0, 0.0), cell_m=4.0, clearance_m=4.0,
                      exit_margin_m=11.6)
    # deep inside the U: the way out leads west, out of the mouth
    start = emap.start_cell(290.0, 0.0)
    cells = emap.path(start, 500)
    assert emap.exits[cells[-1]]
    xs = [emap.centre(*c) for c in cells]
    # out by the mouth: never toward the back wall, leaving west of the side walls' zone tips
    # (x = 188.4), not through the corner seams (x = 343)
    assert max(x for x, _ in xs) <= 290.0 + 4.0 and xs[-1][0] < 188.4
    # every point of the way, and every segment between its cells, is outside every zone
    for (x0, y0), (x1, y1) in zip(xs, xs[1:]):
        for t in np.linspace(0.0, 1.0, 5):
            p = np.array([[x0 + t * (x1 - x0), y0 + t * (y1 - y0)]])
            assert np.min(radial_distance(p, za)) > 0.0
    # the waypoint is in straight view and farther along than the start
    wx, wy = emap.waypoint(290.0, 0.0, 60.0)
    assert wx < 290.0 - 30.0 and abs(wy) < 30.0
    # the seams at the far corners are closed: no free cell joins inside and outside there
    for corner in ((343.0, 70.0), (343.0, -70.0)):
        c = emap.cell(*corner)
        assert not emap.free[c]


def test_a_closed_ring_has_no_way_out_and_a_refuge_in_its_middle():
    members = tuple(_zone(f'w{k}', 60.0 * math.cos(k * math.pi / 2), 60.0 * math.sin(
        k * math.pi / 2), 80.0, 40.0, k * math.pi / 2 + math.pi / 2) for k in range(4))
    common = ZoneArrays.of((_zone('merged', 0.0, 0.0, 110.0, 110.0),)).rows[0]
    emap = escape_map(common, ZoneArrays.of(members), (300.0, 0.0), cell_m=4.0,
                      clearance_m=4.0, exit_margin_m=11.6)
    assert emap.start_cell(0.0, 0.0) is not None
    assert math.isinf(emap.cost_at(0.0, 0.0)) and emap.waypoint(0.0, 0.0, 60.0) is None
    x, y, clearance = emap.refuge(5.0, -3.0)
    assert math.hypot(x, y) <= 4.0 and clearance > 10.0
    assert np.isfinite(emap.cost_m[emap.exits]).all()      # outside, the exits are reachable


def test_a_gap_wider_than_the_zones_is_a_passage_toward_the_goal():
    # two zones with 30 m of free water between them: the way out goes through the gap
    members = (_zone('a', 0.0, 40.0, 25.0, 25.0), _zone('b', 0.0, -40.0, 25.0, 25.0))
    common = ZoneArrays.of((_zone('merged', 0.0, 0.0, 40.0, 70.0),)).rows[0]
    emap = escape_map(common, ZoneArrays.of(members), (200.0, 0.0), cell_m=2.0,
                      clearance_m=2.0, exit_margin_m=5.0)
    cells = emap.path(emap.start_cell(-10.0, 0.0), 200)
    assert emap.centre(*cells[-1])[0] > 30.0               # out on the goal side
