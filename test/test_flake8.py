"""ament_flake8 over the package, as `colcon test` runs it on a full ROS install."""

from ament_flake8.main import main_with_errors
import pytest


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # The Makefile builds in the repository (colcon workspace = package root): skip its output.
    rc, errors = main_with_errors(argv=['--exclude', 'build', 'install', 'log', '.venv', 'out',
                                        '--', '.'])
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
