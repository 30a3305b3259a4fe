"""The error budget (`risley budget`): the static measure, calibration's effect, the CLI."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from risley_core.optics import perturbed_from_parameters
from risley_core.studies import (
    BudgetError,
    check_tolerances,
    load_tolerances,
    run_budget,
    static_pointing_errors,
)


def test_a_perfect_model_points_exactly_after_one_adjustment(system):
    errors = static_pointing_errors(system, (0.0, 0.0), system, (0.0, 0.0))
    assert len(errors) == 35 and np.max(errors) < 1e-5


def test_the_measure_sees_a_model_error_and_the_truth_offsets(system):
    import first_order

    true = perturbed_from_parameters(system, {'errors.principal_point': [3.0, 0.0]})
    wrong = static_pointing_errors(system, (0.0, 0.0), true, (0.0, 0.0))
    # Feedback to the wrong image centre: the target is held 3 px off the true one, up to the
    # prisms' mapping between the two orientations (measured 2.991 px RMS; bound 2x).
    assert np.sqrt(np.mean(wrong**2)) == pytest.approx(3.0, rel=0.006)
    offsets = (math.radians(0.1), math.radians(-0.1))
    told = static_pointing_errors(system, offsets, system, offsets)
    assert np.max(told) < 1e-5  # encoder zeros the model knows cost nothing
    # Zeros it does not know: through the forward model's Jacobian in the angles
    # (`first_order`; measured within 0.45 % of it at every point; bound 2x).
    untold = static_pointing_errors(system, (0.0, 0.0), system, offsets)
    predicted = first_order.static_errors(system, {'errors.encoder_offset_deg': [0.1, -0.1]})
    assert np.linalg.norm(predicted, axis=1) == pytest.approx(untold, rel=0.01, abs=1e-4)


@pytest.mark.slow
def test_calibration_removes_what_it_models_not_the_camera_pose(system):
    modelled = run_budget(system, {'errors.principal_point': [2.0, 2.0]}, samples=2, seed=1)
    pose = run_budget(system, {'errors.camera_rotation_deg': [0.3, 0.3, 0.3]}, samples=2, seed=1)
    pp, rot = modelled.sources[0], pose.sources[0]
    assert min(pp.before) > 0.5 and max(pp.after) < 0.05  # no noise: fitted away
    assert max(rot.after) > 0.4 * min(rot.before) > 0.05  # not modelled: stays
    again = run_budget(system, {'errors.principal_point': [2.0, 2.0]}, samples=2, seed=1)
    assert again.sources[0].before == pp.before  # one seed, one budget


def test_a_principal_point_tolerance_takes_the_share_its_variance_predicts(system):
    """
    Check that a principal-point tolerance equal to the noise takes half the mean square.

    A principal-point error and a detection error both displace the seen pixel (test above):
    before calibration each costs its variance, so with equal sigmas the source's share
    beyond the noise is 1/2.  Its spread comes from the draws: per sample the error's square
    is chi-squared with 2 degrees of freedom (variance 1 in units of its mean), the noise's
    mean squares over 35 points each add 4/35; the share moves 1/4 as fast, so its standard
    deviation is 0.25 sqrt((1 + 4/35) / N) = 0.0295 for N = 80.
    """
    samples = 80
    budget = run_budget(system, {'errors.principal_point': [0.3, 0.3],
                                 'errors.detection_noise': [0.3]},
                        samples=samples, calibrate=False)
    assert [s.name for s in budget.sources] == ['errors.principal_point',
                                                'errors.detection_noise']
    share = budget.shares()['errors.principal_point']
    sd = 0.25 * math.sqrt((1 + 4 / 35) / samples)
    # Measured 0.495 +- 0.044 over seeds 0..19 at N = 30 (0.048 predicted), 0.440 at N = 80
    # and seed 0 (-2 sd); bound 4 sd.
    assert abs(share - 0.5) < 4 * sd, share


@pytest.mark.parametrize(
    'table, words',
    [
        ({'errors.no_such': 1.0}, ["'errors.no_such' is not a source", 'errors.focal_length']),
        ({'errors.principal_point': [1.0]}, ["'errors.principal_point'", 'a list of 2']),
        ({'errors.focal_length': -1.0}, ["'errors.focal_length'", '>= 0 [m]']),
        ({'errors.wedge_angle_deg': math.nan}, ["'errors.wedge_angle_deg'"]),
        ({'errors.target_distance': 'abc'}, ["'errors.target_distance'", 'a number']),
    ],
)
def test_bad_tolerances_are_refused_naming_the_key(table, words):
    with pytest.raises(BudgetError) as info:
        check_tolerances(table)
    assert all(w in str(info.value) for w in words), str(info.value)


def test_the_shipped_tolerance_file_is_valid():
    from paper import CONFIG

    tolerances = load_tolerances(CONFIG.parent / 'tolerances.yaml')
    assert 'errors.camera_rotation_deg' in tolerances and len(tolerances) >= 10


def risley(*args):
    return subprocess.run([sys.executable, '-m', 'risley_core.apps.cli', *args],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_risley_budget_prints_writes_and_refuses(tmp_path):
    tolerances = tmp_path / 'tol.yaml'
    tolerances.write_text('tolerances:\n  errors.principal_point: [2.0, 2.0]\n'
                          '  errors.detection_noise: 0.1\n')
    done = risley('budget', '--tolerances', str(tolerances), '--samples', '1', '--json',
                  '--output', str(tmp_path / 'out'))
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    sources = [s['source'] for s in document['sources']]
    assert sources == ['errors.principal_point', 'errors.detection_noise']
    assert document['total']['before_median_px'] > document['total']['after_median_px']
    assert (tmp_path / 'out' / 'budget.png').stat().st_size > 1000
    assert json.loads((tmp_path / 'out' / 'budget.json').read_text()) == document
    bad = tmp_path / 'bad.yaml'
    bad.write_text('tolerances:\n  errors.principal_point: 2.0\n')
    refused = risley('budget', '--tolerances', str(bad), '--samples', '1')
    assert refused.returncode == 2 and "'errors.principal_point'" in refused.stderr
    refused = risley('budget', '--samples', '0')
    assert refused.returncode == 2 and '--samples 0' in refused.stderr
    refused = risley('budget', '--tolerances', str(tmp_path / 'none.yaml'))
    assert refused.returncode == 2 and 'cannot read' in refused.stderr


@pytest.mark.slow
def test_known_intrinsics_let_the_calibration_fit_the_camera_tilt(system):
    tilt = {'errors.camera_rotation_deg': [0.1, 0.1, 0.1]}
    free = run_budget(system, tilt, samples=2, seed=2).sources[0]
    known = run_budget(system, tilt, samples=2, seed=2, known_intrinsics=True).sources[0]
    # Without them the fit moves the principal point by the tilt's image shift (some 4 px
    # per 0.1 deg); with them it fits the tilt, and no noise is left to limit it.
    assert min(free.after) > 1.0 and max(known.after) < 0.1


def test_the_drive_trains_reach_the_static_test(system):
    from risley_core.studies import Drive

    ideal = Drive((0.01, -0.02))
    assert ideal.rest((0.3, -0.4)) == (0.3 + 0.01, -0.4 - 0.02)  # encoder + offset, exactly
    play = Drive((0.0, 0.0), backlash=(math.radians(0.02), 0.0))
    play.rest((0.0, 0.0))
    after_rise = play.rest((0.1, 0.0))[0]
    after_fall = play.rest((0.0, 0.0))[0]
    assert after_rise == pytest.approx(0.1 - math.radians(0.01))  # trails by half the play
    assert after_fall == pytest.approx(math.radians(0.01))
    clean = static_pointing_errors(system, (0.0, 0.0), system, (0.0, 0.0))
    sloppy = static_pointing_errors(
        system, (0.0, 0.0), system, (0.0, 0.0),
        drive=Drive((0.0, 0.0), backlash=(math.radians(0.05), math.radians(0.05))),
    )
    assert np.max(clean) < 1e-5 and np.sqrt(np.mean(sloppy**2)) > 0.05
