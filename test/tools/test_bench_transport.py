"""`risley bench` with the image transport: two node processes over DDS (the rest: core tests)."""

import json
import subprocess

import pytest
from suite import CONFIG


def _bench(*options):
    """Run a short `risley bench` with `options`; return its standard output."""
    p = subprocess.run(
        ['risley', 'bench', '--config', str(CONFIG), '--targets', '5', '--repeats', '2',
         *options],
        capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


@pytest.mark.graph  # the transport between two node processes
def test_bench_measures_the_solver_the_pipeline_and_the_transport():
    """Check that one run gives every figure, positive and from frames that really arrived."""
    r = json.loads(_bench('--json'))
    assert 0 < r['exact_s'] < r['least_squares_s']
    frame = r['pipeline']
    assert (frame['width'], frame['height']) == (1360, 1024)
    assert 0 < frame['detect_near_s'] <= frame['detect_whole_s']
    assert frame['pipeline_near_s'] > frame['locate_solve_s'] > 0
    reliable = r['transport']['reliable_depth_2']
    assert reliable['sent'] == 90 and reliable['received'] > 0
    assert 0 < reliable['median_s'] <= reliable['max_s'] < 5.0
