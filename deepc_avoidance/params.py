"""
The parameter tables of the two nodes, and the session parameters they fill (no rclpy).

ONE table per node: each ``Param`` has its name, default (its type is the parameter's type),
description, unit, bounds and the field it sets (``target``: ``'session.<field>'`` of
``SessionParams``, ``'guidance.<field>'`` of ``GuidanceParams``, None: used by the node
itself). Everything else comes from these tables: the node's ParameterDescriptors
(``ros/node_params.py``), the nodes' ``--help``, ``replay --params`` (``session_params``) and
the scenario -> parameters mapping of the offline runner, ``field`` and ``closed_loop``
(``scenario_values``).

Rule checks: the bounds are enforced by rclpy (descriptor ranges); ``SessionParams.problems``
checks the single-value and cross-parameter rules of the session and of the guidance core
(``guidance.validate_params``) and is what the node's on-set callback and ``replay`` apply.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple

from .adapters import DEFAULT_MAX_MARKERS
from .guidance import validate_params
from .guidance.validation import MAX_CURVATURE_RADIUS_M  # noqa: F401 (re-exported)
from .types import BENCHMARK_METHODS, GuidanceParams, METHODS


@dataclass(frozen=True)
class Param:
    """
    One node parameter.

    :ivar name: ROS parameter name.
    :ivar default: default value; its type (bool, int, float, str) is the parameter's type.
    :ivar description: one line for the descriptor and ``--help``.
    :ivar unit: unit ('' for none).
    :ivar bounds: (low, high) inclusive, enforced by rclpy; None: unbounded.
    :ivar target: ``'session.<field>'`` or ``'guidance.<field>'`` set by it; None: node only.
    :ivar int_step: step of an integer range.
    :ivar choices: accepted values of a string parameter (told in the descriptor).
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    bounds: Optional[Tuple[float, float]] = None
    target: Optional[str] = None
    int_step: int = 1
    choices: Tuple[str, ...] = ()


EXECUTORS = ('events', 'single_threaded')
"""Accepted values of guidance_node's ``executor`` (the rclpy executor of the process)."""

GOAL_DURABILITIES = ('volatile', 'transient_local')
"""Accepted values of guidance_node's ``goal_durability`` (the goal_pose subscription QoS)."""

GUIDANCE_NODE: Tuple[Param, ...] = (
    Param('rate_hz', 10.0, 'fixed guidance rate', 'Hz', (0.1, 100.0), 'session.rate_hz'),
    Param('method', 'geometric', 'guidance method: ' + ', '.join(METHODS), '', None,
          'guidance.method', choices=METHODS),
    Param('vehicle_length', 5.8, 'vehicle length L', 'm', (0.1, 500.0),
          'guidance.vehicle_length_m'),
    Param('safety_factor', 2.0,
          'n: safety zone = obstacle enlarged by n * vehicle_length (par. 2.1)', '',
          (0.0, 20.0), 'guidance.safety_factor'),
    Param('cruise_speed', 2.0, 'cruise speed v_cruise for v_rel (eq. 8) and cmd_vel linear.x',
          'm/s', (0.01, 50.0), 'guidance.cruise_speed_mps'),
    Param('max_turn_rate', 0.1, 'saturation of guidance/turn_rate and guidance/cmd_vel',
          'rad/s', (0.001, 5.0), 'guidance.max_turn_rate_radps'),
    Param('heading_gain', 0.5, 'heading feedback gain of guidance/cmd_vel', '1/s', (0.0, 20.0),
          'session.heading_gain_per_s'),
    Param('goal_tolerance', 5.0, 'goal reached within this distance', 'm', (0.01, 10000.0),
          'session.goal_tolerance_m'),
    Param('odom_timeout', 1.0, 'odometry older than this on the node clock = no setpoints', 's',
          (0.01, 3600.0), 'session.odom_timeout_s'),
    Param('obstacle_memory', 60.0,
          'obstacles (lifetime 0) not refreshed for this long are forgotten', 's',
          (0.1, 86400.0), 'session.obstacle_memory_s'),
    Param('world_frame', 'map', 'world frame id (ENU)', target='session.world_frame'),
    Param('base_frame', 'base_link', 'body frame id (x forward, y left)',
          target='session.base_frame'),
    Param('design_turn_rate', 0.1, 'turn rate the geometric zones are shaped for: boundary '
          'curvature radius >= cruise_speed / min(design_turn_rate, max_turn_rate)', 'rad/s',
          (0.001, 5.0), 'guidance.design_turn_rate_radps'),
    Param('ring_width', 5.8, 'R_slid - R: blending ring outside the zone of geometric_2005 '
          '(eq. 5); 0 = no ring', 'm', (0.0, 1000.0), 'guidance.ring_width_m'),
    Param('inner_ring', 11.6, 'width of the blending ring of geometric, inside the zone from '
          'R - w to R', 'm', (0.0, 1000.0), 'guidance.inner_ring_m'),
    Param('d_line_max', 10.0, 'half width of the switching band between two zones (eq. 16)',
          'm', (0.0, 1000.0), 'guidance.d_line_max_m'),
    Param('side_hysteresis', 5.8, 'lateral distance beyond the symmetry axis before the passing '
          'side of a zone may change', 'm', (0.0, 1000.0), 'guidance.side_hysteresis_m'),
    Param('polygon_vertices', 16, 'vertices of the polygon circumscribing each zone before '
          'merging (eqs. 18-19), a multiple of 4', '', (4, 256), 'guidance.polygon_vertices',
          int_step=4),
    Param('max_markers', 5000, 'markers used per MarkerArray; the rest are counted and dropped',
          '', (1, 1000000), 'session.max_markers'),
    Param('future_stamp_tolerance', 1.0, 'stamps further ahead of the node clock are rejected',
          's', (0.0, 3600.0), 'session.max_future_s'),
    Param('velocity_window', 5.0, 'window of the short obstacle velocity fit (a 16 s fit is '
          'made too; the one with the smaller standard error is used)', 's', (0.1, 600.0),
          'session.velocity_window_s'),
    Param('max_obstacle_speed', 15.0, 'obstacle velocity fits above this are rejected as jumps',
          'm/s', (0.1, 100.0), 'session.max_obstacle_speed_mps'),
    Param('markers_rate_hz', 2.0, 'publication rate of guidance/markers (0 = off)', 'Hz',
          (0.0, 100.0)),
    Param('diagnostics_period', 1.0, 'period of /diagnostics (also published on state changes)',
          's', (0.1, 60.0)),
    Param('autostart', True, 'configure and activate at start (false: wait in unconfigured for '
          'a lifecycle manager)'),
    Param('goal_durability', 'volatile', 'QoS durability of the goal_pose subscription: '
          'volatile, or transient_local to get the last goal of a transient_local publisher '
          'back after a (re)start (taken at configure)', choices=GOAL_DURABILITIES),
    Param('executor', 'events', 'rclpy executor of the process (taken at start): events '
          '(rclpy.experimental.EventsExecutor, dispatch in C++: the CPU floor of a small '
          'vehicle computer) or single_threaded (rclpy SingleThreadedExecutor)',
          choices=EXECUTORS),
)
"""Parameters of guidance_node (INTERFACE.md), in declaration and ``--help`` order."""

SIM_VEHICLE: Tuple[Param, ...] = (
    Param('scenario', '', 'scenario YAML file (required)'),
    Param('summary', '', 'summary JSON written at the end ("" = none)'),
    Param('method', 'geometric', 'method name for the summary (the guidance diagnostics win)'),
    Param('real_time_factor', 1.0, 'simulated seconds per wall second', '', (0.01, 1000.0)),
    Param('sim_dt', 0.05, 'simulation step', 's', (0.001, 1.0)),
    Param('odom_rate_hz', 20.0, 'odometry rate (at most 1 / sim_dt)', 'Hz', (0.1, 1000.0)),
    Param('current_rate_hz', 1.0, 'current rate', 'Hz', (0.01, 100.0)),
    Param('obstacles_frame', 'world', 'frame of the sonar markers: world or body'),
    Param('sensor', '', 'what the sonar publishes: markers (obstacles), scan (sonar/scan, raw '
          'LaserScan for sonar_obstacles), both; "" = the sonar.output of the scenario'),
    Param('world_frame', 'map', 'world frame id (ENU)'),
    Param('base_frame', 'base_link', 'body frame id (x forward, y left)'),
    Param('sonar_frame', 'sonar_link', 'frame id of sonar/scan (mounted at sonar.mount of the '
          'scenario)'),
    Param('seed', 0, 'seed of the sonar noise and dropouts', '', (0, 2 ** 31 - 1)),
    Param('setpoint_timeout', 1.0, 'setpoints older than this: hold the course, no '
          'feed-forward', 's', (0.01, 100.0)),
    Param('max_setpoint_lag', 0.25, 'once setpoints flow, simulated time waits (up to 2 s wall) '
          'when the newest is older than this (a CPU-starved guidance at a high real-time '
          'factor still steers at its rate; 0: never wait)', 's', (0.0, 100.0)),
    Param('wait_for_subscribers', 1, 'subscribers of odom to wait for before starting (the '
          'guidance, plus e.g. a recorder)', '', (0, 1000)),
    Param('start_file', '', 'also wait until this file exists (a start signal from a supervisor '
          'such as closed_loop; "" = none)'),
    Param('wait_for_guidance', 10.0, 'wall time to wait for the guidance before starting '
          '(0: none)', 's', (0.0, 600.0)),
)
"""Parameters of sim_vehicle (INTERFACE.md), in declaration and ``--help`` order."""

SONAR_OBSTACLES: Tuple[Param, ...] = (
    Param('min_range', 1.0, 'returns nearer than this are ignored', 'm', (0.0, 100000.0)),
    Param('max_range', 200.0, 'returns farther than this are ignored', 'm', (0.01, 100000.0)),
    Param('min_intensity', 0.0, 'returns weaker than this are ignored (scans with intensities)',
          '', (-1.0e9, 1.0e9)),
    Param('cluster_distance', 2.0, 'returns closer than this plus 2 x range x beam width are one '
          'cluster', 'm', (0.01, 1000.0)),
    Param('min_cluster_points', 3, 'smaller clusters are dropped (clutter)', '', (1, 100000)),
    Param('confirm_hits', 3, 'M: a track is published after M hits ...', '', (1, 1000)),
    Param('confirm_window', 5, 'N: ... in its last N scans that covered it', '', (1, 1000)),
    Param('track_memory', 60.0, 'a confirmed track not hit for this long is dropped (DELETE)',
          's', (0.1, 86400.0)),
    Param('max_obstacle_speed', 15.0, 'association gate and velocity cap', 'm/s', (0.1, 100.0)),
    Param('min_obstacle_radius', 0.5, 'smallest published semi-axis', 'm', (0.01, 1000.0)),
    Param('exact_ellipse', False, 'shapes that are not circles: the smallest enclosing ellipse '
          '(geometry.ellipse_fit, ~0.5 ms per cluster) instead of the moment ellipse (closed '
          'form)', '', None),
    Param('mount_x', 2.5, 'sonar_frame origin on the body frame, x forward',
          'm', (-1000.0, 1000.0)),
    Param('mount_y', 0.0, 'sonar_frame origin on the body frame, y left', 'm', (-1000.0, 1000.0)),
    Param('mount_yaw', 0.0, 'sonar_frame yaw on the body frame', 'rad', (-math.pi, math.pi)),
    Param('world_frame', 'map', 'world frame id (ENU); the obstacles are published in it',
          '', None),
    Param('base_frame', 'base_link', 'body frame id (x forward, y left)', '', None),
    Param('sonar_frame', 'sonar_link', 'sonar frame id, mounted at mount_x/y/yaw', '', None),
    Param('odom_timeout', 1.0, 'a beam farther than this in time from the odometry is not placed',
          's', (0.01, 3600.0)),
    Param('max_beams', 20000, 'larger LaserScans are rejected', '', (1, 1e+06)),
    Param('max_points', 100000, 'larger PointCloud2s are rejected', '', (1, 1e+07)),
    Param('publish_period', 0.5, 'the obstacle list is re-sent at least this often without scans',
          's', (0.01, 60.0)),
    Param('diagnostics_period', 1.0, 'period of /diagnostics', 's', (0.1, 60.0)),
    Param('autostart', True, 'configure and activate at start (false: wait for a lifecycle '
          'manager)', '', None),
)
"""Parameters of sonar_obstacles (INTERFACE.md), in declaration and ``--help`` order."""

GUIDANCE_NODE_BY_NAME: Dict[str, Param] = {p.name: p for p in GUIDANCE_NODE}

SETPOINT_PARAMETERS: Tuple[str, ...] = tuple(p.name for p in GUIDANCE_NODE if p.target)
"""guidance_node parameters that shape the setpoints (those ``replay --params`` applies)."""


def choice_problems(table: Iterable[Param], values: Mapping[str, Any]) -> List[str]:
    """Return one text per string parameter of ``table`` whose value is not among its choices."""
    return [f'{p.name} must be one of {", ".join(p.choices)}, got {values[p.name]!r}'
            for p in table if p.choices and p.name in values
            and values[p.name] not in p.choices]


def defaults(table: Iterable[Param]) -> Dict[str, Any]:
    """Return name -> default of a table."""
    return {p.name: p.default for p in table}


def usage(header: str, table: Iterable[Param]) -> str:
    """Return a node's ``--help``: the header, then every parameter, default, unit, range."""
    lines = [header]
    for p in table:
        limits = f' [{p.bounds[0]:g} .. {p.bounds[1]:g}]' if p.bounds else ''
        unit_text = f' {p.unit}' if p.unit else ''
        lines.append(f'  {p.name} (default {p.default!r}{unit_text}){limits}: {p.description}')
    return '\n'.join(lines)


@dataclass(frozen=True)
class SessionParams:
    """
    Parameters of a guidance session (the node's parameters of the same meaning).

    :ivar guidance: parameters of the guidance core.
    :ivar rate_hz: fixed guidance rate [Hz] (used by the caller's timer).
    :ivar odom_timeout_s: odometry older than this on the caller's clock = no setpoints [s].
    :ivar obstacle_memory_s: lifetime-0 obstacles not refreshed for this long are forgotten [s].
    :ivar goal_tolerance_m: goal reached within this distance [m].
    :ivar world_frame, base_frame: frame ids of the world and body frames.
    :ivar heading_gain_per_s: heading feedback of ``cmd_vel`` [1/s].
    :ivar max_markers: markers used per MarkerArray (the rest are counted and dropped).
    :ivar max_future_s: stamps further ahead of ``now_s`` are rejected [s].
    :ivar time_jump_s: time going back further than this clears the time-dependent state [s].
    :ivar velocity_window_s: window of the short obstacle velocity fit [s] (with a 16 s fit).
    :ivar max_obstacle_speed_mps: faster obstacle velocity fits are rejected [m/s].
    """

    guidance: GuidanceParams = field(default_factory=GuidanceParams)
    rate_hz: float = 10.0
    odom_timeout_s: float = 1.0
    obstacle_memory_s: float = 60.0
    goal_tolerance_m: float = 5.0
    world_frame: str = 'map'
    base_frame: str = 'base_link'
    heading_gain_per_s: float = 0.5
    max_markers: int = DEFAULT_MAX_MARKERS
    max_future_s: float = 1.0
    time_jump_s: float = 1.0
    velocity_window_s: float = 5.0
    max_obstacle_speed_mps: float = 15.0

    def problems(self, methods: Iterable[str] = BENCHMARK_METHODS) -> List[str]:
        """
        Return the violated rules (single values and cross-parameter), empty if valid.

        :param methods: accepted values of ``guidance.method``.
        """
        g = self.guidance
        out: List[str] = []
        methods = tuple(methods)
        if g.method not in methods:
            out.append(f'method {g.method!r} is not one of {", ".join(methods)}')
        else:
            try:
                validate_params(g)
            except ValueError as exc:
                out.append(str(exc))
        out += self._session_problems()
        return out

    def _session_problems(self) -> List[str]:
        """Return the violated rules of the session's own fields."""
        out: List[str] = []
        positive = {
            'rate_hz': self.rate_hz, 'odom_timeout': self.odom_timeout_s,
            'obstacle_memory': self.obstacle_memory_s, 'goal_tolerance': self.goal_tolerance_m,
            'velocity_window': self.velocity_window_s,
            'max_obstacle_speed': self.max_obstacle_speed_mps, 'time_jump': self.time_jump_s,
        }
        non_negative = {'heading_gain': self.heading_gain_per_s, 'max_future': self.max_future_s}
        for name, value in positive.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                out.append(f'{name} must be a finite number > 0 (got {value!r})')
        for name, value in non_negative.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                out.append(f'{name} must be a finite number >= 0 (got {value!r})')
        if self.max_markers < 1:
            out.append(f'max_markers must be >= 1 (got {self.max_markers})')
        if not self.world_frame.strip('/') or not self.base_frame.strip('/'):
            out.append('world_frame and base_frame must not be empty')
        elif self.world_frame.strip('/') == self.base_frame.strip('/'):
            out.append(f'world_frame and base_frame must differ (both {self.world_frame!r})')
        return out


def _typed(param: Param, value: Any) -> Any:
    """Return ``value`` as the parameter's type (int accepted for float); raise TypeError."""
    kind = type(param.default)
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, int) and not isinstance(value, bool):
        return int(value)
    if kind is str and isinstance(value, str):
        return value
    raise TypeError(f'parameter {param.name} must be {kind.__name__}, got {value!r}')


def session_params(values: Mapping[str, Any], base: Optional[SessionParams] = None
                   ) -> SessionParams:
    """
    Apply guidance_node parameter values (by name) to ``base`` (default ``SessionParams()``).

    Parameters without a target (``markers_rate_hz``, ...) are ignored; no rule is checked
    (see ``SessionParams.problems``).

    :raises KeyError: a name that is no guidance_node parameter.
    :raises TypeError: a value of the wrong type.
    """
    base = base or SessionParams()
    fields_of: Dict[str, Dict[str, Any]] = {'session': {}, 'guidance': {}}
    for name, value in values.items():
        param = GUIDANCE_NODE_BY_NAME[name]
        if param.target is None:
            continue
        owner, attr = param.target.split('.')
        fields_of[owner][attr] = _typed(param, value)
    return replace(base, guidance=replace(base.guidance, **fields_of['guidance']),
                   **fields_of['session'])


def scenario_values(scenario: Any) -> Dict[str, float]:
    """
    Return the guidance_node parameter values a scenario sets (by name, in this order).

    The scenario's vehicle sets the vehicle length, the cruise speed, the turn-rate limit
    (also the vehicle's) and the heading gain; the scenario its goal tolerance.
    """
    v = scenario.vehicle
    return {'vehicle_length': v.length, 'cruise_speed': v.cruise_speed,
            'max_turn_rate': v.max_turn_rate, 'heading_gain': v.heading_gain,
            'goal_tolerance': scenario.goal_tolerance}


def scenario_session_params(scenario: Any, method: str, *, rate_hz: float = 10.0
                            ) -> SessionParams:
    """Return the session parameters of a scenario flown with ``method`` at ``rate_hz``."""
    return session_params({'method': method, **scenario_values(scenario), 'rate_hz': rate_hz})
