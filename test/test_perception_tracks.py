"""Perception stage 4: association, M-of-N confirmation, velocity, memory, ids, DELETE."""

import math

from deepc_avoidance.perception.pipeline import PerceptionParams, SonarPerception
from deepc_avoidance.perception.returns import Mount
from deepc_avoidance.perception.shapes import Shape
from deepc_avoidance.perception.tracks import associate, Coverage, Detection, SonarTracker
from deepc_avoidance.sim.scenario import SonarMount, SonarSpec
import numpy as np
from perception_helpers import circle, fan_scan, simulate
import pytest

EVERYWHERE = Coverage(np.zeros(2), 0.0, 0.0, 0.0, 1e9, all_bearings=True)


def det(x, y, t, r=3.0):
    """Return a circular detection."""
    return Detection(Shape(x, y, r, r, 0.0, 'circle', 10), t)


def test_m_of_n_confirmation_counts_only_the_scans_that_covered_the_track():
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    pattern = [True, False, True, False, True]         # 3 of 5: confirmed on the 5th scan
    for k, seen in enumerate(pattern):
        tracker.update([det(50.0, 0.0, 0.5 * k)] if seen else [], EVERYWHERE, 0.5 * k)
        assert bool(tracker.reports()) == (k == 4)
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k, seen in enumerate([True, False, False, True, False, True]):   # 2 in any 5
        tracker.update([det(50.0, 0.0, 0.5 * k)] if seen else [], EVERYWHERE, 0.5 * k)
        assert not tracker.reports()
    # scans that did not cover it (outside the sector) neither confirm nor count as misses
    elsewhere = Coverage(np.zeros(2), math.pi / 2, 0.5, 0.0, 1e9)
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k, seen in enumerate([True, False, False, False, False, False, True, True]):
        tracker.update([det(50.0, 0.0, 0.5 * k)] if seen else [],
                       EVERYWHERE if seen else elsewhere, 0.5 * k)
    assert len(tracker.reports()) == 1


def test_a_track_around_the_sonar_is_not_missed_by_scans_that_cannot_see_it():
    # Monte Carlo --sensor scan seed 11: a thin rock passed 7 m abeam, its track (b = 12 m)
    # around the sonar. A disc containing the sonar is beside, behind or under it: the fan,
    # looking ahead (east), gives no returns of it, and that is not a miss. Five such scans
    # used to drop the confirmed track (confirm_window 5); the vehicle then turned into it.
    ahead = Coverage(np.zeros(2), -0.5, 1.0, 1.0, 150.0)     # a 57 deg fan facing east
    assert not ahead.covers(0.0, 7.0, 12.0)                   # abeam, around the sonar
    assert ahead.covers(40.0, 0.0, 12.0)                      # ahead: looked at
    assert not ahead.covers(0.0, 40.0, 12.0)                  # abeam, clear of it: not
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k in range(5):
        tracker.update([det(0.0, 7.0, 0.5 * k, r=12.0)], EVERYWHERE, 0.5 * k)
    assert len(tracker.reports()) == 1
    for k in range(5, 20):                                     # 7.5 s of scans ahead
        tracker.update([], ahead, 0.5 * k)
    assert len(tracker.reports()) == 1 and not tracker.take_deleted()
    assert not EVERYWHERE.covers(0.0, 7.0, 12.0)              # whatever the fan
    behind = Coverage(np.array([0.0, -40.0]), 0.0, 0.0, 0.0, 150.0, all_bearings=True)
    for k in range(20, 25):                        # from 47 m: looked at and not there
        tracker.update([], behind, 0.5 * k)
    assert not tracker.reports() and tracker.take_deleted() == [1]


@pytest.mark.parametrize('clutter, min_points', [(20.0, 3), (2.0, 1)])
def test_isolated_clutter_never_becomes_a_confirmed_track(clutter, min_points):
    # min_points 1: every clutter return is a cluster and a tentative track; only the
    # tracker's M-of-N with gated, straight-line association keeps it out. (Clutter at
    # uniform ranges is dense near the sonar: 6 % of it within 10 m, where single returns do
    # chain up; min_range 10 m keeps that out of this stress case.)
    spec = SonarSpec(beams=256, clutter_per_scan=clutter, range_noise_std_m=0.2,
                     beam_dropout=0.02, mount=SonarMount(0.0, 0.0, 0.0))
    seen = []
    perception, _ = simulate([], duration_s=120.0, spec=spec,
                             params=PerceptionParams(mount=Mount(), min_range_m=10.0,
                                                     min_cluster_points=min_points),
                             every=lambda t, p, u: seen.append(len(p.confirmed())))
    assert max(seen) == 0
    assert perception.counters['returns'] > 150 * clutter        # it did see the clutter
    if min_points == 1:
        assert perception.tracker.counters['created'] > 150 * clutter


def test_a_rock_in_clutter_is_confirmed_and_the_clutter_is_not():
    spec = SonarSpec(beams=256, clutter_per_scan=10.0, mount=SonarMount(0.0, 0.0, 0.0))
    perception, history = simulate([circle(1, 60.0, 10.0, 6.0)], duration_s=20.0, spec=spec)
    (report,) = perception.confirmed()
    assert math.hypot(report.x_m - 60.0, report.y_m - 10.0) < 0.5
    assert report.a_m >= 6.0


def test_association_under_crossing_keeps_each_identity():
    # two movers cross at (60, 0) at t = 10 s: one east-bound, one north-bound
    a = circle(1, 40.0, 0.0, 2.0, vx=2.0)
    b = circle(2, 60.0, -20.0, 2.0, vy=2.0)
    spec = SonarSpec(beams=512, clutter_per_scan=0.0, range_noise_std_m=0.05, beam_dropout=0.0,
                     mount=SonarMount(0.0, 0.0, 0.0))
    tracks = {}

    def check(t, perception, updates):
        for r in perception.confirmed():
            tracks.setdefault(r.track_id, []).append((t, r.vx_mps, r.vy_mps))

    perception, _ = simulate([a, b], duration_s=20.0, spec=spec, every=check)
    final = {r.track_id: r for r in perception.confirmed()}
    assert len(final) == 2
    east = [r for r in final.values() if r.vx_mps > 1.0]
    north = [r for r in final.values() if r.vy_mps > 1.0]
    assert len(east) == 1 and len(north) == 1
    assert east[0].x_m == pytest.approx(80.0, abs=1.5)
    assert north[0].y_m == pytest.approx(20.0, abs=1.5)
    # each id kept its direction through the crossing (never swapped)
    for tid, samples in tracks.items():
        late = [s for s in samples if s[0] > 4.0]
        directions = {('east' if vx > vy else 'north') for _, vx, vy in late}
        assert len(directions) == 1, (tid, late)


def test_a_mover_gets_its_velocity():
    mover = circle(1, 80.0, -40.0, 5.0, vx=-0.5, vy=1.0)
    perception, _ = simulate([mover], duration_s=15.0)
    (report,) = perception.confirmed()
    assert report.vx_mps == pytest.approx(-0.5, abs=0.1)
    assert report.vy_mps == pytest.approx(1.0, abs=0.1)


def test_a_track_out_of_view_is_kept_until_track_memory_then_deleted():
    # the rock is in view for 5 s, then the vehicle turns away (yaw pi)
    def pose_at(t):
        return (0.0, 0.0, 0.0 if t < 5.0 else math.pi)

    params = PerceptionParams(mount=Mount(), track_memory_s=20.0)
    out = []
    perception, history = simulate([circle(1, 50.0, 0.0, 5.0)], duration_s=30.0,
                                   params=params, pose_at=pose_at,
                                   every=lambda t, p, u: out.append((t, u)))
    listed = [t for t, u in out if any(x.key == 'sonar/1' and x.action == 'add' for x in u)]
    deleted = [t for t, u in out if any(x.key == 'sonar/1' and x.action == 'delete' for x in u)]
    assert listed[0] <= 1.5 and listed[-1] == pytest.approx(24.5, abs=0.6)   # re-sent out of view
    assert deleted == [pytest.approx(25.0, abs=0.6)]                        # one DELETE
    assert all(x.key != 'sonar/1' for t, u in out if t > 25.5 for x in u)
    # the re-sent marker keeps the stamp of its latest hit (no fake samples for the guidance)
    stamps = {x.stamp_s for t, u in out if t > 6.0 for x in u if x.action == 'add'}
    assert len(stamps) == 1 and stamps.pop() < 5.0


def test_a_track_in_view_but_gone_is_dropped_after_the_window():
    tracker = SonarTracker(confirm_hits=2, confirm_window=3)
    for k in range(4):
        tracker.update([det(50.0, 0.0, 0.5 * k)], EVERYWHERE, 0.5 * k)
    assert [r.track_id for r in tracker.reports()] == [1]
    for k in range(4, 7):
        tracker.update([], EVERYWHERE, 0.5 * k)
    assert tracker.reports() == [] and tracker.take_deleted() == [1]
    assert tracker.take_deleted() == []
    tracker.update([det(50.0, 0.0, 4.0)], EVERYWHERE, 4.0)
    tracker.update([det(50.0, 0.0, 4.5)], EVERYWHERE, 4.5)
    assert [r.track_id for r in tracker.reports()] == [2]       # ids are never reused


def test_a_shadowed_track_is_not_missed():
    cov = Coverage(np.zeros(2), -0.5, 1.0, 0.0, 150.0,
                   beam_bearing=np.linspace(-0.5, 0.5, 11), beam_range=np.full(11, 20.0))
    assert not cov.covers(50.0, 0.0, 3.0)          # a return at 20 m on its beam: shadowed
    assert cov.covers(15.0, 0.0, 3.0)
    assert not cov.covers(0.0, 50.0, 3.0)          # outside the fan


def test_gated_assignment_pairs_the_nearest_consistent_set():
    predicted = np.array([[0.0, 0.0], [10.0, 0.0]])
    dets = np.array([[9.0, 0.0], [1.0, 0.0], [100.0, 0.0]])
    pairs = associate(predicted, np.array([3.0, 3.0]), np.zeros(2), dets)
    assert sorted(pairs) == [(0, 1), (1, 0)]
    assert associate(predicted, np.array([0.5, 0.5]), np.zeros(2), dets) == []


def test_extent_of_a_rock_seen_from_one_side_never_falls_below_the_truth():
    truth = circle(1, 70.0, 0.0, 8.0)
    extents = []
    simulate([truth], duration_s=20.0,
             every=lambda t, p, u: extents.extend(r.a_m for r in p.confirmed()))
    assert extents and min(extents) >= 8.0


def test_any_sequence_of_scans_keeps_outputs_finite():
    rng = np.random.default_rng(3)
    perception = SonarPerception(PerceptionParams(min_cluster_points=1, mount=Mount()))
    for k in range(60):
        scan = fan_scan([circle(1, 40.0 + rng.normal(0, 20), rng.normal(0, 30),
                                abs(rng.normal(3, 3)) + 0.1)], beams=64, stamp_s=0.5 * k,
                        noise_std=float(abs(rng.normal(0, 2))), seed=k)
        scan.ranges[rng.integers(0, 64, 5)] = rng.uniform(-10, 200, 5)
        perception.process_scan(scan)
        for u in perception.marker_updates():
            assert all(math.isfinite(v) for v in (u.x_m, u.y_m, u.a_m, u.b_m, u.yaw_rad))


def test_time_jumping_backwards_forgets_the_tracks_and_is_counted():
    perception = SonarPerception(PerceptionParams(mount=Mount(), confirm_hits=2,
                                                  confirm_window=3))
    perception.poses.push(0.0, 0.0, 0.0, 0.0)
    perception.poses.push(50.0, 0.0, 0.0, 0.0)
    for k in range(4):
        perception.process_scan(fan_scan([circle(1, 50.0, 0.0, 5.0)], stamp_s=20.0 + 0.5 * k))
    assert len(perception.confirmed()) == 1
    assert [u.action for u in perception.marker_updates()] == ['add']
    perception.process_scan(fan_scan([circle(1, 50.0, 0.0, 5.0)], stamp_s=1.0))   # bag loop
    assert perception.counters['time_jumps'] == 1 and perception.confirmed() == []
    assert [(u.key, u.action) for u in perception.marker_updates()] == [('sonar/1', 'delete')]


def test_a_long_rock_passed_along_its_side_is_one_track_that_covers_it():
    # 80 m x 8 m along the track, 14 m beside it: first seen nearly end-on (its side at grazing
    # incidence), then abeam; the shape of all that was seen covers it
    from deepc_avoidance.sim.scenario import ObstacleSpec
    from perception_helpers import inside, outline
    from deepc_avoidance.perception.shapes import Shape
    rock = ObstacleSpec(1, 220.0, 14.0, 40.0, 4.0, 0.0)
    covered = []

    def check(t, perception, updates):
        for r in perception.confirmed():
            shape = Shape(r.x_m, r.y_m, r.a_m, r.b_m, r.yaw_rad, 'ellipse', 0)
            covered.append(inside(shape, outline(rock)).mean())

    perception, _ = simulate([rock], duration_s=110.0, spec=SonarSpec(),
                             params=PerceptionParams(mount=Mount(2.5, 0.0, 0.0)),
                             pose_at=lambda t: (2.0 * t, 0.0, 0.0), every=check)
    assert perception.tracker.counters['created'] <= 3
    assert np.median(covered) >= 0.99 and np.percentile(covered, 25) >= 0.9


@pytest.mark.xfail(strict=True, reason='KNOWN DEFECT (issue 17): the shape of the returns a '
                   'track accumulated is their moment ellipse scaled to contain them; their '
                   'smallest enclosing ellipse instead (session 25) flies 574, 576, 671 and '
                   '765 clear but brings in other collisions (docs/METHOD.md)')
def test_the_shape_of_all_a_long_rock_showed_is_not_many_times_the_rock():
    # Scan Monte Carlo seed 245's 25 x 8 m rock, passed 15 m off its centre. The moment ellipse
    # of the accumulated returns (a dense face and a few returns off it), scaled to contain
    # them, is 19 times the rock's area at worst, median 7.6 (941 m long in the seed's flight
    # with session 21's history offset); the smallest ellipse enclosing them and their
    # reflections (shapes, exact=True): 5.7, median 2.4.
    from deepc_avoidance.sim.scenario import ObstacleSpec
    a, b = 25.5, 7.8
    rock = ObstacleSpec(1, 120.0, 15.0, a, b, 0.638)
    ratios = []

    def check(t, perception, updates):
        for track in perception.tracker.tracks.values():
            if track.union is not None:
                ratios.append(track.union.a_m * track.union.b_m / (a * b))

    simulate([rock], duration_s=110.0, spec=SonarSpec(),
             params=PerceptionParams(mount=Mount(2.5, 0.0, 0.0)),
             pose_at=lambda t: (2.0 * t, 0.0, 0.0), every=check)
    assert len(ratios) > 100
    assert np.median(ratios) <= 3.5 and max(ratios) <= 8.0


def test_a_round_track_refits_the_centre_at_its_radius():
    # a one-sided noisy arc: the free circle fit wanders along the line of sight, a circle of
    # the track's radius through the same returns much less
    from collections import deque
    from deepc_avoidance.perception.shapes import cluster_shape
    from deepc_avoidance.perception.tracks import refine_round_centres, Track
    from deepc_avoidance.perception.returns import gate_returns, scan_to_world
    free, fixed = [], []
    for seed in range(30):
        scan = fan_scan([circle(1, 60.0, 0.0, 8.0)], beams=128, noise_std=0.2, seed=seed)
        ret = scan_to_world(scan, gate_returns(scan), None, Mount())
        shape = cluster_shape(ret.xy, np.zeros(2), min_radius_m=0.5)
        track = Track(1, deque([(0.0, 60.0, 0.0)]), deque([shape._replace(a_m=8.0, b_m=8.0)] * 3),
                      deque([True]), 0.0)
        (det,) = refine_round_centres([(track, Detection(shape, 1.0, False, ret.xy,
                                                         np.zeros(2)))])
        free.append(shape.x_m)
        fixed.append(det.shape.x_m)
        assert det.shape.a_m == shape.a_m                      # the extent is kept
    assert np.std(fixed) < 0.5 * np.std(free)
    assert abs(np.mean(fixed) - 60.0) < 0.1


def test_a_report_that_changed_always_has_a_newer_stamp():
    # A mover at 1 m/s along y, then a hit that gives no position (an ellipse cut by the fan's
    # edge): the track still changed (trimmed fit, hit time), so its report is stamped with
    # that hit and placed there with the fitted velocity. The guidance's memory replaces a
    # sample of the same stamp, and a replay orders the lists by stamp: a list that changed
    # under an old stamp would be taken as known before it was sent.
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k in range(40):
        tracker.update([det(50.0, 0.5 * k, 0.5 * k)], EVERYWHERE, 0.5 * k)
    before = tracker.reports()[0]
    assert before.stamp_s == pytest.approx(19.5) and before.vy_mps == pytest.approx(1.0, abs=0.02)
    cut = Detection(Shape(50.0, 18.0, 6.0, 2.0, 0.3, 'ellipse', 10), 20.0, cut=True)
    tracker.update([cut], EVERYWHERE, 20.0)
    after = tracker.reports()[0]
    assert after.stamp_s == pytest.approx(20.0)
    assert after.y_m == pytest.approx(before.y_m + 0.5 * before.vy_mps, abs=1e-9)
    assert after.x_m == pytest.approx(50.0, abs=1e-6)
    # out of view (no hit): re-sent unchanged, stamp unchanged
    tracker.update([], None, 20.5)
    assert tracker.reports() == [after]


def test_a_delete_is_stamped_with_the_time_the_track_was_dropped():
    perception = SonarPerception(PerceptionParams(mount=Mount(), confirm_hits=2,
                                                  confirm_window=3))
    for k in range(4):
        perception.tracker.update([det(50.0, 0.0, 0.5 * k)], EVERYWHERE, 0.5 * k)
    assert [u.action for u in perception.marker_updates()] == ['add']
    for k in range(4, 7):
        perception.tracker.update([], EVERYWHERE, 0.5 * k)
    (delete,) = perception.marker_updates()
    assert delete.action == 'delete' and delete.stamp_s == pytest.approx(3.0)


def test_a_track_first_seen_cut_takes_no_velocity_from_that_view():
    # Scan Monte Carlo seed 280: a rock first seen cut by the fan's edge, the view's centre
    # 17 m off the true one; the first uncut views then gave it 1.5 m/s (the cut centre was
    # the first entry of its history), and its zone was stretched 90 m toward the vehicle. A
    # cut view is no position: the first view that is one starts the history.
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k in range(18):                      # cut views, then two uncut ones 3 s apart
        t = 0.5 * k
        view = (det(50.0, 0.0, t, r=15.0) if t in (5.5, 8.5) else
                Detection(Shape(33.0, 0.0, 9.0, 6.0, 0.0, 'ellipse', 10), t, cut=True))
        tracker.update([view], EVERYWHERE, t)
    (report,) = tracker.reports()
    assert math.hypot(report.vx_mps, report.vy_mps) < 0.05
    assert report.x_m == pytest.approx(50.0, abs=1e-6)


def test_a_round_mover_seen_only_by_cut_views_keeps_its_velocity_and_moves_on():
    # Scan Monte Carlo seed 78: a rock crossing at 0.67 m/s was hit for 38 s by views cut
    # by a shadow only (no position); its history aged out against the hits' time, the
    # velocity fell to 0 and the track stayed where it was last placed, 25 m behind the rock.
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k in range(40):                                        # a circle at 0.65 m/s along y
        t = 0.5 * k
        tracker.update([det(50.0, 0.65 * t, t, r=13.0)], EVERYWHERE, t)
    assert tracker.reports()[0].vy_mps == pytest.approx(0.65, abs=0.02)
    for k in range(1, 77):                                     # 38 s of cut views only
        t = 19.5 + 0.5 * k
        cut = Detection(Shape(45.0, 0.65 * t - 4.0, 8.0, 3.0, 0.0, 'ellipse', 10), t,
                        cut=True)
        tracker.update([cut], EVERYWHERE, t)
    (report,) = tracker.reports()
    assert report.stamp_s == pytest.approx(57.5)
    assert report.vy_mps == pytest.approx(0.65, abs=0.02)
    assert report.y_m == pytest.approx(0.65 * 57.5, abs=0.5)        # moved on with the rock


def test_the_extent_contains_the_returns_of_every_hit():
    # Scan Monte Carlo seed 165: a 35 x 27 m rock tracked as a 27.6 m circle from one side;
    # the views of its far end were cut (not used for the extent) and lay up to 10.7 m outside
    # the circle for 60 s. The extent is scaled to contain the returns of each hit.
    from deepc_avoidance.perception.tracks import cover_factor, MAX_COVER_GROWTH
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k in range(6):
        tracker.update([det(50.0, 0.0, 0.5 * k, r=10.0)], EVERYWHERE, 0.5 * k)
    angle = np.linspace(-0.4, 0.4, 9)
    points = np.stack([50.0 + 14.0 * np.cos(angle), 14.0 * np.sin(angle)], axis=-1)
    cut = Detection(Shape(60.0, 0.0, 6.0, 3.0, 0.0, 'ellipse', 9), 3.0, cut=True,
                    points=points, origin=np.zeros(2))
    tracker.update([cut], EVERYWHERE, 3.0)
    (report,) = tracker.reports()
    assert min(report.a_m, report.b_m) == pytest.approx(14.0, abs=0.05)
    assert tracker.counters['extent_grown'] == 1
    track = next(iter(tracker.tracks.values()))
    assert cover_factor(points, track, 3.0) == pytest.approx(1.0, abs=1e-9)
    # not kept: the next hit, with its returns inside, starts from the window's circles
    inner = Detection(Shape(50.0, 0.0, 10.0, 10.0, 0.0, 'circle', 9), 3.5,
                      points=points * 0.5 + (25.0, 0.0), origin=np.zeros(2))
    tracker.update([inner], EVERYWHERE, 3.5)
    assert tracker.counters['extent_grown'] == 1
    assert tracker.reports()[0].a_m == pytest.approx(10.0, abs=0.05)
    # returns more than MAX_COVER_GROWTH out are not this body's: no growth
    far = Detection(Shape(60.0, 0.0, 6.0, 3.0, 0.0, 'ellipse', 9), 4.0, cut=True,
                    points=(points - (50.0, 0.0)) * (16.0 / 14.0) + (50.0, 0.0),
                    origin=np.zeros(2))
    assert cover_factor(far.points, track, 4.0) > MAX_COVER_GROWTH
    tracker.update([far], EVERYWHERE, 4.0)
    assert tracker.counters['extent_grown'] == 1
    assert tracker.reports()[0].a_m == pytest.approx(10.0, abs=0.05)


def test_a_body_seen_in_cut_views_only_is_confirmed_and_held_still():
    # Scan Monte Carlo seed 187: a 27 x 17 m mover closing in from the side was seen for 24 s
    # only in views cut by the fan's edge; a track needed an uncut shape to be confirmed, so
    # the guidance got it when the vehicle was already inside its zone (-2.3 m). M of N
    # confirms it, with the median of its recent cut shapes (seed 775: a view cut by a shadow
    # was 72 m for a 32 m rock; the largest, grown, gave a 108 m track whose zone swallowed
    # the vehicle).
    from deepc_avoidance.perception.tracks import CUT_ONLY_GROWTH
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    sizes = (20.0, 25.0, 72.0, 22.0, 21.0)
    for k, a in enumerate(sizes):
        t = 0.5 * k
        view = Detection(Shape(80.0 - 0.3 * t, -190.0 - 0.6 * t, a, 0.6 * a, 0.4, 'ellipse', 40),
                         t, cut=True)
        tracker.update([view], EVERYWHERE, t)
        assert bool(tracker.reports()) == (k >= 2)                 # 3 of 5
    (report,) = tracker.reports()
    # with the median shape, grown for the cut part; it has no velocity, so it stays where it
    # was placed while the median of its views' centres is within GATE_M of it (seed 345:
    # placed at each latest view, a static rock's track jumped with the cut, and the
    # guidance's fit of the published positions gave it 2.5 m/s)
    assert (report.x_m, report.y_m) == (pytest.approx(80.0), pytest.approx(-190.0))
    assert report.a_m == pytest.approx(22.0 * CUT_ONLY_GROWTH)
    for k in range(5, 10):                      # it did move: 10 m on, the median follows
        t = 0.5 * k
        view = Detection(Shape(70.0, -190.0, 22.0, 13.2, 0.4, 'ellipse', 40), t, cut=True)
        tracker.update([view], EVERYWHERE, t)
    (report,) = tracker.reports()
    assert (report.x_m, report.y_m) == (pytest.approx(70.0), pytest.approx(-190.0))
    assert (report.vx_mps, report.vy_mps) == (0.0, 0.0)              # no velocity from them


def test_a_patch_of_a_body_seen_from_close_by_is_no_position():
    # Scan Monte Carlo seed 64: the vehicle 0.6 m from a 19 m rock saw 3 m of its face and
    # fitted a 0.7 m circle there; taken as the track's position, the centre jumped 18 m onto
    # the vehicle, and escaping from that centre led into the rock (-7.4 m).
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k in range(10):
        tracker.update([det(307.0, 79.0, 0.5 * k, r=19.0)], EVERYWHERE, 0.5 * k)
    for k in range(10, 14):
        patch = det(307.0, 60.0, 0.5 * k, r=0.7)
        tracker.update([patch], EVERYWHERE, 0.5 * k)
        (report,) = tracker.reports()
        assert report.stamp_s == pytest.approx(0.5 * k)               # a hit,
        assert (report.x_m, report.y_m) == (pytest.approx(307.0), pytest.approx(79.0))
        assert report.a_m == pytest.approx(19.0)
        assert math.hypot(report.vx_mps, report.vy_mps) < 1e-6
    # a view of half the body's size or more is a position (the fits of one rock vary; the
    # round track refits its centre at its radius, so it moves toward the view, not onto it)
    tracker.update([det(310.0, 79.0, 7.5, r=10.0)], EVERYWHERE, 7.5)
    assert 308.0 < tracker.reports()[0].x_m < 310.0


def test_the_gate_of_a_long_track_reaches_its_semi_major_axis_only_along_it():
    # Scan Monte Carlo seed 64: a 67 x 14 m track (a thin rock seen cut) took the view of
    # another rock 82 m off across its short axis -- the gate used the semi-major axis for
    # every bearing -- and the union of the two grew to 209 m.
    from deepc_avoidance.perception.tracks import radius_along
    axes = np.array([[67.0, 14.0, 0.0]])
    along = radius_along(axes, np.array([[[10.0, 0.0], [0.0, -3.0], [1.0, 1.0], [0.0, 0.0]]]))
    diagonal = 67.0 * 14.0 / math.sqrt(0.5 * (67.0 ** 2 + 14.0 ** 2))
    assert along[0] == pytest.approx([67.0, 14.0, diagonal, 67.0])
    for offset, same in (((0.0, 60.0), False), ((60.0, 0.0), True)):
        tracker = SonarTracker(confirm_hits=3, confirm_window=5)
        long_view = Detection(Shape(0.0, 0.0, 67.0, 14.0, 0.0, 'ellipse', 40), 0.0)
        tracker.update([long_view], EVERYWHERE, 0.0)
        other = det(offset[0], offset[1], 0.5, r=8.0)
        tracker.update([other], EVERYWHERE, 0.5)
        assert len(tracker.tracks) == (1 if same else 2)


def test_one_view_far_larger_than_all_others_is_not_the_extent():
    # Scan Monte Carlo seed 753: one view of a 21 x 6 m rock was 104 x 22 m, the other seven
    # 16-27 x 10 m; as the largest of the window it stayed the extent, and its zone swallowed
    # the vehicle. A lone outlier is passed over; a second view that large is taken.
    def view(t, a, b):
        return Detection(Shape(0.0, 50.0, a, b, 0.3, 'ellipse', 30), t)

    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k, (a, b) in enumerate([(16.0, 10.0), (22.0, 10.0), (24.0, 10.0), (104.0, 22.0),
                                (20.0, 10.0)]):
        tracker.update([view(0.5 * k, a, b)], EVERYWHERE, 0.5 * k)
    (report,) = tracker.reports()
    assert (report.a_m, report.b_m) == (pytest.approx(24.0), pytest.approx(10.0))
    tracker.update([view(2.5, 100.0, 21.0)], EVERYWHERE, 2.5)        # more of it seen again
    assert tracker.reports()[0].a_m == pytest.approx(104.0)


def test_hits_that_give_no_position_never_make_a_track_faster():
    # Scan Monte Carlo seed 345: a rock's centres of t = 1.5-6 s, jittering by 9 m, then 14 s
    # of views cut by a shadow (no position); as the history aged out, the fit of its last
    # few positions gave it 2.6 m/s, and the report moved it 35 m on. Such hits may let a
    # velocity age out, never make one faster.
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    xs = [90.1, 96.9, 93.1, 101.6, 90.7, 108.9, 102.5, 90.4, 97.4, 92.5]
    for k, x in enumerate(xs):
        t = 1.5 + 0.5 * k
        tracker.update([Detection(Shape(x, -11.5, 40.0, 15.0, 2.76, 'ellipse', 20), t)],
                       EVERYWHERE, t)
    slow = math.hypot(tracker.reports()[0].vx_mps, tracker.reports()[0].vy_mps)
    assert slow < 0.3
    for k in range(1, 40):                     # 19.5 s of cut views, the history ageing
        t = 6.0 + 0.5 * k
        cut = Detection(Shape(94.0, -16.0, 25.0, 9.0, 2.9, 'ellipse', 20), t, cut=True)
        tracker.update([cut], EVERYWHERE, t)
        # one track: a history aged down to two old positions is not a young track's, whose
        # difference predicts it (seed 345: predicted 34 m off, the views went to a new track)
        assert len(tracker.tracks) == 1
        (report,) = tracker.reports()
        assert math.hypot(report.vx_mps, report.vy_mps) <= slow + 1e-12   # without: 4.3 m/s
        assert abs(report.x_m - 96.0) < 10.0


@pytest.mark.xfail(strict=True, reason='KNOWN DEFECT (issue 17, scan Monte Carlo seed 574): '
                   'circle and ellipse centres of one rock are mixed in its velocity fit; the '
                   'two fixes tried (restart, or move the history by the offset) each brought '
                   'in other collisions (seed 187; seeds 245, 247, 483, 635, 657, 714, 929)')
def test_no_velocity_from_circle_centres_followed_by_ellipse_centres():
    # Scan Monte Carlo seed 574: a 27 x 20 m rock seen from one side gave circles centred 17 m
    # from the centres of its later reflected ellipses; when the window turned to ellipses,
    # the fit through both kinds of centre gave the static rock 2.2 m/s, and the zone stretched
    # over it led the vehicle's escape into it (-18.9 m). No velocity may come from the jump.
    tracker = SonarTracker(confirm_hits=3, confirm_window=5)
    for k in range(8):
        t = 0.5 * k
        tracker.update([det(-59.0, 53.0, t, r=34.0)], EVERYWHERE, t)
    for k in range(8, 30):
        t = 0.5 * k
        view = Detection(Shape(-42.0, 42.0, 45.0, 26.0, 1.1, 'ellipse', 30), t)
        tracker.update([view], EVERYWHERE, t)
        (report,) = tracker.reports()
        assert math.hypot(report.vx_mps, report.vy_mps) < 0.05
    assert (report.x_m, report.y_m) == (pytest.approx(-42.0), pytest.approx(42.0))
