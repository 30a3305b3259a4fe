"""
Lens distortion through the system: parameters, CameraInfo, calibration file, tracking.

The camera model itself is checked in test_distortion.py.
"""

import math

import numpy as np
from paper import CONFIG, SIM_CONFIG
import pytest
from risley_core import calibration as cal
from risley_core.config import ConfigError, GEOMETRY_SPECS, load_parameters, system_from_parameters
from risley_core.control import TargetPath, TrackerSettings
from risley_core.optics import locate, perturbed_from_parameters, project, Solver
from risley_core.simulation import LoopSettings, simulate
from risley_core.studies import REALISTIC_ERRORS

D = [-0.25, 0.1, 1e-3, -5e-4, 0.0]
RATIONAL = [-0.25, 0.1, 1e-3, -5e-4, 0.02, 0.05, -0.01, 0.003]


def with_lens(params, model, d):
    return {**params, 'camera.distortion_model': model, 'camera.distortion': list(d)}


def test_yaml_default_is_the_pinhole_and_keys_reach_the_camera():
    params = load_parameters(CONFIG)
    assert params['camera.distortion_model'] == 'none'
    assert params['camera.distortion'] == [0.0] * 5
    assert load_parameters(SIM_CONFIG, 'sim')['errors.distortion'] == [0.0] * 5
    assert system_from_parameters(params).camera.distortion == ()
    specs = {s.name: s for s in GEOMETRY_SPECS}
    assert specs['camera.distortion_model'].check('plumb_bob') == 'plumb_bob'
    for model, d in (('plumb_bob', D), ('rational_polynomial', RATIONAL)):
        cam = system_from_parameters(with_lens(params, model, d)).camera
        assert cam.distortion_model == model and cam.distortion == tuple(d)
    # Absent keys: the pinhole, as before.
    old = {k: v for k, v in params.items() if 'distortion' not in k}
    assert system_from_parameters(old) == system_from_parameters(params)


@pytest.mark.parametrize(
    ('model', 'd'),
    [('plumb_bob', RATIONAL), ('rational_polynomial', D), ('none', D), ('fisheye', [0.0] * 4)],
)
def test_a_distortion_that_does_not_fit_its_model_is_refused_naming_both(model, d):
    params = with_lens(load_parameters(CONFIG), model, d)
    with pytest.raises(ConfigError) as err:
        system_from_parameters(params)
    assert 'camera.distortion' in str(err.value)
    assert 'camera.distortion_model' in str(err.value)


def test_sim_errors_distortion_makes_the_true_bench_plumb_bob(system):
    true = perturbed_from_parameters(system, {'errors.distortion': D})
    assert true.camera.distortion_model == 'plumb_bob' and true.camera.distortion == tuple(D)
    assert perturbed_from_parameters(system, {'errors.distortion': [0.0] * 5}) == system


@pytest.mark.slow
def test_calibration_fits_a_distorted_bench_and_its_file_carries_the_lens(tmp_path):
    params = with_lens(load_parameters(CONFIG), 'rational_polynomial', RATIONAL)
    nominal = system_from_parameters(params)
    true = perturbed_from_parameters(nominal, REALISTIC_ERRORS)
    assert true.camera.distortion == nominal.camera.distortion
    targets = ((0.06, 0.0), (-0.055, 0.095), (-0.075, -0.13))
    offsets = tuple(math.radians(a) for a in REALISTIC_ERRORS['errors.encoder_offset_deg'])
    plan = cal.orientations(nominal, targets, 13)
    obs = cal.synthesize(true, offsets, targets, plan, noise=0.1, rng=np.random.default_rng(11))
    result = cal.fit(obs, targets, nominal)
    z = result.z_scores(cal.parameter_vector(true, offsets))
    assert np.all(np.abs(z[list(result.free)]) < 3.0), dict(zip(result.names, np.round(z, 2)))
    assert result.residual_sigma == pytest.approx(0.1, rel=0.25)
    path = cal.write_parameter_file(result, tmp_path / 'calibrated.yaml')
    for node in ('tracker', 'camera'):
        back = load_parameters(path, node)
        assert back['camera.distortion_model'] == 'rational_polynomial'
        assert back['camera.distortion'] == RATIONAL
    assert system_from_parameters(load_parameters(path, 'tracker')).camera == result.system.camera


def _one_shot_error(nominal, true, start, target):
    """Pixel error [px] after the one-shot adjustment to `target`, seen from `start`."""
    path = TargetPath('static', (target,), dwell=1.0, loop=False)
    records = simulate(
        nominal, true, path,
        LoopSettings(duration=0.99, motor_rate=500, start_angles=start),
        TrackerSettings(mode='one_shot'),
    )
    assert sum(r.commanded for r in records) == 1
    return records[0].true_pixel, records[-1].error_px


def test_tracker_told_of_the_distortion_centres_the_target_as_without_it(system):
    """
    Rendered through a distorted lens, the marker is centred only by a tracker told of it.

    The marker starts some 400 px out.  A tracker that treats its distorted pixel as the
    pinhole's locates the target where the ray of that pixel's undistorted position does
    not go: after its adjustment the target is off by about the distortion there (the
    pixel minus its undistorted position), a few px; told of the lens, as without one.
    """
    lens = with_lens(load_parameters(CONFIG), 'plumb_bob', D)
    true = system_from_parameters(lens)
    solver = Solver(system.prisms)
    aim = solver.solve((0.10, 0.05, system.target_plane_z))
    start = (aim.theta1, aim.theta2)
    target = (-0.07, 0.06)
    _, pinhole = _one_shot_error(system, system, start, target)
    pixel, told = _one_shot_error(true, true, start, target)
    _, untold = _one_shot_error(system, true, start, target)
    cx, cy = true.camera.principal_point
    assert math.dist(pixel, (cx, cy)) > 350.0  # far enough out to be distorted
    assert pinhole < 0.5 and told < 0.5
    assert abs(told - pinhole) < 0.1
    # Expected miss of the untold tracker: where its pinhole model locates the pixel against
    # where the target is, in pixels of one pixel's footprint on the plane (the plane's
    # distance from the optical centre, z5 + dt - f, times pixel / f).
    cam = system.camera
    located = locate(system, pixel, *start).target_point
    footprint = (system.target_plane_z + cam.sensor_to_prism - cam.focal_length) * (
        cam.pixel_size / cam.focal_length
    )
    expected = math.dist(located[:2], target) / footprint  # 2.10 px
    ideal = true.camera.undistort_pixel(*pixel)
    assert expected == pytest.approx(math.dist(ideal, pixel), rel=0.1)  # 2.20 px
    assert untold == pytest.approx(expected, rel=0.1)  # 2.05 px
    assert untold > 5 * told
    # And the marker centre the renderer draws is the pixel `project` gives.
    assert project(true, (*target, true.target_plane_z), *start) == pytest.approx(pixel)


def test_rendered_distorted_frame_shows_the_marker_where_project_puts_it():
    from risley_core.imaging import MarkerDetector, Renderer, RenderSettings

    true = system_from_parameters(with_lens(load_parameters(CONFIG), 'plumb_bob', D))
    renderer = Renderer(true, RenderSettings(noise_sigma=0.0))
    assert renderer.interpolation_error(0.3, 1.2) < 0.05
    aim = Solver(true.prisms).solve((0.10, 0.05, true.target_plane_z))
    angles = (aim.theta1, aim.theta2)
    for target in ((0.1, 0.05), (-0.07, 0.06), (0.12, 0.17), (2.0, 2.6)):
        pixel = project(true, (*target, true.target_plane_z), *angles)
        found = MarkerDetector().detect(renderer.render(*angles, target))
        if pixel is None or not (0 < pixel[0] < 1359 and 0 < pixel[1] < 1023):
            assert found is None
            continue
        assert found is not None
        assert math.dist((found.u, found.v), pixel) < 0.1
