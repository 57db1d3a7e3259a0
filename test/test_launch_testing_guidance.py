"""
launch_testing: guidance.launch.py in a namespace answers odometry and a goal with setpoints.

Collected by pytest (and so by ``colcon test``) through launch_testing's LaunchTestModule (see
``conftest.py``); also runnable alone with ``launch_test test/test_launch_testing_guidance.py``.
Without launch_testing the file has nothing to collect; ``test_ros2_tools.py`` then reports the
skip with its reason. Domain 83, discovery on localhost (set for the launched processes only).
"""

import math
import os
from pathlib import Path
import time
import unittest

from dds_domain import claim_domain
import pytest

try:
    from launch import LaunchDescription
    from launch.actions import IncludeLaunchDescription, SetEnvironmentVariable
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    import launch_testing
    import launch_testing.actions
    import launch_testing.asserts
except ImportError:                       # nothing to collect without launch_testing
    launch_testing = None

DOMAIN_ID = claim_domain()      # held for the life of the test process
NAMESPACE = 'lt_auv'
LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'guidance.launch.py'

if launch_testing is not None:
    @pytest.mark.launch_test
    @pytest.mark.integration
    def generate_test_description():
        """Launch guidance.launch.py in a namespace on its own domain, then run the tests."""
        return LaunchDescription([
            SetEnvironmentVariable('ROS_DOMAIN_ID', str(DOMAIN_ID)),
            SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),
            IncludeLaunchDescription(PythonLaunchDescriptionSource(str(LAUNCH_FILE)),
                                     launch_arguments={'namespace': NAMESPACE}.items()),
            launch_testing.actions.ReadyToTest(),
        ])

    class TestSetpointsFlow(unittest.TestCase):
        """While the launch runs: inputs under the namespace give setpoints under it."""

        def test_course_towards_the_goal(self):
            import rclpy
            from rclpy.context import Context
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            from ros_helpers import goal_msg, odom_msg
            from geometry_msgs.msg import PoseStamped
            from nav_msgs.msg import Odometry
            from std_msgs.msg import Float64

            old = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
            context = Context()
            rclpy.init(context=context, domain_id=DOMAIN_ID)
            try:
                node = rclpy.create_node('launch_testing_probe', context=context)
                executor = SingleThreadedExecutor(context=context)
                executor.add_node(node)
                reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
                pub_odom = node.create_publisher(Odometry, f'/{NAMESPACE}/odom', reliable)
                pub_goal = node.create_publisher(PoseStamped, f'/{NAMESPACE}/goal_pose',
                                                 reliable)
                courses = []
                node.create_subscription(Float64, f'/{NAMESPACE}/guidance/course',
                                         lambda m: courses.append(m.data), reliable)
                end = time.monotonic() + 40.0
                while not courses and time.monotonic() < end:
                    pub_odom.publish(odom_msg(time.time(), 0.0, 0.0, 0.0, 2.0))
                    pub_goal.publish(goal_msg(time.time(), 300.0, 400.0))
                    executor.spin_once(timeout_sec=0.1)
                self.assertTrue(courses, 'no guidance/course under the namespace')
                self.assertAlmostEqual(courses[-1], math.atan2(400.0, 300.0), places=9)
                executor.shutdown()
                node.destroy_node()
            finally:
                rclpy.shutdown(context=context)
                if old is None:
                    os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
                else:
                    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = old

    @launch_testing.post_shutdown_test()
    class TestShutdown(unittest.TestCase):
        """After the launch is shut down: guidance_node exited cleanly."""

        def test_exit_codes(self, proc_info):
            launch_testing.asserts.assertExitCodes(proc_info)
