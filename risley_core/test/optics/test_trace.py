"""
Forward trace (Sec. 2.1) and inverse trace from a pixel (Sec. 2.2).

Physics checks that do not reuse the code under test: Snell's law in its scalar
form at every surface, Fermat's principle solved by a general optimiser, a 2-D
principal-section calculation, and the trace run backwards.
"""

import math

import numpy as np
import pytest
from risley_core.optics import (
    locate,
    locate_batch,
    pixel_ray,
    PrismPair,
    refract,
    trace,
    trace_batch,
    TraceStatus,
)
from scipy.optimize import minimize

ANGLES = [(0.0, 0.0), (0.3, -1.2), (2.0, 2.5), (-2.8, 1.1), (math.pi, 0.0), (1.0, 1.0 + math.pi)]
RAYS = [((0, 0, 1), (0, 0)), ((0.05, -0.08, 1), (0.003, -0.002)), ((-0.1, 0.1, 1), (-0.01, 0.006))]


def normals(prisms, t1, t2):
    sa, ca = math.sin(prisms.wedge_angle), math.cos(prisms.wedge_angle)
    return [
        np.array([0, 0, 1.0]),
        np.array([math.cos(t1) * sa, math.sin(t1) * sa, ca]),
        np.array([-math.cos(t2) * sa, -math.sin(t2) * sa, ca]),
        np.array([0, 0, 1.0]),
    ]


@pytest.mark.parametrize('t1, t2', ANGLES)
@pytest.mark.parametrize('direction, start', RAYS)
def test_directions_are_unit_and_snell_holds_at_each_surface(prisms, t1, t2, direction, start):
    r = trace(prisms, t1, t2, 1.0, direction=direction, start=start)
    assert r.status is TraceStatus.OK
    n = prisms.refractive_index
    index = [1.0, n, 1.0, n, 1.0]  # medium before surface i+1 (camera side first)
    for a in r.directions:
        assert np.linalg.norm(a) == pytest.approx(1.0, abs=1e-14)
    for i, normal in enumerate(normals(prisms, t1, t2)):
        a_in, a_out = r.directions[i], r.directions[i + 1]
        # n_in sin(theta_in) = n_out sin(theta_out), and A_in, A_out, N coplanar.
        sin_in = np.linalg.norm(np.cross(a_in, normal))
        sin_out = np.linalg.norm(np.cross(a_out, normal))
        assert index[i] * sin_in == pytest.approx(index[i + 1] * sin_out, abs=1e-13)
        assert np.dot(np.cross(a_in, a_out), normal) == pytest.approx(0.0, abs=1e-13)
        assert np.dot(a_out, normal) > 0  # transmitted, not reflected


@pytest.mark.parametrize('t1, t2', ANGLES)
def test_points_lie_on_their_surfaces(prisms, t1, t2):
    r = trace(prisms, t1, t2, 0.8, direction=(0.02, 0.03, 1), start=(0.002, 0.001))
    m1, m2, m3, m4, m5 = r.points
    n = normals(prisms, t1, t2)
    assert m1[2] == 0.0
    assert np.dot(n[1], m2 - [0, 0, prisms.surface2_axial_z]) == pytest.approx(0, abs=1e-15)
    assert np.dot(n[2], m3 - [0, 0, prisms.surface3_axial_z]) == pytest.approx(0, abs=1e-15)
    assert m4[2] == pytest.approx(prisms.plane_separation, abs=1e-15)
    assert m5[2] == pytest.approx(prisms.plane_separation + 0.8, abs=1e-15)
    # Each segment runs along its direction (eq. 3).
    for i in range(4):
        seg = r.points[i + 1] - r.points[i]
        assert np.linalg.norm(np.cross(seg, r.directions[i + 1])) == pytest.approx(0, abs=1e-15)


def test_fermat_path_matches_the_trace(prisms):
    """Independent tracer: minimise the optical path M1 -> surfaces 2, 3, 4 -> M5."""
    t1, t2 = 0.7, -2.1
    r = trace(prisms, t1, t2, 1.0, direction=(0.03, -0.04, 1), start=(0.004, 0.002))
    n = prisms.refractive_index
    nrm = normals(prisms, t1, t2)
    z2, z3, d1 = prisms.surface2_axial_z, prisms.surface3_axial_z, prisms.plane_separation

    m1, m5 = r.points[0], r.points[4]
    surfaces = [(nrm[1], z2), (nrm[2], z3), (nrm[3], d1)]
    index = [n, 1.0, n, 1.0]  # medium of each segment M1-M2, M2-M3, M3-M4, M4-M5

    def points(p):  # the three free points from their (x, y) on planes 2, 3, 4
        return [
            np.array([x, y, z0 - (nv[0] * x + nv[1] * y) / nv[2]])
            for (x, y), (nv, z0) in zip(p.reshape(3, 2), surfaces)
        ]

    def path_and_gradient(p_mm):  # millimetres, for a well-scaled optimisation
        chain = [m1] + points(1e-3 * p_mm) + [m5]
        length, grad = 0.0, np.zeros(6)
        for i in range(4):
            seg = chain[i + 1] - chain[i]
            dist = np.linalg.norm(seg)
            length += index[i] * dist
            unit = index[i] * seg / dist
            for j, sign in ((i, 1.0), (i - 1, -1.0)):  # d|seg|/d(end), d/d(start)
                if 0 <= j < 3:
                    nv = surfaces[j][0]
                    dx = np.array([1.0, 0.0, -nv[0] / nv[2]])
                    dy = np.array([0.0, 1.0, -nv[1] / nv[2]])
                    grad[2 * j] += sign * unit @ dx
                    grad[2 * j + 1] += sign * unit @ dy
        return 1e3 * length, grad

    res = minimize(
        path_and_gradient,
        np.zeros(6),
        jac=True,
        method='BFGS',
        options={'gtol': 1e-14, 'maxiter': 5000},
    )
    p = 1e-3 * res.x
    assert p[0:2] == pytest.approx(r.points[1][:2], abs=2e-8)
    assert p[2:4] == pytest.approx(r.points[2][:2], abs=2e-8)
    assert p[4:6] == pytest.approx(r.points[3][:2], abs=2e-8)


def test_reversibility_back_trace_returns_to_the_camera_ray(prisms):
    t1, t2 = -0.4, 2.2
    r = trace(prisms, t1, t2, 1.0, direction=(-0.05, 0.02, 1), start=(0.003, -0.001))
    n = prisms.refractive_index
    nrm = normals(prisms, t1, t2)
    # Back from M5 along -A4; reversed normals keep A . N > 0; eta swaps.
    a = -r.directions[4]
    p = r.points[4]
    planes = [
        (nrm[3], np.array([0, 0, prisms.plane_separation]), n),
        (nrm[2], np.array([0, 0, prisms.surface3_axial_z]), 1.0 / n),
        (nrm[1], np.array([0, 0, prisms.surface2_axial_z]), n),
        (nrm[0], np.array([0, 0, 0.0]), 1.0 / n),
    ]
    back_points = []
    for normal, origin, eta in planes:
        t = np.dot(normal, origin - p) / np.dot(normal, a)
        p = p + t * a
        back_points.append(p)
        *a, tir = refract(*a, *(-normal), 1.0 / eta)
        a = np.array(a)
        assert not tir
    assert back_points[0] == pytest.approx(r.points[3], abs=1e-13)
    assert back_points[3] == pytest.approx(r.points[0], abs=1e-13)
    assert -a == pytest.approx(r.directions[0], abs=1e-13)


def test_aligned_prisms_pitch_matches_principal_section_calculation(prisms):
    """2-D Snell in the principal section for theta_r1 = theta_r2 = 0, on axis."""
    n, alpha = prisms.refractive_index, prisms.wedge_angle
    out2 = math.asin(n * math.sin(alpha))  # leaving surface 2, from its normal
    dev1 = out2 - alpha  # deviation after prism 1
    in3 = dev1 - alpha  # surface 3 normal is tilted by -alpha
    r3 = math.asin(math.sin(in3) / n)
    inside = r3 + alpha  # ray inside prism 2, from Z (=N4)
    pitch = math.asin(n * math.sin(inside))
    a4 = trace(prisms, 0.0, 0.0).direction
    assert math.atan2(math.hypot(a4[0], a4[1]), a4[2]) == pytest.approx(pitch, abs=1e-14)
    assert math.degrees(pitch) == pytest.approx(10.48, abs=0.005)  # the paper's rho_max
    assert a4[0] < 0 and a4[1] == pytest.approx(0, abs=1e-16)  # towards the thick ends


def test_deviation_is_towards_the_thick_end_and_rotates_with_the_prisms(prisms):
    for theta in (0.3, 1.9, -2.5):
        a4 = trace(prisms, theta, theta).direction
        assert math.atan2(a4[1], a4[0]) == pytest.approx(
            math.atan2(math.sin(theta + math.pi), math.cos(theta + math.pi)), abs=1e-12
        )


def test_total_internal_reflection_is_reported_not_raised():
    steep = PrismPair(1.517, math.radians(38.0), 0.002, 0.03, 0.2)
    # Tilted towards the thick end: 49 deg inside the glass at surface 2 (critical 41).
    r = trace(steep, 0.0, 0.0, 1.0, direction=(-0.3, 0.0, 1.0))
    assert r.status is TraceStatus.TIR and r.status.label == 'tir'
    b = trace_batch(steep, [0.0, 0.0], [0.0, 0.0], 1.0, directions=[[-0.3, 0, 1], [0, 0, 1]])
    assert list(b.status) == [TraceStatus.TIR, trace(steep, 0.0, 0.0, 1.0).status]


def test_ray_outside_clear_aperture_is_reported(prisms):
    assert trace(prisms, 0.0, 0.0, 1.0, start=(0.041, 0.0)).status is TraceStatus.VIGNETTED
    assert trace(prisms, 0.0, 0.0, 1.0, start=(0.039, 0.0)).status is TraceStatus.OK


def test_batch_trace_equals_single_traces(prisms):
    rng = np.random.default_rng(3)
    t1, t2 = rng.uniform(-4, 4, 50), rng.uniform(-4, 4, 50)
    d = np.column_stack([rng.normal(0, 0.05, 50), rng.normal(0, 0.05, 50), np.ones(50)])
    s = rng.normal(0, 0.003, (50, 2))
    b = trace_batch(prisms, t1, t2, 1.5, directions=d, starts=s)
    for i in range(50):
        one = trace(prisms, t1[i], t2[i], 1.5, direction=d[i], start=s[i])
        assert b.points[i] == pytest.approx(one.points, abs=1e-15)
        assert b.directions[i] == pytest.approx(one.directions, abs=1e-15)


def test_pixel_ray_follows_the_papers_mapping(system):
    cam = system.camera
    cx, cy = cam.principal_point
    a0, m1 = pixel_ray(cam, cx, cy)
    assert a0 == pytest.approx([0, 0, 1]) and m1 == pytest.approx([0, 0, 0])
    # u to the right: x_m > 0 maps to +Y_P; v down: y_m > 0 maps to -X_P (eq. 5).
    a0, m1 = pixel_ray(cam, cx + 100, cy + 50)
    xm, ym = 100 * cam.pixel_size, 50 * cam.pixel_size
    f, dt = cam.focal_length, cam.sensor_to_prism
    assert a0 == pytest.approx(np.array([-ym, xm, f]) / math.sqrt(xm**2 + ym**2 + f**2), abs=1e-15)
    assert m1 == pytest.approx([-ym * (dt - f) / f, xm * (dt - f) / f, 0], abs=1e-15)
    # M1 lies on the ray from the optical centre at z = -(dt - f).
    centre = np.array([0, 0, -(dt - f)])
    assert np.linalg.norm(np.cross(m1 - centre, a0)) == pytest.approx(0, abs=1e-15)


def test_locate_of_the_image_centre_is_the_boresight(system):
    cx, cy = system.camera.principal_point
    r = locate(system, (cx, cy), 1.1, -0.3)
    assert r.target_point == pytest.approx(trace(system.prisms, 1.1, -0.3, 1.0).target_point)
    b = locate_batch(system, np.array([cx, 10.0]), np.array([cy, 20.0]), 1.1, -0.3)
    assert b.target_point[0] == pytest.approx(r.target_point)
    assert b.target_point[1] == pytest.approx(locate(system, (10, 20), 1.1, -0.3).target_point)


def test_locate_rejects_non_finite_pixels(system):
    with pytest.raises(ValueError, match='finite'):
        locate(system, (float('nan'), 3.0), 0.0, 0.0)
