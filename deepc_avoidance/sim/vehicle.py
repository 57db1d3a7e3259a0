"""
3-DOF kinematic AUV model with a heading autopilot (pure Python, no rclpy).

Conventions (REP-103): world frame ENU, x east, y north, yaw counter-clockwise from +x [rad],
wrapped to (-pi, pi]; positive turn rate = counter-clockwise [rad/s]. Defaults after DeepC
(paper Table 1): length L = 5.8 m, cruise speed 4 kn ~ 2.0 m/s.

Model (state x [m], y [m], psi [rad], r [rad/s]; inputs course chi_c [rad] and turn-rate
feed-forward r_ff [rad/s]; uniform sea current v_c = (v_cx, v_cy) [m/s], world frame)::

    heading autopilot:  r_cmd = clamp(k_psi * wrap(chi_c - psi) + r_ff, -r_max, +r_max)
    yaw-rate response:  dr/dt   = (r_cmd - r) / tau
    heading:            dpsi/dt = r
    over ground:        dx/dt   = U cos(psi) + v_cx
                        dy/dt   = U sin(psi) + v_cy

U is the surge speed through the water (cruise speed), k_psi the heading gain [1/s], tau the
time constant of the yaw-rate response [s], r_max the turn-rate limit [rad/s]. Sway through the
water is neglected (kinematic model); the current adds to the velocity over ground.

Integration with a fixed step dt, r_cmd held over the step (zero-order hold): the first-order
yaw-rate response and the heading are integrated exactly,

    r(t+dt)   = r_cmd + (r - r_cmd) e^(-dt/tau)
    psi(t+dt) = psi + r_cmd dt + (r - r_cmd) tau (1 - e^(-dt/tau)),

the position with the mid-step heading (second order in dt). |r| never exceeds r_max because
r(t+dt) lies between r and r_cmd.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Tuple

from deepc_avoidance.types import wrap_angle


@dataclass(frozen=True)
class VehicleParams:
    """
    Parameters of the kinematic vehicle model.

    :ivar length_m: hull length L [m] (collision: hull as a circle of diameter L).
    :ivar cruise_speed_mps: surge speed U through the water [m/s].
    :ivar max_turn_rate_radps: turn-rate limit r_max of the autopilot [rad/s].
    :ivar turn_time_constant_s: time constant tau of the yaw-rate response [s] (0 = instant).
    :ivar heading_gain_per_s: heading feedback gain k_psi [1/s].
    """

    length_m: float = 5.8
    cruise_speed_mps: float = 2.0
    max_turn_rate_radps: float = 0.1
    turn_time_constant_s: float = 2.0
    heading_gain_per_s: float = 0.5

    def __post_init__(self) -> None:
        """Reject non-finite or out-of-range values with a message naming the field."""
        checks = (
            ('length_m', self.length_m, 0.0, False),
            ('cruise_speed_mps', self.cruise_speed_mps, 0.0, True),
            ('max_turn_rate_radps', self.max_turn_rate_radps, 0.0, False),
            ('turn_time_constant_s', self.turn_time_constant_s, 0.0, True),
            ('heading_gain_per_s', self.heading_gain_per_s, 0.0, True),
        )
        for name, value, low, low_ok in checks:
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f'{name} must be a finite number, got {value!r}')
            if value < low or (value == low and not low_ok):
                raise ValueError(f'{name} must be {">=" if low_ok else ">"} {low}, got {value}')


@dataclass(frozen=True)
class VehicleStateSim:
    """
    Full simulated state.

    :ivar x_m, y_m: position, world frame [m].
    :ivar yaw_rad: heading psi [rad].
    :ivar turn_rate_radps: actual yaw rate r [rad/s].
    :ivar vx_mps, vy_mps: velocity over ground, world frame [m/s] (of the last step).
    :ivar t_s: simulated time [s].
    """

    x_m: float
    y_m: float
    yaw_rad: float
    turn_rate_radps: float = 0.0
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    t_s: float = 0.0

    def body_velocity(self) -> Tuple[float, float]:
        """
        Velocity over ground in the body frame (REP-105 odometry twist) [m/s].

        :return: (u, v): forward and port components of the velocity over ground.
        """
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return (c * self.vx_mps + s * self.vy_mps, -s * self.vx_mps + c * self.vy_mps)


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def autopilot_turn_rate(params: VehicleParams, yaw_rad: float, course_rad: float,
                        turn_rate_ff_radps: float = 0.0) -> float:
    """
    Heading autopilot: r_cmd = clamp(k_psi * wrap(course - yaw) + r_ff, +-r_max) [rad/s].

    Non-finite inputs are treated as "hold the heading" (course = yaw, r_ff = 0).
    """
    if not math.isfinite(course_rad):
        course_rad = yaw_rad
    if not math.isfinite(turn_rate_ff_radps):
        turn_rate_ff_radps = 0.0
    command = params.heading_gain_per_s * wrap_angle(course_rad - yaw_rad) + turn_rate_ff_radps
    return _clamp(command, params.max_turn_rate_radps)


class Vehicle:
    """
    The kinematic vehicle: holds a state and integrates it with a fixed step.

    Example::

        v = Vehicle(VehicleParams(), x_m=0.0, y_m=0.0, yaw_rad=0.0)
        v.step(0.05, course_rad=0.3, turn_rate_ff_radps=0.0, current_xy=(0.0, -0.3))
    """

    def __init__(self, params: VehicleParams, *, x_m: float = 0.0, y_m: float = 0.0,
                 yaw_rad: float = 0.0, t_s: float = 0.0) -> None:
        """Place the vehicle at (x, y) heading yaw, at rest in yaw rate."""
        for name, value in (('x_m', x_m), ('y_m', y_m), ('yaw_rad', yaw_rad), ('t_s', t_s)):
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite, got {value!r}')
        self.params = params
        yaw = wrap_angle(yaw_rad)
        u = params.cruise_speed_mps
        self.state = VehicleStateSim(x_m, y_m, yaw, 0.0, u * math.cos(yaw), u * math.sin(yaw),
                                     t_s)
        self.last_turn_rate_cmd_radps = 0.0

    def step(self, dt_s: float, *, course_rad: float, turn_rate_ff_radps: float = 0.0,
             current_xy: Tuple[float, float] = (0.0, 0.0)) -> VehicleStateSim:
        """
        Advance the model by dt_s with the autopilot following course_rad.

        :param dt_s: step [s], > 0.
        :param course_rad: course setpoint chi_c [rad] (non-finite: hold heading).
        :param turn_rate_ff_radps: feed-forward r_ff [rad/s] (non-finite: 0).
        :param current_xy: sea current over ground, world frame [m/s] (non-finite: 0).

        :return: The new state (also kept in ``self.state``).
        """
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f'dt_s must be finite and > 0, got {dt_s!r}')
        p = self.params
        st = self.state
        r_cmd = autopilot_turn_rate(p, st.yaw_rad, course_rad, turn_rate_ff_radps)
        self.last_turn_rate_cmd_radps = r_cmd
        if p.turn_time_constant_s > 0.0:
            decay = math.exp(-dt_s / p.turn_time_constant_s)
            r_new = r_cmd + (st.turn_rate_radps - r_cmd) * decay
            dpsi = (r_cmd * dt_s
                    + (st.turn_rate_radps - r_cmd) * p.turn_time_constant_s * (1.0 - decay))
        else:
            r_new = r_cmd
            dpsi = r_cmd * dt_s
        yaw_mid = st.yaw_rad + 0.5 * dpsi
        cx, cy = current_xy
        if not (math.isfinite(cx) and math.isfinite(cy)):
            cx, cy = 0.0, 0.0
        vx = p.cruise_speed_mps * math.cos(yaw_mid) + cx
        vy = p.cruise_speed_mps * math.sin(yaw_mid) + cy
        self.state = VehicleStateSim(
            x_m=st.x_m + vx * dt_s,
            y_m=st.y_m + vy * dt_s,
            yaw_rad=wrap_angle(st.yaw_rad + dpsi),
            turn_rate_radps=_clamp(r_new, p.max_turn_rate_radps),
            vx_mps=vx,
            vy_mps=vy,
            t_s=st.t_s + dt_s,
        )
        return self.state

    def set_current(self, current_xy: Tuple[float, float]) -> None:
        """Refresh the velocity over ground for a new current without moving (t = start)."""
        st = self.state
        u = self.params.cruise_speed_mps
        self.state = replace(st, vx_mps=u * math.cos(st.yaw_rad) + current_xy[0],
                             vy_mps=u * math.sin(st.yaw_rad) + current_xy[1])
