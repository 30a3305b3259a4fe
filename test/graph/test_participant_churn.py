"""One process creates and destroys 100 contexts while reliable traffic flows: no hang."""

import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from suite import record_figure

pytestmark = pytest.mark.graph

CHURN = Path(__file__).with_name('churn.py')
CYCLES = 100


def test_a_hundred_contexts_come_and_go_beside_reliable_traffic_without_a_hang():
    """
    Check 100 create/destroy cycles of a context, node and reliable pub/sub in one process.

    Each cycle must hear the peer (its first pong and stream message) and end; a hang dumps
    every thread's stack (churn.py's faulthandler) and fails the test with it.
    """
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    peer = subprocess.Popen([sys.executable, str(CHURN), 'peer'], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        assert peer.stdout.readline().strip() == 'ready'
        result = subprocess.run([sys.executable, str(CHURN), 'churn', str(CYCLES)], env=env,
                                text=True, capture_output=True, timeout=CYCLES * 30 + 60)
    finally:
        peer.kill()
        peer.wait()
    assert result.returncode == 0, (result.stdout[-2000:], result.stderr[-6000:])
    lines = result.stdout.split()
    assert lines and lines[-1] == 'done', result.stdout[-2000:]
    cycles = [json.loads(line) for line in result.stdout.splitlines() if line.startswith('{')]
    assert [c['cycle'] for c in cycles] == list(range(CYCLES))
    unheard = [c for c in cycles if c['pong'] is None or c['stream'] is None]
    assert not unheard, unheard[:5]
    seconds = np.array([c['seconds'] for c in cycles])
    first = np.array([max(c['pong'], c['stream']) for c in cycles])
    record_figure('participant_churn', cycles=CYCLES, cycle_p50_s=float(np.median(seconds)),
                  cycle_max_s=float(seconds.max()), heard_p50_s=float(np.median(first)),
                  heard_max_s=float(first.max()))
