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
    nodes = [e for e in description.entities if isinstance(e, Node)]
    assert len(nodes) == 1
    assert nodes[0].node_executable == 'guidance_node'
    assert nodes[0].node_package == 'deepc_avoidance'
    assert arguments['autostart'].default_value[0].text == 'true'


def test_sim_launch_file_declares_the_contract_arguments():
    from launch.actions import DeclareLaunchArgument

    description = load_description(LAUNCH_DIR / 'sim.launch.py')
    arguments = {e.name: e for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    assert {'scenario', 'method', 'sensor', 'namespace', 'real_time_factor',
            'respawn'} <= set(arguments)
    assert arguments['sensor'].default_value[0].text == 'markers'
    assert arguments['respawn'].default_value[0].text == 'false'
