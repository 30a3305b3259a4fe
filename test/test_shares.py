"""The shares of one bench (`risley budget --errors`): the decomposition and the CLI."""

import json
import math
import subprocess
import sys

import pytest
from risley_core.calibration.shares import LOOP, NOISE, run_shares, sources_of, TOTAL

pytestmark = pytest.mark.slow  # each runs the in-process loop or calibration several times


def test_a_source_is_each_error_with_its_companions_and_no_zero_or_noise():
    errors = {
        'errors.principal_point': [2.0, -1.5],
        'errors.focal_length': 0.0,
        'errors.encoder_periodic_deg': [0.01, 0.0],
        'errors.encoder_periodic_phase_deg': [30.0, 0.0],
        'errors.detection_noise': 0.1,
        'sim.exposure_time': 0.005,
    }
    assert sources_of(errors) == [
        ('errors.principal_point', {'errors.principal_point': [2.0, -1.5]}),
        ('errors.encoder_periodic_deg', {'errors.encoder_periodic_deg': [0.01, 0.0],
                                         'errors.encoder_periodic_phase_deg': [30.0, 0.0]}),
        ('sim.exposure_time', {'sim.exposure_time': 0.005}),
    ]


def test_a_modelled_source_is_most_of_the_error_before_and_gone_after_calibration(system):
    errors = {'errors.principal_point': [2.0, -1.5], 'errors.encoder_offset_deg': [0.05, -0.04],
              NOISE: 0.1}
    shares = run_shares(system, errors, tests=('static',), seeds=2)
    assert [r.name for r in shares.rows] == [LOOP, NOISE, 'errors.principal_point',
                                             'errors.encoder_offset_deg', TOTAL]
    before, after = shares.shares('static', False), shares.shares('static', True)
    assert before['errors.principal_point'] > 0.8  # pixels of it, against 0.1 px of noise
    assert shares.row(TOTAL).rms('static', False) > 1.5
    # Calibrated: what is left is the noise's (the fit takes both away), within the seeds.
    assert shares.row(TOTAL).rms('static', True) < 0.2
    assert after[NOISE] > 0.8 and abs(after['errors.principal_point']) < 0.1
    assert all(math.isfinite(v) for v in shares.part_errors('static', True).values())


def test_the_exposure_costs_the_dynamic_loop_and_a_lone_source_is_the_whole_total(system):
    # No noise: each run is deterministic, so one source alone is the total, to the bit.
    shares = run_shares(system, {'sim.exposure_time': 0.01}, tests=('200mm',), seeds=1,
                        calibrate=False)
    alone = shares.row('sim.exposure_time').mean_square('200mm', False)
    assert alone == shares.row(TOTAL).mean_square('200mm', False)
    parts = shares.parts('200mm', False)
    assert parts['interaction'] == pytest.approx(0.0, abs=1e-12)
    # The frame is published at the exposure's end, its stamp 5 ms before: that much more
    # prediction for the loop, which costs at 200 mm/s.
    assert parts['sim.exposure_time'] > 0.05 * parts[LOOP] > 0.0


def risley(*args):
    return subprocess.run([sys.executable, '-m', 'risley_core.apps.cli', *args],
                          capture_output=True, text=True, timeout=300)


def test_risley_budget_errors_prints_json_and_refuses_bad_flags():
    p = risley('budget', '--errors', 'realistic', '--tests', 'static', '--seeds', '1',
               '--no-calibration', '--json', '--output', '')
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc['error_set'] == 'realistic' and doc['seeds'] == 1
    parts = doc['parts_px2']['before']['static']
    runs = {r['source']: r for r in doc['runs']}
    total = runs[TOTAL]['before_mean_square_px2']['static'][0]
    assert sum(parts.values()) == pytest.approx(total, rel=1e-9)
    assert math.isclose(parts[LOOP], 0.0, abs_tol=1e-9)  # the perfect bench points exactly
    for flags, words in ((('--seeds', '0'), '--seeds'), (('--latency', '1'), '--latency'),
                         (('--tests', 'slow'), '--tests'),
                         (('--samples', '5'), '--samples: not an option of the shares')):
        p = risley('budget', '--errors', 'bench', *flags, '--output', '')
        assert p.returncode == 2 and words in p.stderr, p.stderr
    p = risley('budget', '--seeds', '2', '--output', '')  # the Monte Carlo has no seeds
    assert p.returncode == 2 and '--seeds: not an option of the Monte Carlo' in p.stderr
