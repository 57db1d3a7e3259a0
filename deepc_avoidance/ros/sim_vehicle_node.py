"""
sim_vehicle: simulated AUV, sea current, obstacle world and sonar as a ROS 2 node.

A thin shell around the simulation stepper (``deepc_avoidance.sim.stepper``, the same one as the
offline runner's; messages from ``ros/messages.py``): it owns simulated time and
publishes it on ``/clock``; every ``sim_dt`` seconds of simulated time (``sim_dt /
real_time_factor`` wall seconds) it steps the vehicle model with the heading autopilot following
the latest ``guidance/course`` with ``guidance/turn_rate`` as feed-forward, and publishes:

- ``odom`` (nav_msgs/Odometry, ``odom_rate_hz``): pose in ``world_frame``, twist (velocity over
  ground and yaw rate) in ``base_frame`` (REP-105);
- ``obstacles`` (visualization_msgs/MarkerArray): the sonar's detections at its rate (ns
  ``sonar``, id = scenario id, CYLINDER, lifetime 0) in ``world_frame`` or ``base_frame``
  (parameter ``obstacles_frame``: ``world`` or ``body``), unless the sonar publishes raw scans
  only (parameter ``sensor`` or the scenario's ``sonar.output``: ``scan``);
- ``sonar/scan`` (sensor_msgs/LaserScan in ``sonar_frame``, with ``sensor`` / ``sonar.output``
  ``scan`` or ``both``): the beam-casting sonar of ``sim/beams.py`` (noise, dropouts, clutter,
  sector or scanning mode), for ``sonar_obstacles``;
- ``current`` (geometry_msgs/TwistStamped, ``current_rate_hz``): the true sea current;
- ``goal_pose`` (geometry_msgs/PoseStamped, reliable, transient_local depth 1: a guidance_node
  restarted with ``goal_durability`` transient_local gets it at once; 4 Hz of sim time until
  setpoints arrive, then every 10 s for late joiners);
- ``sim/truth`` (visualization_msgs/MarkerArray, 1 Hz): the true obstacles (ns ``truth``).

The scenario's ``faults`` (``sim/faults.py``, the same seeded links as the offline runner's,
seeded with ``seed``) act on what it publishes: ``odom`` goes through the odometry link, the
``obstacles`` lists and the ``sonar/scan`` scans through the sonar link (drop, delay + jitter in
simulated time, duplicates, reordering, sonar outages). A message keeps its stamp (the time it
was measured) and is published at its delivery time; ``/clock``, ``current``, ``goal_pose`` and
``sim/truth`` are not faulted. The summary then has ``fault_counts`` (sent, dropped, duplicated,
reordered per link).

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

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

from . import messages, node_params
from .messages import time_from_s
from .scan_messages import laser_scan_msg
from .. import diagnostics
from ..atomic import write_json_atomic
from ..params import SIM_VEHICLE
from ..sim.faults import FaultyInputs
from ..sim.metrics import format_row
from ..sim.scan_sensor import ScanSource
from ..sim.scenario import load_scenario, Scenario, ScenarioError, SONAR_OUTPUTS
from ..sim.sonar import marker_fields, truth_marker_fields
from ..sim.stepper import SimStepper

PARAMETERS = SIM_VEHICLE
"""The node's parameters (``deepc_avoidance.params.SIM_VEHICLE``)."""


SYNC_WAIT_WALL_S = 2.0
"""Longest wall-time wait for a lagging guidance before running on without it [s]."""


ConfigError = node_params.ConfigError
"""Invalid start parameters or scenario (one-line message)."""


class SimVehicleNode(Node):
    """Simulated vehicle + world + sonar; owns /clock."""

    def __init__(self, **kwargs: Any) -> None:
        """
        Declare the parameters, load the scenario and build publishers and subscriptions.

        :raises ConfigError: invalid parameters or scenario.
        """
        super().__init__('sim_vehicle', **kwargs)
        self.p = p = node_params.declare(self, PARAMETERS)
        self.scenario = self._load_scenario(p)
        self.dt_s = float(p['sim_dt'])
        self.rtf = float(p['real_time_factor'])
        self.sim = SimStepper(self.scenario, dt_s=self.dt_s, seed=int(p['seed']),
                              watch_collisions=True)
        self.output = p['sensor'] or self.scenario.sonar.output
        if self.output not in SONAR_OUTPUTS:
            raise ConfigError(f'parameter sensor must be one of {", ".join(SONAR_OUTPUTS)} or '
                              f'"" (got {self.output!r})')
        self.scan = (ScanSource(self.scenario.sonar, seed=int(p['seed']))
                     if self.output in ('scan', 'both') else None)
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
        self.done = False
        self.summary: Optional[Dict[str, Any]] = None
        self.sync_waits = 0
        self.sync_given_up = False
        self.wall_start = time.monotonic()
        # the scenario's faults on the published inputs (None: published as measured)
        self.faults = (FaultyInputs(self.scenario.faults, int(p['seed']),
                                    self._deliver_odom, self._deliver_sonar)
                       if self.scenario.faults.active else None)

        self.add_on_set_parameters_callback(self._on_set_parameters)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_clock = self.create_publisher(Clock, '/clock', reliable)
        self.pub_odom = self.create_publisher(Odometry, 'odom', reliable)
        self.pub_obstacles = self.create_publisher(MarkerArray, 'obstacles', reliable)
        self.pub_current = self.create_publisher(TwistStamped, 'current', reliable)
        # latched: a guidance_node (re)started with goal_durability transient_local gets it
        self.pub_goal = self.create_publisher(PoseStamped, 'goal_pose', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.pub_truth = self.create_publisher(MarkerArray, 'sim/truth', reliable)
        self.pub_scan = (self.create_publisher(LaserScan, 'sonar/scan', reliable)
                         if self.scan is not None else None)
        self.create_subscription(Float64, 'guidance/course', self._on_course, reliable)
        self.create_subscription(Float64, 'guidance/turn_rate', self._on_turn_rate, reliable)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                 reliable)
        self.get_logger().info(
            f'sim_vehicle: scenario {self.scenario.name}, {len(self.scenario.obstacles)} '
            f'obstacles, real-time factor {self.rtf:g}, sonar frame {p["obstacles_frame"]}')

    @staticmethod
    def _load_scenario(p: Dict[str, Any]) -> Scenario:
        """Check the start parameters and load the scenario; raise ConfigError."""
        if not p['scenario']:
            raise ConfigError('parameter scenario is required (a scenario YAML file)')
        try:
            scenario = load_scenario(p['scenario'])
        except ScenarioError as exc:
            raise ConfigError(str(exc)) from None
        if p['obstacles_frame'] not in ('world', 'body'):
            raise ConfigError(f"obstacles_frame must be 'world' or 'body', "
                              f"got {p['obstacles_frame']!r}")
        if not p['world_frame'].strip('/') or p['world_frame'] == p['base_frame']:
            raise ConfigError('world_frame and base_frame must be non-empty and differ')
        return scenario

    @property
    def t_s(self) -> float:
        """Return the simulated time [s]."""
        return self.sim.t_s

    @property
    def k(self) -> int:
        """Return the number of simulation steps done."""
        return self.sim.k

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
            if values.get(diagnostics.METHOD):
                self.method_seen = values[diagnostics.METHOD]
            raw = values.get(diagnostics.COMPUTE_TIME_US)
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
        self.pub_goal.publish(messages.goal_msg(self.scenario.goal, self.t_s,
                                                self.p['world_frame']))

    def _deliver_odom(self, msg: Odometry, t_s: float) -> None:
        self.pub_odom.publish(msg)

    @staticmethod
    def _deliver_sonar(item: Any, t_s: float) -> None:
        publisher, msg = item               # obstacles and scans share the sonar link
        publisher.publish(msg)

    def _send_sonar(self, publisher: Any, msg: Any) -> None:
        """Publish a sonar message now, or hand it to the faulty sonar link."""
        if self.faults is None:
            publisher.publish(msg)
        else:
            self.faults.sonar.send(self.t_s, (publisher, msg))

    def _publish_odom(self) -> None:
        msg = messages.odometry_msg(self.sim.vehicle.state, self.t_s, self.p['world_frame'],
                                    self.p['base_frame'])
        if self.faults is None:
            self.pub_odom.publish(msg)
        else:
            self.faults.odom.send(self.t_s, msg)

    def _publish_current(self) -> None:
        self.pub_current.publish(messages.current_msg(self.sim.current(), self.t_s,
                                                      self.p['world_frame']))

    def _publish_sonar(self) -> None:
        dets = self.sim.ping(self.p['obstacles_frame'])
        frame_ids = {'world': self.p['world_frame'], 'body': self.p['base_frame']}
        self._send_sonar(self.pub_obstacles, MarkerArray(markers=[
            messages.marker_from_fields(marker_fields(d, frame_ids[d.frame])) for d in dets]))

    def _publish_scans(self) -> None:
        st = self.sim.vehicle.state
        self.scan.push_pose(self.t_s, st.x_m, st.y_m, st.yaw_rad)
        if self.scan.due(self.t_s):
            for fields in self.scan.scans(self.t_s, self.sim.world.obstacle_specs_at):
                self._send_sonar(self.pub_scan, laser_scan_msg(fields, self.p['sonar_frame']))

    def _publish_truth(self) -> None:
        self.pub_truth.publish(MarkerArray(markers=[
            messages.marker_from_fields(truth_marker_fields(o, self.t_s, self.p['world_frame']))
            for o in self.sim.obstacles()]))

    # -- the simulation step ------------------------------------------------------------------

    def _record(self) -> None:
        collision = self.sim.record()
        if collision is not None:
            self.get_logger().warn(f'collision with obstacle {collision.obstacle_id} at t = '
                                   f'{collision.t_s:.1f} s (clearance '
                                   f'{collision.clearance_m:.2f} m)')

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
        if self.scan is not None:
            self._publish_scans()
        if self.output != 'scan' and self.sim.sonar_due():
            self._publish_sonar()
        if self.faults is not None:
            self.faults.deliver(self.t_s)     # what the faulty links deliver by now

    def step(self) -> None:
        """Advance the simulation by one step, detect collisions and the end of the run."""
        if self.done:
            return
        if self.k == 0:
            self._record()
        course = self.course_rad if self.course_rad is not None else \
            self.sim.vehicle.state.yaw_rad
        fresh = self.t_s - self.setpoint_t_s <= float(self.p['setpoint_timeout'])
        self.sim.advance(course, self.turn_rate_radps if fresh else 0.0)
        self._record()
        if self.sim.finished():
            self.finish()
            return
        self.publish_all()

    def finish(self) -> None:
        """Compute the summary row, write it (if ``summary`` is set) and mark the run done."""
        self.publish_clock()
        method = self.method_seen or self.p['method']
        row = self.sim.result_row(method, turn_rate_setpoints_radps=self.turn_rate_log,
                                  step_us=self.compute_us)
        row['steps'] = len(self.turn_rate_log)
        row['wall_time_s'] = time.monotonic() - self.wall_start
        row['real_time_factor'] = self.rtf
        collision = self.sim.collision
        row['collision_time'] = collision.t_s if collision is not None else None
        row['sync_waits'] = self.sync_waits
        if self.faults is not None:
            row['fault_counts'] = dict(self.faults.counts())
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


def _spin(node: SimVehicleNode) -> int:
    executor = EventsExecutor()
    executor.add_node(node)
    run(node, executor)
    return 0 if node.done else 1          # 1: interrupted before the end of the run


FAILURES = ((OSError, 2, lambda exc: f'cannot write the summary: {exc}'),)
"""Exceptions -> exit status and the line printed after ``sim_vehicle: ``."""


def main(args: Optional[List[str]] = None) -> int:
    """Run sim_vehicle until the end of the scenario; return the exit code."""
    return node_params.node_main('sim_vehicle', USAGE, PARAMETERS, args, SimVehicleNode, _spin,
                                 interrupted=1, failures=FAILURES)


if __name__ == '__main__':
    sys.exit(main())
