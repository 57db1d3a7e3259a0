"""
pytest set-up of the suite: launch_testing files collected under pytest >= 9.

launch_testing (Jazzy, 3.4.x) ships a pytest plugin whose ``pytest_pycollect_makemodule(path,
parent)`` uses the py.path ``path`` argument that pytest 9 removed: pytest refuses to load it
(PluginValidationError), and the ``launch_ros`` plugin depends on its hook specification.
``pytest.ini`` therefore disables both (``-p no:launch_testing -p no:launch_ros``) and this file
does what the plugin does with the new argument name: a test file whose
``generate_test_description`` carries ``@pytest.mark.launch_test`` becomes launch_testing's own
``LaunchTestModule`` (the launch description is run by launch_testing's runner, the test cases
are its unittest classes). Without launch_testing installed nothing is collected from such a file
and it is reported as skipped by ``test_launch_testing_tools.py``.
"""

import os
from pathlib import Path

from hypothesis import settings
import pytest

# The one hypothesis profile of the suite: reproducible examples (derandomize), no deadline
# (a loaded 2-core machine makes example timings meaningless); 60 examples unless a test says
# otherwise with @settings. (test_geometry.py and test_guidance.py registered 'ci' with 150 and
# 60: the one imported last won, so 60 is what the suite ran.)
settings.register_profile('ci', derandomize=True, max_examples=60, deadline=None)
settings.load_profile('ci')

# DDS tests talk only on this machine: every rclpy context of the test process and every node
# process started from it (they inherit the environment) discovers on localhost only. Each
# test file claims its own domains (dds_domain.claim_domain); a test that forgets to still does
# not leave the machine.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def _has_launch_testing() -> bool:
    try:
        import launch_testing.pytest.hooks  # noqa: F401
    except ImportError:
        return False
    return True


def pytest_addoption(parser):
    """Give launch_testing's items the option they read (``--launch-args``)."""
    parser.addoption('--launch-args', action='append', nargs='*', default=[],
                     help='launch arguments of the launch_testing tests')


def pytest_configure(config):
    """Register the launch_testing marker."""
    config.addinivalue_line('markers', 'launch_test: a launch_testing entry point')


def pytest_pycollect_makemodule(module_path: Path, parent):
    """Collect a launch_testing file as launch_testing's LaunchTestModule."""
    if not module_path.name.startswith('test_') or not _has_launch_testing():
        return None
    if 'generate_test_description' not in module_path.read_text(encoding='utf-8'):
        return None
    from launch_testing.pytest.hooks import find_launch_test_entrypoint, LaunchTestModule
    entrypoint = find_launch_test_entrypoint(module_path)
    marks = getattr(entrypoint, 'pytestmark', []) if entrypoint is not None else []
    if not any(m.name == 'launch_test' for m in marks):
        return None
    module = LaunchTestModule.from_parent(parent=parent, path=module_path)
    for mark in marks:
        module.add_marker(getattr(pytest.mark, mark.name).with_args(*mark.args, **mark.kwargs))
    return module
