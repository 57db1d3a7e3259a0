"""ament_pep257 (docstring conventions) over the package."""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    # ament convention, plus Google-style sections (Args:, Returns:) and either summary line.
    rc = main(argv=['--add-ignore', 'D213', 'D406', 'D407', 'D413',
                    '--exclude', 'build', 'install', 'log', '.venv', 'out', '--', '.'])
    assert rc == 0, 'Found code style errors / warnings'
