"""Tests of GuidanceSession: states, staleness, goal, time jumps, rejections, determinism."""

import math
import random

from deepc_avoidance.adapters import CurrentSample, GoalSample, MarkerUpdate, OdomSample
from deepc_avoidance.guidance import Guidance
from deepc_avoidance.session import (cmd_vel_turn_rate, ERROR, GuidanceSession, OK,
                                     RECENT_REJECTION_S, SessionParams, WARN)
from deepc_avoidance.types import GuidanceParams
from hypothesis import given, settings, strategies as st
import pytest
from ros_helpers import current_msg, goal_msg, marker, marker_array, odom_msg
from visualization_msgs.msg import Marker

R_ZONE_2005 = 10.0 + 2.0 * 5.8   # obstacle radius + n * L [m]


class RecordingGuidance(Guidance):
    """The real core, recording what the session hands it."""

    def __init__(self, params):
        """Create the core and the records."""
        super().__init__(params)
        self.worlds = []
        self.states = []
        self.resets = 0

    def set_world(self, obstacles, current_xy=(0.0, 0.0)):
        """Record and forward."""
        self.worlds.append((obstacles, current_xy))
        super().set_world(obstacles, current_xy)

    def step(self, state, goal_xy):
        """Record and forward."""
        self.states.append(state)
        return super().step(state, goal_xy)

    def reset(self):
        """Count and forward."""
        self.resets += 1
        super().reset()


def make(method: str = 'geometric_2005', **kwargs) -> GuidanceSession:
    """Build a session on the real core (recording), odom_timeout 1 s."""
    params = SessionParams(guidance=GuidanceParams(method=method), **kwargs)
    return GuidanceSession(params, core_factory=RecordingGuidance)


def rock(t_s: float, x_m: float = 100.0, y_m: float = 0.0, radius_m: float = 10.0,
         key: str = 's/1') -> MarkerUpdate:
    """Build a world-frame circle marker update."""
    return MarkerUpdate(key, 'add', t_s, 'world', x_m, y_m, 0.0, radius_m, radius_m, 0.0)


def test_states_no_odom_no_goal_ok_stale_and_recovery():
    s = make()
    assert s.tick(0.0).state == 'no_odom'
    assert s.diagnostics(0.0)[0] == ERROR
    s.push_odom(OdomSample(1.0, 0.0, 0.0, 0.0, 2.0, 0.0), 1.0)
    assert s.tick(1.0).state == 'no_goal'
    assert s.diagnostics(1.0)[0] == OK
    s.push_goal(GoalSample(1.0, 300.0, 400.0), 1.0)
    result = s.tick(1.1)
    assert result.state == 'ok' and result.odom_stamp_s == 1.0
    # Free space: the course points straight at the goal.
    assert result.output.course_rad == pytest.approx(math.atan2(400.0, 300.0))
    assert s.tick(2.0).state == 'ok'                  # 1.0 s old: still fresh (timeout 1 s)
    stale = s.tick(2.05)
    assert stale.state == 'stale_odom' and stale.output is None
    level, message, values = s.diagnostics(2.05)
    assert level == ERROR and 'stale' in message
    assert float(values['odometry age [s]']) == pytest.approx(1.05)
    s.push_odom(OdomSample(2.1, 1.0, 0.0, 0.0, 2.0, 0.0), 2.1)
    assert s.tick(2.1).state == 'ok'                  # automatic recovery


def test_tangent_to_a_blocking_circle_and_radial_escape():
    s = make('geometric_2005')
    s.push_markers([rock(0.5)], 0.5)
    s.push_goal(GoalSample(0.5, 300.0, 0.0), 0.5)
    s.push_odom(OdomSample(1.0, 0.0, 1.0, 0.0, 2.0, 0.0), 1.0)
    out = s.tick(1.0).output
    # Analytic tangent from (0, 1) to the circle of radius R = r + n L around (100, 0),
    # on the vehicle's (left) side of the symmetry axis.
    d = math.hypot(100.0, -1.0)
    assert out.sector == 1
    assert out.course_rad == pytest.approx(math.atan2(-1.0, 100.0) + math.asin(R_ZONE_2005 / d),
                                           abs=1e-9)
    s.push_odom(OdomSample(1.1, 95.0, 1.0, 0.0, 2.0, 0.0), 1.1)
    out = s.tick(1.1).output
    assert out.sector == 3 and out.inside_zone
    assert out.gradient_xy == pytest.approx((-5.0 / math.hypot(5, 1), 1.0 / math.hypot(5, 1)))
    level, message, _ = s.diagnostics(1.1)
    assert level == WARN and 'inside' in message


def test_latest_odometry_with_world_velocity_is_the_vehicle_state():
    s = make()
    s.push_goal(GoalSample(0.0, 0.0, 500.0), 0.0)
    s.on_odom(odom_msg(1.0, 0.0, 0.0, math.pi / 2, 2.0, 0.0), 1.0)   # heading north, surge 2
    s.on_odom(odom_msg(1.2, 0.0, 0.4, math.pi / 2, 2.0, 0.0), 1.2)
    s.on_odom(odom_msg(1.1, 0.0, 0.2, math.pi / 2, 2.0, 0.0), 1.2)   # late: not the latest
    assert s.tick(1.25).state == 'ok'
    state = s.core.states[-1]
    assert (state.x_m, state.y_m) == (0.0, pytest.approx(0.4))
    assert (state.vx_mps, state.vy_mps) == (pytest.approx(0.0, abs=1e-12), pytest.approx(2.0))
    assert s.rejected['out_of_order'] == 1


def test_goal_reached_stops_and_a_new_goal_restarts():
    s = make(goal_tolerance_m=5.0)
    s.push_goal(GoalSample(0.0, 100.0, 0.0), 0.0)
    s.push_odom(OdomSample(1.0, 96.0, 0.0, 0.0, 2.0, 0.0), 1.0)
    assert s.tick(1.0).state == 'goal_reached'
    assert s.diagnostics(1.0)[1] == 'goal reached'
    s.push_odom(OdomSample(1.5, 90.0, 0.0, 0.0, 2.0, 0.0), 1.5)      # drifted out again
    assert s.tick(1.5).state == 'goal_reached'                       # latched
    s.push_goal(GoalSample(1.6, 100.0, 0.0), 1.6)                    # same goal republished
    assert s.tick(1.6).state == 'goal_reached'
    s.push_goal(GoalSample(1.7, 100.0, 200.0), 1.7)                  # a new goal
    assert s.tick(1.7).state == 'ok'


def test_time_jump_backwards_clears_memory_and_carries_on():
    s = make()
    s.push_goal(GoalSample(0.0, 500.0, 0.0), 0.0)
    s.push_markers([rock(99.0)], 100.0)
    s.push_odom(OdomSample(100.0, 0.0, 1.0, 0.0, 2.0, 0.0), 100.0)
    assert s.tick(100.0).output.sector == 1
    # Bag loop / simulator restart: the clock goes back to 3 s.
    assert s.tick(3.0).state == 'no_odom'
    assert s.obstacles == ()
    assert s.counters['time_jump'] == 1
    s.push_odom(OdomSample(3.0, 0.0, 1.0, 0.0, 2.0, 0.0), 3.0)
    result = s.tick(3.0)
    assert result.state == 'ok' and result.output.active_zone is None   # rock forgotten
    # A fresh odometry stamp going back by more than time_jump_s: the source restarted.
    s.push_markers([rock(3.0)], 3.0)
    s.push_odom(OdomSample(3.9, 0.0, 1.0, 0.0, 2.0, 0.0), 3.0)
    s.push_odom(OdomSample(2.6, 0.0, 1.0, 0.0, 2.0, 0.0), 3.1)
    assert s.counters['time_jump'] == 2
    assert s.tracker.obstacles(3.1) == ()
    assert s.odom.stamp_s == 2.6 and s.tick(3.1).state == 'ok'
    # A stale one (old on the caller's clock too) is only a late message: rejected.
    assert not s.push_odom(OdomSample(0.5, 0.0, 1.0, 0.0, 2.0, 0.0), 3.2)
    assert s.rejected['stamp_too_old'] == 1 and s.counters['time_jump'] == 2
    assert s.diagnostics(3.1)[2]['time jumps'] == '2'


def test_stamps_in_the_future_and_far_past_are_rejected():
    s = make()
    assert not s.push_odom(OdomSample(20.0, 0.0, 0.0, 0.0, 0.0, 0.0), 10.0)
    assert s.push_markers([rock(50.0)], 10.0) == ['stamp_in_future']
    assert s.push_markers([rock(100.0)], 200.0) == ['stamp_too_old']   # older than memory
    assert not s.push_goal(GoalSample(30.0, 1.0, 1.0), 10.0)
    assert s.rejected['stamp_in_future'] == 3
    assert s.rejected['stamp_too_old'] == 1
    assert s.tick(200.0).state == 'no_odom'


def test_non_finite_plain_values_are_rejected_too():
    s = make()
    nan = math.nan
    assert not s.push_odom(OdomSample(1.0, nan, 0.0, 0.0, 2.0, 0.0), 1.0)
    assert not s.push_goal(GoalSample(1.0, 10.0, math.inf), 1.0)
    assert not s.push_current(CurrentSample(1.0, nan, 0.0), 1.0)
    assert s.push_markers([MarkerUpdate('s/1', 'add', 1.0, 'world', 5.0, nan, 0.0, 1.0, 1.0),
                           MarkerUpdate('s/2', 'add', 1.0, 'world', 5.0, 0.0, 0.0, 0.0, 1.0),
                           rock(1.0)], 1.0) == ['nan', 'bad_size']
    assert s.rejected == {'nan': 4, 'bad_size': 1}
    assert [o.key for o in s.tracker.obstacles(1.0)] == ['s/1'] and s.odom is None


def test_message_rejections_are_counted_by_reason_in_diagnostics():
    s = make()
    bad_odom = odom_msg(1.0, math.nan)
    assert not s.on_odom(bad_odom, 1.0)
    assert not s.on_odom(odom_msg(1.0, frame='odom'), 1.0)
    assert not s.on_goal(object(), 1.0)
    assert not s.on_current(current_msg(1.0, math.inf, 0.0), 1.0)
    reasons = s.on_obstacles(marker_array(marker(1.0, marker_id=1, size_x_m=0.0),
                                          marker(1.0, marker_id=2, frame='sonar'),
                                          marker(1.0, marker_id=3, marker_type=1),
                                          marker(1.0, marker_id=4, x_m=100.0)), 1.0)
    assert sorted(reasons) == ['bad_size', 'unknown_frame', 'unsupported_type']
    assert [o.key for o in s.tracker.obstacles(1.0)] == ['sonar/4']     # the rest is used
    level, message, values = s.diagnostics(1.0)
    assert values['rejected: nan'] == '2'
    assert values['rejected: unknown_frame'] == '2'
    assert values['rejected: malformed'] == '1'
    assert values['rejected: bad_size'] == '1'
    assert values['rejected messages'] == '7'
    # A rejected marker makes a guiding session WARN for a while; markers of other types are
    # ignored by contract: counted, but no WARN for them.
    for marker_type, size, expected in ((9, 10.0, (OK, 'guiding')),
                                        (Marker.CYLINDER, -1.0,
                                         (WARN, 'guiding; rejected input (bad_size)'))):
        other = make()
        other.on_obstacles(marker_array(marker(1.0, marker_id=3, marker_type=marker_type,
                                               size_x_m=size)), 1.0)
        assert sum(other.rejected.values()) == 1
        other.push_odom(OdomSample(1.0, 0.0, 0.0, 0.0, 2.0, 0.0), 1.0)
        other.push_goal(GoalSample(1.0, 300.0, 0.0), 1.0)
        other.tick(1.0)
        assert other.diagnostics(1.0)[:2] == expected
        later = 1.0 + RECENT_REJECTION_S
        other.push_odom(OdomSample(later, 1.0, 0.0, 0.0, 2.0, 0.0), later)
        other.tick(later)
        assert other.diagnostics(later)[0] == OK


def test_body_frame_obstacle_equals_its_world_twin():
    outputs = []
    for frame, x_m, y_m in (('map', 100.0, 0.0), ('base_link', 50.0, 10.0)):
        s = make()
        s.on_goal(goal_msg(0.0, 300.0, 0.0), 0.0)
        # Vehicle at (60, -50) heading north (yaw pi/2).
        s.on_odom(odom_msg(1.0, 60.0, -50.0, math.pi / 2, 2.0, 0.0), 1.0)
        # In the body frame (x forward = +y world, y left = -x world), the world point
        # (100, 0) is 50 m ahead and 40 m to the right: (50, -40).
        bx, by = (x_m, y_m) if frame == 'map' else (50.0, -40.0)
        s.on_obstacles(marker_array(marker(1.0, x_m=bx, y_m=by, size_x_m=20.0, frame=frame)),
                       1.0)
        obstacle = s.tracker.obstacles(1.0)[0]
        assert (obstacle.x_m, obstacle.y_m) == (pytest.approx(100.0), pytest.approx(0.0))
        outputs.append(s.tick(1.0).output)
    assert outputs[0].course_rad == pytest.approx(outputs[1].course_rad, abs=1e-9)
    assert outputs[0].sector == outputs[1].sector


def test_unchanged_world_hands_the_core_the_same_tuple():
    s = make('geometric')
    s.push_goal(GoalSample(0.0, 500.0, 0.0), 0.0)
    s.push_markers([rock(0.0), rock(0.0, 200.0, 30.0, key='s/2')], 0.0)
    for k in range(5):
        s.push_odom(OdomSample(0.1 * k, 2.0 * k, 0.0, 0.0, 2.0, 0.0), 0.1 * k)
        s.tick(0.1 * k)
    first = s.core.worlds[0][0]
    assert all(world[0] is first for world in s.core.worlds)
    assert s.core.rebuilds == 1


def test_parameter_updates_take_effect_on_the_next_step_and_bad_ones_are_refused():
    s = make('geometric_2005')
    s.push_goal(GoalSample(0.0, 300.0, 0.0), 0.0)
    s.push_markers([rock(0.0)], 0.0)
    s.push_odom(OdomSample(1.0, 0.0, 1.0, 0.0, 2.0, 0.0), 1.0)
    before = s.tick(1.0).output.course_rad
    bigger = GuidanceParams(method='geometric_2005', safety_factor=4.0)
    s.set_params(SessionParams(guidance=bigger))
    after = s.tick(1.0).output.course_rad
    d = math.hypot(100.0, -1.0)
    assert after == pytest.approx(math.atan2(-1.0, 100.0) + math.asin((10 + 4 * 5.8) / d))
    assert after > before
    with pytest.raises(ValueError, match='must differ'):
        s.set_params(SessionParams(world_frame='map', base_frame='map'))
    assert s.params.guidance.safety_factor == 4.0                    # old value kept


def test_cmd_vel_turn_rate_is_heading_feedback_plus_feed_forward_clamped():
    # course 3.0, yaw -3.0: the short way is clockwise, wrap(6.0) = 6.0 - 2 pi.
    assert cmd_vel_turn_rate(3.0, -3.0, 0.0, 0.5, 1.0) == pytest.approx(0.5 * (6.0 - 2 * math.pi))
    assert cmd_vel_turn_rate(0.1, 0.0, 0.02, 0.5, 0.1) == pytest.approx(0.07)
    assert cmd_vel_turn_rate(1.0, 0.0, 0.0, 0.5, 0.1) == 0.1
    assert cmd_vel_turn_rate(-1.0, 0.0, 0.0, 0.5, 0.1) == -0.1
    assert cmd_vel_turn_rate(math.nan, 0.0, 0.0, 0.5, 0.1) == 0.0


def _run(seed: int, clock=None):
    """Feed a session a seeded random mission; return its outputs."""
    rng = random.Random(seed)
    s = GuidanceSession(SessionParams(), clock=clock)
    s.push_goal(GoalSample(0.0, 400.0, 20.0), 0.0)
    results = []
    x, y = 0.0, 0.0
    for k in range(60):
        t = 0.1 * k
        x += 0.2
        s.push_odom(OdomSample(t, x, y + rng.gauss(0, 0.05), 0.0, 2.0, 0.0), t)
        if k % 5 == 0:
            s.push_markers([rock(t, 100.0 + rng.gauss(0, 0.3), 2.0, key='s/1'),
                            rock(t, 160.0, -30.0 + 0.5 * t, 8.0, key='s/2')], t)
        results.append(s.tick(t))
    return results


def test_session_is_deterministic_and_the_clock_only_measures():
    ticks = iter(range(10 ** 6))
    a = _run(7)
    b = _run(7, clock=lambda: next(ticks) * 1e-6)
    assert a == b
    assert all(r.state == 'ok' for r in a)


_any = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(['odom', 'marker', 'goal', 'current', 'tick']),
                          _any, _any, _any, st.floats(-5.0, 50.0)), max_size=12))
def test_garbage_never_crashes_nor_yields_non_finite_output(events):
    s = GuidanceSession(SessionParams())
    s.push_goal(GoalSample(0.0, 200.0, 0.0), 0.0)
    now = 0.0
    for kind, a, b, c, dt in events:
        now = max(0.0, now + dt)
        t = now
        if kind == 'odom':
            s.on_odom(odom_msg(t, a, b, 0.3, c, 0.0), now)
        elif kind == 'marker':
            s.on_obstacles(marker_array(marker(t, x_m=a, y_m=b, size_x_m=c)), now)
        elif kind == 'goal':
            s.on_goal(goal_msg(t, a, b), now)
        elif kind == 'current':
            s.on_current(current_msg(t, a, c), now)
        result = s.tick(now)
        if result.output is not None:
            o = result.output
            assert all(math.isfinite(v) for v in (*o.gradient_xy, o.course_rad,
                                                  o.turn_rate_radps))
        s.diagnostics(now)
    # ...and does not poison it: a good goal and odometry afterwards get a finite setpoint
    # (without this, a session rejecting everything would pass the loop above).
    now += 0.1
    s.on_goal(goal_msg(now, 5000.0, 5000.0), now)
    s.on_odom(odom_msg(now, 1234.0, -987.0, 0.3, 2.0, 0.0), now)
    o = s.tick(now).output
    assert o is not None, s.diagnostics(now)
    assert all(math.isfinite(v) for v in (*o.gradient_xy, o.course_rad, o.turn_rate_radps))


def test_goal_inside_a_zone_diagnostics_name_the_loiter_circle():
    s = make('geometric')
    s.push_markers([rock(0.5, 200.0, 0.0, 10.0)], 0.5)
    s.push_goal(GoalSample(0.5, 205.0, 0.0), 0.5)            # inside the 21.6 m zone
    s.push_odom(OdomSample(1.0, 0.0, 3.0, 0.0, 2.0, 0.0), 1.0)
    out = s.tick(1.0).output
    assert out.goal_in_zone
    level, message, values = s.diagnostics(1.0)
    assert level == WARN and message == 'goal inside a safety zone: loitering beside it'
    # S = (200 + 21.6 + 20 + 5.8, 0): the circle 5.8 m outside the zone, 20 m radius.
    assert values['goal loiter circle'].startswith('centre (247.4, 0.0) m, radius 20.0 m')
    s.push_goal(GoalSample(1.0, 300.0, 50.0), 1.0)           # a free goal: no loiter
    s.tick(1.0)
    assert s.diagnostics(1.0)[2]['goal loiter circle'] == 'none'
