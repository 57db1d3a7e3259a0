"""
The two helper processes of ``node_load``: the load publisher and the bare rclpy node.

``python -m deepc_avoidance.ros.load_nodes publisher --layout L --namespaces NS ...`` publishes
the load of ``deepc_avoidance.evaluation.node_load`` (odometry 20 Hz, 50 obstacles as one
MarkerArray at 2 Hz, goal and current at 1 Hz) into each namespace, with the QoS of the
guidance_node contract (sensor inputs best-effort, goal reliable).

``python -m deepc_avoidance.ros.load_nodes bare [--executor E] [--ros-args -r __ns:=/NS]`` is
the floor: a plain rclpy node with guidance_node's subscriptions and publications (same topics,
types, QoS and rates: four setpoints at 10 Hz stamped with the latest odometry stamp,
``/diagnostics`` at 1 Hz with as many key/values, ``guidance/markers`` at 2 Hz while it has
subscribers) and no computation: prebuilt messages, only the stamps change. ``--executor``
spins it in the same executor as guidance_node (``ros/executors.py``), like for like.
"""

from __future__ import annotations

import argparse
import math
import struct
import sys
import time
from typing import Any, List, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker, MarkerArray

from .executors import make_executor
from ..evaluation import node_load as L
from ..params import EXECUTORS

DIAGNOSTIC_VALUES = 25
"""Key/values of the bare node's diagnostics (about as many as guidance_node's)."""


def _stamp(t_s: float) -> Time:
    sec = int(math.floor(t_s))
    return Time(sec=sec, nanosec=min(999_999_999, int((t_s - sec) * 1e9)))


class LoadPublisher(Node):
    """Publishes the load into each namespace (wall-clock stamps)."""

    def __init__(self, layout: str, namespaces: List[str]) -> None:
        """Create the publishers and the timers of the load for ``layout``."""
        super().__init__('node_load_publisher')
        self.layout = layout
        self.start_s = time.monotonic()
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = []
        for ns in namespaces:
            prefix = ns.rstrip('/') + '/'
            self.pubs.append({
                'odom': self.create_publisher(Odometry, prefix + 'odom',
                                              qos_profile_sensor_data),
                'obstacles': self.create_publisher(MarkerArray, prefix + 'obstacles',
                                                   qos_profile_sensor_data),
                'current': self.create_publisher(TwistStamped, prefix + 'current',
                                                 qos_profile_sensor_data),
                'goal_pose': self.create_publisher(PoseStamped, prefix + 'goal_pose', reliable),
            })
        self.create_timer(1.0 / L.ODOM_HZ, self._odom)
        self.create_timer(1.0 / L.OBSTACLES_HZ, self._obstacles)
        self.create_timer(1.0 / L.CURRENT_HZ, self._current)
        self.create_timer(1.0 / L.GOAL_HZ, self._goal)

    def _now(self) -> Time:
        return self.get_clock().now().to_msg()

    def _publish(self, topic: str, msg: Any) -> None:
        for pubs in self.pubs:
            pubs[topic].publish(msg)

    def _odom(self) -> None:
        x, y, yaw = L.vehicle_pose(time.monotonic() - self.start_s, self.layout)
        msg = Odometry()
        msg.header.stamp = self._now()
        msg.header.frame_id = 'map'
        msg.child_frame_id = 'base_link'
        msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
        msg.pose.pose.orientation.z = math.sin(0.5 * yaw)
        msg.pose.pose.orientation.w = math.cos(0.5 * yaw)
        msg.twist.twist.linear.x = L.SPEED_MPS
        self._publish('odom', msg)

    def _obstacles(self) -> None:
        stamp = self._now()
        out = MarkerArray()
        for i, (x, y) in enumerate(L.obstacle_positions(self.layout)):
            m = Marker()
            m.header.stamp = stamp
            m.header.frame_id = 'map'
            m.ns, m.id = 'load', i
            m.type, m.action = Marker.CYLINDER, Marker.ADD
            m.pose.position.x, m.pose.position.y = x, y
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = L.OBSTACLE_DIAMETER_M
            m.scale.z = 1.0
            out.markers.append(m)
        self._publish('obstacles', out)

    def _current(self) -> None:
        msg = TwistStamped()
        msg.header.stamp = self._now()
        msg.header.frame_id = 'map'
        msg.twist.linear.x, msg.twist.linear.y = L.CURRENT_XY_MPS
        self._publish('current', msg)

    def _goal(self) -> None:
        msg = PoseStamped()
        msg.header.stamp = self._now()
        msg.header.frame_id = 'map'
        msg.pose.position.x, msg.pose.position.y = L.GOAL_XY_M
        msg.pose.orientation.w = 1.0
        self._publish('goal_pose', msg)


class _BareIO:
    """guidance_node's I/O without its computation (the rclpy floor), on any node class."""

    def _setup(self, raw: bool = False) -> None:
        """
        Create guidance_node's subscriptions, publishers and timers.

        ``raw``: odometry and obstacles are taken as serialized bytes, as guidance_node takes
        them, and nothing of them is decoded but the odometry stamp (the floor of a node that
        decodes nothing).
        """
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._odom_stamp = Time()
        self.create_subscription(Odometry, 'odom', self._on_odom_raw if raw else self._on_odom,
                                 qos_profile_sensor_data, raw=raw)
        self.create_subscription(MarkerArray, 'obstacles', self._on_any, qos_profile_sensor_data,
                                 raw=raw)
        self.create_subscription(TwistStamped, 'current', self._on_any, qos_profile_sensor_data)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_any, reliable)
        self.pub_course = self.create_publisher(Float64, 'guidance/course', reliable)
        self.pub_turn_rate = self.create_publisher(Float64, 'guidance/turn_rate', reliable)
        self.pub_gradient = self.create_publisher(Vector3Stamped, 'guidance/gradient', reliable)
        self.pub_cmd_vel = self.create_publisher(TwistStamped, 'guidance/cmd_vel', reliable)
        self.pub_markers = self.create_publisher(MarkerArray, 'guidance/markers', reliable)
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', reliable)
        self.course = Float64(data=0.0)
        self.turn_rate = Float64(data=0.0)
        self.gradient = Vector3Stamped()
        self.gradient.header.frame_id = 'map'
        self.gradient.vector.x = 1.0
        self.cmd_vel = TwistStamped()
        self.cmd_vel.header.frame_id = 'base_link'
        self.cmd_vel.twist.linear.x = L.SPEED_MPS
        self.markers = MarkerArray()
        arrow = Marker()
        arrow.header.frame_id = 'map'
        arrow.ns, arrow.type = 'gradient', Marker.ARROW
        self.markers.markers.append(arrow)
        status = DiagnosticStatus(name='bare_node: guidance', message='ok',
                                  hardware_id=self.get_fully_qualified_name())
        status.values = [KeyValue(key=f'key {i}', value='0') for i in range(DIAGNOSTIC_VALUES)]
        self.diagnostics = DiagnosticArray(status=[status])
        self.create_timer(0.1, self._on_timer)
        self.create_timer(0.5, self._on_markers)
        self.create_timer(1.0, self._on_diagnostics)

    def _on_odom(self, msg: Odometry) -> None:
        self._odom_stamp = msg.header.stamp

    def _on_odom_raw(self, raw: bytes) -> None:
        if len(raw) >= 12:                  # the encapsulation header, then the stamp
            sec, nanosec = struct.unpack_from('<iI', raw, 4)
            self._odom_stamp = Time(sec=sec, nanosec=nanosec)

    def _on_any(self, msg: Any) -> None:
        pass

    def _on_timer(self) -> None:
        self.gradient.header.stamp = self._odom_stamp
        self.cmd_vel.header.stamp = self._odom_stamp
        self.pub_course.publish(self.course)
        self.pub_turn_rate.publish(self.turn_rate)
        self.pub_gradient.publish(self.gradient)
        self.pub_cmd_vel.publish(self.cmd_vel)

    def _on_markers(self) -> None:
        if self.pub_markers.get_subscription_count() > 0:
            self.markers.markers[0].header.stamp = self.get_clock().now().to_msg()
            self.pub_markers.publish(self.markers)

    def _on_diagnostics(self) -> None:
        self.diagnostics.header.stamp = self.get_clock().now().to_msg()
        self.pub_diagnostics.publish(self.diagnostics)


class BareNode(_BareIO, Node):
    """The bare node: a plain rclpy Node."""

    def __init__(self, raw: bool = False) -> None:
        """Create the node and guidance_node's I/O."""
        Node.__init__(self, 'bare_node')
        self._setup(raw)


class BareLifecycleNode(_BareIO, LifecycleNode):
    """The bare node as an (unconfigured) rclpy LifecycleNode: the lifecycle services too."""

    def __init__(self, raw: bool = False) -> None:
        """Create the node, its lifecycle services and guidance_node's I/O."""
        LifecycleNode.__init__(self, 'bare_node')
        self._setup(raw)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the helper processes."""
    p = argparse.ArgumentParser(prog='load_nodes', description=(
        'Helper processes of node_load: the load publisher and the bare rclpy node.'))
    sub = p.add_subparsers(dest='role', required=True)
    pub = sub.add_parser('publisher', help='publish the load into each namespace')
    pub.add_argument('--layout', choices=L.LAYOUTS, required=True)
    pub.add_argument('--namespaces', nargs='+', required=True, metavar='NS')
    bare = sub.add_parser('bare', help='the bare rclpy node (guidance_node I/O, no computation)')
    bare.add_argument('--lifecycle', action='store_true',
                      help='an rclpy LifecycleNode (with its services) instead of a plain Node')
    bare.add_argument('--raw', action='store_true',
                      help='take odom and obstacles as serialized bytes and decode nothing '
                           '(guidance_node takes them as bytes and reads them with wire.py)')
    bare.add_argument('--executor', choices=EXECUTORS, default='single_threaded',
                      help="the executor it spins in, as guidance_node's executor parameter "
                           '(default: single_threaded)')
    return p


def main(argv: Optional[List[str]] = None) -> int:
    """Run one helper process until SIGINT; return the exit status."""
    argv = list(sys.argv if argv is None else argv)
    user = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    args = build_parser().parse_args(user)
    rclpy.init(args=argv)
    node: Any = None
    try:
        if args.role == 'publisher':
            node = LoadPublisher(args.layout, args.namespaces)
            executor = SingleThreadedExecutor()
        else:
            node = (BareLifecycleNode if args.lifecycle else BareNode)(args.raw)
            executor = make_executor(args.executor)
        executor.add_node(node)
        # spin_once in a loop, as guidance_node spins (rclpy's EventsExecutor.spin() in Jazzy
        # blocks in C++ without dispatching timers or signals; spin_once dispatches them)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
