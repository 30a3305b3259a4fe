"""
Tilted prisms (rotation axis, plane face): the trace, the solver, the loop, the parameters.

The tilted trace is checked against a ray tracer written here from the geometry's definition
alone: each surface an explicit plane (a point and a normal) placed with scipy's rotations,
the vector law of refraction (the paper's eq. 2) written afresh in its tangential form, and
the ray's plane intersections.  It imports nothing of `snell` or `trace`.
"""

from dataclasses import replace
import math

import numpy as np
import pytest
from risley_core.config import ConfigError, system_from_parameters
from risley_core.control import TargetPath, TrackerSettings
from risley_core.optics import (
    GeometryError,
    locate,
    perturbed,
    perturbed_from_parameters,
    project,
    Solver,
    trace,
    trace_batch,
    TraceStatus,
)
from risley_core.optics.snell import ARRAY, SCALAR
from risley_core.optics.trace import prism_constants, trace_components
from risley_core.simulation import LoopSettings, simulate
from scipy.spatial.transform import Rotation

DEG = math.pi / 180.0
# Realistic sizes (config/tolerances.yaml: 0.02 deg 1 sigma each), about 1-2 sigma.
AXIS = tuple(a * DEG for a in (0.02, -0.015, 0.01, 0.025))
FACE = tuple(a * DEG for a in (0.02, 0.03, -0.025, 0.015))


# --- an independent ray tracer --------------------------------------------------------------
def _refract(a, normal, eta):
    """Vector Snell (eq. 2): keep eta times the tangential part, complete a unit vector."""
    cos_in = a @ normal
    tangential = eta * (a - cos_in * normal)
    return tangential + math.sqrt(1.0 - tangential @ tangential) * normal


def _meet(point, a, plane_point, normal):
    """Return where the ray point + t a meets the plane (plane_point, normal)."""
    t = (plane_point - point) @ normal / (a @ normal)
    return point + t * a


def surfaces(prisms, theta1, theta2):
    """Return the planes (point, normal) of surfaces 1-4, built from rotation matrices."""
    n, alpha, d0 = prisms.refractive_index, prisms.wedge_angle, prisms.thin_end_thickness
    dp, d1 = prisms.clear_aperture, prisms.plane_separation
    z = np.array([0.0, 0.0, 1.0])
    planes = []
    for i, theta in ((0, theta1), (1, theta2)):
        ax, ay = prisms.axis_tilt[2 * i: 2 * i + 2]
        fx, fy = prisms.face_tilt[2 * i: 2 * i + 2]
        # Body -> prism frame: turned by theta about the axis, the axis tilted (extrinsic
        # x then y: R_y R_x), about the pivot at the plane face's centre.
        body = Rotation.from_euler('xy', [ax, ay]) * Rotation.from_euler('z', theta)
        pivot = np.array([0.0, 0.0, 0.0 if i == 0 else d1])
        plane_normal = body.apply(Rotation.from_euler('xy', [fx, fy]).apply(z))
        # The wedge face: thin end d0 at the rim in the body's +x.
        if i == 0:
            wedge_point = np.array([0.0, 0.0, d0 + 0.5 * dp * math.tan(alpha)])
            wedge_normal = np.array([math.sin(alpha), 0.0, math.cos(alpha)])
        else:
            wedge_point = np.array([0.0, 0.0, -(d0 + 0.5 * dp * math.tan(alpha))])
            wedge_normal = np.array([-math.sin(alpha), 0.0, math.cos(alpha)])
        wedge = (pivot + body.apply(wedge_point), body.apply(wedge_normal))
        plane = (pivot, plane_normal)
        planes += [plane, wedge] if i == 0 else [wedge, plane]
    return planes, n


def reference_trace(prisms, theta1, theta2, a0, m1, z5):
    """Return M1..M5 (5, 3) and A0..A4 (5, 3) of the ray along a0 through (m1, 0)."""
    planes, n = surfaces(prisms, theta1, theta2)
    a = np.asarray(a0, float) / np.linalg.norm(a0)
    point = np.array([m1[0], m1[1], 0.0])
    etas = (1.0 / n, n, 1.0 / n, n)
    points, directions = [], [a]
    for (plane_point, normal), eta in zip(planes, etas):
        point = _meet(point, a, plane_point, normal)
        a = _refract(a, normal, eta)
        points.append(point)
        directions.append(a)
    points.append(_meet(point, a, np.array([0.0, 0.0, z5]), np.array([0.0, 0.0, 1.0])))
    return np.array(points), np.array(directions)


def random_tilts(rng, size_deg):
    return (tuple(rng.uniform(-size_deg, size_deg, 4) * DEG),
            tuple(rng.uniform(-size_deg, size_deg, 4) * DEG))


@pytest.mark.parametrize('size_deg', [0.02, 1.0, 4.0])
def test_the_tilted_trace_agrees_with_an_independent_one(system, size_deg):
    rng = np.random.default_rng(int(size_deg * 100))
    z5 = system.target_plane_z
    worst = 0.0
    for _ in range(40):
        axis, face = random_tilts(rng, size_deg)
        prisms = replace(system.prisms, axis_tilt=axis, face_tilt=face)
        theta1, theta2 = rng.uniform(-math.pi, math.pi, 2)
        a0 = (rng.normal(0, 0.15), rng.normal(0, 0.15), 1.0)
        m1 = tuple(rng.normal(0.0, 0.005, 2))
        ref_points, ref_dirs = reference_trace(prisms, theta1, theta2, a0, m1, z5)
        got = trace(prisms, theta1, theta2, system.target_distance, a0, m1)
        assert got.status in (TraceStatus.OK, TraceStatus.VIGNETTED)
        worst = max(worst, float(np.abs(got.points - ref_points).max()),
                    float(np.abs(got.directions - ref_dirs).max()))
        assert got.points == pytest.approx(ref_points, abs=1e-12, rel=0)
        assert got.directions == pytest.approx(ref_dirs, abs=1e-12, rel=0)
    assert worst < 1e-12


def test_scalar_and_array_tilted_traces_agree(system):
    rng = np.random.default_rng(7)
    prisms = replace(system.prisms, axis_tilt=AXIS, face_tilt=FACE)
    n = 500
    t1, t2 = rng.uniform(-7, 7, n), rng.uniform(-7, 7, n)
    dirs = np.column_stack([rng.normal(0, 0.1, n), rng.normal(0, 0.1, n), np.ones(n)])
    starts = rng.normal(0.0, 0.004, (n, 2))
    batch = trace_batch(prisms, t1, t2, 1.0, dirs, starts)
    for i in range(0, n, 25):
        one = trace(prisms, t1[i], t2[i], 1.0, dirs[i], starts[i])
        assert one.points == pytest.approx(batch.points[i], abs=1e-15, rel=0)
        assert one.directions == pytest.approx(batch.directions[i], abs=1e-15, rel=0)
    # Vignetting is judged from each prism's own axis: a ray at the rim is cut as untilted.
    edge = trace(prisms, 0.0, 0.0, 1.0, (0.0, 0.0, 1.0), (0.0401, 0.0))
    assert edge.status is TraceStatus.VIGNETTED


# --- zero tilt: today's trace, bit for bit ------------------------------------------------
def _frozen_refract(ax, ay, az, nx, ny, nz, eta, ops):
    c = ax * nx + ay * ny + az * nz
    k = 1.0 - eta * eta * (1.0 - c * c)
    g = ops.sqrt(ops.clip_negative(k)) - eta * c
    return eta * ax + g * nx, eta * ay + g * ny, eta * az + g * nz, k < 0.0


def frozen_trace_components(k, c1, s1, c2, s2, ax, ay, az, mx, my, z5, ops=SCALAR):
    """`trace.trace_components` as it was before prism tilts (main at 626bc48), verbatim."""
    refract = _frozen_refract
    n, sa, ca, z2, z3, z4, r2 = k
    inv_n = 1.0 / n
    a0 = (ax, ay, az)
    m1 = (mx, my, 0.0 * mx)
    ax, ay, az, _ = refract(ax, ay, az, 0.0, 0.0, 1.0, inv_n, ops)
    a1 = (ax, ay, az)
    nx, ny, nz = c1 * sa, s1 * sa, ca
    t = (nz * z2 - nx * mx - ny * my) / (nx * ax + ny * ay + nz * az)
    px, py, pz = mx + t * ax, my + t * ay, t * az
    m2 = (px, py, pz)
    ax, ay, az, tir2 = refract(ax, ay, az, nx, ny, nz, n, ops)
    a2 = (ax, ay, az)
    nx, ny, nz = -c2 * sa, -s2 * sa, ca
    t = (nz * (z3 - pz) - nx * px - ny * py) / (nx * ax + ny * ay + nz * az)
    px, py, pz = px + t * ax, py + t * ay, pz + t * az
    m3 = (px, py, pz)
    ax, ay, az, _ = refract(ax, ay, az, nx, ny, nz, inv_n, ops)
    a3 = (ax, ay, az)
    t = (z4 - pz) / az
    px, py, pz = px + t * ax, py + t * ay, pz + t * az
    m4 = (px, py, pz)
    ax, ay, az, tir4 = refract(ax, ay, az, 0.0, 0.0, 1.0, n, ops)
    a4 = (ax, ay, az)
    t = (z5 - pz) / az
    m5 = (px + t * ax, py + t * ay, pz + t * az)
    vignetted = (
        (m1[0] * m1[0] + m1[1] * m1[1] > r2)
        | (m2[0] * m2[0] + m2[1] * m2[1] > r2)
        | (m3[0] * m3[0] + m3[1] * m3[1] > r2)
        | (m4[0] * m4[0] + m4[1] * m4[1] > r2)
    )
    return (*m1, *m2, *m3, *m4, *m5, *a0, *a1, *a2, *a3, *a4, tir2 | tir4, vignetted)


def test_zero_tilts_trace_as_today_bit_for_bit(system):
    prisms = replace(system.prisms, axis_tilt=(0.0,) * 4, face_tilt=(-0.0, 0.0, 0.0, 0.0))
    assert prisms == system.prisms and not prisms.tilted
    k = prism_constants(prisms)
    assert len(k) == 7
    rng = np.random.default_rng(11)
    n = 200_000
    t1, t2 = rng.uniform(-7, 7, n), rng.uniform(-7, 7, n)
    args = (np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2))
    dirs = np.column_stack([rng.normal(0, 0.3, n), rng.normal(0, 0.3, n), np.ones(n)])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    starts = rng.normal(0.0, 0.02, (n, 2))  # some vignetted, some totally reflected
    ray = (dirs[:, 0], dirs[:, 1], dirs[:, 2], starts[:, 0], starts[:, 1], 1.067 + 0 * t1)
    with np.errstate(invalid='ignore', divide='ignore'):
        now = trace_components(k, *args, *ray, ARRAY)
        then = frozen_trace_components(k, *args, *ray, ARRAY)
    for a, b in zip(now, then):
        assert np.array_equal(a, b, equal_nan=True)

    # The scalar trace of the same rays, a sample and every totally reflected one: where the
    # reference raises (reflected at surface 4, the ray leaves along the face: a division by
    # zero) the product must raise the same, else return the same values (NaN as NaN).
    def outcome(trace_one, one):
        try:
            return np.array(trace_one(k, *one), dtype=float)
        except (ValueError, ZeroDivisionError) as exc:
            return type(exc)

    reflected = np.flatnonzero(now[-2])
    raised = 0
    for i in sorted({*range(0, n, 997), *reflected}):
        one = [float(c[i]) for c in (*args, *ray)]
        expected, got = outcome(frozen_trace_components, one), outcome(trace_components, one)
        if isinstance(expected, type):
            assert got is expected, (i, expected, got)
            raised += 1
        else:
            assert isinstance(got, np.ndarray) and np.array_equal(got, expected, equal_nan=True), i
    assert raised > 0, 'no sample made the reference raise'  # measured: 13 of 17 reflected
    solver = Solver(prisms)
    assert not solver.refines and solver.boresight is None


# --- the solver and the loop ------------------------------------------------------------------
@pytest.fixture
def tilted(system):
    return replace(system, prisms=replace(system.prisms, axis_tilt=AXIS, face_tilt=FACE))


def test_the_solver_points_the_boresight_of_a_tilted_pair_at_the_target(tilted, system):
    z = tilted.target_plane_z
    solver = Solver.for_system(tilted)
    assert solver.refines
    big = replace(tilted, prisms=replace(tilted.prisms, axis_tilt=(0.01, -0.02, 0.015, 0.0),
                                         face_tilt=(-0.01, 0.005, 0.02, 0.01)))
    rng = np.random.default_rng(5)
    for bench in (tilted, big):
        solver = Solver.for_system(bench)
        for _ in range(15):
            r, a = rng.uniform(0.02, 0.17), rng.uniform(-math.pi, math.pi)
            target = (r * math.cos(a), r * math.sin(a), z)
            for method in ('exact', 'irm'):
                sol = solver.solve(target, current=(0.3, -0.2), method=method)
                assert sol.status == 'ok' and sol.residual < 1e-7
                for angles in ((sol.theta1, sol.theta2), sol.alternative):
                    hit = locate(bench, bench.camera.principal_point, *angles).target_point
                    assert math.dist(hit[:2], target[:2]) < 1e-7
    # solve_batch refines too.
    targets = [(0.1, 0.02, z), (-0.06, 0.09, z)]
    batch = Solver.for_system(tilted).solve_batch(targets)
    for i, target in enumerate(targets):
        hit = locate(tilted, tilted.camera.principal_point, batch.theta1[i, 0],
                     batch.theta2[i, 0]).target_point
        assert math.dist(hit[:2], target[:2]) < 1e-7


def test_project_inverts_locate_through_a_tilted_pair(tilted):
    theta1, theta2 = 0.7, -1.9
    for pixel in ((100.0, 900.0), (679.5, 511.5), (1200.0, 40.0)):
        point = locate(tilted, pixel, theta1, theta2).target_point
        assert project(tilted, point, theta1, theta2) == pytest.approx(pixel, abs=1e-6)


@pytest.mark.slow
def test_a_tracker_told_of_the_tilts_centres_the_target_one_told_nothing_does_not(
    tilted, system
):
    path = TargetPath('static', ((0.09, 0.02), (-0.05, 0.1), (0.03, -0.12)), dwell=2.0,
                      loop=False)
    settings = LoopSettings(duration=path.duration - 0.01, motor_rate=1000)

    def final_errors(nominal):
        records = simulate(nominal, tilted, path, settings, TrackerSettings(mode='one_shot'))
        return [[r.error_px for r in records if path.at(r.stamp)[2] == i][-1] for i in (0, 1, 2)]

    told = final_errors(tilted)
    assert max(told) < 0.1, told  # measured 0.013, 0.037, 0.024 px
    # Told nothing, these 1-2 sigma tilts leave 0.04, 2.1 and 1.3 px: the first point gets
    # several adjustments (the search), the others one.  Nearly all of it is the face tilts
    # (alone 0.04, 2.09, 1.34 px): their deviation, about (n - 1) x 0.03 deg, turns with the
    # prisms, so the error where the target was located is not the one where it is solved.
    # The axis tilts, turning both faces together, change the deviation at second order only
    # (alone 0.03, 0.02, 0.02 px).
    blind = final_errors(system)
    assert max(blind) > 1.0, (told, blind)


# --- parameters ---------------------------------------------------------------------------
def test_tilt_parameters_are_read_with_zeros_for_older_files(system):
    from paper import CONFIG
    from risley_core.config import load_parameters

    params = load_parameters(CONFIG)
    assert not system_from_parameters(params).prisms.tilted
    older = {k: v for k, v in params.items() if not k.endswith('_tilt_deg')}
    assert system_from_parameters(older) == system_from_parameters(params)
    bench = system_from_parameters({**params, 'prism.axis_tilt_deg': [0.02, -0.015, 0.01, 0.025],
                                    'prism.face_tilt_deg': [0.02, 0.03, -0.025, 0.015]})
    assert bench.prisms.axis_tilt == pytest.approx(AXIS, abs=1e-18)
    assert bench.prisms.face_tilt == pytest.approx(FACE, abs=1e-18)
    with pytest.raises(ConfigError, match='prism.axis_tilt_deg'):
        system_from_parameters({**params, 'prism.axis_tilt_deg': [0.0, 0.0]})
    with pytest.raises(ConfigError, match='prism.face_tilt_deg'):
        system_from_parameters({**params, 'prism.face_tilt_deg': [6.0, 0.0, 0.0, 0.0]})
    with pytest.raises(GeometryError, match='prism.axis_tilt_deg'):
        replace(system.prisms, axis_tilt=(math.nan, 0.0, 0.0, 0.0))


def test_the_sims_errors_make_the_true_tilted_bench(system, tilted):
    errors = {'errors.axis_tilt_deg': [0.02, -0.015, 0.01, 0.025],
              'errors.face_tilt_deg': [0.02, 0.03, -0.025, 0.015]}
    true = perturbed_from_parameters(system, errors)
    assert true.prisms.axis_tilt == pytest.approx(AXIS, abs=1e-18)
    assert true.prisms.face_tilt == pytest.approx(FACE, abs=1e-18)
    assert perturbed_from_parameters(system, {}) == system
    assert perturbed(tilted, axis_tilt=(0.0,) * 4) == tilted
    with pytest.raises(GeometryError, match='errors.face_tilt_deg'):
        perturbed(system, face_tilt=(0.0, 0.0))


def test_the_calibration_carries_the_tilts_through(tilted, tmp_path):
    from risley_core import calibration as cal
    from risley_core.config import load_parameters

    p = cal.parameter_vector(tilted, (0.0, 0.0))
    assert cal.system_from_vector(tilted, p) == tilted
    # The fit's vectorised projection traces the nominal's tilts, as `project` does.
    theta1, theta2 = np.array([0.4, -2.0]), np.array([1.1, 0.3])
    x, y = np.array([0.08, -0.05]), np.array([0.03, 0.1])
    u, v, ok = cal.predict(tilted, p, x, y, theta1, theta2)
    assert ok.all()
    for i in range(2):
        want = project(tilted, (x[i], y[i], tilted.target_plane_z), theta1[i], theta2[i],
                       tolerance=1e-10)
        assert (u[i], v[i]) == pytest.approx(want, abs=1e-6)
    n = len(cal.PARAMETERS)
    result = cal.CalibrationResult(
        tilted, cal.PARAMETERS, p, p, np.zeros(n), np.eye(n), (True,) * n, 0.0, 0.0, 1
    )
    path = cal.write_parameter_file(result, tmp_path / 'calibrated.yaml')
    back = system_from_parameters(load_parameters(path, 'tracker')).prisms
    assert back.axis_tilt == pytest.approx(AXIS, rel=1e-15, abs=0)
    assert back.face_tilt == pytest.approx(FACE, rel=1e-15, abs=0)
