"""Kinematic vehicle model: straight run, steady turn at the rate limit, drift with current."""

import math

from deepc_avoidance.sim.vehicle import autopilot_turn_rate, Vehicle, VehicleParams
import pytest


def _fly(vehicle, seconds, dt=0.05, **kwargs):
    for _ in range(int(round(seconds / dt))):
        vehicle.step(dt, **kwargs)
    return vehicle.state


def test_straight_run_covers_cruise_speed_times_time():
    v = Vehicle(VehicleParams(), x_m=10.0, y_m=-5.0, yaw_rad=0.7)
    st = _fly(v, 100.0, course_rad=0.7)
    assert st.x_m == pytest.approx(10.0 + 200.0 * math.cos(0.7), abs=1e-6)
    assert st.y_m == pytest.approx(-5.0 + 200.0 * math.sin(0.7), abs=1e-6)
    assert st.yaw_rad == pytest.approx(0.7, abs=1e-12)
    assert st.t_s == pytest.approx(100.0)


def test_steady_turn_at_the_rate_limit_is_a_circle_of_radius_u_over_r():
    p = VehicleParams(cruise_speed_mps=2.0, max_turn_rate_radps=0.1, turn_time_constant_s=0.0)
    v = Vehicle(p, yaw_rad=0.0)
    # course far to port and a large feed-forward: the autopilot saturates at +r_max (CCW)
    st = _fly(v, 2.0 * math.pi / 0.1, dt=0.01, course_rad=math.pi / 2.0,
              turn_rate_ff_radps=10.0)
    assert v.last_turn_rate_cmd_radps == pytest.approx(0.1)
    assert st.turn_rate_radps == pytest.approx(0.1)
    # one full circle of radius U / r = 20 m brings the vehicle back to the start
    assert math.hypot(st.x_m, st.y_m) < 0.05


def test_turn_rate_lags_with_first_order_time_constant_and_never_exceeds_limit():
    p = VehicleParams(max_turn_rate_radps=0.1, turn_time_constant_s=2.0)
    v = Vehicle(p)
    rates = []
    for _ in range(400):
        st = v.step(0.05, course_rad=-3.0, turn_rate_ff_radps=-5.0)
        rates.append(st.turn_rate_radps)
    assert max(abs(r) for r in rates) <= 0.1 + 1e-12
    # after one time constant: 1 - 1/e of the commanded rate (exact integration)
    assert rates[39] == pytest.approx(-0.1 * (1.0 - math.exp(-1.0)), rel=1e-9)


def test_drift_equals_current():
    v = Vehicle(VehicleParams(), yaw_rad=math.pi / 2.0)
    st = _fly(v, 50.0, course_rad=math.pi / 2.0, current_xy=(0.3, -0.5))
    assert st.x_m == pytest.approx(0.3 * 50.0, abs=1e-6)
    assert st.y_m == pytest.approx((2.0 - 0.5) * 50.0, abs=1e-6)
    assert st.vx_mps == pytest.approx(0.3, abs=1e-9)
    u, w = st.body_velocity()
    assert u == pytest.approx(1.5, abs=1e-9)   # forward over ground
    assert w == pytest.approx(-0.3, abs=1e-9)  # to starboard (body y is to port)


def test_heading_autopilot_law():
    p = VehicleParams(heading_gain_per_s=0.5, max_turn_rate_radps=0.1)
    assert autopilot_turn_rate(p, 0.0, 0.1, 0.02) == pytest.approx(0.07)
    # wrap: course just across +-pi turns the short way (clockwise here)
    assert autopilot_turn_rate(p, 3.1, -3.1, 0.0) == pytest.approx(0.5 * (2 * math.pi - 6.2))
    assert autopilot_turn_rate(p, 0.0, 2.0, 0.0) == pytest.approx(0.1)
    assert autopilot_turn_rate(p, 0.0, float('nan'), float('inf')) == 0.0


def test_bad_values_are_refused_with_the_field_name():
    with pytest.raises(ValueError, match='max_turn_rate_radps'):
        VehicleParams(max_turn_rate_radps=0.0)
    with pytest.raises(ValueError, match='length_m'):
        VehicleParams(length_m=float('nan'))
    v = Vehicle(VehicleParams())
    with pytest.raises(ValueError, match='dt_s'):
        v.step(0.0, course_rad=0.0)
    st = v.step(0.1, course_rad=float('nan'), turn_rate_ff_radps=float('nan'),
                current_xy=(float('inf'), 0.0))
    assert all(math.isfinite(x) for x in (st.x_m, st.y_m, st.yaw_rad, st.turn_rate_radps))
