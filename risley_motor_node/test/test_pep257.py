"""The docstrings of this package, as ament_pep257 checks them (`ros2 pkg create`'s test)."""

from pathlib import Path

from ament_pep257.main import main
import pytest

PACKAGE = Path(__file__).resolve().parents[1]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    """Check the package's docstrings with ament_pep257's default convention."""
    assert main(argv=[str(PACKAGE)]) == 0, 'ament_pep257 findings (printed above)'
