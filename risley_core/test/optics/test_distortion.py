"""Lens distortion of the camera model: OpenCV's plumb_bob and rational_polynomial."""

from dataclasses import replace
import math

import cv2
import numpy as np
import pytest
from risley_core.optics import (
    Camera,
    GeometryError,
    image_ray,
    locate,
    locate_batch,
    perturbed,
    pixel_ray,
    project,
    System,
)
from risley_core.optics.trace import prism_constants, trace_components

PLUMB_BOB = ('plumb_bob', (-0.25, 0.1, 1e-3, -5e-4, 0.0))
RATIONAL = ('rational_polynomial', (-0.25, 0.1, 1e-3, -5e-4, 0.02, 0.05, -0.01, 0.003))
ZEROS = [('plumb_bob', (0.0,) * 5), ('rational_polynomial', (0.0,) * 8), ('none', ())]


def distorted(camera, model):
    return replace(camera, distortion_model=model[0], distortion=model[1])


def sensor_grid(camera, step=7.3):
    """Pixels over the whole sensor, edges and corners included [px]."""
    u = np.append(np.arange(-0.5, camera.width - 0.5, step), camera.width - 0.5)
    v = np.append(np.arange(-0.5, camera.height - 0.5, step), camera.height - 0.5)
    return np.meshgrid(u, v)


def camera_matrix(camera):
    cx, cy = camera.principal_point
    return np.array([[camera.fx, 0.0, cx], [0.0, camera.fx, cy], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize('model', [PLUMB_BOB, RATIONAL])
def test_pixel_undistort_distort_round_trip_within_1e_9_px(system, model):
    cam = distorted(system.camera, model)
    u, v = sensor_grid(cam)
    ui, vi = cam.undistort_pixel(u, v)
    assert np.isfinite(ui).all() and np.isfinite(vi).all()
    assert np.abs(ui - u).max() > 10.0  # the distortion is not negligible at the corners
    u2, v2 = cam.distort_pixel(ui, vi)
    assert np.abs(u2 - u).max() < 1e-9 and np.abs(v2 - v).max() < 1e-9
    # Scalars (the tracker's one pixel) the same way, as Python floats.
    su, sv = cam.undistort_pixel(3.25, 1000.5)
    assert isinstance(su, float)
    assert cam.distort_pixel(su, sv) == pytest.approx((3.25, 1000.5), abs=1e-9)


@pytest.mark.parametrize('model', [PLUMB_BOB, RATIONAL])
def test_undistortion_agrees_with_cv2_undistort_points(system, model):
    cam = distorted(system.camera, model)
    u, v = sensor_grid(cam, 13.1)
    ui, vi = cam.undistort_pixel(u, v)
    k = camera_matrix(cam)
    points = np.stack([u.ravel(), v.ravel()], axis=-1)[:, None, :]
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-13)
    ref = cv2.undistortPoints(points, k, np.array(cam.distortion), P=k, criteria=criteria)
    assert np.abs(ref[:, 0, 0] - ui.ravel()).max() < 1e-6
    assert np.abs(ref[:, 0, 1] - vi.ravel()).max() < 1e-6


@pytest.mark.parametrize('model', [PLUMB_BOB, RATIONAL])
def test_distortion_agrees_with_cv2_project_points(system, model):
    cam = distorted(system.camera, model)
    rng = np.random.default_rng(3)
    # Points in the camera frame (x right, y down, z along the axis) seen over the sensor.
    x, y = rng.uniform(-0.3, 0.3, 500), rng.uniform(-0.22, 0.22, 500)
    z = rng.uniform(0.5, 3.0, 500)
    obj = np.stack([x * z, y * z, z], axis=-1)
    k = camera_matrix(cam)
    ref, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), k, np.array(cam.distortion))
    cx, cy = cam.principal_point
    u, v = cam.distort_pixel(cx + cam.fx * obj[:, 0] / z, cy + cam.fx * obj[:, 1] / z)
    assert np.abs(ref[:, 0, 0] - u).max() < 1e-6 and np.abs(ref[:, 0, 1] - v).max() < 1e-6


def _pinhole_project(system, point, theta1, theta2, tolerance=1e-6, max_iterations=30):
    """`project` as it was before the lens model: the pinhole written out inline."""
    x, y, z = point
    cam = system.camera
    k = prism_constants(system.prisms)
    c1, s1, c2, s2 = math.cos(theta1), math.sin(theta1), math.cos(theta2), math.sin(theta2)
    f, scale = cam.focal_length, (cam.sensor_to_prism - cam.focal_length) / cam.focal_length
    cx, cy = cam.principal_point

    def hit(u, v):
        xm, ym = (u - cx) * cam.pixel_size, (v - cy) * cam.pixel_size
        norm = math.sqrt(xm * xm + ym * ym + f * f)
        out = trace_components(
            k, c1, s1, c2, s2, -ym / norm, xm / norm, f / norm, -ym * scale, xm * scale, z
        )
        return out[12] - x, out[13] - y

    u, v, h = cx, cy, 0.5
    for _ in range(max_iterations):
        fx, fy = hit(u, v)
        ax, ay = hit(u + h, v)
        bx, by = hit(u, v + h)
        j11, j21, j12, j22 = (ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h
        det = j11 * j22 - j12 * j21
        du, dv = (j22 * fx - j12 * fy) / det, (-j21 * fx + j11 * fy) / det
        u, v = u - du, v - dv
        if abs(du) < tolerance and abs(dv) < tolerance:
            return u, v
    return None


@pytest.mark.parametrize('model', ZEROS)
def test_zero_distortion_gives_the_pinhole_numbers_exactly(system, model):
    cam = distorted(system.camera, model)
    assert not cam.distorted
    zero = System(system.prisms, cam, system.target_distance)
    u, v = sensor_grid(cam, 37.7)
    # The pinhole of eqs. (5), (6) written out.
    cx, cy = cam.principal_point
    a0, m1 = image_ray((u - cx) * cam.pixel_size, (v - cy) * cam.pixel_size,
                       cam.focal_length, cam.sensor_to_prism)
    b0, n1 = pixel_ray(cam, u, v)
    assert np.array_equal(a0, b0) and np.array_equal(m1, n1)
    got = locate_batch(zero, u, v, 0.3, -1.1).target_point
    ref = locate_batch(system, u, v, 0.3, -1.1).target_point
    assert np.array_equal(got, ref)
    one = locate(zero, (100.25, 900.5), 0.3, -1.1).target_point
    assert np.array_equal(one, locate(system, (100.25, 900.5), 0.3, -1.1).target_point)
    for point in [(0.1, 0.05, system.target_plane_z), (-0.07, 0.12, 2.5)]:
        assert project(zero, point, 0.3, -1.1) == _pinhole_project(zero, point, 0.3, -1.1)


@pytest.mark.parametrize('model', [PLUMB_BOB, RATIONAL])
def test_project_returns_the_distorted_pixel_locate_inverts(system, model):
    true = System(system.prisms, distorted(system.camera, model), system.target_distance)
    for point, angles in [((0.1, 0.05), (0.3, -1.1)), ((-0.12, 0.02), (2.0, 2.9))]:
        p = (*point, true.target_plane_z)
        pix = project(true, p, *angles, tolerance=1e-10)
        ideal = project(system, p, *angles, tolerance=1e-10)
        assert pix == pytest.approx(true.camera.distort_pixel(*ideal), abs=1e-8)
        assert math.dist(pix, ideal) > 1.0
        hit = locate(true, pix, *angles).target_point
        assert hit[:2] == pytest.approx(point, abs=1e-9)
        # A guess (a distorted pixel) converges to the same pixel.
        again = project(true, p, *angles, guess=(pix[0] + 5.0, pix[1] - 3.0), tolerance=1e-10)
        assert again == pytest.approx(pix, abs=1e-8)


@pytest.mark.parametrize(
    ('model', 'coefficients', 'says'),
    [
        ('fisheye', (0.0,) * 4, "camera.distortion_model = 'fisheye'"),
        ('plumb_bob', (0.1, 0.0, 0.0, 0.0), '5 numbers (k1, k2, p1, p2, k3) with '
         "camera.distortion_model 'plumb_bob'"),
        ('rational_polynomial', (0.1,) * 5, '8 numbers (k1, k2, p1, p2, k3, k4, k5, k6) with '
         "camera.distortion_model 'rational_polynomial'"),
        ('none', (0.1, 0.0, 0.0, 0.0, 0.0), "all zero with camera.distortion_model 'none'"),
        ('plumb_bob', (math.nan, 0.0, 0.0, 0.0, 0.0), 'a finite number'),
        ('plumb_bob', (-3.0, 0.0, 0.0, 0.0, 0.0), 'one-to-one over the sensor'),
        ('plumb_bob', (0.0, -20.0, 0.0, 0.0, 0.0), 'one-to-one over the sensor'),
    ],
)
def test_bad_distortion_is_refused_naming_the_parameters(system, model, coefficients, says):
    with pytest.raises(GeometryError, match='camera.distortion') as err:
        replace(system.camera, distortion_model=model, distortion=coefficients)
    assert says in str(err.value)


def test_perturbed_adds_distortion_errors_in_the_nominal_model(system):
    delta = (-0.25, 0.1, 1e-3, -5e-4, 0.0)
    true = perturbed(system, distortion=delta)
    assert true.camera.distortion_model == 'plumb_bob' and true.camera.distortion == delta
    assert perturbed(system, distortion=(0.0,) * 5) == system
    nominal = System(system.prisms, distorted(system.camera, RATIONAL), system.target_distance)
    more = perturbed(nominal, distortion=(0.01,) + (0.0,) * 7)
    assert more.camera.distortion_model == 'rational_polynomial'
    assert more.camera.distortion[0] == pytest.approx(-0.24)
    with pytest.raises(GeometryError, match='errors.distortion'):
        perturbed(nominal, distortion=(0.01,) + (0.0,) * 4)
    with pytest.raises(GeometryError, match='errors.distortion'):
        perturbed(system, distortion=(0.01,) + (0.0,) * 7)


def test_camera_default_has_no_distortion(system):
    assert system.camera.distortion_model == 'none'
    assert system.camera.distortion == ()
    assert Camera(0.016, 6.45e-6, 1360, 1024, (679.5, 511.5), 0.06).distorted is False
