"""
Launch sim_vehicle + guidance_node (+ sonar_obstacles with ``sensor:=scan``) on one scenario.

The closed loop of ``closed_loop`` without its recorder: guidance_node gets the scenario's
vehicle length, cruise speed, turn-rate limit, heading gain and goal tolerance
(``deepc_avoidance.params.scenario_values``) and ``method``; sim_vehicle gets the scenario and
the real-time factor. Both run on ``/clock`` (``use_sim_time``), which sim_vehicle owns: its
messages carry simulated time from 0, so this holds for ``real_time_factor:=1`` too. The launch
ends when sim_vehicle ends (goal reached or ``max_time``; it logs the result line and writes
``summary`` when given).

Usage::

    ros2 launch deepc_avoidance sim.launch.py scenario:=single_circle namespace:=auv1 \
        real_time_factor:=10.0 method:=geometric

``scenario`` is a YAML file or the name of one of the package's scenarios
(``share/deepc_avoidance/config/scenarios/<name>.yaml``). ``sensor:=scan`` adds the
``sonar_obstacles`` node (raw sonar -> ``obstacles``, mount and range from the scenario) and
makes sim_vehicle publish raw scans on ``sonar/scan`` instead of its obstacle list, so
guidance_node hears only the tracker. ``respawn:=true`` restarts
guidance_node (and sonar_obstacles) ``respawn_delay`` s after it dies; guidance_node then
subscribes ``goal_pose`` transient_local (``goal_durability``; sim_vehicle's goal publisher is
transient_local), so the restarted node gets the goal back at once.
"""

import os

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction,
                            RegisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

SENSORS = ('markers', 'scan')


def _scenario_path(text: str, share: str) -> str:
    """Return the scenario file: a path, or a name among the package's scenarios."""
    if os.path.isfile(text):
        return os.path.abspath(text)
    name = text if text.endswith('.yaml') else text + '.yaml'
    path = os.path.join(share, 'config', 'scenarios', name)
    if os.path.isfile(path):
        return path
    raise ValueError(f'scenario {text!r}: no such file (nor {path})')


def _nodes(context, *args, **kwargs):
    """Build the nodes from the evaluated arguments (the scenario sets guidance parameters)."""
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    from deepc_avoidance import launch_args
    from deepc_avoidance.params import scenario_values
    from deepc_avoidance.sim.scenario import load_scenario
    from deepc_avoidance.types import METHODS

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    share = get_package_share_directory('deepc_avoidance')
    scenario_file = _scenario_path(arg('scenario'), share)
    scenario = load_scenario(scenario_file)
    method, sensor, namespace = arg('method'), arg('sensor'), arg('namespace')
    if method not in METHODS:
        raise ValueError(f'method must be one of {", ".join(METHODS)}, got {method!r}')
    if sensor not in SENSORS:
        raise ValueError(f'sensor must be one of {", ".join(SENSORS)}, got {sensor!r}')
    try:
        rtf = float(arg('real_time_factor'))
    except ValueError:
        raise ValueError(f'real_time_factor must be a number, '
                         f'got {arg("real_time_factor")!r}') from None
    respawn, delay = launch_args.respawn(arg('respawn'), arg('respawn_delay'))
    durability = launch_args.goal_durability(arg('goal_durability'),
                                             'transient_local' if respawn else 'volatile')

    guidance_params = {'use_sim_time': True, 'method': method, 'goal_durability': durability}
    guidance_params.update((k, float(v)) for k, v in scenario_values(scenario).items())
    sim_params = {'use_sim_time': True, 'scenario': scenario_file, 'method': method,
                  'real_time_factor': rtf, 'summary': arg('summary')}
    log = ['--ros-args', '--log-level', arg('log_level')]
    guidance = Node(package='deepc_avoidance', executable='guidance_node',
                    name='guidance_node', namespace=namespace, parameters=[guidance_params],
                    arguments=log, output='screen', respawn=respawn, respawn_delay=delay)
    if sensor == 'scan':
        sim_params['sensor'] = 'scan'      # sim_vehicle publishes sonar/scan, no obstacle list
    sim = Node(package='deepc_avoidance', executable='sim_vehicle', name='sim_vehicle',
               namespace=namespace, parameters=[sim_params], arguments=log, output='screen')
    actions = [guidance, sim]
    if sensor == 'scan':
        exe = os.path.join(get_package_prefix('deepc_avoidance'), 'lib', 'deepc_avoidance',
                           'sonar_obstacles')
        if not os.path.isfile(exe):
            raise ValueError('sensor:=scan needs the sonar_obstacles executable, which this '
                             'build of deepc_avoidance does not install')
        mount = scenario.sonar.mount
        sonar_params = {'use_sim_time': True, 'mount_x': float(mount.x),
                        'mount_y': float(mount.y), 'mount_yaw': float(mount.yaw),
                        'max_range': float(scenario.sonar.range_m)}
        actions.append(Node(package='deepc_avoidance', executable='sonar_obstacles',
                            name='sonar_obstacles', namespace=namespace,
                            parameters=[sonar_params], arguments=log,
                            output='screen', respawn=respawn, respawn_delay=delay))
    actions.append(RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=[
        LogInfo(msg='sim_vehicle finished: shutting down'),
        EmitEvent(event=Shutdown(reason='sim_vehicle finished'))])))
    return actions


def generate_launch_description() -> LaunchDescription:
    """Return the launch description of the simulated closed loop."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='paper_course',
                              description='scenario YAML file, or the name of a package '
                                          'scenario (config/scenarios/<name>.yaml)'),
        DeclareLaunchArgument('method', default_value='geometric',
                              description='guidance method: geometric, geometric_2005, dipole'),
        DeclareLaunchArgument('sensor', default_value='markers',
                              description='markers: sim_vehicle publishes the obstacle list; '
                                          'scan: raw sonar through sonar_obstacles'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the nodes and their relative topics'),
        DeclareLaunchArgument('real_time_factor', default_value='1.0',
                              description='simulated seconds per wall second (both nodes run '
                                          'on /clock)'),
        DeclareLaunchArgument('respawn', default_value='false',
                              description='restart guidance_node (and sonar_obstacles) if it '
                                          'dies'),
        DeclareLaunchArgument('respawn_delay', default_value='1.0',
                              description='wall seconds between a death and the restart'),
        DeclareLaunchArgument('goal_durability', default_value='',
                              description='goal_pose subscription of guidance_node: volatile '
                                          'or transient_local ("" = transient_local with '
                                          'respawn:=true, else volatile)'),
        DeclareLaunchArgument('summary', default_value='',
                              description='summary JSON written by sim_vehicle at the end '
                                          '("" = none)'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='logging level of the nodes'),
        OpaqueFunction(function=_nodes),
    ])
