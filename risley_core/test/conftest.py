"""
Fixtures of the core's tests: the paper's system from config/risley.yaml.

These tests import no ROS (test/project/test_code_quality.py scans them as it scans the
core), so `colcon test --packages-select risley_core` runs them on their own; the suite
(`./scripts/test.sh`) runs them with the rest.  Helpers they share are modules of this
folder (`paper`, `first_order`), importable from the tests in its sub-folders.
"""

from pathlib import Path
import signal
import sys

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # `paper`, for the tests in the sub-folders
try:
    import risley_core  # noqa: F401  (installed by colcon, on PYTHONPATH via env.sh)
except ImportError:  # plain `pytest` without env.sh: use the source tree
    sys.path.insert(0, str(HERE.parent))

from paper import CONFIG  # noqa: E402
import pytest  # noqa: E402
from risley_core.config import load_system  # noqa: E402
from risley_core.optics import Solver  # noqa: E402

TEST_TIME_LIMIT = 480  # [s]; the slowest core test takes about 20 s


def pytest_configure(config):
    # The markers of the whole suite (pyproject.toml), for `colcon test` in this package alone.
    config.addinivalue_line('markers', 'slow: a long in-process study (over about 5 s)')


def pytest_collection_modifyitems(items):
    # The package's ament lint tests (as `ros2 pkg create` writes them) take seconds each: out
    # of the quick loop, as the other packages' are.
    for item in items:
        if item.path.parent == HERE and item.path.name in ('test_flake8.py', 'test_pep257.py'):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True)
def time_limit():
    """End a test that hangs (SIGALRM in the main thread) instead of the whole run."""

    def expired(signum, frame):
        raise TimeoutError(f'the test ran for more than {TEST_TIME_LIMIT} s')

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(TEST_TIME_LIMIT)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope='session')
def system():
    return load_system(CONFIG)


@pytest.fixture(scope='session')
def prisms(system):
    return system.prisms


@pytest.fixture(scope='session')
def solver(system):
    return Solver(system.prisms)
