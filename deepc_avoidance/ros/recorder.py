"""
In-process recorder of the contract topics (rclpy), for ``closed_loop``.

Subscribes every topic of INTERFACE.md with ``raw=True`` (the CDR bytes as they arrived, no
re-serialisation) and hands them to a writer with ``write_raw(topic, msgtype, data,
log_time_ns)`` (``deepc_avoidance.bag.BagWriter``: rosbag2 directory, MCAP storage). The log
time is the receive time on the node clock (sim time with ``use_sim_time``), as rosbag2 does.
It also keeps the vehicle path (from ``odom``) and the turn-rate setpoints for plots and the
progress line.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

CONTRACT_TOPICS: Tuple[Tuple[str, Any, str], ...] = (
    ('odom', Odometry, 'nav_msgs/msg/Odometry'),
    ('obstacles', MarkerArray, 'visualization_msgs/msg/MarkerArray'),
    ('current', TwistStamped, 'geometry_msgs/msg/TwistStamped'),
    ('goal_pose', PoseStamped, 'geometry_msgs/msg/PoseStamped'),
    ('guidance/course', Float64, 'std_msgs/msg/Float64'),
    ('guidance/turn_rate', Float64, 'std_msgs/msg/Float64'),
    ('guidance/gradient', Vector3Stamped, 'geometry_msgs/msg/Vector3Stamped'),
    ('guidance/cmd_vel', TwistStamped, 'geometry_msgs/msg/TwistStamped'),
    ('guidance/markers', MarkerArray, 'visualization_msgs/msg/MarkerArray'),
    ('/diagnostics', DiagnosticArray, 'diagnostic_msgs/msg/DiagnosticArray'),
    ('/clock', Clock, 'rosgraph_msgs/msg/Clock'),
    ('sim/truth', MarkerArray, 'visualization_msgs/msg/MarkerArray'),
    ('sonar/scan', LaserScan, 'sensor_msgs/msg/LaserScan'),
)
"""(relative or absolute topic name, rclpy message class, ROS 2 type name) of every topic."""


class ContractRecorder(Node):
    """
    Record the contract topics into a writer; keep path and turn-rate series.

    :ivar counts: messages received per topic.
    :ivar path_t_s, path_x_m, path_y_m: odometry stamps and positions.
    :ivar turn_rate_t_s, turn_rate_radps: receive time (sim) and value of guidance/turn_rate.
    :ivar errors: writer errors (the first few), recording continues without the bag.
    """

    def __init__(self, writer: Optional[Any], *, use_sim_time: bool = True,
                 name: str = 'closed_loop_recorder', **kwargs: Any) -> None:
        """
        Create the subscriptions.

        :param writer: object with ``write_raw(topic, msgtype, data, log_time_ns)``, or None
            (no bag; only the series are kept).
        :param use_sim_time: stamp with the /clock time.
        :param name: node name.
        :param kwargs: passed to ``rclpy.node.Node`` (e.g. ``context``).
        """
        super().__init__(name, parameter_overrides=[Parameter('use_sim_time',
                                                              value=use_sim_time)], **kwargs)
        self.writer = writer
        self.counts: Dict[str, int] = {}
        self.path_t_s: List[float] = []
        self.path_x_m: List[float] = []
        self.path_y_m: List[float] = []
        self.turn_rate_t_s: List[float] = []
        self.turn_rate_radps: List[float] = []
        self.errors: List[str] = []
        qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        for topic, cls, msgtype in CONTRACT_TOPICS:
            full = self.resolve_topic_name(topic)
            self.counts[full] = 0
            self.create_subscription(cls, topic, self._callback(full, cls, msgtype), qos,
                                     raw=True)

    def _callback(self, topic: str, cls: Any, msgtype: str) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            now_ns = max(0, self.get_clock().now().nanoseconds)
            self.counts[topic] += 1
            if self.writer is not None and not self.errors:
                try:
                    self.writer.write_raw(topic, msgtype, bytes(data), now_ns)
                except Exception as exc:  # noqa: B902 - keep running, report at the end
                    self.errors.append(f'{topic}: {exc}')
            if cls is Odometry:
                msg = deserialize_message(bytes(data), Odometry)
                p = msg.pose.pose.position
                if math.isfinite(p.x) and math.isfinite(p.y):
                    stamp = msg.header.stamp
                    self.path_t_s.append(stamp.sec + stamp.nanosec * 1e-9)
                    self.path_x_m.append(p.x)
                    self.path_y_m.append(p.y)
            elif topic.endswith('guidance/turn_rate'):
                value = deserialize_message(bytes(data), Float64).data
                if math.isfinite(value):
                    self.turn_rate_t_s.append(now_ns * 1e-9)
                    self.turn_rate_radps.append(value)
        return on_message

    def sees_guidance(self) -> bool:
        """Tell whether every guidance output topic has a publisher in this node's graph."""
        return all(self.count_publishers(t) > 0 for t in (
            'guidance/course', 'guidance/turn_rate', 'guidance/gradient', 'guidance/cmd_vel',
            'guidance/markers', '/diagnostics'))

    @property
    def total(self) -> int:
        """Return the number of messages received on all topics."""
        return sum(self.counts.values())


class RecordingSession:
    """
    An rclpy context of its own with a ``ContractRecorder`` and an executor (context manager).

    Example::

        with RecordingSession(writer) as rec:
            while running:
                rec.spin_once(0.05)
            print(rec.node.total)
    """

    def __init__(self, writer: Optional[Any], *, use_sim_time: bool = True,
                 events_executor: bool = True) -> None:
        """Initialise rclpy in a private context and create the recorder node."""
        self.context = Context()
        rclpy.init(context=self.context)
        try:
            self.node = ContractRecorder(writer, use_sim_time=use_sim_time,
                                         context=self.context)
            self.executor = (EventsExecutor(context=self.context) if events_executor
                             else SingleThreadedExecutor(context=self.context))
            self.executor.add_node(self.node)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise

    def spin_once(self, timeout_s: float) -> None:
        """Process at most one callback, waiting up to ``timeout_s`` wall seconds."""
        self.executor.spin_once(timeout_sec=timeout_s)

    def spin_for(self, duration_s: float) -> None:
        """Process callbacks for ``duration_s`` wall seconds."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> 'RecordingSession':
        """Return the open session."""
        return self

    def __exit__(self, *exc: Any) -> None:
        """Close the session."""
        self.close()
