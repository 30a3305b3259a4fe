"""
Geometry of the camera and the Risley prism pair, in the paper's frames.

Frames and conventions (Li et al., Opt. Express 2020, Sec. 2 and Fig. 1-3); every
other module follows these, and this is the one place that defines them:

* Prism frame O_P X_P Y_P Z_P: origin at the centre of surface 1 (the plane face of
  prism 1, facing the camera), Z_P along the optical axis towards the target.
  Lengths in metres, angles in radians.
* Surfaces, in the order a camera ray meets them (the paper traces from the camera
  to the target, the reverse of the light, which is allowed by reversibility):
  surface 1 = plane face of prism 1 at z = 0, normal N1 = [0, 0, 1];
  surface 2 = wedge face of prism 1, normal
  N2 = [cos(theta_r1) sin(alpha), sin(theta_r1) sin(alpha), cos(alpha)];
  surface 3 = wedge face of prism 2, normal
  N3 = [-cos(theta_r2) sin(alpha), -sin(theta_r2) sin(alpha), cos(alpha)];
  surface 4 = plane face of prism 2 at z = D1, normal N4 = [0, 0, 1];
  the target plane ("surface 5") at z = D1 + D2.
  All normals point along +Z_P, the direction of travel of the traced ray.
* With these normals, prism 1 is thinnest (thickness d0) at the rim in the direction
  theta_r1 and prism 2 thinnest at the rim in the direction theta_r2; each prism
  deviates the ray towards its thick end, so theta_r1 = theta_r2 = theta gives the
  largest pitch, towards azimuth theta + pi.  D1 is the distance between the two
  plane faces (surfaces 1 and 4), as in the paper's Fig. 2.
* Camera: pinhole, image coordinates x_m = (u - c_x) * pixel_size and
  y_m = (v - c_y) * pixel_size, with u the column and v the row of a pixel.  With lens
  distortion (`Camera.distortion_model`, OpenCV's conventions: `optics.distortion`) (u, v)
  is the ideal pixel, the one the undistorted pixel maps to (`Camera.undistort_pixel`); by
  default there is none, the paper's model.  The
  camera frame maps to the prism frame as [x, y, z]_P = [-y, x, z]_C (the paper's
  eq. 5); the optical centre lies on Z_P at z = -(dt - f), dt being the distance from
  the image sensor to surface 1.
* Camera pose (`CameraPose`, beyond the paper, zero by default): the camera turned about
  its optical centre by R = R_z(r_z) R_y(r_y) R_x(r_x) about the prism frame's axes (r_x,
  r_y tilt its optical axis against Z_P, r_z rolls the image about it) and its optical
  centre moved across Z_P by (o_x, o_y); a camera ray [x, y, z]_P = R [-y, x, z]_C leaves
  (o_x, o_y, -(dt - f)).  dt stays the axial distance from the image sensor to surface 1.
* Prism tilts (`PrismPair.axis_tilt`, `PrismPair.face_tilt`, beyond the paper, zero by
  default; four angles each, (x_1, y_1, x_2, y_2) for prisms 1 and 2).  Prism i turns by
  theta_ri about its own rotation axis; its body frame (origin at its pivot, z along that
  axis, x towards its thin end) maps to the prism frame as P = pivot_i + A_i R_z(theta_ri) b.
  The pivot is the centre of the prism's plane face on Z_P, fixed in space: (0, 0, 0) for
  prism 1 (surface 1), (0, 0, D1) for prism 2 (surface 4).
  Axis tilt: A_i = R_y(y_i) R_x(x_i) about the prism frame's axes (as the camera pose's
  R): the rotation axis is A_i Z_P and the whole prism, both faces, is turned by A_i about
  the pivot; A_i does not turn with theta_ri (a mounting or bearing tilt).
  Face tilt: the plane face (surface 1 of prism 1, surface 4 of prism 2) is cut tilted by
  F_i = R_y(y_i) R_x(x_i) about the body frame's x and y axes, through the pivot: its body
  normal F_i Z = [sin y_i cos x_i, -sin x_i, cos x_i cos y_i] turns with the prism, so in
  the prism frame it precesses once per turn.  To first order (thin prism) a face tilt
  changes that prism's wedge vector: y_i its wedge angle by -y_i, x_i its wedge azimuth by
  x_i / alpha (an encoder-zero-like error); which face is tilted matters at second order
  only, and the axis tilt, turning both faces together, also only at second order.  The
  wedge faces stay as designed in the body frame (body normals [sin alpha, 0, cos alpha] and
  [-sin alpha, 0, cos alpha] through (0, 0, z_2) and (0, 0, z_3 - D1) from the pivots).
  So, in the prism frame: N1 = A_1 R_z(theta_r1) F_1 Z through O_P; N2 = A_1 [c1 sin alpha,
  s1 sin alpha, cos alpha] through A_1 (0, 0, z_2); N3 = A_2 [-c2 sin alpha, -s2 sin alpha,
  cos alpha] through (0, 0, D1) + A_2 (0, 0, z_3 - D1); N4 = A_2 R_z(theta_r2) F_2 Z through
  (0, 0, D1).  All zero: exactly the normals above (the trace then runs the paper's
  planes, bit for bit).  A camera ray is still given by A0 and its point M1 on the plane
  z = 0; the trace's M1 is then its point on the tilted surface 1.
* Pitch rho = angle between a direction and +Z_P (computed with atan2); azimuth
  phi = atan2(y, x) in the prism frame.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import risley_core.optics.distortion as lens
from risley_core.optics.snell import refract

__all__ = [
    'GeometryError',
    'PrismPair',
    'Camera',
    'CameraPose',
    'System',
    'MAX_TILT',
    'max_wedge_angle',
    'perturbed',
    'perturbed_from_parameters',
]


MAX_TILT = math.radians(5.0)  # [rad] largest prism axis or face tilt accepted


class GeometryError(ValueError):
    """A geometry parameter is outside its physically allowed range."""


def _require(ok: bool, name: str, value: object, allowed: str) -> None:
    if not ok:
        raise GeometryError(f'{name} = {value!r} is not allowed: must be {allowed}')


def _finite(name: str, value: float) -> float:
    value = float(value)
    _require(math.isfinite(value), name, value, 'a finite number')
    return value


@dataclass(frozen=True)
class PrismPair:
    """
    Two identical wedge prisms in the plane-wedge / wedge-plane arrangement.

    refractive_index n, wedge_angle alpha [rad], thin_end_thickness d0 [m],
    clear_aperture Dp [m] (diameter), plane_separation D1 [m] between surfaces 1 and 4;
    axis_tilt and face_tilt (x_1, y_1, x_2, y_2) [rad] of the prisms' rotation axes and
    plane faces (see the module docstring; zero by default: the paper's pair).

    Raises
    ------
    GeometryError
        n <= 1, d0 or Dp <= 0, alpha outside (0, `max_wedge_angle(n)`), D1 <= 2 (d0 + Dp
        tan(alpha)) (the thick ends would overlap), or a tilt that is not four finite angles
        within (-5, 5) deg.

    """

    refractive_index: float
    wedge_angle: float
    thin_end_thickness: float
    clear_aperture: float
    plane_separation: float
    axis_tilt: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    face_tilt: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        n = _finite('prism.refractive_index', self.refractive_index)
        alpha = _finite('prism.wedge_angle', self.wedge_angle)
        d0 = _finite('prism.thin_end_thickness', self.thin_end_thickness)
        dp = _finite('prism.clear_aperture', self.clear_aperture)
        d1 = _finite('prism.plane_separation', self.plane_separation)
        _require(n > 1.0, 'prism.refractive_index', n, '> 1')
        _require(d0 > 0.0, 'prism.thin_end_thickness', d0, '> 0 m')
        _require(dp > 0.0, 'prism.clear_aperture', dp, '> 0 m')
        alpha_max = max_wedge_angle(n)
        _require(
            0.0 < alpha < alpha_max,
            'prism.wedge_angle',
            f'{math.degrees(alpha):.6g} deg',
            f'in (0, {math.degrees(alpha_max):.6g}) deg for n = {n:g}: at larger wedge '
            'angles the on-axis ray is totally internally reflected at surface 4 when '
            'the prisms are aligned',
        )
        d1_min = 2.0 * (d0 + dp * math.tan(alpha))
        _require(
            d1 > d1_min,
            'prism.plane_separation',
            d1,
            f'> 2 (d0 + Dp tan(alpha)) = {d1_min:.6g} m, or the thick ends of the '
            'prisms overlap when they face each other',
        )
        for name in ('axis_tilt', 'face_tilt'):
            key = f'prism.{name}_deg'
            tilt = tuple(getattr(self, name))
            _require(len(tilt) == 4, key, tilt, 'four angles (x_1, y_1, x_2, y_2)')
            tilt = tuple(_finite(key, a) for a in tilt)
            for a in tilt:
                _require(abs(a) < MAX_TILT, key, [math.degrees(b) for b in tilt],
                         'each within (-5, 5) deg')
            object.__setattr__(self, name, tilt)

    @property
    def tilted(self) -> bool:
        """Tell whether a rotation axis or a plane face leans: not the paper's pair."""
        return any(self.axis_tilt) or any(self.face_tilt)

    def axis_rotation(self, prism: int) -> np.ndarray:
        """Return A_i = R_y(y_i) R_x(x_i) of prism `prism` (1 or 2): its axis tilt."""
        x, y = self.axis_tilt[2 * prism - 2: 2 * prism]
        cx, sx, cy, sy = math.cos(x), math.sin(x), math.cos(y), math.sin(y)
        r_x = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
        r_y = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
        return r_y @ r_x

    def face_normal(self, prism: int) -> tuple[float, float, float]:
        """Return F_i Z, the body-frame normal of prism `prism`'s (1 or 2) plane face."""
        x, y = self.face_tilt[2 * prism - 2: 2 * prism]
        return (math.sin(y) * math.cos(x), -math.sin(x), math.cos(x) * math.cos(y))

    # Axial positions of the wedge faces at the rotation axis: the thin end (d0) is
    # at the rim in the direction theta_r, so the axis sits (Dp / 2) tan(alpha) deeper.
    @property
    def surface2_axial_z(self) -> float:
        """Z of surface 2 on the rotation axis [m]: d0 + (Dp / 2) tan(alpha)."""
        return self.thin_end_thickness + 0.5 * self.clear_aperture * math.tan(self.wedge_angle)

    @property
    def surface3_axial_z(self) -> float:
        """Z of surface 3 on the rotation axis [m]: D1 - d0 - (Dp / 2) tan(alpha)."""
        return (
            self.plane_separation
            - self.thin_end_thickness
            - 0.5 * self.clear_aperture * math.tan(self.wedge_angle)
        )

    @property
    def first_order_deviation(self) -> float:
        """Thin-prism deviation (n - 1) alpha of one prism [rad]."""
        return (self.refractive_index - 1.0) * self.wedge_angle


def _aligned_axis_ray_ok(n: float, alpha: float) -> bool:
    """Return True if the on-axis ray passes both prisms aligned (theta_r1 = theta_r2 = 0)."""
    sa, ca = math.sin(alpha), math.cos(alpha)
    ax, ay, az = 0.0, 0.0, 1.0  # unchanged by surface 1 (normal incidence)
    ax, ay, az, tir2 = refract(ax, ay, az, sa, 0.0, ca, n)
    ax, ay, az, _ = refract(ax, ay, az, -sa, 0.0, ca, 1.0 / n)
    _, _, _, tir4 = refract(ax, ay, az, 0.0, 0.0, 1.0, n)
    return not (tir2 or tir4)


def max_wedge_angle(n: float) -> float:
    """Largest wedge angle [rad] at which the aligned pair transmits the axis ray."""
    lo, hi = 0.0, math.asin(1.0 / n)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _aligned_axis_ray_ok(n, mid):
            lo = mid
        else:
            hi = mid
    return lo


@dataclass(frozen=True)
class Camera:
    """
    Pinhole camera behind the prism pair, optionally with lens distortion.

    focal_length f [m], pixel_size [m], width and height [px], principal_point
    (c_x, c_y) [px], sensor_to_prism dt [m] from the image sensor to surface 1;
    distortion_model 'none' (default: the paper's pinhole), 'plumb_bob' or
    'rational_polynomial' with its `distortion` coefficients D (5 or 8, OpenCV's and
    CameraInfo's order and conventions: `risley_core.optics.distortion`).

    Raises
    ------
    GeometryError
        a value out of range, a principal point off the sensor, dt <= f (the optical centre
        must lie behind surface 1), an unknown distortion model, coefficients of the wrong
        number for it (with 'none': any not zero), or a distortion that is not one-to-one
        over the sensor.

    """

    focal_length: float
    pixel_size: float
    width: int
    height: int
    principal_point: tuple[float, float]
    sensor_to_prism: float
    distortion_model: str = 'none'
    distortion: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        f = _finite('camera.focal_length', self.focal_length)
        p = _finite('camera.pixel_size', self.pixel_size)
        _require(f > 0.0, 'camera.focal_length', f, '> 0 m')
        _require(p > 0.0, 'camera.pixel_size', p, '> 0 m')
        for name, value in (('camera.width', self.width), ('camera.height', self.height)):
            _require(
                isinstance(value, (int, np.integer))
                and not isinstance(value, bool)
                and value >= 1,
                name,
                value,
                'an integer >= 1 px',
            )
        pp = tuple(self.principal_point)
        _require(len(pp) == 2, 'camera.principal_point', pp, 'two numbers (c_x, c_y) in px')
        cx, cy = (_finite('camera.principal_point', c) for c in pp)
        _require(
            -0.5 <= cx <= self.width - 0.5,
            'camera.principal_point[0]',
            cx,
            f'within the sensor, [-0.5, {self.width - 0.5}] px',
        )
        _require(
            -0.5 <= cy <= self.height - 0.5,
            'camera.principal_point[1]',
            cy,
            f'within the sensor, [-0.5, {self.height - 0.5}] px',
        )
        object.__setattr__(self, 'principal_point', (cx, cy))
        dt = _finite('camera.sensor_to_prism', self.sensor_to_prism)
        _require(
            dt > f,
            'camera.sensor_to_prism',
            dt,
            f'> camera.focal_length = {f:g} m (the optical centre must lie behind surface 1)',
        )
        self._check_distortion()

    def _check_distortion(self) -> None:
        model = self.distortion_model
        _require(
            isinstance(model, str) and model in lens.DISTORTION_MODELS,
            'camera.distortion_model',
            model,
            'one of ' + ', '.join(repr(m) for m in lens.DISTORTION_MODELS),
        )
        d = tuple(self.distortion)
        count = lens.DISTORTION_MODELS[model]
        if model == 'none':
            _require(
                all(c == 0.0 for c in d),
                'camera.distortion',
                list(d),
                "all zero with camera.distortion_model 'none' (set camera.distortion_model to "
                "'plumb_bob' or 'rational_polynomial' to use them)",
            )
            d = ()
        else:
            names = 'k1, k2, p1, p2, k3' + (', k4, k5, k6' if count == 8 else '')
            _require(
                len(d) == count,
                'camera.distortion',
                list(d),
                f'{count} numbers ({names}) with camera.distortion_model {model!r}',
            )
            d = tuple(_finite('camera.distortion', c) for c in d)
        object.__setattr__(self, 'distortion', d)
        if self.distorted:
            self._check_one_to_one()

    def _check_one_to_one(self) -> None:
        """Raise GeometryError unless the distortion is one-to-one over the sensor."""
        # Every pixel's ideal position must exist (the corners and edge midpoints undistort)
        # and the map must not fold over on a disc holding them: its Jacobian determinant is
        # positive on a polar grid (radius steps of 1 % and 64 directions, to 1.02 times the
        # farthest ideal position).
        cx, cy = self.principal_point
        w, h = self.width - 0.5, self.height - 0.5
        u = np.array([-0.5, w, -0.5, w, cx, cx, -0.5, w])
        v = np.array([-0.5, -0.5, h, h, -0.5, h, cy, cy])
        xd, yd = (u - cx) / self.fx, (v - cy) / self.fx
        x, y = lens.undistort(xd, yd, self.distortion)
        r = np.hypot(x, y)
        problem = None
        if not np.isfinite(r).all():
            problem = 'a sensor corner or edge has no undistorted position'
        else:
            radius = 1.02 * float(r.max()) * np.linspace(0.0, 1.0, 103)[1:, None]
            phi = np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False)
            gx, gy = radius * np.cos(phi), radius * np.sin(phi)
            with np.errstate(invalid='ignore', divide='ignore'):
                _, _, jxx, jxy, jyy = lens.distortion_jacobian(gx, gy, self.distortion)
                det = jxx * jyy - jxy * jxy
            if not (det > 0.0).all():
                k = np.unravel_index(np.argmin(np.where(det > 0.0, np.inf, radius)), det.shape)
                problem = (
                    f'it folds over at the normalized radius {float(radius[k[0], 0]):.4g} '
                    f'(ideal position of a sensor corner: {float(r.max()):.4g})'
                )
        _require(
            problem is None,
            'camera.distortion',
            list(self.distortion),
            f'one-to-one over the sensor with camera.distortion_model '
            f'{self.distortion_model!r}: {problem}',
        )

    @property
    def distorted(self) -> bool:
        """Return True when the lens distorts (a model other than 'none', a coefficient not 0)."""
        return any(c != 0.0 for c in self.distortion)

    @property
    def fx(self) -> float:
        """Focal length in pixels f / pixel_size (f_x = f_y, K[0] and K[4] of CameraInfo)."""
        return self.focal_length / self.pixel_size

    def in_image(self, pixel) -> bool:
        """Return True when `pixel` (u, v) [px] is not None and on the sensor's pixel centres."""
        return pixel is not None and (
            0 <= pixel[0] <= self.width - 1 and 0 <= pixel[1] <= self.height - 1
        )

    @property
    def field_angle_vertical(self) -> float:
        """Full vertical field angle [rad] (the paper's theta_c = 23.32 deg, pinhole)."""
        return 2.0 * math.atan(0.5 * self.height * self.pixel_size / self.focal_length)

    def pinhole_coordinates(self, u, v):
        """
        Ideal pixel (u, v) -> image coordinates (x_m, y_m) [m]: the pinhole, eq. (5).

        x_m = (u - c_x) pixel_size, y_m = (v - c_y) pixel_size; plain arithmetic, so floats stay
        floats.
        """
        cx, cy = self.principal_point
        return (u - cx) * self.pixel_size, (v - cy) * self.pixel_size

    def image_coordinates(self, u, v):
        """
        Pixel (u, v) -> image coordinates (x_m, y_m) [m] of its ray on the ideal sensor.

        The pixel undistorted (`undistort_pixel`), then `pinhole_coordinates`; without
        distortion exactly the pinhole's.  Floats give floats, anything else arrays.
        """
        if not (isinstance(u, float) and isinstance(v, float)):
            u, v = np.asarray(u, float), np.asarray(v, float)
        if self.distorted:
            u, v = self.undistort_pixel(u, v)
        return self.pinhole_coordinates(u, v)

    def undistort_pixel(self, u, v):
        """
        Return the ideal (pinhole) pixel of pixel (u, v), as `cv2.undistortPoints` with P = K.

        Newton's method (`distortion.undistort`) until its step is below 5e-10 px (it
        converges quadratically: the error left is far below 1e-12 px), 3-4 passes over this
        sensor for k1 = -0.25; NaN where it does not converge (far off the sensor, where the
        lens model folds over).  Without distortion (u, v) unchanged.
        """
        if not self.distorted:
            return u, v
        cx, cy = self.principal_point
        fx = self.fx
        x, y = lens.undistort((u - cx) / fx, (v - cy) / fx, self.distortion, 5e-10 / fx)
        return cx + fx * x, cy + fx * y

    def distort_pixel(self, u, v):
        """
        Return the pixel at which ideal pixel (u, v) is imaged (`cv2.projectPoints`' mapping).

        Without distortion (u, v) unchanged.
        """
        if not self.distorted:
            return u, v
        cx, cy = self.principal_point
        fx = self.fx
        x, y = lens.distort((u - cx) / fx, (v - cy) / fx, self.distortion)
        return cx + fx * x, cy + fx * y


@dataclass(frozen=True)
class CameraPose:
    """
    Where the camera sits against the prism pair, beyond the paper's placement (see above).

    rotation (r_x, r_y, r_z) [rad] about the prism frame's axes, applied as
    R = R_z R_y R_x; offset (o_x, o_y) [m] of the optical centre across Z_P.

    Raises
    ------
    GeometryError
        a value not finite, or a rotation of 45 degrees or more.

    """

    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        rotation = tuple(_finite('camera.pose_rotation_deg', r) for r in self.rotation)
        offset = tuple(_finite('camera.pose_offset', o) for o in self.offset)
        _require(len(rotation) == 3, 'camera.pose_rotation_deg', rotation, 'three angles')
        _require(len(offset) == 2, 'camera.pose_offset', offset, 'two lengths (o_x, o_y) m')
        for r in rotation:
            _require(abs(r) < math.pi / 4, 'camera.pose_rotation_deg', math.degrees(r),
                     'each within (-45, 45) deg')
        object.__setattr__(self, 'rotation', rotation)
        object.__setattr__(self, 'offset', offset)

    @property
    def is_ideal(self) -> bool:
        """Tell whether this is the paper's placement (no rotation, no offset)."""
        return not any(self.rotation) and not any(self.offset)

    @property
    def matrix(self) -> np.ndarray:
        """Return R = R_z(r_z) R_y(r_y) R_x(r_x), camera-placed to posed directions."""
        rx, ry, rz = self.rotation
        cx, sx, cy, sy, cz, sz = (math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry),
                                  math.cos(rz), math.sin(rz))
        r_x = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
        r_y = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
        r_z = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
        return r_z @ r_y @ r_x


_IDEAL_POSE = CameraPose()


@dataclass(frozen=True)
class System:
    """
    Camera + prism pair + target plane at distance D2 = `target_distance` [m] beyond surface 4.

    Raises
    ------
    GeometryError
        D2 not finite and > 0.

    """

    prisms: PrismPair
    camera: Camera
    target_distance: float
    camera_pose: CameraPose = _IDEAL_POSE

    def __post_init__(self) -> None:
        d2 = _finite('target.distance', self.target_distance)
        _require(d2 > 0.0, 'target.distance', d2, '> 0 m (the target lies beyond surface 4)')

    @property
    def target_plane_z(self) -> float:
        """Z of the target plane in the prism frame [m]."""
        return self.prisms.plane_separation + self.target_distance


def perturbed(
    system: System,
    *,
    focal_length: float = 0.0,
    principal_point=(0.0, 0.0),
    wedge_angle: float = 0.0,
    refractive_index: float = 0.0,
    plane_separation: float = 0.0,
    sensor_to_prism: float = 0.0,
    target_distance: float = 0.0,
    camera_rotation=(0.0, 0.0, 0.0),
    camera_offset=(0.0, 0.0),
    distortion=(),
    axis_tilt=(0.0, 0.0, 0.0, 0.0),
    face_tilt=(0.0, 0.0, 0.0, 0.0),
) -> System:
    """
    Return `system` with each named quantity changed by the given amount (SI, rad).

    The true bench of a simulation whose nominal model is `system`.

    Parameters
    ----------
    system : System
        the nominal system.
    focal_length : float
        change of f [m].
    principal_point
        change of (c_x, c_y) [px].
    wedge_angle : float
        change of alpha [rad].
    refractive_index : float
        change of n.
    plane_separation : float
        change of D1 [m].
    sensor_to_prism : float
        change of dt [m].
    target_distance : float
        change of D2 [m].
    camera_rotation
        change of the camera's rotation (r_x, r_y, r_z) [rad] (`CameraPose`).
    camera_offset
        change of its optical centre's offset (o_x, o_y) [m].
    distortion
        change of the distortion coefficients D, in the nominal camera's model, or in
        'plumb_bob' (5 values) when the nominal one has none; all zero or empty: no change.
    axis_tilt
        change of the prisms' axis tilts (x_1, y_1, x_2, y_2) [rad] (`PrismPair`).
    face_tilt
        change of their plane-face tilts (x_1, y_1, x_2, y_2) [rad].

    Returns
    -------
    System
        A new, validated `System` (GeometryError if the changed one is not allowed).

    """
    pr, cam = system.prisms, system.camera
    prisms = PrismPair(
        pr.refractive_index + refractive_index,
        pr.wedge_angle + wedge_angle,
        pr.thin_end_thickness,
        pr.clear_aperture,
        pr.plane_separation + plane_separation,
        _added(pr.axis_tilt, axis_tilt, 'errors.axis_tilt_deg'),
        _added(pr.face_tilt, face_tilt, 'errors.face_tilt_deg'),
    )
    cx, cy = cam.principal_point
    model, d = cam.distortion_model, cam.distortion
    delta = [float(c) for c in distortion]
    if any(c != 0.0 for c in delta):
        if model == 'none':
            model, d = 'plumb_bob', (0.0,) * 5
        _require(
            len(delta) == len(d),
            'errors.distortion',
            delta,
            f'{len(d)} numbers, the coefficients of camera.distortion_model {model!r}',
        )
        d = tuple(a + b for a, b in zip(d, delta))
    camera = Camera(
        cam.focal_length + focal_length,
        cam.pixel_size,
        cam.width,
        cam.height,
        (cx + principal_point[0], cy + principal_point[1]),
        cam.sensor_to_prism + sensor_to_prism,
        model,
        d,
    )
    pose = system.camera_pose
    pose = CameraPose(
        tuple(a + b for a, b in zip(pose.rotation, camera_rotation)),
        tuple(a + b for a, b in zip(pose.offset, camera_offset)),
    )
    return System(prisms, camera, system.target_distance + target_distance, pose)


def _added(tilt, change, name: str) -> tuple[float, ...]:
    change = tuple(float(c) for c in change)
    _require(len(change) == 4, name, change, 'four angles (x_1, y_1, x_2, y_2)')
    return tuple(a + b for a, b in zip(tilt, change))


def perturbed_from_parameters(system: System, params: dict) -> System:
    """`perturbed` with the simulator's `errors.*` parameters (missing ones are 0)."""
    get = params.get
    return perturbed(
        system,
        focal_length=get('errors.focal_length', 0.0),
        principal_point=tuple(get('errors.principal_point', (0.0, 0.0))),
        wedge_angle=math.radians(get('errors.wedge_angle_deg', 0.0)),
        refractive_index=get('errors.refractive_index', 0.0),
        plane_separation=get('errors.plane_separation', 0.0),
        sensor_to_prism=get('errors.sensor_to_prism', 0.0),
        target_distance=get('errors.target_distance', 0.0),
        camera_rotation=tuple(
            math.radians(a) for a in get('errors.camera_rotation_deg', (0.0, 0.0, 0.0))
        ),
        camera_offset=tuple(get('errors.camera_offset', (0.0, 0.0))),
        distortion=tuple(get('errors.distortion', ())),
        axis_tilt=tuple(math.radians(a) for a in get('errors.axis_tilt_deg', (0.0,) * 4)),
        face_tilt=tuple(math.radians(a) for a in get('errors.face_tilt_deg', (0.0,) * 4)),
    )
