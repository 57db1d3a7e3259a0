"""
The launch files' declarations (skipped when `launch`/`launch_ros` are not installed).

`launch` and `launch_ros` are not on PyPI: they come from a full ROS 2 install or from
../shared/ros2-tools (`make test` installs them); skipped, never faked, elsewhere. Running the
launch files for real is in test_ros2_tools.py and test_launch_testing_guidance.py.
"""

import importlib.util
from pathlib import Path

import pytest

launch = pytest.importorskip('launch')
pytest.importorskip('launch_ros')

LAUNCH_DIR = Path(__file__).resolve().parents[1] / 'launch'
LAUNCH_FILE = LAUNCH_DIR / 'guidance.launch.py'


def load_description(path: Path = LAUNCH_FILE):
    """Import a launch file and return its launch description."""
    spec = importlib.util.spec_from_file_location(path.name.split('.')[0] + '_launch', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def test_launch_file_declares_its_arguments_and_the_node():
    from launch.actions import DeclareLaunchArgument
    from launch_ros.actions import Node

    description = load_description()
    arguments = {e.name: e for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    assert {'params_file', 'namespace', 'use_sim_time', 'log_level'} <= set(arguments)
    assert arguments['use_sim_time'].default_value[0].text == 'false'
    assert arguments['autostart'].default_value[0].text == 'true'
    assert arguments['respawn'].default_value[0].text == 'false'
    nodes = guidance_actions()
    assert len(nodes) == 1 and isinstance(nodes[0], Node)
    assert nodes[0].node_executable == 'guidance_node'
    assert nodes[0].node_package == 'deepc_avoidance'
    assert nodes[0]._ExecuteLocal__respawn is False


def guidance_actions(**arguments):
    """Evaluate guidance.launch.py's node for the given launch arguments."""
    from launch import LaunchContext

    spec = importlib.util.spec_from_file_location('guidance_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    context = LaunchContext()
    values = {'params_file': '/nonexistent/guidance.yaml', 'namespace': 'auv1',
              'use_sim_time': 'false', 'log_level': 'info', 'autostart': 'true',
              'respawn': 'false', 'respawn_delay': '1.0', 'goal_durability': ''}
    values.update(arguments)
    context.launch_configurations.update(values)
    return module._node(context)


def _parameters(node):
    """Return the dict parameters of a launch_ros Node (YAML text -> values)."""
    import yaml

    def text(v):
        return yaml.safe_load(''.join(x.text for x in v)) if isinstance(v, tuple) else v
    out = {}
    for entry in node._Node__parameters:
        if isinstance(entry, dict):
            out.update({text(k): text(v) for k, v in entry.items()})
    return out


def test_guidance_launch_respawns_with_a_latched_goal_on_request():
    (node,) = guidance_actions(respawn='true', respawn_delay='0.5',
                               goal_durability='transient_local')
    assert node._ExecuteLocal__respawn is True and node._ExecuteLocal__respawn_delay == 0.5
    assert _parameters(node)['goal_durability'] == 'transient_local'
    (node,) = guidance_actions()
    assert 'goal_durability' not in _parameters(node)      # the params file's value stays
    for arguments, reason in (({'respawn': 'often'}, 'respawn must be true or false'),
                              ({'respawn_delay': '-1'}, 'respawn_delay must be'),
                              ({'goal_durability': 'sticky'}, 'goal_durability must be')):
        with pytest.raises(ValueError, match=reason):
            guidance_actions(**arguments)


def test_sim_launch_file_declares_the_contract_arguments():
    from launch.actions import DeclareLaunchArgument

    description = load_description(LAUNCH_DIR / 'sim.launch.py')
    arguments = {e.name: e for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    assert {'scenario', 'method', 'sensor', 'namespace', 'real_time_factor',
            'respawn'} <= set(arguments)
    assert arguments['sensor'].default_value[0].text == 'markers'
    assert arguments['respawn'].default_value[0].text == 'false'


def sim_actions(**arguments):
    """Evaluate sim.launch.py's node set-up for the given launch arguments."""
    from launch import LaunchContext

    spec = importlib.util.spec_from_file_location('sim_launch', LAUNCH_DIR / 'sim.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    context = LaunchContext()
    values = {'scenario': 'single_circle', 'method': 'geometric', 'sensor': 'markers',
              'namespace': 'auv7', 'real_time_factor': '5.0', 'respawn': 'false',
              'respawn_delay': '1.0', 'goal_durability': '', 'summary': '', 'log_level': 'info'}
    values.update(arguments)
    context.launch_configurations.update(values)
    return module._nodes(context)


def test_sim_launch_gives_the_guidance_the_scenario_parameters_on_sim_time():
    from launch_ros.actions import Node

    pytest.importorskip('ament_index_python')
    try:
        actions = sim_actions()
    except Exception as exc:  # noqa: B902 - the package is not installed (no ament index)
        pytest.skip(f'deepc_avoidance not found in the ament index: {exc}')
    nodes = {a.node_executable: a for a in actions if isinstance(a, Node)}
    assert set(nodes) == {'guidance_node', 'sim_vehicle'}
    (guidance_params,) = nodes['guidance_node']._Node__parameters
    values = {k[0].text if isinstance(k, tuple) else k: v for k, v in guidance_params.items()}
    assert values.get('max_turn_rate') is not None and values.get('vehicle_length') is not None


def test_sim_launch_respawn_gives_guidance_a_latched_goal_subscription():
    from launch_ros.actions import Node

    pytest.importorskip('ament_index_python')
    try:
        actions = sim_actions(respawn='true')
    except Exception as exc:  # noqa: B902 - the package is not installed (no ament index)
        pytest.skip(f'deepc_avoidance not found in the ament index: {exc}')
    nodes = {a.node_executable: a for a in actions if isinstance(a, Node)}
    guidance = nodes['guidance_node']
    assert guidance._ExecuteLocal__respawn is True
    assert guidance._ExecuteLocal__respawn_delay == 1.0
    assert _parameters(guidance)['goal_durability'] == 'transient_local'
    assert nodes['sim_vehicle']._ExecuteLocal__respawn is False
    (plain,) = [a for a in sim_actions() if isinstance(a, Node)
                and a.node_executable == 'guidance_node']
    assert _parameters(plain)['goal_durability'] == 'volatile'


def test_sim_launch_refuses_bad_arguments_with_the_reason():
    pytest.importorskip('ament_index_python')
    for arguments, reason in (({'method': 'potential'}, 'method must be one of'),
                              ({'sensor': 'lidar'}, 'sensor must be one of'),
                              ({'real_time_factor': 'fast'}, 'real_time_factor'),
                              ({'respawn_delay': 'soon'}, 'respawn_delay'),
                              ({'goal_durability': 'sticky'}, 'goal_durability must be'),
                              ({'scenario': 'no_such_scenario'}, 'no such file')):
        try:
            sim_actions(**arguments)
        except ValueError as exc:
            assert reason in str(exc), (arguments, exc)
        except Exception as exc:  # noqa: B902 - the package is not installed (no ament index)
            pytest.skip(f'deepc_avoidance not found in the ament index: {exc}')
        else:
            raise AssertionError(f'{arguments} accepted')


def test_sim_launch_with_raw_scans_adds_sonar_obstacles_at_the_scenario_mount():
    from launch_ros.actions import Node

    pytest.importorskip('ament_index_python')
    try:
        actions = sim_actions(scenario='scan_crossing_mover', sensor='scan')
    except Exception as exc:  # noqa: B902 - the package is not installed (no ament index)
        pytest.skip(f'deepc_avoidance not found in the ament index: {exc}')
    nodes = {a.node_executable: a for a in actions if isinstance(a, Node)}
    assert set(nodes) == {'guidance_node', 'sim_vehicle', 'sonar_obstacles'}

    def text(v):                             # launch keeps values as YAML text
        import yaml
        return yaml.safe_load(''.join(x.text for x in v)) if isinstance(v, tuple) else v

    def params(node):
        (p,) = node._Node__parameters
        return {text(k): text(v) for k, v in p.items()}

    assert params(nodes['sim_vehicle'])['sensor'] == 'scan'
    sonar = params(nodes['sonar_obstacles'])
    assert float(sonar['mount_x']) == 2.5 and float(sonar['max_range']) == 150.0
