"""
sim_vehicle: simulated AUV, sea current, obstacle world and sonar as a ROS 2 node.

A thin shell around the pure simulator (``deepc_avoidance.sim``): it owns simulated time and
publishes it on ``/clock``; every ``sim_dt`` seconds of simulated time (``sim_dt /
real_time_factor`` wall seconds) it steps the vehicle model with the heading autopilot following
the latest ``guidance/course`` with ``guidance/turn_rate`` as feed-forward, and publishes:

- ``odom`` (nav_msgs/Odometry, ``odom_rate_hz``): pose in ``world_frame``, twist (velocity over
  ground and yaw rate) in ``base_frame`` (REP-105);
- ``obstacles`` (visualization_msgs/MarkerArray): the sonar's detections at its rate (ns
  ``sonar``, id = scenario id, CYLINDER, lifetime 0) in ``world_frame`` or ``base_frame``
  (parameter ``obstacles_frame``: ``world`` or ``body``);
- ``current`` (geometry_msgs/TwistStamped, ``current_rate_hz``): the true sea current;
- ``goal_pose`` (geometry_msgs/PoseStamped, reliable; 4 Hz of sim time until setpoints arrive,
  then every 10 s for late joiners);
- ``sim/truth`` (visualization_msgs/MarkerArray, 1 Hz): the true obstacles (ns ``truth``).

Collisions are detected against the true obstacle shapes (hull = circle of diameter L). The run
ends at the goal (scenario ``goal_tolerance``) or at ``max_time``; the node then writes the
summary JSON (parameter ``summary``, INTERFACE.md result fields) and exits 0. Before starting,
it waits up to ``wait_for_guidance`` wall seconds for ``wait_for_subscribers`` subscribers of
``odom``, a publisher of ``guidance/turn_rate`` and (if set) the file ``start_file`` (time
stands still at 0 meanwhile). Once
setpoints flow, simulated time also waits (up to 2 s wall) whenever the newest setpoint is older
than ``max_setpoint_lag``, so a CPU-starved guidance at a high real-time factor still steers at
its own rate.

Compute-time fields of the summary (``mean_step_us``, ``p99_step_us``) come from the guidance's
``/diagnostics`` ('compute time per step [us]', sampled at the diagnostics rate); ``steps`` is
the number of turn-rate setpoints received.
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any, Dict, List, Optional

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker, MarkerArray

from . import node_params
from .messages import time_from_s
from ..atomic import write_json_atomic
from ..sim.metrics import format_row, result_row
from ..sim.runner import vehicle_params
from ..sim.scenario import load_scenario, ScenarioError
from ..sim.sonar import marker_fields, Sonar, truth_marker_fields
from ..sim.vehicle import Vehicle
from ..sim.world import World

# name: (default, description, unit, (min, max) or None)
PARAMETERS: Dict[str, Any] = {
    'scenario': ('', 'scenario YAML file (required)', '', None),
    'summary': ('', 'summary JSON written at the end ("" = none)', '', None),
    'method': ('geometric', 'method name for the summary (the guidance diagnostics win)', '',
               None),
    'real_time_factor': (1.0, 'simulated seconds per wall second', '', (0.01, 1000.0)),
    'sim_dt': (0.05, 'simulation step', 's', (0.001, 1.0)),
    'odom_rate_hz': (20.0, 'odometry rate (at most 1 / sim_dt)', 'Hz', (0.1, 1000.0)),
    'current_rate_hz': (1.0, 'current rate', 'Hz', (0.01, 100.0)),
    'obstacles_frame': ('world', 'frame of the sonar markers: world or body', '', None),
    'world_frame': ('map', 'world frame id (ENU)', '', None),
    'base_frame': ('base_link', 'body frame id (x forward, y left)', '', None),
    'seed': (0, 'seed of the sonar noise and dropouts', '', (0, 2 ** 31 - 1)),
    'setpoint_timeout': (1.0, 'setpoints older than this: hold the course, no feed-forward',
                         's', (0.01, 100.0)),
    'max_setpoint_lag': (0.25, 'once setpoints flow, simulated time waits (up to 2 s wall) when '
                         'the newest is older than this (a CPU-starved guidance at a high '
                         'real-time factor still steers at its rate; 0: never wait)', 's',
                         (0.0, 100.0)),
    'wait_for_subscribers': (1, 'subscribers of odom to wait for before starting (the guidance, '
                             'plus e.g. a recorder)', '', (0, 1000)),
    'start_file': ('', 'also wait until this file exists (a start signal from a supervisor such '
                   'as closed_loop; "" = none)', '', None),
    'wait_for_guidance': (10.0, 'wall time to wait for the guidance before starting (0: none)',
                          's', (0.0, 600.0)),
}


SYNC_WAIT_WALL_S = 2.0
"""Longest wall-time wait for a lagging guidance before running on without it [s]."""


class ConfigError(Exception):
    """Invalid start parameters or scenario (one-line message)."""


def _duration(t_s: float) -> Duration:
    sec = int(math.floor(max(0.0, t_s)))
    return Duration(sec=sec, nanosec=int((max(0.0, t_s) - sec) * 1e9))


def _marker(fields: Dict[str, Any]) -> Marker:
    m = Marker()
    m.header.frame_id = fields['frame_id']
    m.header.stamp = time_from_s(fields['stamp_s'])
    m.ns = fields['ns']
    m.id = int(fields['id'])
    m.type = int(fields['type'])
    m.action = int(fields['action'])
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in
                                                               fields['position'])
    q = fields['orientation']
    m.pose.orientation.x, m.pose.orientation.y = float(q[0]), float(q[1])
    m.pose.orientation.z, m.pose.orientation.w = float(q[2]), float(q[3])
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in fields['scale'])
    c = fields['color']
    m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in c)
    m.lifetime = _duration(fields['lifetime_s'])
    return m


class SimVehicleNode(Node):
    """Simulated vehicle + world + sonar; owns /clock."""

    def __init__(self, **kwargs: Any) -> None:
        """
        Declare the parameters, load the scenario and build publishers and subscriptions.

        :raises ConfigError: invalid parameters or scenario.
        """
        super().__init__('sim_vehicle', **kwargs)
        for name, (default, description, unit, bounds) in PARAMETERS.items():
            try:
                self.declare_parameter(name, default,
                                       node_params.descriptor(name, default, description, unit,
                                                              bounds))
            except Exception as exc:  # noqa: B902 - rclpy raises several types here
                raise ConfigError(f'parameter {name}: {" ".join(str(exc).split())}') from None
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        if not p['scenario']:
            raise ConfigError('parameter scenario is required (a scenario YAML file)')
        try:
            self.scenario = load_scenario(p['scenario'])
        except ScenarioError as exc:
            raise ConfigError(str(exc)) from None
        if p['obstacles_frame'] not in ('world', 'body'):
            raise ConfigError(f"obstacles_frame must be 'world' or 'body', "
                              f"got {p['obstacles_frame']!r}")
        if not p['world_frame'].strip('/') or p['world_frame'] == p['base_frame']:
            raise ConfigError('world_frame and base_frame must be non-empty and differ')
        self.p = p
        self.dt_s = float(p['sim_dt'])
        self.rtf = float(p['real_time_factor'])
        self.world = World(self.scenario)
        self.sonar = Sonar(self.scenario.sonar, seed=int(p['seed']))
        v = self.scenario.vehicle
        self.vehicle = Vehicle(vehicle_params(self.scenario), x_m=v.x, y_m=v.y, yaw_rad=v.yaw)
        self.vehicle.set_current(self.world.current_at(0.0))
        self.t_s = 0.0
        self.k = 0
        self.odom_every = max(1, int(round(1.0 / (p['odom_rate_hz'] * self.dt_s))))
        self.current_every = max(1, int(round(1.0 / (p['current_rate_hz'] * self.dt_s))))
        self.second_every = max(1, int(round(1.0 / self.dt_s)))
        # setpoints
        self.course_rad: Optional[float] = None
        self.turn_rate_radps = 0.0
        self.setpoint_t_s = -math.inf
        self.turn_rate_log: List[float] = []
        self.compute_us: List[float] = []
        self.method_seen: Optional[str] = None
        # bookkeeping
        self.traj_t: List[float] = []
        self.traj_x: List[float] = []
        self.traj_y: List[float] = []
        self.collided_at: Optional[float] = None
        self.reached = False
        self.done = False
        self.summary: Optional[Dict[str, Any]] = None
        self.sync_waits = 0
        self.sync_given_up = False
        self.wall_start = time.monotonic()

        self.add_on_set_parameters_callback(self._on_set_parameters)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_clock = self.create_publisher(Clock, '/clock', reliable)
        self.pub_odom = self.create_publisher(Odometry, 'odom', reliable)
        self.pub_obstacles = self.create_publisher(MarkerArray, 'obstacles', reliable)
        self.pub_current = self.create_publisher(TwistStamped, 'current', reliable)
        self.pub_goal = self.create_publisher(PoseStamped, 'goal_pose', reliable)
        self.pub_truth = self.create_publisher(MarkerArray, 'sim/truth', reliable)
        self.create_subscription(Float64, 'guidance/course', self._on_course, reliable)
        self.create_subscription(Float64, 'guidance/turn_rate', self._on_turn_rate, reliable)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                 reliable)
        self.get_logger().info(
            f'sim_vehicle: scenario {self.scenario.name}, {len(self.scenario.obstacles)} '
            f'obstacles, real-time factor {self.rtf:g}, sonar frame {p["obstacles_frame"]}')

    def _on_set_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        """Accept real_time_factor (from the next step on) and use_sim_time; refuse the rest."""
        for param in parameters:
            if param.name == 'real_time_factor':
                value = param.value
                if not (isinstance(value, float) and math.isfinite(value) and value > 0.0):
                    return SetParametersResult(successful=False,
                                               reason='real_time_factor must be a float > 0')
            elif param.name != 'use_sim_time':
                return SetParametersResult(successful=False,
                                           reason=f'{param.name} is read at start only')
        for param in parameters:
            if param.name == 'real_time_factor':
                self.rtf = float(param.value)
        return SetParametersResult(successful=True)

    # -- inputs -------------------------------------------------------------------------------

    def _on_course(self, msg: Float64) -> None:
        if math.isfinite(msg.data):
            self.course_rad = float(msg.data)
            self.setpoint_t_s = self.t_s

    def _on_turn_rate(self, msg: Float64) -> None:
        if math.isfinite(msg.data):
            self.turn_rate_radps = float(msg.data)
            self.setpoint_t_s = self.t_s
            self.turn_rate_log.append(float(msg.data))
            self.sync_given_up = False

    def lagging(self) -> bool:
        """Tell whether simulated time should wait for the guidance's next setpoint."""
        lag = float(self.p['max_setpoint_lag'])
        return (lag > 0.0 and not self.sync_given_up and self.course_rad is not None
                and self.t_s - self.setpoint_t_s > lag)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'method' in values and values['method']:
                self.method_seen = values['method']
            raw = values.get('compute time per step [us]')
            try:
                value = float(raw) if raw is not None else math.nan
            except ValueError:
                value = math.nan
            if math.isfinite(value):
                self.compute_us.append(value)

    # -- outputs ------------------------------------------------------------------------------

    def publish_clock(self) -> None:
        """Publish the simulated time on /clock."""
        self.pub_clock.publish(Clock(clock=time_from_s(self.t_s)))

    def publish_goal(self) -> None:
        """Publish the scenario's goal on goal_pose."""
        msg = PoseStamped()
        msg.header.frame_id = self.p['world_frame']
        msg.header.stamp = time_from_s(self.t_s)
        msg.pose.position.x, msg.pose.position.y = self.scenario.goal
        msg.pose.orientation.w = 1.0
        self.pub_goal.publish(msg)

    def _publish_odom(self) -> None:
        st = self.vehicle.state
        msg = Odometry()
        msg.header.frame_id = self.p['world_frame']
        msg.header.stamp = time_from_s(self.t_s)
        msg.child_frame_id = self.p['base_frame']
        msg.pose.pose.position.x, msg.pose.pose.position.y = st.x_m, st.y_m
        msg.pose.pose.orientation.z = math.sin(0.5 * st.yaw_rad)
        msg.pose.pose.orientation.w = math.cos(0.5 * st.yaw_rad)
        u, w = st.body_velocity()
        msg.twist.twist.linear.x, msg.twist.twist.linear.y = u, w
        msg.twist.twist.angular.z = st.turn_rate_radps
        self.pub_odom.publish(msg)

    def _publish_current(self) -> None:
        cx, cy = self.world.current_at(self.t_s)
        msg = TwistStamped()
        msg.header.frame_id = self.p['world_frame']
        msg.header.stamp = time_from_s(self.t_s)
        msg.twist.linear.x, msg.twist.linear.y = cx, cy
        self.pub_current.publish(msg)

    def _publish_sonar(self) -> None:
        st = self.vehicle.state
        frame = self.p['obstacles_frame']
        dets = self.sonar.ping(self.t_s, self.world.obstacle_specs_at(self.t_s), st.x_m, st.y_m,
                               st.yaw_rad, frame=frame)
        frame_ids = {'world': self.p['world_frame'], 'body': self.p['base_frame']}
        self.pub_obstacles.publish(MarkerArray(markers=[
            _marker(marker_fields(d, frame_ids[d.frame])) for d in dets]))

    def _publish_truth(self) -> None:
        self.pub_truth.publish(MarkerArray(markers=[
            _marker(truth_marker_fields(o, self.t_s, self.p['world_frame']))
            for o in self.world.obstacle_specs_at(self.t_s)]))

    # -- the simulation step ------------------------------------------------------------------

    def _record(self) -> None:
        st = self.vehicle.state
        self.traj_t.append(self.t_s)
        self.traj_x.append(st.x_m)
        self.traj_y.append(st.y_m)
        clearance, index = self.world.clearance(self.t_s, st.x_m, st.y_m)
        if (self.collided_at is None and math.isfinite(clearance)
                and clearance < self.scenario.vehicle.length / 2.0):
            self.collided_at = self.t_s
            oid = self.scenario.obstacles[index].obstacle_id
            self.get_logger().warn(f'collision with obstacle {oid} at t = {self.t_s:.1f} s '
                                   f'(clearance {clearance:.2f} m)')

    def publish_all(self) -> None:
        """Publish what is due at the current step (called after each step and at t = 0)."""
        self.publish_clock()
        if self.k % self.odom_every == 0:
            self._publish_odom()
        if self.k % self.current_every == 0:
            self._publish_current()
        # the goal 4 times a second until setpoints arrive, then every 10 s (late joiners)
        quarter = max(1, self.second_every // 4)
        if ((self.course_rad is None and self.k % quarter == 0)
                or self.k % (10 * self.second_every) == 0):
            self.publish_goal()
        if self.k % self.second_every == 0:
            self._publish_truth()
        if self.sonar.due(self.t_s):
            self._publish_sonar()

    def step(self) -> None:
        """Advance the simulation by one step, detect collisions and the end of the run."""
        if self.done:
            return
        if self.k == 0:
            self._record()
        course = self.course_rad if self.course_rad is not None else self.vehicle.state.yaw_rad
        fresh = self.t_s - self.setpoint_t_s <= float(self.p['setpoint_timeout'])
        ff = self.turn_rate_radps if fresh else 0.0
        self.vehicle.step(self.dt_s, course_rad=course, turn_rate_ff_radps=ff,
                          current_xy=self.world.current_at(self.t_s))
        self.k += 1
        self.t_s = self.k * self.dt_s
        self._record()
        st = self.vehicle.state
        gx, gy = self.scenario.goal
        if math.hypot(gx - st.x_m, gy - st.y_m) <= self.scenario.goal_tolerance:
            self.reached = True
        if self.reached or self.t_s >= self.scenario.max_time - 1e-9:
            self.finish()
            return
        self.publish_all()

    def finish(self) -> None:
        """Compute the summary row, write it (if ``summary`` is set) and mark the run done."""
        self.publish_clock()
        method = self.method_seen or self.p['method']
        row = result_row(self.scenario, method, t_s=self.traj_t, x_m=self.traj_x,
                         y_m=self.traj_y, turn_rate_setpoints_radps=self.turn_rate_log,
                         reached=self.reached,
                         time_to_goal_s=self.t_s if self.reached else None,
                         step_us=self.compute_us)
        row['steps'] = len(self.turn_rate_log)
        wall = time.monotonic() - self.wall_start
        row['wall_time_s'] = wall
        row['real_time_factor'] = self.rtf
        row['collision_time'] = self.collided_at
        row['sync_waits'] = self.sync_waits
        self.summary = row
        self.done = True
        self.get_logger().info(format_row(row))
        if self.p['summary']:
            write_json_atomic(self.p['summary'], row)

    def guidance_ready(self) -> bool:
        """Tell whether odom, goal_pose, /clock are subscribed and guidance/turn_rate published."""
        start_file = self.p['start_file']
        return (self.count_subscribers('odom') >= int(self.p['wait_for_subscribers'])
                and self.count_subscribers('goal_pose') > 0
                and self.count_subscribers('/clock') >= int(self.p['wait_for_subscribers'])
                and self.count_publishers('guidance/turn_rate') > 0
                and (not start_file or os.path.exists(start_file)))


def run(node: SimVehicleNode, executor: Executor) -> None:
    """Wait for the guidance, then step the simulation paced by the real-time factor."""
    deadline = time.monotonic() + float(node.p['wait_for_guidance'])
    next_goal = 0.0
    while time.monotonic() < deadline and not node.guidance_ready():
        if time.monotonic() >= next_goal:
            node.publish_clock()
            node.publish_goal()
            next_goal = time.monotonic() + 0.5
        executor.spin_once(timeout_sec=0.05)
    if not node.guidance_ready() and float(node.p['wait_for_guidance']) > 0.0:
        node.get_logger().warn('no guidance found; starting anyway')
    settle = time.monotonic() + 0.5          # let discovery finish matching all endpoints
    while time.monotonic() < settle:
        executor.spin_once(timeout_sec=0.05)
    node.wall_start = time.monotonic()
    node.publish_all()
    period = node.dt_s / node.rtf
    start = time.monotonic()
    while rclpy.ok() and not node.done:
        if node.dt_s / node.rtf != period:      # real_time_factor changed at run time
            period = node.dt_s / node.rtf
            start = time.monotonic() - node.k * period
        if node.lagging():
            node.sync_waits += 1
            give_up = time.monotonic() + SYNC_WAIT_WALL_S
            while node.lagging() and time.monotonic() < give_up:
                executor.spin_once(timeout_sec=0.005)
            node.sync_given_up = node.lagging()
            start = time.monotonic() - node.k * period     # no sprint to catch up
        target = start + (node.k + 1) * period
        while True:
            remaining = target - time.monotonic()
            if remaining <= 0.0:
                break
            executor.spin_once(timeout_sec=remaining)
        executor.spin_once(timeout_sec=0.0)
        node.step()
    # give the last messages a moment to leave
    end = time.monotonic() + 0.2
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)


USAGE = """usage: sim_vehicle [-h] --ros-args -p scenario:=FILE [-p NAME:=VALUE ...]

Simulated AUV (3-DOF kinematics, heading autopilot), sea current, obstacle world and sonar.
Publishes /clock, odom, obstacles, current, goal_pose, sim/truth; follows guidance/course and
guidance/turn_rate; writes the summary JSON at the end and exits 0.

parameters (ROS parameters, --ros-args -p NAME:=VALUE):
"""


def main(args: Optional[List[str]] = None) -> int:
    """Run sim_vehicle until the end of the scenario; return the exit code."""
    if node_params.wants_help(list(sys.argv if args is None else args)):
        print(node_params.usage(USAGE, PARAMETERS))
        return 0
    rclpy.init(args=args)
    node: Optional[SimVehicleNode] = None
    code = 0
    try:
        node = SimVehicleNode()
        executor = EventsExecutor()
        executor.add_node(node)
        run(node, executor)
        if not node.done:
            code = 1          # interrupted before the end of the run
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 1
    except ConfigError as exc:
        print(f'sim_vehicle: {exc}', file=sys.stderr)
        code = 2
    except OSError as exc:
        print(f'sim_vehicle: cannot write the summary: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
