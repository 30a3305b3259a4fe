"""Shared fixtures: the paper's system from config/risley.yaml."""

import math
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
try:
    import risley_core  # noqa: F401  (installed by colcon, on PYTHONPATH via env.sh)
except ImportError:  # plain `pytest` without env.sh: use the source tree
    sys.path.insert(0, str(ROOT / "risley_core"))

from risley_core.config import load_system  # noqa: E402
from risley_core.solve import Solver  # noqa: E402

CONFIG = ROOT / "config" / "risley.yaml"
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="session")
def system():
    return load_system(CONFIG)


@pytest.fixture(scope="session")
def prisms(system):
    return system.prisms


@pytest.fixture(scope="session")
def solver(system):
    return Solver(system.prisms)


def deg(x):
    return math.radians(x)
