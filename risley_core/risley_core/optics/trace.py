"""
Forward ray trace through the prism pair (Sec. 2.1) and image-based inverse trace (Sec. 2.2).

The forward ray trace runs through the prism pair (Sec. 2.1); the image-based inverse ray
trace goes from a pixel to the target (Sec. 2.2).

Frames, normals and angles are those of `risley_core.optics.geometry`.  The trace runs
from the camera towards the target: A0 is the ray leaving the camera, M1 its point
on surface 1, A_i the direction after surface i and M_{i+1} the next intersection
(eq. 3), M5 on the target plane z = D1 + D2.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
import math

import numpy as np
from risley_core.optics.geometry import Camera, CameraPose, PrismPair, System
from risley_core.optics.snell import ARRAY, refract, SCALAR

__all__ = [
    'TraceStatus',
    'RayTrace',
    'BatchTrace',
    'trace',
    'trace_batch',
    'pixel_ray',
    'image_ray',
    'posed_ray',
    'camera_ray',
    'boresight',
    'locate',
    'locate_batch',
    'project',
    'pair_constants',
    'prism_constants',
    'tilt_constants',
]


class TraceStatus(IntEnum):
    """
    How a traced ray ended: `RayTrace.status`, and the codes of `BatchTrace.status`.

    After TIR or vignetting the points beyond that surface are not meaningful.
    """

    OK = 0
    TIR = 1  # totally internally reflected at a glass -> air surface
    VIGNETTED = 2  # crosses a prism face outside the clear aperture

    @property
    def label(self) -> str:
        """Return the name the command prints: "ok", "tir" or "vignetted"."""
        return self.name.lower()


def pair_constants(n, alpha, d0, dp, d1, sin=math.sin, cos=math.cos, tan=math.tan) -> tuple:
    """
    Return what the inner loop needs from (n, alpha, d0, Dp, D1).

    With numpy's sin, cos and tan it also takes complex values (complex-step derivatives,
    `analysis`).
    """
    lift = 0.5 * dp * tan(alpha)  # the axis sits this much deeper than the thin end
    return (n, sin(alpha), cos(alpha), d0 + lift, d1 - d0 - lift, d1, (0.5 * dp) ** 2)


def tilt_constants(prisms: PrismPair) -> tuple:
    """
    Return what the trace of a tilted pair needs beyond `pair_constants`.

    (A_1, F_1 Z, A_2, F_2 Z): the axis tilts row by row (9 floats each) and the plane
    faces' body normals (`PrismPair.axis_rotation`, `PrismPair.face_normal`).
    """
    return tuple(
        part
        for i in (1, 2)
        for part in (tuple(prisms.axis_rotation(i).ravel().tolist()), prisms.face_normal(i))
    )


def prism_constants(prisms: PrismPair) -> tuple:
    """
    Return `pair_constants` of a prism pair, computed once per pair.

    A tilted pair (`PrismPair.tilted`) has its `tilt_constants` appended as an eighth
    element, which makes `trace_components` trace its general planes.
    """
    k = pair_constants(
        prisms.refractive_index,
        prisms.wedge_angle,
        prisms.thin_end_thickness,
        prisms.clear_aperture,
        prisms.plane_separation,
    )
    return k + (tilt_constants(prisms),) if prisms.tilted else k


def trace_components(k, c1, s1, c2, s2, ax, ay, az, mx, my, z5, ops=SCALAR):
    """
    Trace ray (A0, M1) through surfaces 1-4 to the plane z = z5.

    k: `prism_constants`; (c1, s1), (c2, s2): cos and sin of theta_r1, theta_r2.
    Works on floats or on numpy arrays (with ops=ARRAY).  Returns the components of
    M1..M5 and A0..A4 as a flat tuple of 30 values, then the tir and vignetted flags.
    M1 is given on the plane z = 0; with a tilted pair (eight constants) the ray is
    traced through the general planes (`_trace_tilted`) and M1 returned on surface 1.
    """
    if len(k) != 7:
        return _trace_tilted(k, c1, s1, c2, s2, ax, ay, az, mx, my, z5, ops)
    n, sa, ca, z2, z3, z4, r2 = k
    inv_n = 1.0 / n
    a0 = (ax, ay, az)
    m1 = (mx, my, 0.0 * mx)
    # Surface 1 (z = 0, N1 = Z): air -> glass.
    ax, ay, az, _ = refract(ax, ay, az, 0.0, 0.0, 1.0, inv_n, ops)
    a1 = (ax, ay, az)
    # Surface 2: plane through (0, 0, z2) with N2 = [c1 sa, s1 sa, ca]; glass -> air.
    nx, ny, nz = c1 * sa, s1 * sa, ca
    t = (nz * z2 - nx * mx - ny * my) / (nx * ax + ny * ay + nz * az)
    px, py, pz = mx + t * ax, my + t * ay, t * az
    m2 = (px, py, pz)
    ax, ay, az, tir2 = refract(ax, ay, az, nx, ny, nz, n, ops)
    a2 = (ax, ay, az)
    # Surface 3: plane through (0, 0, z3) with N3 = [-c2 sa, -s2 sa, ca]; air -> glass.
    nx, ny, nz = -c2 * sa, -s2 * sa, ca
    t = (nz * (z3 - pz) - nx * px - ny * py) / (nx * ax + ny * ay + nz * az)
    px, py, pz = px + t * ax, py + t * ay, pz + t * az
    m3 = (px, py, pz)
    ax, ay, az, _ = refract(ax, ay, az, nx, ny, nz, inv_n, ops)
    a3 = (ax, ay, az)
    # Surface 4 (z = D1, N4 = Z): glass -> air.
    t = (z4 - pz) / az
    px, py, pz = px + t * ax, py + t * ay, pz + t * az
    m4 = (px, py, pz)
    ax, ay, az, tir4 = refract(ax, ay, az, 0.0, 0.0, 1.0, n, ops)
    a4 = (ax, ay, az)
    # Target plane z = z5.
    t = (z5 - pz) / az
    m5 = (px + t * ax, py + t * ay, pz + t * az)
    vignetted = (
        (m1[0] * m1[0] + m1[1] * m1[1] > r2)
        | (m2[0] * m2[0] + m2[1] * m2[1] > r2)
        | (m3[0] * m3[0] + m3[1] * m3[1] > r2)
        | (m4[0] * m4[0] + m4[1] * m4[1] > r2)
    )
    return (*m1, *m2, *m3, *m4, *m5, *a0, *a1, *a2, *a3, *a4, tir2 | tir4, vignetted)


def _turn(m, x, y, z):
    """Return the 3x3 matrix `m` (9 floats, row by row) applied to (x, y, z)."""
    return (
        m[0] * x + m[1] * y + m[2] * z,
        m[3] * x + m[4] * y + m[5] * z,
        m[6] * x + m[7] * y + m[8] * z,
    )


def _trace_tilted(k, c1, s1, c2, s2, ax, ay, az, mx, my, z5, ops):
    """
    `trace_components` through a tilted pair: each surface a plane N . P = d.

    The planes of `geometry` (prism tilts): with the pivots on Z_P and A_i orthogonal,
    d = 0 (surface 1), z_2 cos(alpha) (2), D1 N3_z + (z_3 - D1) cos(alpha) (3) and D1 N4_z
    (4).  Vignetting is judged by the distance from each prism's own rotation axis.
    """
    n, sa, ca, z2, z3, z4, r2, (a1, f1, a2, f2) = k
    inv_n = 1.0 / n
    a0 = (ax, ay, az)
    # Surface 1: N1 = A_1 R_z(theta_r1) F_1 Z through O_P; the ray passes (mx, my, 0).
    fx, fy, fz = f1
    nx, ny, nz = _turn(a1, c1 * fx - s1 * fy, s1 * fx + c1 * fy, fz)
    t = -(nx * mx + ny * my) / (nx * ax + ny * ay + nz * az)
    px, py, pz = mx + t * ax, my + t * ay, t * az
    m1 = (px, py, pz)
    ax, ay, az, _ = refract(ax, ay, az, nx, ny, nz, inv_n, ops)
    a1d = (ax, ay, az)
    # Surface 2: N2 = A_1 [c1 sa, s1 sa, ca] through A_1 (0, 0, z2); glass -> air.
    nx, ny, nz = _turn(a1, c1 * sa, s1 * sa, ca)
    t = (z2 * ca - nx * px - ny * py - nz * pz) / (nx * ax + ny * ay + nz * az)
    px, py, pz = px + t * ax, py + t * ay, pz + t * az
    m2 = (px, py, pz)
    ax, ay, az, tir2 = refract(ax, ay, az, nx, ny, nz, n, ops)
    a2d = (ax, ay, az)
    # Surface 3: N3 = A_2 [-c2 sa, -s2 sa, ca] through (0, 0, D1) + A_2 (0, 0, z3 - D1).
    nx, ny, nz = _turn(a2, -c2 * sa, -s2 * sa, ca)
    d = z4 * nz + (z3 - z4) * ca
    t = (d - nx * px - ny * py - nz * pz) / (nx * ax + ny * ay + nz * az)
    px, py, pz = px + t * ax, py + t * ay, pz + t * az
    m3 = (px, py, pz)
    ax, ay, az, _ = refract(ax, ay, az, nx, ny, nz, inv_n, ops)
    a3d = (ax, ay, az)
    # Surface 4: N4 = A_2 R_z(theta_r2) F_2 Z through (0, 0, D1); glass -> air.
    fx, fy, fz = f2
    nx, ny, nz = _turn(a2, c2 * fx - s2 * fy, s2 * fx + c2 * fy, fz)
    t = (nz * z4 - nx * px - ny * py - nz * pz) / (nx * ax + ny * ay + nz * az)
    px, py, pz = px + t * ax, py + t * ay, pz + t * az
    m4 = (px, py, pz)
    ax, ay, az, tir4 = refract(ax, ay, az, nx, ny, nz, n, ops)
    a4d = (ax, ay, az)
    # Target plane z = z5.
    t = (z5 - pz) / az
    m5 = (px + t * ax, py + t * ay, pz + t * az)

    def outside(m, axis, z0):
        # Squared distance of m from the axis through (0, 0, z0) along `axis` beyond r2.
        x, y, z = m[0], m[1], m[2] - z0
        along = axis[0] * x + axis[1] * y + axis[2] * z
        return x * x + y * y + z * z - along * along > r2

    e1, e2 = (a1[2], a1[5], a1[8]), (a2[2], a2[5], a2[8])
    vignetted = (
        outside(m1, e1, 0.0) | outside(m2, e1, 0.0) | outside(m3, e2, z4) | outside(m4, e2, z4)
    )
    return (*m1, *m2, *m3, *m4, *m5, *a0, *a1d, *a2d, *a3d, *a4d, tir2 | tir4, vignetted)


@dataclass(frozen=True)
class RayTrace:
    """One traced ray: points M1..M5 (rows of `points`) and directions A0..A4."""

    points: np.ndarray  # (5, 3) [m]; M5 is NaN when no target plane was given
    directions: np.ndarray  # (5, 3) unit vectors
    status: TraceStatus

    @property
    def exit_point(self) -> np.ndarray:
        """M4, where the ray leaves surface 4 [m]."""
        return self.points[3]

    @property
    def direction(self) -> np.ndarray:
        """A4, the emergent direction."""
        return self.directions[4]

    @property
    def target_point(self) -> np.ndarray:
        """M5, the intersection with the target plane [m]."""
        return self.points[4]


@dataclass(frozen=True)
class BatchTrace:
    """
    Traced rays of any batch shape S.

    `points` [m], `directions` are S + (5, 3), `status` S codes (`TraceStatus` values, int).
    """

    points: np.ndarray
    directions: np.ndarray
    status: np.ndarray

    @property
    def exit_point(self) -> np.ndarray:
        """M4 of every ray, S + (3,) [m]."""
        return self.points[..., 3, :]

    @property
    def direction(self) -> np.ndarray:
        """A4 of every ray, S + (3,) unit vectors."""
        return self.directions[..., 4, :]

    @property
    def target_point(self) -> np.ndarray:
        """M5 of every ray, S + (3,) [m]; NaN where no target plane was given."""
        return self.points[..., 4, :]


def _status_code(tir, vignetted):
    return np.where(
        tir, TraceStatus.TIR, np.where(vignetted, TraceStatus.VIGNETTED, TraceStatus.OK)
    )


def _unit(v) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in v)
    norm = math.sqrt(x * x + y * y + z * z)
    if not (norm > 0.0 and math.isfinite(norm)) or z <= 0.0:
        raise ValueError(f'direction {v!r} must be finite with a positive z component')
    return x / norm, y / norm, z / norm


def trace(
    prisms: PrismPair,
    theta1: float,
    theta2: float,
    distance: float | None = None,
    direction=(0.0, 0.0, 1.0),
    start=(0.0, 0.0),
) -> RayTrace:
    """
    Trace the ray leaving the camera along `direction` from `start` (x, y on surface 1).

    With prism angles theta1, theta2 [rad]; M5 at D2 = `distance` [m].

    Implements eq. (3): Snell refraction (eq. 2) at surfaces 1-4, then the target plane.

    Parameters
    ----------
    prisms : PrismPair
        the prism pair.
    theta1 : float
        rotation angle theta_r1 of prism 1 [rad].
    theta2 : float
        rotation angle theta_r2 of prism 2 [rad].
    distance : float | None
        D2 [m] of the target plane beyond surface 4; None: M5 is NaN.
    direction
        A0 in the prism frame, normalised here; needs z > 0.
    start
        (x, y) of M1 on surface 1 [m].

    Returns
    -------
    RayTrace
        The `RayTrace`; its status says whether the ray was totally internally reflected or
        vignetted (then the points after that surface are not meaningful).

    Raises
    ------
    ValueError
        `direction` is not finite or has no positive z component.

    Examples
    --------
    The paper's pair (n = 1.517, alpha = 10 deg, d0 = 5 mm, Dp = 80 mm, D1 = 67 mm), both
    prisms at 0: the boresight leaves deviated the most, rho_max, towards theta + pi.

    >>> import math
    >>> from risley_core.optics import PrismPair, trace
    >>> prisms = PrismPair(1.517, math.radians(10.0), 0.005, 0.080, 0.067)
    >>> ray = trace(prisms, 0.0, 0.0, distance=1.0)
    >>> ray.status
    <TraceStatus.OK: 0>
    >>> round(math.degrees(math.acos(ray.direction[2])), 2)  # rho_max [deg]
    10.48
    >>> ray.exit_point.round(4).tolist()  # M4 [m], off the axis by d_m
    [-0.0054, 0.0, 0.067]
    >>> ray.target_point.round(4).tolist()  # M5 on the plane 1 m beyond surface 4 [m]
    [-0.1904, 0.0, 1.067]

    A ray that enters outside the clear aperture is reported, not raised:

    >>> trace(prisms, 0.0, 0.0, 1.0, start=(0.041, 0.0)).status.label
    'vignetted'

    """
    ax, ay, az = _unit(direction)
    z5 = math.nan if distance is None else prisms.plane_separation + float(distance)
    k = prism_constants(prisms)
    c1, s1, c2, s2 = math.cos(theta1), math.sin(theta1), math.cos(theta2), math.sin(theta2)
    mx, my = float(start[0]), float(start[1])
    try:
        out = trace_components(k, c1, s1, c2, s2, ax, ay, az, mx, my, z5)
    except (ZeroDivisionError, ValueError):
        # A ray that failed (TIR) can divide by zero further on; numpy gives inf/NaN.
        f = np.float64
        with np.errstate(invalid='ignore', divide='ignore'):
            out = trace_components(
                k, f(c1), f(s1), f(c2), f(s2), f(ax), f(ay), f(az), f(mx), f(my), f(z5), ops=ARRAY
            )
    values = np.array(out[:30], dtype=float)
    status = TraceStatus(int(_status_code(out[30], out[31])))
    return RayTrace(values[:15].reshape(5, 3), values[15:].reshape(5, 3), status)


def trace_batch(
    prisms: PrismPair, theta1, theta2, distance=None, directions=None, starts=None
) -> BatchTrace:
    """
    Vectorised `trace`: theta1, theta2 (N,), directions (N, 3), starts (N, 2).

    Parameters
    ----------
    prisms : PrismPair
        the prism pair.
    theta1
        theta_r1 [rad], any shape broadcast with the others.
    theta2
        theta_r2 [rad].
    distance
        D2 [m] (scalar or broadcast); None: M5 is NaN.
    directions
        A0 (..., 3), normalised here; None: the boresight [0, 0, 1].
    starts
        M1 (..., 2) [m] on surface 1; None: the origin.

    Returns
    -------
    BatchTrace
        A `BatchTrace` of the broadcast shape; never raises for a failed ray (its status code says
        so).

    """
    theta1, theta2 = np.asarray(theta1, float), np.asarray(theta2, float)
    directions = np.asarray([0.0, 0.0, 1.0] if directions is None else directions, float)
    starts = np.asarray([0.0, 0.0] if starts is None else starts, float)
    shape = np.broadcast_shapes(
        theta1.shape, theta2.shape, directions.shape[:-1], starts.shape[:-1]
    )
    theta1, theta2 = np.broadcast_to(theta1, shape), np.broadcast_to(theta2, shape)
    directions = np.broadcast_to(directions, shape + (3,))
    directions = directions / np.linalg.norm(directions, axis=-1, keepdims=True)
    starts = np.broadcast_to(starts, shape + (2,))
    z5 = np.nan if distance is None else prisms.plane_separation + np.asarray(distance, float)
    with np.errstate(invalid='ignore', divide='ignore'):
        out = trace_components(
            prism_constants(prisms),
            np.cos(theta1),
            np.sin(theta1),
            np.cos(theta2),
            np.sin(theta2),
            directions[..., 0],
            directions[..., 1],
            directions[..., 2],
            starts[..., 0],
            starts[..., 1],
            z5 + 0.0 * theta1,
            ARRAY,
        )
    values = np.stack(np.broadcast_arrays(*out[:30]), axis=-1)
    return BatchTrace(
        values[..., :15].reshape(shape + (5, 3)),
        values[..., 15:].reshape(shape + (5, 3)),
        _status_code(out[30], out[31]),
    )


def pixel_ray(camera: Camera, u, v):
    """
    Pixel (u, v) -> camera ray in the prism frame: (A0, M1), eqs. (4)-(6).

    A distorted camera's pixel is undistorted first (`Camera.image_coordinates`, Newton to
    well below 1e-9 px, 3-4 passes over the sensor for k1 = -0.25).  Works on scalars or
    arrays; returns arrays of shape (..., 3).
    """
    xm, ym = camera.image_coordinates(u, v)
    return image_ray(xm, ym, camera.focal_length, camera.sensor_to_prism)


def image_ray(xm, ym, f, dt):
    """
    Map image point (x_m, y_m) [m] -> (A0, M1) in the prism frame.

    A0^P = [-y_m, x_m, f] / |.| and M1 = [-y_m, x_m, 0] (dt - f) / f (eqs. 5, 6).
    Plain arithmetic on numpy values, so complex f or dt pass through.
    """
    xm, ym = np.asarray(xm), np.asarray(ym)
    norm = np.sqrt(xm * xm + ym * ym + f * f)
    a0 = np.stack(np.broadcast_arrays(-ym / norm, xm / norm, f / norm), axis=-1)
    scale = (dt - f) / f
    m1 = np.stack(np.broadcast_arrays(-ym * scale, xm * scale, 0.0 * xm * scale), axis=-1)
    return a0, m1


def posed_ray(pose: CameraPose, a0, m1, f: float, dt: float):
    """
    Move camera rays (A0, M1) of the paper's placement to the camera posed by `pose`.

    The direction turns by R (`CameraPose.matrix`), the ray leaves the moved optical centre
    (o_x, o_y, -(dt - f)), M1 is its point on surface 1.  The ideal pose returns the rays as
    they are.
    """
    if pose.is_ideal:
        return a0, m1
    a = np.asarray(a0) @ pose.matrix.T
    ox, oy = pose.offset
    t = (dt - f) / a[..., 2]
    m1 = np.stack(np.broadcast_arrays(ox + t * a[..., 0], oy + t * a[..., 1], 0.0 * t), axis=-1)
    return a, m1


def camera_ray(system: System, u, v):
    """Pixel (u, v) -> the ray (A0, M1) of the system's camera as it is posed (arrays)."""
    cam = system.camera
    a0, m1 = pixel_ray(cam, u, v)
    return posed_ray(system.camera_pose, a0, m1, cam.focal_length, cam.sensor_to_prism)


def boresight(system: System) -> tuple[tuple[float, float, float], tuple[float, float]] | None:
    """
    Return the ray of the principal point: ((A0), (M1 x, y)); None for the paper's placement.

    The inverse solvers point this ray at the target (`Solver(boresight=...)`); the paper's
    is A0 = Z_P from the centre of surface 1.
    """
    if system.camera_pose.is_ideal:
        return None
    a0, m1 = camera_ray(system, *system.camera.principal_point)
    return (float(a0[0]), float(a0[1]), float(a0[2])), (float(m1[0]), float(m1[1]))


def locate(
    system: System, pixel, theta1: float, theta2: float, distance: float | None = None
) -> RayTrace:
    """
    Image-based inverse ray trace: locate the target M5 seen at `pixel` (u, v) [px].

    M5 is on the plane at D2 = `distance` (default: the system's).

    The camera ray of the pixel (eqs. 4-6, `pixel_ray`) traced through the prisms at
    theta1, theta2 [rad] (eq. 3, `trace`).

    Raises
    ------
    ValueError
        the pixel is not finite.

    Examples
    --------
    The paper's bench, D2 = 1 m: the centre pixel sees where the boresight points, and the
    target a pixel sees projects back onto that pixel (`project`).

    >>> import math
    >>> from risley_core.optics import Camera, locate, PrismPair, project, System
    >>> prisms = PrismPair(1.517, math.radians(10.0), 0.005, 0.080, 0.067)
    >>> camera = Camera(0.016, 6.45e-6, 1360, 1024, (679.5, 511.5), 0.060)
    >>> system = System(prisms, camera, target_distance=1.0)
    >>> locate(system, (679.5, 511.5), 0.0, 0.0).target_point.round(4).tolist()
    [-0.1904, 0.0, 1.067]
    >>> seen = locate(system, (1000.0, 300.0), 0.5, -0.5)
    >>> seen.target_point.round(4).tolist()  # M5 [m]
    [-0.0714, 0.1405, 1.067]
    >>> [round(c, 6) for c in project(system, seen.target_point, 0.5, -0.5)]
    [1000.0, 300.0]

    """
    u, v = (float(c) for c in pixel)
    if not (math.isfinite(u) and math.isfinite(v)):
        raise ValueError(f'pixel {pixel!r} must be finite')
    a0, m1 = camera_ray(system, u, v)
    d2 = system.target_distance if distance is None else distance
    return trace(system.prisms, theta1, theta2, d2, direction=a0, start=m1[:2])


def locate_batch(system: System, u, v, theta1, theta2, distance=None) -> BatchTrace:
    """
    Vectorise `locate` over arrays of pixels u, v [px] and prism angles theta1, theta2 [rad].

    The arrays are broadcast together; D2 = `distance` [m] (default: the system's).
    """
    a0, m1 = camera_ray(system, u, v)
    d2 = system.target_distance if distance is None else distance
    return trace_batch(system.prisms, theta1, theta2, d2, directions=a0, starts=m1[..., :2])


def project(
    system: System,
    point,
    theta1: float,
    theta2: float,
    guess=None,
    tolerance: float = 1e-6,
    max_iterations: int = 30,
):
    """
    Project `point` [m, prism frame]: the pixel (u, v) at which the camera sees it.

    The inverse of `locate`, by Newton's method on the ideal (pinhole) pixel
    (finite-difference Jacobian of 0.5 px), then distorted by the camera's lens model
    (`Camera.distort_pixel`; without distortion the ideal pixel is the pixel).

    Parameters
    ----------
    system : System
        camera and prisms (its D2 is not used: the plane is z = point's z).
    point
        (x, y, z) [m] in the prism frame.
    theta1 : float
        theta_r1 [rad].
    theta2 : float
        theta_r2 [rad].
    guess
        starting pixel (u, v) [px]; None: the principal point.
    tolerance : float
        Newton step [px] of the ideal pixel below which it has converged.
    max_iterations : int
        Newton passes at most.

    Returns
    -------
    (u, v) [px] (may lie off the sensor), or None where it does not converge (the point cannot be
    seen).

    """
    x, y, z = (float(c) for c in point)
    cam = system.camera
    k = prism_constants(system.prisms)
    c1, s1, c2, s2 = math.cos(theta1), math.sin(theta1), math.cos(theta2), math.sin(theta2)
    f, scale = cam.focal_length, (cam.sensor_to_prism - cam.focal_length) / cam.focal_length
    pinhole = cam.pinhole_coordinates
    pose = system.camera_pose
    rot = None if pose.is_ideal else pose.matrix.tolist()
    ox, oy = pose.offset
    depth = cam.sensor_to_prism - f  # optical centre to surface 1, along Z_P

    def hit(u: float, v: float) -> tuple[float, float]:
        xm, ym = pinhole(u, v)
        norm = math.sqrt(xm * xm + ym * ym + f * f)
        ax, ay, az = -ym / norm, xm / norm, f / norm
        if rot is None:
            mx, my = -ym * scale, xm * scale
        else:  # the posed camera (`posed_ray`)
            ax, ay, az = (r[0] * ax + r[1] * ay + r[2] * az for r in rot)
            mx, my = ox + depth * ax / az, oy + depth * ay / az
        out = trace_components(k, c1, s1, c2, s2, ax, ay, az, mx, my, z)
        return out[12] - x, out[13] - y

    # A guess that does not undistort (NaN) does not converge: None, as for a NaN guess.
    u, v = (
        cam.principal_point
        if guess is None
        else cam.undistort_pixel(float(guess[0]), float(guess[1]))
    )
    h = 0.5
    try:
        for _ in range(max_iterations):
            fx, fy = hit(u, v)
            ax, ay = hit(u + h, v)
            bx, by = hit(u, v + h)
            j11, j21 = (ax - fx) / h, (ay - fy) / h
            j12, j22 = (bx - fx) / h, (by - fy) / h
            det = j11 * j22 - j12 * j21
            if det == 0.0 or not math.isfinite(det):
                return None
            du = (j22 * fx - j12 * fy) / det
            dv = (-j21 * fx + j11 * fy) / det
            u, v = u - du, v - dv
            if abs(du) < tolerance and abs(dv) < tolerance:
                return cam.distort_pixel(u, v)
    except (ZeroDivisionError, ValueError):
        return None
    return None
