"""`risley bench`: the solver, frame pipeline and transport figures, measured and printed."""

import json
import math
import subprocess

from paper import CONFIG
import pytest


def _bench(*options):
    """Run a short `risley bench` with `options`; return its standard output."""
    p = subprocess.run(
        ['risley', 'bench', '--config', str(CONFIG), '--targets', '5', '--repeats', '2',
         *options],
        capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def test_a_target_is_met_on_its_side_of_the_bound_and_never_by_nan():
    """Check the verdicts: at or under an upper bound, at or over a lower one, NaN never."""
    from risley_core.apps.bench import Target

    assert Target('t', 1e-3, 1e-3, True, 'ms').met
    assert not Target('t', 1.001e-3, 1e-3, True, 'ms').met
    assert Target('t', 20.0, 20.0, False, 'x').met and not Target('t', 19.9, 20.0, False, 'x').met
    assert not Target('t', math.nan, 1.0, True, 'ms').met
    assert not Target('t', math.nan, 1.0, False, 'x').met
    assert Target('pipeline', 5.77e-3, 5e-3, True, 'ms').line() == (
        'pipeline: 5.77 ms (target <= 5 ms): MISSED')


@pytest.mark.slow
def test_bench_check_exits_1_exactly_when_a_figure_misses_its_target():
    """
    Check `--check`: each verdict is its figure against the target, and the status follows.

    Whether this machine meets the targets is the benchmark's to say, not the test's: the test
    only checks that what `risley bench --check` says agrees with the figures it measured.
    """
    from risley_core.apps import bench

    p = subprocess.run(
        ['risley', 'bench', '--config', str(CONFIG), '--targets', '5', '--repeats', '2',
         '--no-transport', '--json', '--check'],
        capture_output=True, text=True, timeout=120,
    )
    assert p.returncode in (0, 1), p.stdout + p.stderr
    r = json.loads(p.stdout)
    frame = r['pipeline']
    expected = {
        'inverse solve (default)': r['exact_s'] <= bench.SOLVE_TARGET_S,
        'speed-up over least_squares': r['speedup_vs_least_squares'] >= bench.SPEEDUP_TARGET,
        'pipeline, last position known': frame['pipeline_near_s'] <= bench.PIPELINE_TARGET_NEAR_S,
        'pipeline, whole frame': frame['pipeline_whole_s'] <= bench.PIPELINE_TARGET_WHOLE_S,
    }
    assert {t['name']: t['met'] for t in r['targets']} == expected
    assert p.returncode == (0 if all(expected.values()) else 1)
    # Without --check the figures are printed with their verdicts and the status is 0.
    out = _bench('--no-transport')
    assert 'image transport: not measured' in out
    assert '(target <= 1 ms): ' in out and '(target <= 5 ms): ' in out
    assert 'targets: ' in out and ' of 4 met' in out
