"""
Test of launch/guidance.launch.py (skipped when `launch`/`launch_ros` are not installed).

`launch` and `launch_ros` are not on PyPI, so this runs only on a full ROS 2 install; it is
skipped, never faked, elsewhere.
"""

import importlib.util
from pathlib import Path

import pytest

launch = pytest.importorskip('launch')
pytest.importorskip('launch_ros')

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'guidance.launch.py'


def load_description():
    """Import the launch file and return its launch description."""
    spec = importlib.util.spec_from_file_location('guidance_launch', LAUNCH_FILE)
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
