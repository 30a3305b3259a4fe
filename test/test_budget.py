"""The error budget (`risley budget`): the static measure, calibration's effect, the CLI."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from risley_core.calibration.budget import (
    BudgetError,
    check_tolerances,
    load_tolerances,
    run_budget,
    static_pointing_errors,
)
from risley_core.optics.geometry import perturbed_from_parameters


def test_a_perfect_model_points_exactly_after_one_adjustment(system):
    errors = static_pointing_errors(system, (0.0, 0.0), system, (0.0, 0.0))
    assert len(errors) == 35 and np.max(errors) < 1e-5


def test_the_measure_sees_a_model_error_and_the_truth_offsets(system):
    true = perturbed_from_parameters(system, {'errors.principal_point': [3.0, 0.0]})
    wrong = static_pointing_errors(system, (0.0, 0.0), true, (0.0, 0.0))
    # Feedback to the wrong image centre: the target is held about 3 px off the true one.
    assert 1.5 < np.sqrt(np.mean(wrong**2)) < 4.5
    offsets = (math.radians(0.1), math.radians(-0.1))
    told = static_pointing_errors(system, offsets, system, offsets)
    assert np.max(told) < 1e-5  # encoder zeros the model knows cost nothing


@pytest.mark.slow
def test_calibration_removes_what_it_models_not_the_camera_pose(system):
    modelled = run_budget(system, {'errors.principal_point': [2.0, 2.0]}, samples=2, seed=1)
    pose = run_budget(system, {'errors.camera_rotation_deg': [0.3, 0.3, 0.3]}, samples=2, seed=1)
    pp, rot = modelled.sources[0], pose.sources[0]
    assert min(pp.before) > 0.5 and max(pp.after) < 0.05  # no noise: fitted away
    assert max(rot.after) > 0.4 * min(rot.before) > 0.05  # not modelled: stays
    again = run_budget(system, {'errors.principal_point': [2.0, 2.0]}, samples=2, seed=1)
    assert again.sources[0].before == pp.before  # one seed, one budget


@pytest.mark.slow
def test_shares_count_a_source_beyond_the_detection_noise(system):
    budget = run_budget(
        system,
        {'errors.camera_rotation_deg': [0.3, 0.3, 0.3], 'errors.detection_noise': [0.1]},
        samples=2,
    )
    names = [s.name for s in budget.sources]
    assert names == ['errors.camera_rotation_deg', 'errors.detection_noise']
    shares = budget.shares()
    assert sum(shares.values()) == pytest.approx(1.0)
    assert shares['errors.camera_rotation_deg'] > shares['errors.detection_noise']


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
    from conftest import CONFIG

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
    from risley_core.calibration.budget import Drive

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
