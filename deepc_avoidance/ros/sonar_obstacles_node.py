"""
sonar_obstacles: raw sonar returns (LaserScan / PointCloud2) -> tracked obstacle list.

A thin managed (lifecycle) shell around ``perception.pipeline.SonarPerception``: subscriptions
feed the scans, clouds and odometry into the core; after every processed scan (and at least
every ``publish_period`` without one) the confirmed tracks are published on ``obstacles`` in the
guidance_node format (CYLINDER, ns ``sonar``, stable ids, scale = 2 x extents, lifetime 0, DELETE
when dropped), the returns, clusters and tentative tracks on ``sonar/markers``, and the health
on ``/diagnostics``. Topics, QoS, parameters and lifecycle are those of INTERFACE.md.

Lifecycle: ``autostart`` (default true) configures and activates at start. Unconfigured: no
subscriptions. Inactive: inputs are taken (tracks stay current), nothing but diagnostics is
published, diagnostics say ``inactive``. Cleanup forgets every track and the odometry.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Dict, List, Optional, Tuple

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import LaserScan, PointCloud2
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from . import messages, node_params
from ..adapters import odom_from_msg, Rejected
from ..params import SONAR_OBSTACLES as PARAMETERS
from ..perception.pipeline import CycleResult, PerceptionParams, SONAR_NS, SonarPerception
from ..perception.returns import Mount


MAX_DRAWN_POINTS = 5000
"""Returns drawn per sonar/markers message."""


class ConfigError(Exception):
    """A parameter set the node cannot start with (one-line message)."""


def perception_params(values: Dict[str, Any]) -> PerceptionParams:
    """Build the core's parameters from the node's parameter values (by name)."""
    return PerceptionParams(
        min_range_m=float(values['min_range']), max_range_m=float(values['max_range']),
        min_intensity=float(values['min_intensity']),
        cluster_distance_m=float(values['cluster_distance']),
        min_cluster_points=int(values['min_cluster_points']),
        confirm_hits=int(values['confirm_hits']), confirm_window=int(values['confirm_window']),
        track_memory_s=float(values['track_memory']),
        max_obstacle_speed_mps=float(values['max_obstacle_speed']),
        min_obstacle_radius_m=float(values['min_obstacle_radius']),
        mount=Mount(float(values['mount_x']), float(values['mount_y']),
                    float(values['mount_yaw'])),
        world_frame=str(values['world_frame']), base_frame=str(values['base_frame']),
        sonar_frame=str(values['sonar_frame']), odom_timeout_s=float(values['odom_timeout']),
        max_beams=int(values['max_beams']), max_points=int(values['max_points']),
        exact_ellipse=bool(values['exact_ellipse']))


def _color(r: float, g: float, b: float, a: float) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def obstacle_markers(perception: SonarPerception, world_frame: str) -> MarkerArray:
    """Return the ``obstacles`` MarkerArray: DELETE of dropped tracks, ADD of every live one."""
    out = MarkerArray()
    for update in perception.marker_updates():
        m = Marker()
        m.header.frame_id = world_frame
        m.header.stamp = messages.time_from_s(update.stamp_s)
        m.ns = SONAR_NS
        m.id = int(update.key.split('/')[-1])
        m.type = Marker.CYLINDER
        if update.action == 'delete':
            m.action = Marker.DELETE
            out.markers.append(m)
            continue
        if not _finite(update.x_m, update.y_m, update.yaw_rad, update.a_m, update.b_m):
            continue
        m.action = Marker.ADD
        m.pose.position.x, m.pose.position.y = float(update.x_m), float(update.y_m)
        m.pose.orientation.z = math.sin(0.5 * update.yaw_rad)
        m.pose.orientation.w = math.cos(0.5 * update.yaw_rad)
        m.scale.x, m.scale.y, m.scale.z = 2.0 * update.a_m, 2.0 * update.b_m, 2.0
        m.color = _color(1.0, 0.3, 0.1, 0.8)
        m.lifetime = Duration(sec=0, nanosec=0)
        out.markers.append(m)
    return out


def debug_markers(perception: SonarPerception, result: Optional[CycleResult],
                  world_frame: str, stamp: Any) -> MarkerArray:
    """Return ``sonar/markers``: returns used (POINTS), clusters, tentative tracks."""
    out = MarkerArray()
    clear = Marker()
    clear.header.frame_id = world_frame
    clear.header.stamp = stamp
    clear.action = Marker.DELETEALL
    out.markers.append(clear)

    def base(ns: str, marker_id: int, marker_type: int) -> Marker:
        m = Marker()
        m.header.frame_id = world_frame
        m.header.stamp = stamp
        m.ns, m.id, m.type, m.action = ns, marker_id, marker_type, Marker.ADD
        m.pose.orientation.w = 1.0
        return m

    if result is not None and result.returns is not None and len(result.returns.xy):
        points = base('sonar_returns', 0, Marker.POINTS)
        points.scale.x = points.scale.y = 0.5
        points.color = _color(0.2, 0.9, 1.0, 1.0)
        for x, y in result.returns.xy[:MAX_DRAWN_POINTS].tolist():
            if _finite(x, y):
                points.points.append(Point(x=x, y=y, z=0.0))
        out.markers.append(points)
    if result is not None:
        for i, shape in enumerate(result.clusters):
            strip = base('sonar_clusters', i, Marker.LINE_STRIP)
            strip.scale.x = 0.2
            strip.color = _color(1.0, 1.0, 0.0, 0.9)
            if not _finite(shape.x_m, shape.y_m, shape.a_m, shape.b_m, shape.yaw_rad):
                continue
            strip.points = messages.ellipse_points(shape.x_m, shape.y_m, shape.a_m, shape.b_m,
                                                   shape.yaw_rad)
            out.markers.append(strip)
    for report in perception.tentative():
        if not _finite(report.x_m, report.y_m, report.a_m, report.b_m, report.yaw_rad):
            continue
        m = base('sonar_tentative', report.track_id, Marker.CYLINDER)
        m.pose.position.x, m.pose.position.y = report.x_m, report.y_m
        m.pose.orientation.z = math.sin(0.5 * report.yaw_rad)
        m.pose.orientation.w = math.cos(0.5 * report.yaw_rad)
        m.scale.x, m.scale.y, m.scale.z = 2.0 * report.a_m, 2.0 * report.b_m, 0.5
        m.color = _color(0.6, 0.6, 0.6, 0.4)
        out.markers.append(m)
    return out


class SonarObstaclesNode(LifecycleNode):
    """The sonar_obstacles managed node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        """
        Declare the parameters and the diagnostics; configure/activate when ``autostart``.

        :raises ConfigError: when the start parameters are invalid.
        """
        super().__init__('sonar_obstacles', **kwargs)
        for param in PARAMETERS:
            name = param.name
            try:
                self.declare_parameter(name, param.default, node_params.descriptor(param))
            except (InvalidParameterTypeException, InvalidParameterValueException,
                    ParameterException) as exc:
                raise ConfigError(f'parameter {name}: {_one_line(exc)}') from None
        params = perception_params(self._values())
        problems = params.problems()
        if problems:
            raise ConfigError('invalid parameters: ' + '; '.join(problems))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self.perception: Optional[SonarPerception] = None
        self._active = False
        self._sub_handles: List[Any] = []
        self._pub_handles: List[Any] = []
        self._timer_handles: List[Any] = []
        self._last_publish_s: Optional[float] = None
        self._last_now_s: Optional[float] = None
        self._sensor_clock: Optional[Tuple[float, float]] = None   # (scan stamp, node time)
        self._rejected_total = 0
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', reliable)
        self._diag_timer = self.create_timer(
            float(self.get_parameter('diagnostics_period').value), self._publish_diagnostics)
        if bool(self.get_parameter('autostart').value):
            self.trigger_configure()
            self.trigger_activate()

    # -- parameters -------------------------------------------------------------------------

    def _values(self, overrides: Optional[List[Parameter]] = None) -> Dict[str, Any]:
        return node_params.parameter_values(self, (p.name for p in PARAMETERS), overrides)

    def _on_set_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        """Refuse an update that breaks a cross-parameter rule (old values kept)."""
        try:
            problems = perception_params(self._values(parameters)).problems()
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=_one_line(exc))
        if problems:
            return SetParametersResult(successful=False, reason='; '.join(problems))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, parameters: List[Parameter]) -> None:
        names = {p.name for p in parameters} & {q.name for q in PARAMETERS}
        if not names:
            return
        if self.perception is not None:
            self.perception.set_params(perception_params(self._values()))
        self.get_logger().info('parameters updated: ' + ', '.join(sorted(names)))

    # -- lifecycle --------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the core, the subscriptions (inputs are taken from now on) and publishers."""
        self.perception = SonarPerception(perception_params(self._values()),
                                          clock=time.perf_counter)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._sub_handles = [
            self.create_subscription(LaserScan, 'sonar/scan', self._on_scan,
                                     qos_profile_sensor_data),
            self.create_subscription(PointCloud2, 'sonar/points', self._on_cloud,
                                     qos_profile_sensor_data),
            self.create_subscription(Odometry, 'odom', self._on_odom, qos_profile_sensor_data),
        ]
        self.pub_obstacles = self.create_publisher(MarkerArray, 'obstacles', reliable)
        self.pub_markers = self.create_publisher(MarkerArray, 'sonar/markers', reliable)
        self._pub_handles = [self.pub_obstacles, self.pub_markers]
        period = float(self.get_parameter('publish_period').value)
        self._timer_handles = [self.create_timer(period, self._on_timer)]
        self.get_logger().info('configured')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start publishing (the next list is built from the current tracks)."""
        self._active = True
        self._last_publish_s = None
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop publishing; inputs are still taken."""
        self._active = False
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Forget every track and the odometry; drop subscriptions and publishers."""
        self._teardown()
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything."""
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _teardown(self) -> None:
        self._active = False
        for sub in self._sub_handles:
            self.destroy_subscription(sub)
        for pub in self._pub_handles:
            self.destroy_publisher(pub)
        for timer in self._timer_handles:
            self.destroy_timer(timer)
        self._sub_handles, self._pub_handles, self._timer_handles = [], [], []
        if self.perception is not None:
            self.perception.reset()
        self.perception = None
        self._sensor_clock = None

    # -- inputs -----------------------------------------------------------------------------

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _check_clock(self) -> float:
        """Return the node clock; a clock that jumped backwards forgets the tracks."""
        now_s = self._now_s()
        if self._last_now_s is not None and now_s < self._last_now_s - 1.0 and self.perception:
            self.get_logger().warn('time jumped backwards: tracks forgotten')
            self.perception.reset()
            self.perception.counters['time_jumps'] += 1
            self._sensor_clock = None
        self._last_now_s = now_s
        return now_s

    def _on_odom(self, msg: Odometry) -> None:
        if self.perception is None:
            return
        p = self.perception.params
        try:
            self.perception.on_odom(odom_from_msg(msg, p.world_frame, p.base_frame))
        except Rejected as exc:
            self.perception.reject(f'odom_{exc.reason}')
        self._after_input('odom')

    def _on_scan(self, msg: LaserScan) -> None:
        if self.perception is None:
            return
        self._check_clock()
        result = self._guard(self.perception.on_scan_msg, msg)
        self._after_input('sonar/scan')
        if result is not None:
            self._sensor_clock = (result.stamp_s, self._now_s())
            self._guard(self._publish, result)

    def _on_cloud(self, msg: PointCloud2) -> None:
        if self.perception is None:
            return
        self._check_clock()
        result = self._guard(self.perception.on_cloud_msg, msg)
        self._after_input('sonar/points')
        if result is not None:
            self._sensor_clock = (result.stamp_s, self._now_s())
            self._guard(self._publish, result)

    def _guard(self, handler: Any, msg: Any) -> Optional[CycleResult]:
        """Run a core handler; an unexpected error is counted, never raised into the executor."""
        try:
            return handler(msg)
        except Exception as exc:       # noqa: B902 - the node must survive any message
            if self.perception is not None:
                self.perception.reject('internal_error')
            self.get_logger().error(f'{getattr(handler, "__name__", "handler")} failed: '
                                    f'{_one_line(exc)}', throttle_duration_sec=5.0)
            return None

    def _after_input(self, what: str) -> None:
        total = sum(self.perception.rejected.values())
        if total != self._rejected_total:
            self._rejected_total = total
            reasons = ', '.join(f'{k} {v}' for k, v in sorted(self.perception.rejected.items()))
            self.get_logger().warn(f'rejected input ({what}); totals: {reasons}',
                                   throttle_duration_sec=5.0)

    # -- outputs ----------------------------------------------------------------------------

    def _on_timer(self) -> None:
        if self.perception is None:
            return
        now_s = self._check_clock()
        period = float(self.get_parameter('publish_period').value)
        if self._last_publish_s is not None and 0.0 <= now_s - self._last_publish_s < period:
            return
        if self._sensor_clock is not None:
            # the tracks' times are sensor stamps: expire on the latest scan stamp advanced by
            # the node time elapsed since (robust to an offset between the two clocks)
            stamp_s, node_s = self._sensor_clock
            self.perception.expire(stamp_s + max(0.0, now_s - node_s))
        self._guard(self._publish, None)

    def _publish(self, result: Optional[CycleResult]) -> None:
        if not self._active or self.perception is None:
            return
        self._last_publish_s = self._now_s()
        world = self.perception.params.world_frame
        self.pub_obstacles.publish(obstacle_markers(self.perception, world))
        if result is not None:
            self.pub_markers.publish(debug_markers(self.perception, result, world,
                                                   messages.time_from_s(result.stamp_s)))

    def _publish_diagnostics(self) -> None:
        now_s = self._now_s()
        state = 'active' if self._active else ('inactive' if self.perception else
                                               'unconfigured')
        values: Dict[str, str] = {'state': state}
        level, message = 0, state
        if self.perception is not None:
            values.update(self.perception.diagnostics())
            if self._active:
                message = (f'{values["confirmed tracks"]} confirmed, '
                           f'{values["tentative tracks"]} tentative tracks')
                if self.perception.counters['scans'] == 0:
                    level, message = 1, 'no scan processed yet'
        else:
            level = 1
        if not self._active:
            level, message = 1, state
        self.pub_diagnostics.publish(messages.diagnostic_array(
            level, message, values, messages.time_from_s(now_s),
            name=f'{self.get_name()}: sonar obstacles',
            hardware_id=self.get_fully_qualified_name()))


def _one_line(exc: BaseException) -> str:
    text = ' '.join(str(exc).split())
    return text or type(exc).__name__


USAGE = """usage: sonar_obstacles [-h] [--ros-args -p NAME:=VALUE ... --params-file FILE ...]

Raw sonar returns -> tracked obstacle list (managed node).
Subscribes sonar/scan (LaserScan), sonar/points (PointCloud2), odom (SensorDataQoS); publishes
obstacles (MarkerArray: CYLINDER, ns sonar), sonar/markers and /diagnostics.

parameters (ROS parameters, --ros-args -p NAME:=VALUE):
"""


def main(args: Optional[List[str]] = None) -> int:
    """Run sonar_obstacles until shutdown; return the exit code."""
    if node_params.wants_help(list(sys.argv if args is None else args)):
        print(node_params.usage(USAGE, PARAMETERS))
        return 0
    rclpy.init(args=args)
    node: Optional[SonarObstaclesNode] = None
    code = 0
    try:
        node = SonarObstaclesNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        print(f'sonar_obstacles: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
