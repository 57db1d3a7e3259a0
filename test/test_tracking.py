"""Tests of the obstacle memory: RViz semantics, expiry, body-frame placement, velocities."""

import math
import random

from deepc_avoidance.adapters import MarkerUpdate, OdomSample
from deepc_avoidance.tracking import ObstacleTracker
from hypothesis import given, settings, strategies as st
import pytest


def add(key: str, t_s: float, x_m: float, y_m: float = 0.0, radius_m: float = 5.0,
        frame: str = 'world', lifetime_s: float = 0.0, yaw_rad: float = 0.0) -> MarkerUpdate:
    """Build an ADD update of a circle."""
    return MarkerUpdate(key, 'add', t_s, frame, x_m, y_m, yaw_rad, radius_m, radius_m,
                        lifetime_s)


def keys(tracker: ObstacleTracker, now_s: float):
    """Return the keys of the tracked obstacles at now_s."""
    return [o.key for o in tracker.obstacles(now_s)]


def test_add_modify_delete_deleteall():
    tracker = ObstacleTracker()
    tracker.apply([add('s/1', 1.0, 10.0), add('s/2', 1.0, 20.0)], 1.0)
    assert keys(tracker, 1.0) == ['s/1', 's/2']
    tracker.apply([add('s/1', 1.5, 10.0, radius_m=8.0)], 1.5)     # MODIFY = ADD of a known id
    assert tracker.obstacles(1.5)[0].a_m == 8.0
    tracker.apply([MarkerUpdate('s/1', 'delete', 2.0, 'world')], 2.0)
    assert keys(tracker, 2.0) == ['s/2']
    tracker.apply([MarkerUpdate('s/9', 'delete', 2.0, 'world')], 2.0)   # unknown: no effect
    assert keys(tracker, 2.0) == ['s/2']
    # DELETEALL clears what came before it in the same message, not what follows.
    tracker.apply([add('s/3', 2.5, 0.0), MarkerUpdate('', 'deleteall', 2.5, 'world'),
                   add('s/4', 2.5, 5.0)], 2.5)
    assert keys(tracker, 2.5) == ['s/4']


def test_lifetime_expires_after_it_and_memory_keeps_lifetime_zero():
    tracker = ObstacleTracker(obstacle_memory_s=60.0)
    tracker.apply([add('s/short', 10.0, 0.0, lifetime_s=2.0), add('s/kept', 10.0, 50.0)], 10.0)
    assert keys(tracker, 11.9) == ['s/kept', 's/short']
    assert keys(tracker, 12.1) == ['s/kept']
    assert keys(tracker, 69.9) == ['s/kept']
    tracker.apply([add('s/kept', 69.9, 50.0)], 69.9)               # refresh restarts the memory
    assert keys(tracker, 129.0) == ['s/kept']
    assert keys(tracker, 130.0) == []
    assert tracker.counters['expired'] == 2


def test_body_frame_marker_uses_the_odometry_pose_nearest_its_stamp():
    tracker = ObstacleTracker()
    tracker.push_odom(OdomSample(1.0, 0.0, 0.0, 0.0, 2.0, 0.0))
    tracker.push_odom(OdomSample(2.0, 100.0, 50.0, math.pi / 2, 0.0, 2.0))
    # 20 m ahead, 5 m to port, stamped 1.9 s: nearest pose is the one at 2.0 s (heading north).
    assert tracker.apply([add('s/1', 1.9, 20.0, 5.0, frame='body', yaw_rad=0.25)], 2.0) == []
    obstacle = tracker.obstacles(2.0)[0]
    assert (obstacle.x_m, obstacle.y_m) == (pytest.approx(95.0), pytest.approx(70.0))
    assert obstacle.yaw_rad == pytest.approx(math.pi / 2 + 0.25)
    # Stamped 1.1 s: the pose at 1.0 s.
    tracker.apply([add('s/2', 1.1, 20.0, 5.0, frame='body')], 2.0)
    other = [o for o in tracker.obstacles(2.0) if o.key == 's/2'][0]
    assert (other.x_m, other.y_m) == (pytest.approx(20.0), pytest.approx(5.0))
    # No odometry near the stamp, or none at all: rejected, not placed somewhere wrong.
    assert tracker.apply([add('s/3', 30.0, 1.0, frame='body')], 30.0) == ['no_odom_at_stamp']
    assert ObstacleTracker().apply([add('s/3', 1.0, 1.0, frame='body')], 1.0) == [
        'no_odom_at_stamp']


def test_first_sighting_has_zero_velocity_then_constant_velocity_is_recovered():
    tracker = ObstacleTracker()
    tracker.apply([add('s/1', 0.0 + 100.0, 10.0, 5.0)], 100.0)
    assert (tracker.obstacles(100.0)[0].vx_mps, tracker.obstacles(100.0)[0].vy_mps) == (0.0, 0.0)
    for k in range(1, 9):                     # 2 Hz sonar, target moving (1.0, -0.5) m/s
        t = 100.0 + 0.5 * k
        tracker.apply([add('s/1', t, 10.0 + 1.0 * 0.5 * k, 5.0 - 0.5 * 0.5 * k)], t)
    obstacle = tracker.obstacles(104.0)[0]
    assert obstacle.vx_mps == pytest.approx(1.0, abs=1e-9)
    assert obstacle.vy_mps == pytest.approx(-0.5, abs=1e-9)
    assert obstacle.x_m == pytest.approx(14.0)   # latest detection, not extrapolated


def test_velocity_fit_is_robust_to_position_jitter():
    rng = random.Random(3)
    tracker = ObstacleTracker(velocity_window_s=5.0)
    previous = None
    worst_difference = 0.0
    for k in range(40):                       # static rock, 0.3 m position noise, 2 Hz
        t = 0.5 * k
        x, y = 50.0 + rng.gauss(0.0, 0.3), rng.gauss(0.0, 0.3)
        if previous is not None:
            worst_difference = max(worst_difference, math.hypot(x - previous[0],
                                                                y - previous[1]) / 0.5)
        previous = (x, y)
        tracker.apply([add('s/1', t, x, y)], t)
    obstacle = tracker.obstacles(19.5)[0]
    speed = math.hypot(obstacle.vx_mps, obstacle.vy_mps)
    assert worst_difference > 1.0             # differencing two detections would be useless
    assert speed < 0.25


def test_first_noisy_sightings_of_a_static_rock_give_little_velocity():
    speeds, naive = [], []
    for seed in range(40):
        rng = random.Random(seed)
        tracker = ObstacleTracker()
        points = []
        for k in range(3):                    # the first three detections, 0.3 m jitter, 2 Hz
            t = 0.5 * k
            points.append((50.0 + rng.gauss(0.0, 0.3), rng.gauss(0.0, 0.3)))
            tracker.apply([add('s/1', t, *points[-1])], t)
        o = tracker.obstacles(1.0)[0]
        speeds.append(math.hypot(o.vx_mps, o.vy_mps))
        naive.append(math.hypot(points[2][0] - points[1][0], points[2][1] - points[1][1]) / 0.5)
    mean, naive_mean = sum(speeds) / len(speeds), sum(naive) / len(naive)
    assert naive_mean > 0.8                   # differencing the last two: ~1 m/s of noise
    assert mean < 0.3 * naive_mean and mean < 0.3
    # Before three detections there is no velocity at all.
    tracker = ObstacleTracker()
    tracker.apply([add('s/1', 0.0, 1.0)], 0.0)
    tracker.apply([add('s/1', 1.0, 3.0)], 1.0)
    assert tracker.obstacles(1.0)[0].vx_mps == 0.0


def test_a_moving_obstacle_is_recognised_despite_jitter():
    rng = random.Random(11)
    tracker = ObstacleTracker()
    for k in range(10):                       # 2 m/s north, 0.3 m jitter
        t = 0.5 * k
        tracker.apply([add('s/1', t, rng.gauss(0.0, 0.3), 2.0 * t + rng.gauss(0.0, 0.3))], t)
    o = tracker.obstacles(4.5)[0]
    assert o.vy_mps == pytest.approx(2.0, abs=0.3)
    assert abs(o.vx_mps) < 0.3


def test_speed_above_the_cap_is_rejected_as_a_jump():
    tracker = ObstacleTracker(max_obstacle_speed_mps=15.0)
    tracker.apply([add('s/1', 0.0, 0.0)], 0.0)
    tracker.apply([add('s/1', 0.5, 1.0)], 0.5)
    tracker.apply([add('s/1', 1.0, 300.0)], 1.0)   # the identity was reused 300 m away
    obstacle = tracker.obstacles(1.0)[0]
    assert obstacle.x_m == 300.0
    assert (obstacle.vx_mps, obstacle.vy_mps) == (0.0, 0.0)
    assert tracker.counters['velocity_jump'] == 1
    # A jump at the second detection already (no fit yet) is caught by the distance.
    fresh = ObstacleTracker(max_obstacle_speed_mps=15.0)
    fresh.apply([add('s/1', 0.0, 0.0)], 0.0)
    fresh.apply([add('s/1', 0.5, 200.0)], 0.5)
    fresh.apply([add('s/1', 1.0, 201.0)], 1.0)
    fresh.apply([add('s/1', 1.5, 202.0)], 1.5)
    assert fresh.counters['velocity_jump'] == 1
    assert fresh.obstacles(1.5)[0].vx_mps == pytest.approx(2.0)


def test_duplicate_identities_in_one_message_last_wins_and_are_counted():
    tracker = ObstacleTracker()
    tracker.apply([add('s/1', 1.0, 10.0), add('s/1', 1.0, 30.0, radius_m=2.0)], 1.0)
    (obstacle,) = tracker.obstacles(1.0)
    assert (obstacle.x_m, obstacle.a_m) == (30.0, 2.0)
    assert (obstacle.vx_mps, obstacle.vy_mps) == (0.0, 0.0)   # same stamp: not a velocity
    assert tracker.counters['duplicate_id'] == 1


def test_out_of_order_detection_is_rejected():
    tracker = ObstacleTracker()
    tracker.apply([add('s/1', 5.0, 10.0)], 5.0)
    assert tracker.apply([add('s/1', 4.0, 99.0)], 5.1) == ['out_of_order']
    assert tracker.obstacles(5.1)[0].x_m == 10.0


def test_tuple_is_identical_while_nothing_changes():
    tracker = ObstacleTracker()
    tracker.apply([add('s/1', 1.0, 10.0), add('s/2', 1.0, 40.0)], 1.0)
    first = tracker.obstacles(1.0)
    assert tracker.obstacles(1.2) is first
    tracker.apply([add('s/1', 1.0, 10.0)], 1.3)   # refresh with identical values
    assert tracker.obstacles(1.3) is first
    tracker.apply([add('s/1', 1.5, 10.0)], 1.5)   # same position later: velocity stays 0
    assert tracker.obstacles(1.5) is first
    tracker.apply([add('s/2', 2.0, 45.0)], 2.0)   # moved: a new tuple
    assert tracker.obstacles(2.0) is not first


def test_clear_forgets_obstacles_and_odometry():
    tracker = ObstacleTracker()
    tracker.push_odom(OdomSample(1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    tracker.apply([add('s/1', 1.0, 10.0)], 1.0)
    tracker.clear()
    assert tracker.obstacles(1.0) == ()
    assert tracker.pose_at(1.0) is None
    assert len(tracker) == 0


@settings(max_examples=80, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(['add', 'add', 'add', 'delete', 'deleteall']),
                          st.integers(0, 3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3),
                          st.floats(0.0, 3.0), st.sampled_from(['world', 'body'])),
                max_size=30))
def test_any_update_sequence_keeps_obstacles_finite_and_speeds_capped(events):
    tracker = ObstacleTracker(max_obstacle_speed_mps=15.0)
    now = 0.0
    for action, ident, x, y, dt, frame in events:
        now += dt
        tracker.push_odom(OdomSample(now, 0.1 * now, 0.0, 0.3, 0.1, 0.0))
        update = MarkerUpdate(f's/{ident}', action, now, frame, x, y, 0.2, 4.0, 2.0, 0.0)
        tracker.apply([update], now)
        if action == 'add':                   # a finite add is tracked, never silently lost
            assert len(tracker.obstacles(now)) >= 1
        for o in tracker.obstacles(now):
            values = (o.x_m, o.y_m, o.yaw_rad, o.a_m, o.b_m, o.vx_mps, o.vy_mps)
            assert all(math.isfinite(v) for v in values)
            assert math.hypot(o.vx_mps, o.vy_mps) <= 15.0 + 1e-9


def test_a_noisy_static_rock_is_placed_still_not_at_each_noisy_detection():
    rng = random.Random(5)
    sigma = 0.5
    tracker = ObstacleTracker(velocity_window_s=5.0)
    xs, ys, raw = [], [], []
    for k in range(80):                       # 40 s at 2 Hz, 0.5 m noise per axis
        t = 0.5 * k
        x, y = 50.0 + rng.gauss(0.0, sigma), -20.0 + rng.gauss(0.0, sigma)
        tracker.apply([add('s/1', t, x, y)], t)
        if t >= 5.0:
            o = tracker.obstacles(t)[0]
            xs.append(o.x_m)
            ys.append(o.y_m)
            raw.append(x)

    def std(v):
        m = sum(v) / len(v)
        return math.sqrt(sum((a - m) ** 2 for a in v) / len(v))

    assert std(raw) > 0.8 * sigma              # the detections do jump by sigma
    assert std(xs) < 0.5 * sigma and std(ys) < 0.5 * sigma
    assert sum(xs) / len(xs) == pytest.approx(50.0, abs=0.2)
    assert sum(ys) / len(ys) == pytest.approx(-20.0, abs=0.2)


def _rock_speeds(tracker: ObstacleTracker, seed: int, sigma_m: float, dropout: float,
                 duration_s: float = 60.0):
    """Feed a static rock seen at 2 Hz with noise and dropouts; return its speed after 5 s."""
    rng = random.Random(seed)
    speeds = []
    for k in range(int(duration_s * 2)):
        t = 0.5 * k
        if rng.random() >= dropout:
            tracker.apply([add('s/1', t, 140.0 + rng.gauss(0.0, sigma_m),
                               -4.0 + rng.gauss(0.0, sigma_m))], t)
        if t >= 5.0 and len(tracker):
            o = tracker.obstacles(t)[0]
            speeds.append(math.hypot(o.vx_mps, o.vy_mps))
    return speeds


def test_a_rock_seen_by_a_poor_sonar_does_not_seem_to_move():
    # The noisy_sonar scenario's sonar: 1 m noise per axis, 20 % dropouts. The 5 s fit alone
    # gave the rock 0.3 m/s now and then, which stretches its zone by 15 % of its radius toward
    # the vehicle (eq. 7-9, v_rel = 0.3 / 2). The long fit keeps it well below that.
    long_fit, short_only = [], []
    for seed in range(20):
        long_fit += _rock_speeds(ObstacleTracker(), seed, 1.0, 0.2)
        short_only += _rock_speeds(ObstacleTracker(long_velocity_window_s=5.0), seed, 1.0, 0.2)
    long_fit.sort()
    short_only.sort()
    p90, p99 = int(0.9 * len(long_fit)), int(0.99 * len(long_fit))
    assert short_only[p99] > 0.3 and short_only[p90] > 0.15    # the failure mode is real
    # Measured: p90 0.044 / 0.179 m/s, p99 0.127 / 0.361 m/s (long / short only).
    assert long_fit[p90] < 0.06 and long_fit[p99] < 0.15
    assert long_fit[p99] < 0.5 * short_only[p99]
    assert sum(long_fit) / len(long_fit) < 0.5 * sum(short_only) / len(short_only)


def test_a_mover_that_turns_is_followed_by_the_short_fit():
    # 1.5 m/s east for 20 s, then 1.5 m/s north; 0.3 m jitter. After the turn the straight line
    # no longer fits the long history, so the 5 s fit takes over within a few seconds.
    rng = random.Random(3)
    tracker = ObstacleTracker()
    x = y = 0.0
    for k in range(61):
        t = 0.5 * k
        if t <= 20.0:
            x = 1.5 * t
        else:
            x, y = 30.0, 1.5 * (t - 20.0)
        tracker.apply([add('s/1', t, x + rng.gauss(0.0, 0.3), y + rng.gauss(0.0, 0.3))], t)
        o = tracker.obstacles(t)[0]
        if t == 19.5:
            assert o.vx_mps == pytest.approx(1.5, abs=0.15) and abs(o.vy_mps) < 0.15
        if t == 26.0:
            assert o.vy_mps == pytest.approx(1.5, abs=0.3) and abs(o.vx_mps) < 0.3
            assert o.y_m == pytest.approx(9.0, abs=1.0)
    o = tracker.obstacles(30.0)[0]
    assert o.vy_mps == pytest.approx(1.5, abs=0.15) and abs(o.vx_mps) < 0.15


DELETEALL = MarkerUpdate('', 'deleteall', 0.0, 'world')


def _mover_lists(t_end_s=12.0, period_s=0.5):
    """Exact detections of two movers and a rock, one list per sonar ping."""
    out = []
    for k in range(int(t_end_s / period_s) + 1):
        t = k * period_s
        out.append((t, [add('s/1', t, 100.0 + 1.2 * t, -50.0 + 0.8 * t),
                        add('s/2', t, 300.0, 20.0 - 1.0 * t, radius_m=12.0),
                        add('s/3', t, 40.0, 40.0)]))
    return out


def _velocities(tracker, t_s):
    return {o.key: (o.x_m, o.y_m, o.vx_mps, o.vy_mps) for o in tracker.obstacles(t_s)}


def test_deleteall_then_the_complete_list_keeps_every_track_and_velocity():
    """DELETEALL + full list (RViz-friendly publishers) == ADD only, to 1e-9, every ping."""
    add_only, relisted = ObstacleTracker(), ObstacleTracker()
    for t, updates in _mover_lists():
        add_only.apply(updates, t)
        relisted.apply([DELETEALL] + updates, t)
        a, b = _velocities(add_only, t), _velocities(relisted, t)
        assert a.keys() == b.keys() == {'s/1', 's/2', 's/3'}
        for key in a:
            assert a[key] == pytest.approx(b[key], abs=1e-9, rel=0.0)
    # the movers really have their velocities (exact detections: the fit is exact)
    final = _velocities(relisted, 12.0)
    assert final['s/1'][2:] == pytest.approx((1.2, 0.8), abs=1e-9)
    assert final['s/2'][2:] == pytest.approx((0.0, -1.0), abs=1e-9)
    assert final['s/3'][2:] == (0.0, 0.0)
    assert relisted.counters['relisted'] == 3 * 24


def test_deleteall_tuple_stays_identical_when_the_list_is_unchanged():
    tracker = ObstacleTracker()
    tracker.apply([add('s/1', 1.0, 10.0), add('s/2', 1.0, 40.0)], 1.0)
    first = tracker.obstacles(1.0)
    tracker.apply([DELETEALL, add('s/1', 1.0, 10.0), add('s/2', 1.0, 40.0)], 1.5)
    assert tracker.obstacles(1.5) is first     # the core's zone cache is not rebuilt


def test_deleteall_without_re_add_removes_everything():
    tracker = ObstacleTracker(relist_window_s=2.0)
    tracker.apply([add('s/1', 1.0, 10.0), add('s/2', 1.0, 40.0)], 1.0)
    tracker.apply([DELETEALL], 1.5)
    assert tracker.obstacles(1.5) == () and len(tracker) == 0
    assert tracker.obstacles(10.0) == ()        # a retired track never comes back by itself


def test_a_detection_lost_from_one_list_continues_its_track_in_the_next():
    """A dropout between two complete lists: within the relist window the history survives."""
    lists = _mover_lists(6.0)
    add_only, relisted = ObstacleTracker(), ObstacleTracker(relist_window_s=2.0)
    for t, updates in lists:
        dropped = [u for u in updates if not (u.key == 's/1' and t in (3.0, 3.5))]
        add_only.apply(dropped, t)
        relisted.apply([DELETEALL] + dropped, t)
        if t in (3.0, 3.5):
            assert 's/1' not in _velocities(relisted, t)       # RViz: not in the list = gone
    assert _velocities(relisted, 6.0)['s/1'] == pytest.approx(
        _velocities(add_only, 6.0)['s/1'], abs=1e-9)


def test_re_add_after_the_relist_window_starts_a_new_track():
    tracker = ObstacleTracker(relist_window_s=1.0)
    for t in (0.0, 0.5, 1.0, 1.5, 2.0):
        tracker.apply([add('s/1', t, 2.0 * t)], t)
    assert tracker.obstacles(2.0)[0].vx_mps == pytest.approx(2.0)
    tracker.apply([DELETEALL], 2.5)
    tracker.apply([add('s/1', 4.0, 8.0)], 4.0)                # 1.5 s after: a new identity
    (obstacle,) = tracker.obstacles(4.0)
    assert (obstacle.x_m, obstacle.vx_mps) == (8.0, 0.0)


def test_delete_is_final_even_within_the_relist_window():
    tracker = ObstacleTracker()
    for t in (0.0, 0.5, 1.0, 1.5):
        tracker.apply([add('s/1', t, 2.0 * t)], t)
    tracker.apply([DELETEALL, MarkerUpdate('s/1', 'delete', 2.0, 'world')], 2.0)
    tracker.apply([add('s/1', 2.0, 4.0)], 2.0)
    assert tracker.obstacles(2.0)[0].vx_mps == 0.0


@pytest.mark.parametrize('seed', range(6))
def test_a_reused_fit_is_the_fit_of_the_history_as_it_is(seed):
    """Lists re-sent with held detections reuse the fit; it always equals a fresh fit."""
    rng = random.Random(seed)
    tracker = ObstacleTracker()
    pos = {f's/{i}': [rng.uniform(-100, 100), rng.uniform(-100, 100)] for i in range(6)}
    vel = {key: [rng.uniform(-2, 2), rng.uniform(-2, 2)] if rng.random() < 0.5 else [0.0, 0.0]
           for key in pos}
    held = {}
    reused = 0
    for step in range(400):
        now_s = 0.25 * step
        if step == 200:
            tracker.min_velocity_span_s = 100.0      # a parameter change drops every reuse
        updates = []
        for key, p in pos.items():
            if key not in held or rng.random() < 0.4:   # a new detection (else re-sent)
                p[0] += 0.25 * vel[key][0] + rng.gauss(0.0, 0.3)
                p[1] += 0.25 * vel[key][1] + rng.gauss(0.0, 0.3)
                if rng.random() < 0.01:
                    p[0] += 80.0                     # a jump: the history restarts
                held[key] = (now_s, p[0], p[1])
            elif rng.random() < 0.1:                 # re-sent with a moved centre, same stamp
                held[key] = (held[key][0], held[key][1] + 0.5, held[key][2])
            t_s, x_m, y_m = held[key]
            updates.append(add(key, t_s, x_m, y_m))
        before = {key: track.fit for key, track in tracker._tracks.items()}
        tracker.apply(updates, now_s)
        for key, track in tracker._tracks.items():
            if track.fit is None:                    # an absurd fitted speed: restarted
                assert len(track.history) == 1
                assert (track.obstacle.vx_mps, track.obstacle.vy_mps) == (0.0, 0.0)
                continue
            fresh = tracker._velocity(track.history)
            assert track.fit[1] == fresh
            assert (track.obstacle.vx_mps, track.obstacle.vy_mps) == (
                (fresh[0], fresh[1]) if fresh[2] <= tracker.max_obstacle_speed_mps else (0.0, 0.0))
            reused += track.fit is before.get(key)
    assert reused > 500                              # the re-sent lists did reuse fits


def test_a_detection_re_sent_with_the_other_zero_is_fitted_again():
    """-0.0 and 0.0 are equal but not the same bits: the history takes the new one."""
    tracker = ObstacleTracker()
    for k in range(8):
        tracker.apply([add('s/1', 0.5 * k, 10.0 + 0.5 * k, 0.0)], 0.5 * k)
    track = tracker._tracks['s/1']
    fit = track.fit
    tracker.apply([add('s/1', 3.5, 13.5, 0.0)], 3.6)             # the same detection again
    assert track.fit is fit
    tracker.apply([add('s/1', 3.5, 13.5, -0.0)], 3.7)
    assert track.fit is not fit and math.copysign(1.0, track.history[-1][2]) == -1.0
