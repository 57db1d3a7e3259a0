"""
Launch guidance_node with a parameters file, in a namespace, optionally on sim time.

``autostart:=false`` leaves the managed node unconfigured for a lifecycle manager.

Usage (full ROS 2 install)::

    ros2 launch deepc_avoidance guidance.launch.py namespace:=auv1 use_sim_time:=true \
        params_file:=/path/to/guidance.yaml
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    """Return the launch description of guidance_node."""
    default_params = PathJoinSubstitution(
        [FindPackageShare('deepc_avoidance'), 'config', 'guidance.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='guidance_node parameters file (YAML)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node and its relative topics'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='run on /clock (true with sim_vehicle or a bag)'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='logging level of guidance_node'),
        DeclareLaunchArgument('autostart', default_value='true',
                              description='configure and activate at start (false: wait in '
                                          'unconfigured for a lifecycle manager)'),
        Node(
            package='deepc_avoidance',
            executable='guidance_node',
            name='guidance_node',
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                LaunchConfiguration('params_file'),
                {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                value_type=bool),
                 'autostart': ParameterValue(LaunchConfiguration('autostart'), value_type=bool)},
            ],
            arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')],
            output='screen',
        ),
    ])
