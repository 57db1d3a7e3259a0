"""
Launch guidance_node with a parameters file, in a namespace, optionally on sim time.

``autostart:=false`` leaves the managed node unconfigured for a lifecycle manager.
``respawn:=true`` restarts the node ``respawn_delay`` s after it dies; with
``goal_durability:=transient_local`` the restarted node gets the last goal back from a
transient_local (latched) goal publisher (a volatile publisher's goal is not replayed: the
mission layer must send it again). ``goal_durability`` empty keeps the parameters file's value
(default volatile).

Usage (full ROS 2 install)::

    ros2 launch deepc_avoidance guidance.launch.py namespace:=auv1 use_sim_time:=true \
        params_file:=/path/to/guidance.yaml respawn:=true goal_durability:=transient_local
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def _node(context, *args, **kwargs):
    """Build guidance_node from the evaluated arguments."""
    from deepc_avoidance import launch_args

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    respawn, delay = launch_args.respawn(arg('respawn'), arg('respawn_delay'))
    overrides = {'use_sim_time': launch_args.boolean('use_sim_time', arg('use_sim_time')),
                 'autostart': launch_args.boolean('autostart', arg('autostart'))}
    durability = launch_args.goal_durability(arg('goal_durability'))
    if durability:
        overrides['goal_durability'] = durability
    return [Node(
        package='deepc_avoidance',
        executable='guidance_node',
        name='guidance_node',
        namespace=arg('namespace'),
        parameters=[arg('params_file'), overrides],
        arguments=['--ros-args', '--log-level', arg('log_level')],
        output='screen',
        respawn=respawn,
        respawn_delay=delay,
    )]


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
        DeclareLaunchArgument('respawn', default_value='false',
                              description='restart guidance_node if it dies'),
        DeclareLaunchArgument('respawn_delay', default_value='1.0',
                              description='wall seconds between a death and the restart'),
        DeclareLaunchArgument('goal_durability', default_value='',
                              description='goal_pose subscription: volatile or transient_local '
                                          '("" = the parameters file\'s, default volatile)'),
        OpaqueFunction(function=_node),
    ])
