"""
Calibration and the camera pose, the lens and a camera calibration file.

The identifiability claims of `fit.identify` / `fit.report` checked by numbers, and what a
fit recovers on a bench whose camera is tilted, with and without the intrinsics given.
"""

from dataclasses import replace
import math

import numpy as np
import pytest
from risley_core import calibration as cal
from risley_core.calibration.camera_file import load_camera_file, write_ros_camera_file
from risley_core.optics import perturbed_from_parameters
from risley_core.studies import REALISTIC_ERRORS, static_pointing_errors

TARGETS = ((0.06, 0.0), (-0.055, 0.095), (-0.075, -0.13))
OFFSETS = tuple(math.radians(a) for a in REALISTIC_ERRORS['errors.encoder_offset_deg'])
TILT = {'errors.camera_rotation_deg': [0.1, -0.08, 0.1], 'errors.camera_offset': [3e-4, -2e-4]}


def rms(errors):
    return float(np.sqrt(np.nanmean(np.square(errors))))


@pytest.fixture(scope='module')
def plan(system):
    return cal.orientations(system, TARGETS, 13)


@pytest.fixture(scope='module')
def tilted(system, plan):
    true = perturbed_from_parameters(system, {**REALISTIC_ERRORS, **TILT})
    obs = cal.synthesize(true, OFFSETS, TARGETS, plan, noise=0.1, rng=np.random.default_rng(11))
    return true, obs


def test_identify_finds_tilt_and_offset_degenerate_with_the_principal_point(system, plan):
    true = perturbed_from_parameters(system, REALISTIC_ERRORS)
    obs = cal.synthesize(true, OFFSETS, TARGETS, plan, noise=0.1, rng=np.random.default_rng(3))
    result = cal.fit(obs, TARGETS, system)
    assert [n for n, f in zip(result.names, result.free) if not f] == [
        'pose_rotation_x', 'pose_rotation_y', 'pose_offset_x', 'pose_offset_y'
    ]
    held = {h.name: h for h in result.held}
    # A tilt is a principal-point shift of f tan(r) / pixel to first order: X_P is the image's
    # -v and Y_P its u (eq. 5), so r_x (about X_P) tilts the axis along u and moves c_x.
    shift = system.camera.fx * math.tan(math.radians(0.1))  # 4.33 px
    for name, partner in (('pose_rotation_x', 'principal_point_x'),
                          ('pose_rotation_y', 'principal_point_y')):
        h = held[name]
        assert h.partner == partner and abs(h.correlation) > 0.9999 - 1e-4
        assert abs(h.absorbed) == pytest.approx(shift, rel=0.02)
        assert h.left < 0.02 * h.seen  # < 2 % of what it moves is left to tell it by
    for name in ('pose_offset_x', 'pose_offset_y'):
        assert abs(held[name].correlation) > 0.999
        assert held[name].partner.startswith('principal_point')
    # The roll is not degenerate: well determined, a correlation of about 0.55 with the zeros.
    j = cal.PARAMETERS.index('pose_rotation_z')
    assert result.data_standard_error[j] < 0.1 * cal.DEFAULT_PRIORS['pose_rotation_z']
    assert np.max(np.abs(result.data_correlation[j, :j])) < 0.7
    # The lens: k1 no better than a checkerboard (0.01), k3 hardly seen at all.
    assert held['k1'].data_se > 0.5 * held['k1'].scale and abs(held['k1'].correlation) > 0.9
    assert held['k3'].data_se > 10 * held['k3'].scale
    text = cal.report(result)
    for words in ('pose_rotation_x', 'unidentifiable: degenerate with principal_point_x',
                  'k3', 'held by their priors'):
        assert words in text, text
    # Freed without the intrinsics, the tilt takes the principal point's precision with it.
    free = cal.fit(obs, TARGETS, system, free_pose=True)
    cx = cal.PARAMETERS.index('principal_point_x')
    assert free.standard_error[cx] > 30 * result.standard_error[cx]


def test_a_tilted_bench_calibrated_without_intrinsics_moves_the_principal_point(system, tilted):
    """The tilt is taken up as c + f tan(r) / pixel: the fit is good, the pointing is not."""
    true, obs = tilted
    result = cal.fit(obs, TARGETS, system)
    expected = np.zeros(2)
    truth = cal.parameter_vector(true, OFFSETS)
    for h in result.held:
        if h.name.startswith('pose_') and h.partner.startswith('principal_point'):
            k = 0 if h.partner.endswith('_x') else 1
            expected[k] += h.absorbed * truth[cal.PARAMETERS.index(h.name)] / h.scale
    moved = result.estimate[3:5] - np.array(true.camera.principal_point)
    assert moved == pytest.approx(expected, abs=0.3)  # (4.9, -2.8) px measured
    # The residual does not give it away (0.107 px against 0.1 px noise; 0.28 px with the
    # roll held as well, which the fit frees and finds).
    assert result.residual_sigma < 0.13
    pointing = rms(static_pointing_errors(result.system, result.encoder_offsets, true, OFFSETS))
    assert pointing > 4.0  # 5.6 px: the tracker centres the target on the moved c


def test_with_the_intrinsics_from_a_camera_file_the_pose_is_fitted_and_pointing_good(
    tmp_path, system, tilted
):
    true, obs = tilted
    path = write_ros_camera_file(true.camera, tmp_path / 'ost.yaml')
    nominal = replace(system, camera=load_camera_file(path).camera(system.camera))
    result = cal.fit(obs, TARGETS, nominal, fixed=cal.INTRINSICS,
                     free_pose=cal.CAMERA_FILE_FREE_POSE)
    z = result.z_scores(cal.parameter_vector(true, OFFSETS))
    assert np.all(np.abs(z[list(result.free)]) < 3.0), dict(zip(result.names, np.round(z, 2)))
    pose = dict(zip(result.names, result.standard_error))
    assert pose['pose_rotation_x'] < math.radians(0.02)  # 0.009 deg against a 0.1 deg prior
    pointing = rms(static_pointing_errors(result.system, result.encoder_offsets, true, OFFSETS))
    assert pointing < 0.05  # 0.018 px measured (5.6 px without the file)
    assert result.residual_sigma == pytest.approx(0.1, rel=0.25)


def test_fit_refuses_an_unknown_pose_name(system, tilted):
    with pytest.raises(ValueError, match='pose_tilt'):
        cal.fit(tilted[1], TARGETS, system, free_pose=('pose_tilt',))
    with pytest.raises(ValueError, match='free_pose names'):
        cal.fit(tilted[1], TARGETS, system, free_pose=('focal_length',))


@pytest.mark.slow
def test_risley_calibrate_takes_a_camera_file_and_refuses_a_bad_one(tmp_path, system):
    from test_cli import risley

    true = perturbed_from_parameters(system, REALISTIC_ERRORS)
    good = write_ros_camera_file(true.camera, tmp_path / 'ost.yaml')
    out = tmp_path / 'calibrated.yaml'
    p = risley('calibrate', '--sim', '--inprocess', '--camera-file', str(good),
               '--output', str(out))
    assert p.returncode == 0, p.stderr
    assert 'held in the fit' in p.stdout and 'pose_offset_y' in p.stdout
    from risley_core.config import load_parameters

    params = load_parameters(out, 'tracker')
    assert params['camera.focal_length'] == pytest.approx(true.camera.focal_length, rel=1e-12)
    assert params['camera.principal_point'] == list(true.camera.principal_point)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(good.read_text().replace('image_width: 1360', 'image_width: 640'))
    p = risley('calibrate', '--sim', '--inprocess', '--camera-file', str(bad))
    assert p.returncode == 2 and 'does not match' in p.stderr, p.stderr
