"""
Calibration (risley_core.calibration: the plan, the fit, identifiability, the output).

Recovery of injected errors, standard errors, identifiability, the parameter file, and the
tracking improvement it buys.
"""

from dataclasses import replace
import math

import numpy as np
import pytest
from risley_core import calibration as cal
from risley_core.config import ConfigError, load_parameters, system_from_parameters
from risley_core.control import paper_static_points, TargetPath, TrackerSettings
from risley_core.optics import CameraPose, perturbed_from_parameters, Solver
from risley_core.simulation import LoopSettings, simulate
from risley_core.studies import REALISTIC_ERRORS

TARGETS = ((0.06, 0.0), (-0.055, 0.095), (-0.075, -0.13))
OFFSETS = tuple(math.radians(a) for a in REALISTIC_ERRORS['errors.encoder_offset_deg'])


def true_bench(system):
    return perturbed_from_parameters(system, REALISTIC_ERRORS)


@pytest.fixture(scope='module')
def plan(system):
    return cal.orientations(system, TARGETS, 13)


@pytest.fixture(scope='module')
def fitted(system, plan):
    true = true_bench(system)
    obs = cal.synthesize(true, OFFSETS, TARGETS, plan, noise=0.1, rng=np.random.default_rng(11))
    return cal.fit(obs, TARGETS, system), cal.parameter_vector(true, OFFSETS)


def test_each_entry_of_the_parameter_vector_is_the_bench_quantity_it_names(system):
    """Check the vector against the System's own fields, by name, and the System back from it."""
    posed = replace(system, camera_pose=CameraPose((0.01, -0.02, 0.03), (1e-4, -2e-4)))
    p = cal.parameter_vector(posed, (0.1, -0.2))
    assert len(p) == len(cal.PARAMETERS) == len(cal.PARAMETER_TABLE)
    named = dict(zip(cal.PARAMETERS, p))
    pr, cam = posed.prisms, posed.camera
    assert named == {
        'encoder_offset1': 0.1, 'encoder_offset2': -0.2,
        'focal_length': cam.focal_length,
        'principal_point_x': cam.principal_point[0], 'principal_point_y': cam.principal_point[1],
        'wedge_angle': pr.wedge_angle, 'refractive_index': pr.refractive_index,
        'plane_separation': pr.plane_separation, 'sensor_to_prism': cam.sensor_to_prism,
        'target_distance': posed.target_distance,
        'pose_rotation_x': 0.01, 'pose_rotation_y': -0.02, 'pose_rotation_z': 0.03,
        'pose_offset_x': 1e-4, 'pose_offset_y': -2e-4,
    }
    assert cal.system_from_vector(system, p) == posed
    assert cal.offsets_from_vector(p) == (0.1, -0.2)
    # A vector without the pose keeps the nominal's.
    without = [v for name, v in named.items() if name not in cal.POSE_PARAMETERS]
    assert cal.system_from_vector(posed, without) == posed
    # The encoder zeros and the principal point, which the images determine, have no prior.
    assert set(cal.DEFAULT_PRIORS).isdisjoint({'encoder_offset1', 'encoder_offset2',
                                               'principal_point_x', 'principal_point_y'})


def test_plan_keeps_the_marker_in_view_spread_over_the_image(system, plan):
    cam = system.camera
    assert len(plan) >= 50
    assert {q.target for q in plan} == {0, 1, 2}
    for q in plan:
        u, v = q.pixel
        assert 80 <= u <= cam.width - 81 and 80 <= v <= cam.height - 81
    us = np.array([q.pixel[0] for q in plan])
    vs = np.array([q.pixel[1] for q in plan])
    assert us.max() - us.min() > 0.5 * cam.width and vs.max() - vs.min() > 0.5 * cam.height
    # Both solution sets: prism 1 is visited in both half-planes of Delta.
    deltas = np.array([math.remainder(q.theta1 - q.theta2, 2 * math.pi) for q in plan])
    assert (deltas > 0).any() and (deltas < 0).any()


def test_recovers_injected_parameters_within_three_standard_errors(fitted):
    result, truth = fitted
    z = result.z_scores(truth)
    assert np.all(np.abs(z[list(result.free)]) < 3.0), dict(zip(result.names, np.round(z, 2)))
    assert result.residual_sigma == pytest.approx(0.1, rel=0.25)
    # The parameters the images determine, much better than their injected errors.
    se = dict(zip(result.names, result.standard_error))
    assert se['encoder_offset1'] < math.radians(0.01) and se['encoder_offset2'] < math.radians(
        0.01
    )
    assert se['principal_point_x'] < 0.05 and se['principal_point_y'] < 0.05


def test_standard_errors_shrink_with_more_observations(system, plan):
    true = true_bench(system)
    obs = cal.synthesize(true, OFFSETS, TARGETS, plan, noise=0.1, rng=np.random.default_rng(5))
    few = cal.fit(obs[::4], TARGETS, system)
    # The same plan observed four times (independent noise): four times the data.
    more = [
        o
        for k in range(4)
        for o in cal.synthesize(
            true, OFFSETS, TARGETS, plan, noise=0.1, rng=np.random.default_rng(20 + k)
        )
    ]
    many = cal.fit(more, TARGETS, system)
    data_driven = [
        cal.PARAMETERS.index(n)
        for n in ('encoder_offset1', 'encoder_offset2', 'principal_point_x', 'principal_point_y')
    ]
    ratio = many.standard_error[data_driven] / few.standard_error[data_driven]
    # 16x the observations: about 1/4 of the standard error.
    assert np.all(ratio < 0.4), ratio
    assert np.all(many.standard_error <= few.standard_error * 1.0001)


def test_degenerate_directions_are_detected_and_held_by_the_priors(system, plan, fitted):
    result, _ = fitted
    sv = result.data_singular_values
    # Several orders of magnitude between the best and the worst determined directions
    # (columns scaled by the prior sigmas): the weakest moves the pixels by less than
    # the noise per prior sigma, i.e. the data alone cannot fix it.
    assert sv[0] / sv[-1] > 1e3 and sv[-1] < 0.1
    weak = dict(zip(result.names, np.abs(result.weakest_direction)))
    assert weak['refractive_index'] > 0.3  # the (n - 1) alpha direction
    assert weak['encoder_offset1'] < 0.05 and weak['principal_point_x'] < 0.05
    c = {
        (a, b): result.data_correlation[i, j]
        for i, a in enumerate(result.names)
        for j, b in enumerate(result.names)
    }
    assert c['wedge_angle', 'refractive_index'] < -0.5
    assert c['plane_separation', 'target_distance'] > 0.85
    # With the priors every parameter is bounded by its prior sigma (or better).
    for name, sigma in cal.DEFAULT_PRIORS.items():
        assert result.standard_error[cal.PARAMETERS.index(name)] <= sigma
    # Only at the image centre (the boresight) f and dt do not enter at all: the fit
    # without priors finds a null direction in f and dt.
    true = true_bench(system)
    centre = [q for q in plan if math.hypot(q.pixel[0] - 679.5, q.pixel[1] - 511.5) < 1.0]
    obs = cal.synthesize(true, OFFSETS, TARGETS, centre, noise=0.1, rng=np.random.default_rng(2))
    boresight = cal.fit(
        obs,
        TARGETS,
        system,
        priors={
            k: v
            for k, v in cal.DEFAULT_PRIORS.items()
            if k not in ('focal_length', 'sensor_to_prism')
        },
    )
    null = dict(zip(boresight.names, np.abs(boresight.weakest_direction)))
    assert boresight.data_singular_values[-1] < 1e-3 * boresight.data_singular_values[0]
    assert null['focal_length'] ** 2 + null['sensor_to_prism'] ** 2 > 0.9


def test_parameter_file_round_trips(tmp_path, system, fitted):
    result, _ = fitted
    path = cal.write_parameter_file(result, tmp_path / 'calibrated.yaml')
    params = load_parameters(path, 'tracker')
    back = system_from_parameters(params)
    assert cal.parameter_vector(
        back, [math.radians(a) for a in params['motor.encoder_offset_deg']]
    ) == pytest.approx(result.estimate, rel=1e-12, abs=1e-15)
    # Overlaid on config/risley.yaml (as a second --params-file) it replaces the geometry.
    from paper import CONFIG

    base = load_parameters(CONFIG, 'tracker')
    merged = {**base, **params}
    assert system_from_parameters(merged) == back
    # Only keys config/risley.yaml gives the tracker (and the tracker declares).
    assert set(params) - set(base) == set()
    # For the tracker and the camera's CameraInfo: the simulator builds its true bench
    # from config/risley.yaml.
    camera = load_parameters(path, 'camera')
    assert set(camera) == {k for k in params if k.startswith('camera.')}
    assert camera['camera.principal_point'] == params['camera.principal_point']
    with pytest.raises(ConfigError):
        load_parameters(path, 'sim')
    # No YAML aliases, which rcl refuses (rcl reads it: test/nodes/test_node_parameters.py).
    assert '&' not in path.read_text() and '*id' not in path.read_text()


@pytest.mark.slow
def test_from_rendered_frames_the_estimates_hold_and_one_shot_rmse_falls_below_half_a_pixel(
    system, plan
):
    """
    Check the estimates from rendered frames and a one-shot RMSE below half a pixel.

    The whole chain as the simulator runs it: rendered frames on the textured background, the
    tracker's detector, the fit, then the static test.
    """
    true = true_bench(system)
    obs = cal.observe_rendered(true, OFFSETS, TARGETS, plan, detection_noise=0.1)
    result = cal.fit(obs, TARGETS, system)
    z = result.z_scores(cal.parameter_vector(true, OFFSETS))
    assert np.all(np.abs(z[list(result.free)]) < 3.0), dict(zip(result.names, np.round(z, 2)))
    points = sorted(paper_static_points(5), key=lambda p: math.atan2(p[1], p[0]))
    path = TargetPath('static', tuple(points), dwell=1.2, loop=False)
    x, y, _ = path.at(0.0)
    start = Solver(system.prisms).solve((x, y, system.target_plane_z))
    rmse = {}
    for label, model, offsets in (
        ('nominal', system, (0.0, 0.0)),
        ('calibrated', result.system, result.encoder_offsets),
    ):
        records = simulate(
            model,
            true,
            path,
            LoopSettings(
                duration=path.duration - 0.01,
                motor_rate=500,
                start_angles=(start.theta1, start.theta2),
            ),
            TrackerSettings(mode='one_shot'),
            encoder_offsets=OFFSETS,
            model_offsets=offsets,
        )
        last = [
            [r for r in records if path.at(r.stamp)[2] == i][-1].error_px
            for i in range(len(points))
        ]
        rmse[label] = float(np.sqrt(np.mean(np.square(last))))
    assert rmse['nominal'] > 1.0
    assert rmse['calibrated'] < 0.5
