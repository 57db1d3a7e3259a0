"""
guidance_node's ``goal_durability`` over real DDS: a restarted node gets a latched goal back.

A transient_local subscriber receives the last sample a transient_local publisher kept; a
volatile one (the default) gets only what is published after it matched.
"""

import signal
import subprocess
import time

from dds_domain import claim_domain
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import goal_msg, odom_msg
from std_msgs.msg import Float64
from test_guidance_node import find_executable, node_env

DOMAIN = claim_domain()      # held for the life of the test process (dds_domain)

pytestmark = pytest.mark.integration


class Mission:
    """A test node: a latched (transient_local) goal published once, odometry at 20 Hz."""

    def __init__(self, latched: bool = True) -> None:
        """Publish the goal once, before any guidance_node runs (``latched`` False: volatile)."""
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = rclpy.create_node('mission_test', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        durable = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_goal = self.node.create_publisher(PoseStamped, 'goal_pose',
                                                   durable if latched else reliable)
        self.latched = latched
        self.pub_odom = self.node.create_publisher(Odometry, 'odom', reliable)
        self.course = []
        self.node.create_subscription(Float64, 'guidance/course',
                                      lambda m: self.course.append(m.data), reliable)
        self.pub_goal.publish(goal_msg(time.time(), 300.0, 400.0))

    def spin(self, duration_s: float, until=None) -> bool:
        """Publish odometry at 20 Hz for ``duration_s``; True as soon as ``until()``."""
        end = time.monotonic() + duration_s
        next_pub = 0.0
        while time.monotonic() < end:
            if time.monotonic() >= next_pub:
                next_pub = time.monotonic() + 0.05
                self.pub_odom.publish(odom_msg(time.time(), 0.0, 0.0, 0.0, 2.0))
                if not self.latched:            # a volatile goal must be sent again and again
                    self.pub_goal.publish(goal_msg(time.time(), 300.0, 400.0))
            self.executor.spin_once(timeout_sec=0.02)
            if until is not None and until():
                return True
        return until is None

    def close(self) -> None:
        """Destroy the node and its context."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def start_guidance(*params: str) -> subprocess.Popen:
    """Start the installed guidance_node with ``-p`` parameters on the test domain."""
    exe = find_executable()
    args = [str(exe), '--ros-args', '--log-level', 'warn']
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(args, env=node_env(exe, DOMAIN), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def stop(proc: subprocess.Popen) -> str:
    """SIGINT the node, wait; return its output."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out or ''


def test_transient_local_node_started_after_a_latched_goal_gets_it_and_steers():
    mission = Mission()
    try:
        mission.spin(1.0)                     # the goal is out, nobody has it yet
        proc = start_guidance('goal_durability:=transient_local')
        try:
            got = mission.spin(30.0, until=lambda: len(mission.course) >= 5)
        finally:
            out = stop(proc)
        assert got, 'no setpoint from the latched goal: ' + out[-1000:]
        # Second start, volatile (the default): the latched goal is not replayed to it.
        mission.course.clear()
        proc = start_guidance()
        try:
            mission.spin(8.0)
        finally:
            out = stop(proc)
        assert mission.course == [], 'a volatile goal_pose subscription got a goal'
    finally:
        mission.close()


def test_transient_local_node_still_hears_a_volatile_goal_publisher():
    # (DDS never matches a volatile publisher with a transient_local subscription alone)
    mission = Mission(latched=False)
    try:
        proc = start_guidance('goal_durability:=transient_local')
        try:
            got = mission.spin(30.0, until=lambda: len(mission.course) >= 5)
        finally:
            out = stop(proc)
        assert got, 'no setpoint from a volatile goal publisher: ' + out[-1000:]
    finally:
        mission.close()


def test_unknown_goal_durability_is_refused_with_one_line():
    exe = find_executable()
    done = subprocess.run([str(exe), '--ros-args', '-p', 'goal_durability:=sometimes'],
                          env=node_env(exe, DOMAIN), capture_output=True, text=True, timeout=30)
    assert done.returncode == 2
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and 'goal_durability must be one of' in lines[0], done.stderr
