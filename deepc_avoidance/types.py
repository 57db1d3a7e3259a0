# noqa: A005  (deepc_avoidance.types is always imported by its full name)
"""Plain value types shared by the guidance core, the session, the simulator and the shells.

Conventions (REP-103): SI units, right-handed ENU world frame, yaw counter-clockwise from +x
(east) in radians, wrapped to (-pi, pi]. Nothing here imports rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional, Tuple

METHODS = ('geometric', 'geometric_2005', 'dipole')
"""Methods of guidance_node (``method`` parameter)."""

BENCHMARK_METHODS = METHODS + ('apf',)
"""Methods of ``benchmark``: the node's plus the classic potential-field reference."""


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi] [rad]."""
    wrapped = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if wrapped <= 0.0:
        wrapped += 2.0 * math.pi
    return wrapped - math.pi


@dataclass(frozen=True)
class Obstacle:
    """A physical obstacle in the world frame, before any safety margin.

    Attributes:
        key: identity, e.g. ``'sonar/3'`` (marker ``ns/id``) or ``'3'`` (scenario id).
        x_m, y_m: centre [m].
        a_m, b_m: semi-axes along the obstacle's own x and y axes [m] (a == b: circle).
        yaw_rad: orientation of the obstacle's x axis [rad].
        vx_mps, vy_mps: velocity over ground [m/s] (v_obst of eq. 6).
    """

    key: str
    x_m: float
    y_m: float
    a_m: float
    b_m: float
    yaw_rad: float = 0.0
    vx_mps: float = 0.0
    vy_mps: float = 0.0

    @staticmethod
    def circle(key: str, x_m: float, y_m: float, radius_m: float,
               vx_mps: float = 0.0, vy_mps: float = 0.0) -> 'Obstacle':
        """Build a circular obstacle."""
        return Obstacle(key, x_m, y_m, radius_m, radius_m, 0.0, vx_mps, vy_mps)


@dataclass(frozen=True)
class VehicleState:
    """Vehicle position, heading and velocity over ground, world frame."""

    x_m: float
    y_m: float
    yaw_rad: float = 0.0
    vx_mps: float = 0.0
    vy_mps: float = 0.0


@dataclass(frozen=True)
class GuidanceParams:
    """Parameters of the guidance core (the node's parameters of the same meaning).

    Attributes:
        method: ``geometric``, ``geometric_2005``, ``dipole`` (node) or ``apf`` (benchmark).
        vehicle_length_m: L [m] (DeepC: 5.8 m, Table 1).
        safety_factor: n; safety zone = obstacle enlarged by n * L (§2.1).
        cruise_speed_mps: v_cruise [m/s] of eq. (8), and the speed of the flyability rule.
        max_turn_rate_radps: saturation of the turn-rate setpoint [rad/s].
        design_turn_rate_radps: turn rate the ``geometric`` zones are shaped for [rad/s]: every
            zone boundary gets a curvature radius >= cruise_speed / min(design, max) turn rate.
        ring_width_m: R_slid - R [m], the blending ring of ``geometric_2005`` outside the zone
            (eq. 5); 0 gives R_slid == R (no ring).
        inner_ring_m: width [m] of the blending ring of ``geometric``, INSIDE the zone from
            R - width to R (default: the default safety margin n L = 11.6 m, so the radial
            escape is blended in across the margin and is pure at the obstacle itself).
        d_line_max_m: half width of the continuous switching band between two zones (eq. 16).
        side_hysteresis_m: lateral distance beyond the symmetry axis before the passing side
            of a zone may change [m].
        polygon_vertices: vertices of the polygon circumscribing each zone before merging
            (eqs. 18-19), a multiple of 4 (the paper builds the first quadrant).
        apf_influence_m: influence distance rho_0 of the ``apf`` repulsion [m].
    """

    method: str = 'geometric'
    vehicle_length_m: float = 5.8
    safety_factor: float = 2.0
    cruise_speed_mps: float = 2.0
    max_turn_rate_radps: float = 0.1
    design_turn_rate_radps: float = 0.1
    ring_width_m: float = 5.8
    inner_ring_m: float = 11.6
    d_line_max_m: float = 10.0
    side_hysteresis_m: float = 5.8
    polygon_vertices: int = 16
    apf_influence_m: float = 30.0

    @property
    def safety_margin_m(self) -> float:
        """Return n * L [m], the enlargement of every obstacle into its safety zone (§2.1)."""
        return self.safety_factor * self.vehicle_length_m

    @property
    def min_curvature_radius_m(self) -> float:
        """Smallest boundary curvature radius a ``geometric`` zone may have [m]."""
        rate = min(self.design_turn_rate_radps, self.max_turn_rate_radps)
        return self.cruise_speed_mps / rate


@dataclass(frozen=True)
class SafetyZone:
    """An elliptic safety zone in the world frame (after enlargement, deformation, merging).

    Attributes:
        key: identity (the obstacle's key, or ``'merged:<k1>+<k2>...'``).
        cx_m, cy_m: centre x_ellipse^center [m].
        a_m, b_m: semi-axes a_ellipse >= b_ellipse [m].
        theta_rad: theta_ellipse, orientation of the a axis [rad].
        members: keys of the member zones of a merged zone (empty for a single zone).
        member_zones: the member zones themselves (for the escape inside a merged zone, §2.6).
        obstacle_key: key of the obstacle of a single zone.
    """

    key: str
    cx_m: float
    cy_m: float
    a_m: float
    b_m: float
    theta_rad: float
    members: Tuple[str, ...] = ()
    member_zones: Tuple['SafetyZone', ...] = field(default=(), repr=False)

    @property
    def merged(self) -> bool:
        """Return True for a common zone covering several overlapping zones (§2.6)."""
        return len(self.members) > 1


@dataclass(frozen=True)
class GuidanceOutput:
    """One guidance step.

    Attributes:
        gradient_xy: unit gradient G, world frame.
        course_rad: course setpoint, atan2(G_y, G_x) [rad].
        turn_rate_radps: reference turning rate r, saturated at +-max_turn_rate [rad/s].
        turn_rate_raw_radps: r before saturation [rad/s].
        sector: active sector of the dominant zone: 1 tangent, 2 goal, 3 inside; 0 = no zone.
        inside_zone: the vehicle is inside a safety zone.
        goal_in_zone: the goal lies inside a safety zone (reported; see README).
        active_zone: key of the dominant (nearest) zone, or None.
        distance_to_goal_m: |x_goal - x_veh| [m].
    """

    gradient_xy: Tuple[float, float]
    course_rad: float
    turn_rate_radps: float
    turn_rate_raw_radps: float
    sector: int
    inside_zone: bool
    goal_in_zone: bool
    active_zone: Optional[str]
    distance_to_goal_m: float
