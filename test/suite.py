"""
What the tests of `risley_tests` import from one another.

Paths, the figures table, the rule for a missing outside tool.  A module of its own, not
conftest.py: with the core's tests beside these (risley_core/test has a conftest.py too) the
name `conftest` may be either, depending on what pytest was given.
"""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'risley.yaml'
SIM_CONFIG = ROOT / 'config' / 'sim.yaml'  # the simulated bench's own keys
# The sim beside the tracker in one test process: the sim renders in its stage timer, since
# its render thread (the default, for a sim in a process of its own) competes there for the
# GIL with the tracker's worker: the tracker processed 70-85 of 91 frames in 3 s with it (54
# once in CI), 91 without (test_debug_image's graph, 3 runs each, 2026-12-21).
IN_ONE_PROCESS = {'sim.render_thread': False}


def missing(what: str, how: str):
    """
    Skip the test for want of `what`, saying `how` to get it; fail it instead under CI=true.

    A user's fresh machine may lack an outside tool the suite checks the product against (the
    upstream ros2 CLI); CI must not pass without it.
    """
    if os.environ.get('CI') == 'true':
        pytest.fail(f'{what} is missing and CI=true requires it: {how}', pytrace=False)
    pytest.skip(f'{what} is not installed: {how}')


# Each fault case (and the graph tests) records what it measured (time to detect, to recover,
# frames accepted, errors); the run prints them at its end and writes
# output/faults/figures.json, so the reliability figures of docs/results.md come from
# `./scripts/test.sh test/faults`.
FIGURES: dict[str, dict] = {}


def record_figure(case: str, **figures) -> None:
    FIGURES.setdefault(case, {}).update(figures)
