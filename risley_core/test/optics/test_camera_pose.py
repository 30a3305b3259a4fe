"""
The camera posed against the prism pair (tilt, roll, offset): rays, projection, solving.

The posed rays are checked against a construction written apart from `trace.posed_ray`:
the pixel's point on the sensor, placed by scipy's rotation, through the optical centre.
"""

from dataclasses import replace
import math

import numpy as np
import pytest
from risley_core.config import ConfigError, system_from_parameters
from risley_core.control import TargetPath, TrackerSettings
from risley_core.optics import (
    boresight,
    camera_ray,
    CameraPose,
    GeometryError,
    locate,
    locate_batch,
    pixel_ray,
    project,
    Solver,
)
from risley_core.simulation import LoopSettings, simulate
from scipy.spatial.transform import Rotation

POSE = CameraPose(
    (math.radians(0.3), math.radians(-0.2), math.radians(0.5)), (1.0e-3, -0.5e-3)
)


@pytest.fixture
def posed(system):
    return replace(system, camera_pose=POSE)


def sensor_construction(system, u, v):
    """(A0, M1) by placing the pixel's sensor point and the optical centre, then z = 0."""
    cam, pose = system.camera, system.camera_pose
    xm, ym = (u - cam.principal_point[0]) * cam.pixel_size, (
        v - cam.principal_point[1]
    ) * cam.pixel_size
    rotation = Rotation.from_euler('xyz', pose.rotation)  # extrinsic x, y, z: Rz Ry Rx
    centre = np.array([pose.offset[0], pose.offset[1], -(cam.sensor_to_prism - cam.focal_length)])
    # The sensor lies f behind the optical centre; the image is inverted through it.
    sensor_point = centre + rotation.apply([ym, -xm, -cam.focal_length])
    direction = centre - sensor_point
    direction /= np.linalg.norm(direction)
    t = -centre[2] / direction[2]
    return direction, centre + t * direction


def test_posed_rays_agree_with_a_sensor_construction(posed):
    cam = posed.camera
    for u, v in ((0.0, 0.0), (cam.width - 1.0, 0.0), (300.5, 800.25), cam.principal_point):
        a0, m1 = camera_ray(posed, u, v)
        a_ref, m_ref = sensor_construction(posed, u, v)
        assert a0 == pytest.approx(a_ref, abs=1e-15)
        assert m1 == pytest.approx(m_ref, abs=1e-15)


def test_the_ideal_pose_is_the_papers_camera_bit_for_bit(system):
    uu, vv = np.meshgrid(np.arange(0.0, 1360.0, 97.0), np.arange(0.0, 1024.0, 89.0))
    a0, m1 = camera_ray(system, uu, vv)
    b0, n1 = pixel_ray(system.camera, uu, vv)
    assert np.array_equal(a0, b0) and np.array_equal(m1, n1)
    assert boresight(system) is None
    assert Solver.for_system(system).boresight is None


def test_project_inverts_locate_for_a_posed_camera(posed):
    theta1, theta2 = 0.7, -1.9
    for pixel in ((100.0, 900.0), (679.5, 511.5), (1200.0, 40.0)):
        point = locate(posed, pixel, theta1, theta2).target_point
        assert project(posed, point, theta1, theta2) == pytest.approx(pixel, abs=1e-6)
    batch = locate_batch(posed, np.array([100.0, 1200.0]), np.array([900.0, 40.0]), theta1,
                         theta2).target_point
    assert batch[0] == pytest.approx(locate(posed, (100.0, 900.0), theta1, theta2).target_point,
                                     abs=1e-12)


def test_the_solver_points_the_posed_boresight_at_the_target(posed, system):
    z = posed.target_plane_z
    solver = Solver.for_system(posed)
    ideal = Solver(system.prisms)
    rng = np.random.default_rng(3)
    misses = []
    for _ in range(20):
        r, a = rng.uniform(0.03, 0.16), rng.uniform(-math.pi, math.pi)
        target = (r * math.cos(a), r * math.sin(a), z)
        for method in ('exact', 'irm'):
            sol = solver.solve(target, method=method)
            assert sol.status == 'ok' and sol.residual < 1e-7
            hit = locate(posed, posed.camera.principal_point, sol.theta1, sol.theta2)
            assert hit.target_point[:2] == pytest.approx(target[:2], abs=2e-7)
            # Either solution set: the other one hits too.
            other = locate(posed, posed.camera.principal_point, *sol.alternative)
            assert other.target_point[:2] == pytest.approx(target[:2], abs=2e-7)
        # The paper's solver, blind to the pose, misses by about the tilt's image shift.
        plain = ideal.solve(target)
        misses.append(math.dist(project(posed, target, plain.theta1, plain.theta2),
                                posed.camera.principal_point))
    tilt = math.hypot(*POSE.rotation[:2])
    expected = posed.camera.focal_length * math.tan(tilt) / posed.camera.pixel_size
    assert 0.5 * expected < np.median(misses) < 2.0 * expected, (np.median(misses), expected)


@pytest.mark.slow
def test_a_tracker_told_the_pose_centres_the_target_one_told_nothing_does_not(posed, system):
    path = TargetPath('static', ((0.09, 0.02), (-0.05, 0.1)), dwell=2.0, loop=False)
    settings = LoopSettings(duration=path.duration - 0.01, motor_rate=1000)

    def final_errors(nominal):
        records = simulate(nominal, posed, path, settings, TrackerSettings(mode='one_shot'))
        return [[r.error_px for r in records if path.at(r.stamp)[2] == i][-1] for i in (0, 1)]

    assert max(final_errors(posed)) < 0.1
    # Told nothing, locating and solving share the wrong camera ray, so most of the tilt's
    # 16 px cancel in the one adjustment of the second point (the first, found by the
    # search, gets several), but not all: 2.6 px are left.
    assert max(final_errors(system)) > 1.0


def test_pose_parameters_are_read_with_zeros_for_older_files(system):
    from paper import CONFIG
    from risley_core.config import load_parameters

    params = load_parameters(CONFIG)
    assert system_from_parameters(params).camera_pose.is_ideal
    older = {k: v for k, v in params.items() if not k.startswith('camera.pose_')}
    assert system_from_parameters(older) == system_from_parameters(params)
    posed = system_from_parameters(
        {**params, 'camera.pose_rotation_deg': [0.3, -0.2, 0.5], 'camera.pose_offset': [1e-3, 0]}
    )
    assert posed.camera_pose.rotation == pytest.approx(POSE.rotation)
    with pytest.raises(ConfigError, match='camera.pose_offset'):
        system_from_parameters({**params, 'camera.pose_offset': [0.0]})
    with pytest.raises(GeometryError, match='camera.pose_rotation_deg'):
        CameraPose((math.radians(50.0), 0.0, 0.0))


def test_pose_and_lens_distortion_together_round_trip(posed):
    cam = replace(posed.camera, distortion_model='plumb_bob',
                  distortion=(-0.25, 0.1, 1e-3, -5e-4, 0.0))
    both = replace(posed, camera=cam)
    theta1, theta2 = -0.4, 2.2
    for pixel in ((60.0, 70.0), (679.5, 511.5), (1300.0, 1000.0)):
        point = locate(both, pixel, theta1, theta2).target_point
        assert project(both, point, theta1, theta2) == pytest.approx(pixel, abs=1e-6)
    # The posed rays of a distorted camera are those of its undistorted pixels.
    u, v = cam.undistort_pixel(60.0, 70.0)
    a0, _ = camera_ray(both, 60.0, 70.0)
    b0, _ = camera_ray(replace(posed, camera=posed.camera), u, v)
    assert a0 == pytest.approx(b0, abs=1e-12)


def test_the_calibration_predicts_the_pixels_of_a_posed_camera_as_project_does(posed):
    from risley_core import calibration as cal

    p = cal.parameter_vector(posed)
    xs, ys = np.array([0.09, -0.05, 0.02]), np.array([0.02, 0.1, -0.12])
    th1, th2 = np.array([0.3, 2.0, -1.0]), np.array([0.1, 1.5, -2.4])
    u, v, ok = cal.predict(posed, p, xs, ys, th1, th2)
    for i in range(3):
        expected = project(posed, (xs[i], ys[i], posed.target_plane_z), th1[i], th2[i])
        if expected is None or not ok[i]:
            continue
        assert (u[i], v[i]) == pytest.approx(expected, abs=1e-6)
    assert ok.any()
