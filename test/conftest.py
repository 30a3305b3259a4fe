"""Shared fixtures: the paper's system from config/risley.yaml."""

import math
import os
from pathlib import Path
import sys

import pytest

try:
    import risley_core  # noqa: F401  (installed by colcon, on PYTHONPATH via env.sh)
except ImportError:  # plain `pytest` without env.sh: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'risley_core'))

from risley_core.config import load_system  # noqa: E402
from risley_core.optics import Solver  # noqa: E402
from suite import CONFIG, FIGURES, ROOT  # noqa: E402

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# scripts/test.sh gives each run a domain; a bare `pytest` gets one too, so the nodes
# it starts and the probes that listen to them meet (and no other run's).
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))


# A test not marked `graph` (the quick loop leaves those out) runs with a ROS_DOMAIN_ID that
# is no number: rcl refuses to initialise, in process and in any node process the test starts.
# Importing rclpy (the `risley` command's plugins do) still works.
NOT_A_DOMAIN = 'none_outside_tests_marked_graph'


@pytest.fixture(autouse=True)
def ros_only_in_graph_tests(request, monkeypatch):
    """Make starting ROS fail, naming the marker, in a test that is not marked `graph`."""
    if request.node.get_closest_marker('graph') is not None:
        return
    monkeypatch.setenv('ROS_DOMAIN_ID', NOT_A_DOMAIN)
    if 'rclpy' in sys.modules:
        def init(*args, **kwargs):
            pytest.fail(f'{request.node.nodeid} starts ROS: mark it pytest.mark.graph')

        monkeypatch.setattr(sys.modules['rclpy'], 'init', init)


TEST_TIME_LIMIT = 480  # [s]; the slowest test takes about 30 s


@pytest.fixture(autouse=True)
def time_limit():
    """End a test that hangs (SIGALRM in the main thread) instead of the whole run."""
    import signal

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


def deg(x):
    return math.radians(x)


# -- the figures the tests recorded (suite.record_figure), printed at the end of the run ---
def _format(value) -> str:
    if isinstance(value, float):
        return f'{value:.3g}'
    return str(value)


def pytest_terminal_summary(terminalreporter):
    if not FIGURES:
        return
    import json

    terminalreporter.section('fault-injection figures')
    for case in sorted(FIGURES):
        terminalreporter.write_line(
            f'{case}: ' + ', '.join(f'{k}={_format(v)}' for k, v in FIGURES[case].items())
        )
    out = ROOT / 'output' / 'faults'
    out.mkdir(parents=True, exist_ok=True)
    (out / 'figures.json').write_text(json.dumps(FIGURES, indent=1, sort_keys=True))
    terminalreporter.write_line(f'written to {out / "figures.json"}')


# -- the motor node beside its emulator (test_motor_node.py, test/faults) -------------------
@pytest.fixture
def context():
    """Return a fresh rclpy Context for nodes made in the test, shut down after it."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


@pytest.fixture
def emulator(tmp_path):
    """
    Yield start(*args, link=None) -> (process, device path), which starts an emulator.

    All of them are stopped at teardown, each of them expected to exit cleanly.
    """
    from motor_harness import start_emulator, stop

    procs: list = []

    def start(*args, link=None):
        link = link or tmp_path / f'motor{len(procs)}'
        return start_emulator(link, tmp_path / f'emulator{len(procs)}.log', *args, procs=procs)

    yield start
    for proc, log in procs:
        assert stop(proc) == 0, 'the emulator did not exit cleanly'
        log.close()


@pytest.fixture
def harness():
    """make(port, **params) -> motor_harness.Harness; all closed at teardown."""
    from motor_harness import Harness

    made = []

    def make(port, **params):
        h = Harness(port, **params)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()
