"""The ROS 2 code style of this package, as ament_flake8 checks it (`ros2 pkg create`'s test)."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

PACKAGE = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    """Check the package with ament_flake8's own configuration."""
    rc, errors = main_with_errors(argv=[str(PACKAGE)])
    assert rc == 0, f'{len(errors)} flake8 findings:\n' + '\n'.join(errors)
