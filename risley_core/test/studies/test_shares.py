"""The shares of one bench (`risley budget --errors`): the decomposition and the CLI."""

import json
import math
import subprocess
import sys

import first_order
import numpy as np
import pytest
from risley_core.studies import run_shares, sources_of
from risley_core.studies.shares import LOOP, NOISE, TOTAL

pytestmark = pytest.mark.slow  # each runs the in-process loop or calibration several times

PP, ENCODER = 'errors.principal_point', 'errors.encoder_offset_deg'
FOCAL, WEDGE = 'errors.focal_length', 'errors.wedge_angle_deg'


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


@pytest.fixture(scope='module')
def path(system):
    return first_order.visits(system)


def test_a_lone_source_costs_the_mean_square_its_first_order_propagation_predicts(system, path):
    """Each source's part (no noise, before calibration) against `first_order.static_errors`."""
    errors = {PP: [1.0, -0.5], ENCODER: [0.05, -0.04], WEDGE: 0.02, FOCAL: 0.05e-3,
              'errors.refractive_index': 0.001}
    parts = run_shares(system, errors, tests=('static',), seeds=1,
                       calibrate=False).parts('static', False)
    assert abs(parts[LOOP]) < 1e-9  # a perfect bench points exactly
    # The tracker centres the target on the model's image centre: the error is the offset
    # itself, up to the prisms' mapping between two orientations (measured 0.9938 |d|^2).
    assert parts[PP] == pytest.approx(np.sum(np.square(errors[PP])), rel=0.012)
    predicted = {k: first_order.mean_square(first_order.static_errors(system, {k: v}, path))
                 for k, v in errors.items()}
    # Measured against the prediction: pp 3e-6, encoder 0.24 %, wedge 0.25 %, index 0.23 %,
    # focal length 0.96 % (second order); bounds about 2x, 1e-4 for pp.
    bounds = {PP: 1e-4, ENCODER: 0.005, WEDGE: 0.005, 'errors.refractive_index': 0.005,
              FOCAL: 0.02}
    for key, bound in bounds.items():
        assert parts[key] == pytest.approx(predicted[key], rel=bound), key


def test_uncorrelated_sources_do_not_interact_and_coherent_ones_do(system, path):
    """
    The interaction is what two sources' error vectors add beyond each alone: 2 mean(a . b).

    A principal-point error holds the target a constant offset off; an encoder offset's
    error turns with the prisms around the 35 points: uncorrelated, they do not interact.
    A focal length and a wedge angle error both scale the deviation radially: their
    errors add coherently.  With detection noise over 8 seeds (common random numbers).
    """
    sigma = 0.3
    apart = run_shares(system, {PP: [1.0, 0.0], ENCODER: [0.05, -0.04], NOISE: sigma},
                       tests=('static',), seeds=8, calibrate=False)
    parts, se = apart.parts('static', False), apart.part_errors('static', False)
    # Over seeds 0..9, |interaction| / its standard error was at most 3.2 (seed 0: 0.27);
    # 4 is Student's t with 7 degrees of freedom at 99.5 %.
    assert abs(parts['interaction']) < 4 * se['interaction'], (parts, se)
    assert abs(parts['interaction']) < 1e-3 * parts[PP]  # measured <= 1e-4 of it, seeds 0..4
    # The noise, through the same gain as a principal-point offset: sigma^2 mean |H1 H0^-1|^2
    # (z over seeds 0..9: -0.9..1.5).
    gain = first_order.noise_gain(path)
    assert abs(parts[NOISE] - sigma**2 * gain) < 4 * se[NOISE], (parts[NOISE], se[NOISE])

    together = run_shares(system, {FOCAL: 0.05e-3, WEDGE: 0.02, NOISE: sigma},
                          tests=('static',), seeds=8, calibrate=False)
    parts, se = together.parts('static', False), together.part_errors('static', False)
    focal = first_order.static_errors(system, {FOCAL: 0.05e-3}, path)
    wedge = first_order.static_errors(system, {WEDGE: 0.02}, path)
    cross = 2 * float(np.mean(np.sum(focal * wedge, axis=1)))  # 0.245 px^2
    # Measured 0.2502 (+2.2 %, the focal length's second order); bound about 2x.
    assert parts['interaction'] == pytest.approx(cross, rel=0.05)
    assert parts['interaction'] > 100 * se['interaction']  # measured 0.2502 +- 0.00014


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
    assert math.isclose(parts[LOOP], 0.0, abs_tol=1e-9)  # the perfect bench points exactly
    # The set's principal-point error [2, -1.5] px costs about its square (6.25 px^2; the
    # test above): measured 6.30, the one seed's noise crossing it; bound 3x.
    assert parts[PP] == pytest.approx(6.25, rel=0.03)
    for flags, words in ((('--seeds', '0'), '--seeds'), (('--latency', '1'), '--latency'),
                         (('--tests', 'slow'), '--tests'),
                         (('--samples', '5'), '--samples: not an option of the shares')):
        p = risley('budget', '--errors', 'bench', *flags, '--output', '')
        assert p.returncode == 2 and words in p.stderr, p.stderr
    p = risley('budget', '--seeds', '2', '--output', '')  # the Monte Carlo has no seeds
    assert p.returncode == 2 and '--seeds: not an option of the Monte Carlo' in p.stderr
