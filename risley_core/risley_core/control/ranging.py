"""
Ranging: the target distance D2 from the prisms' own baseline (no D2 given).

Each observation, a marker pixel (u, v) at prism angles (theta1, theta2), is one ray
in the prism frame: the camera ray of the pixel (`trace.pixel_ray`, eqs. 4-6) traced
through the prisms leaves surface 4 at M4 along A4.  Different prism orientations
move M4 by millimetres and turn A4, so rays of a static target seen at two or more
orientations cross at the target: a triangulation with a baseline of a few mm.

* `triangulate`: the linear least-squares closest point of the rays (perpendicular
  distances, closed form), then Gauss-Newton on the reprojection error in pixels
  (`trace.project`), which is the maximum-likelihood point for Gaussian pixel noise.
  Its covariance is first-order propagation of the pixel noise sigma [px]:
  cov = sigma^2 (H^T H)^-1, H = d(pixel)/d(point) of every observation, obtained by
  implicit differentiation of the inverse trace (the pixel Jacobian of the ray's hit on
  the plane through the point, by central differences of 0.25 px, exact for the
  locally linear trace to ~1e-6 relative).  `distance_jacobian` is the brute-force
  check: central differences of the whole estimator with respect to every pixel.
* `RangeAccumulator`: the tracker's running estimate.  Observations come in segments,
  one per static target; all targets lie on the plane z = D1 + D2 (the model of the
  paper), so each segment has its own (x, y) and all share z.  Per segment the
  normal equations of the pixel-weighted linearised reprojection residual
  r = J^-1 ([x, y] - M4_xy - (z - D1) A4_xy / A4_z) are reduced to the information
  on z (Schur complement), and added to a Gaussian prior on D2.

Which orientations: the two solution sets of one pointing (`Solver.solve` returns the
`alternative`) see the same point with the boresight, from exit points mirrored about
the plane through the axis and the target; their separation is the baseline
(`risley_core.apps.ranging_study` measures it).  The distance precision is then about
sigma_angle D2^2 / baseline (sigma_angle = sigma_px * pixel / f).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from risley_core.optics.geometry import System
from risley_core.optics.trace import pixel_ray, project, trace_batch, TraceStatus

__all__ = [
    'RangingError',
    'RangeObservation',
    'RangeEstimate',
    'observation_rays',
    'closest_point',
    'baseline',
    'triangulate',
    'distance_jacobian',
    'RangeAccumulator',
]

_JACOBIAN_STEP = 0.25  # [px] central differences of the (locally linear) inverse trace


class RangingError(ValueError):
    """The observations cannot fix a point (too few, parallel rays, behind the prisms)."""


@dataclass(frozen=True)
class RangeObservation:
    """The marker seen at pixel (u, v) [px] with the prisms at theta1, theta2 [rad]."""

    u: float
    v: float
    theta1: float
    theta2: float


@dataclass(frozen=True)
class RangeEstimate:
    """
    A triangulated target (`triangulate`).

    The point, D2 and their uncertainty, and the geometry that fixed them.
    """

    point: np.ndarray  # (3,) target in the prism frame [m]
    distance: float  # D2 = z - D1 [m]
    sigma_distance: float  # standard uncertainty of D2 for `sigma_px` [m]
    covariance: np.ndarray  # (3, 3) of `point` [m^2]
    sigma_px: float  # pixel noise assumed [px]
    rms_reprojection: float  # [px]
    baseline: float  # exit-point spread across the line of sight [m]
    parallax: float  # largest angle between two rays [rad]
    iterations: int  # Gauss-Newton passes (0: linear estimate only)


def _as_arrays(observations):
    obs = [o if isinstance(o, RangeObservation) else RangeObservation(*o) for o in observations]
    if len(obs) < 2:
        raise RangingError(
            f'ranging needs at least two observations at different prism '
            f'orientations, got {len(obs)}'
        )
    a = np.array([[o.u, o.v, o.theta1, o.theta2] for o in obs], dtype=float)
    if not np.all(np.isfinite(a)):
        raise RangingError('observations must be finite (pixel and prism angles)')
    return a


def observation_rays(system: System, u, v, theta1, theta2):
    """
    Return the rays (M4, A4) leaving surface 4 for pixels (u, v) [px].

    At prism angles theta1, theta2 [rad]: arrays (..., 3), M4 in [m], A4 unit vectors.

    Raises
    ------
    RangingError
        a ray does not pass the prisms (TIR or vignetted).

    """
    a0, m1 = pixel_ray(system.camera, u, v)
    t = trace_batch(system.prisms, theta1, theta2, None, directions=a0, starts=m1[..., :2])
    if np.any(t.status != TraceStatus.OK):
        raise RangingError("an observation's ray does not pass the prisms (TIR or vignetted)")
    return t.exit_point, t.direction


def _parallax(directions) -> float:
    d = np.asarray(directions, float)
    cos = np.clip(d @ d.T, -1.0, 1.0)
    return float(np.arccos(cos.min()))


def baseline(origins, directions) -> float:
    """Largest separation of two ray origins across the mean line of sight [m]."""
    o, d = np.asarray(origins, float), np.asarray(directions, float)
    mean = d.mean(axis=0)
    mean /= np.linalg.norm(mean)
    perp = o - np.outer(o @ mean, mean)
    diff = perp[:, None, :] - perp[None, :, :]
    return float(np.sqrt((diff**2).sum(axis=-1).max()))


def closest_point(origins, directions, min_parallax: float = 1e-7) -> np.ndarray:
    """
    Point with the least sum of squared perpendicular distances to the rays [m].

    Raises RangingError for fewer than two rays or rays within `min_parallax` rad of
    parallel (no triangulation possible).
    """
    o, d = np.asarray(origins, float), np.asarray(directions, float)
    if len(o) < 2:
        raise RangingError(f'ranging needs at least two rays, got {len(o)}')
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    spread = _parallax(d)
    if not spread > min_parallax:
        raise RangingError(
            f'the rays are parallel (largest angle between them {spread:.3g} rad '
            f'<= {min_parallax:g} rad): observe at other prism orientations'
        )
    proj = np.eye(3)[None, :, :] - d[:, :, None] * d[:, None, :]
    a = proj.sum(axis=0)
    b = np.einsum('nij,nj->i', proj, o)
    return np.linalg.solve(a, b)


def _hit_jacobians(system: System, pixels, angles, z):
    """
    Return per observation J = d(hit on plane z)/d(pixel) (2 x 2, m/px) and t = A4_xy / A4_z.

    Central differences of `_JACOBIAN_STEP` px.
    """
    pixels, angles = np.asarray(pixels, float), np.asarray(angles, float)
    h = _JACOBIAN_STEP
    offsets = np.array([[0, 0], [h, 0], [-h, 0], [0, h], [0, -h]], float)
    p = pixels[:, None, :] + offsets[None, :, :]  # (N, 5, 2)
    a0, m1 = pixel_ray(system.camera, p[..., 0], p[..., 1])
    z = np.broadcast_to(np.asarray(z, float), (len(pixels),))[:, None]
    tr = trace_batch(
        system.prisms,
        angles[:, None, 0],
        angles[:, None, 1],
        z - system.prisms.plane_separation + 0.0 * p[..., 0],
        directions=a0,
        starts=m1[..., :2],
    )
    hit = tr.target_point[..., :2]  # (N, 5, 2)
    jac = np.stack([(hit[:, 1] - hit[:, 2]) / (2 * h), (hit[:, 3] - hit[:, 4]) / (2 * h)], axis=-1)
    a4 = tr.direction[:, 0]
    return jac, a4[:, :2] / a4[:, 2:3], tr.exit_point[:, 0], hit[:, 0]


def triangulate(
    system: System,
    observations,
    sigma_px: float = 0.1,
    refine: bool = True,
    max_iterations: int = 10,
    tolerance: float = 1e-10,
) -> RangeEstimate:
    """
    Triangulate the static target seen in `observations`.

    `observations` are RangeObservation or (u, v, theta1, theta2) tuples: closest point of the
    rays, then (`refine`) least reprojection error in pixels; D2 and its standard uncertainty
    for pixel noise `sigma_px`.

    Parameters
    ----------
    system : System
        camera and prisms (its D2 is not used).
    observations
        at least two, at different prism orientations.
    sigma_px : float
        pixel noise [px] the covariance is scaled by.
    refine : bool
        run Gauss-Newton on the reprojection error after the linear estimate.
    max_iterations : int
        Gauss-Newton passes at most.
    tolerance : float
        step [m] below which Gauss-Newton stops.

    Returns
    -------
    RangeEstimate
        The `RangeEstimate`.

    Raises
    ------
    ValueError
        sigma_px < 0.
    RangingError
        too few or non-finite observations, rays that do not pass the prisms, are parallel or
        converge at or before surface 4, or a point the refinement cannot project at some
        observation's angles.

    """
    if not sigma_px >= 0.0:
        raise ValueError(f'sigma_px = {sigma_px!r} must be >= 0 px')
    a = _as_arrays(observations)
    origins, directions = observation_rays(system, a[:, 0], a[:, 1], a[:, 2], a[:, 3])
    point = closest_point(origins, directions)
    d1 = system.prisms.plane_separation
    if point[2] <= d1:
        raise RangingError(
            f'the rays converge at z = {point[2]:.4g} m, not beyond surface 4 '
            f'(z > {d1:g} m): the target moved, or the pixels are wrong'
        )
    iterations = 0
    pixels, angles = a[:, :2], a[:, 2:]
    while refine and iterations < max_iterations:
        iterations += 1
        res, h = _residuals(system, point, pixels, angles)
        step = np.linalg.lstsq(h, res, rcond=None)[0]
        point = point + step
        if float(np.abs(step).max()) < tolerance:
            break
    res, h = _residuals(system, point, pixels, angles)
    cov = sigma_px**2 * np.linalg.inv(h.T @ h)
    return RangeEstimate(
        point,
        float(point[2] - d1),
        float(math.sqrt(cov[2, 2])),
        cov,
        float(sigma_px),
        float(np.sqrt(np.mean(res**2) * 2.0)),
        baseline(origins, directions),
        _parallax(directions),
        iterations if refine else 0,
    )


def _residuals(system: System, point, pixels, angles):
    """
    Return the reprojection residuals (observed - projected) [px], (2N,), and their Jacobian.

    H = d(projected pixel)/d(point), (2N, 3), by the implicit function theorem on the inverse
    trace.
    """
    seen = []
    for (u, v), (t1, t2) in zip(pixels, angles):
        p = project(system, point, float(t1), float(t2), guess=(u, v), tolerance=1e-9)
        if p is None:
            raise RangingError(
                f'the point {np.round(point, 4).tolist()} cannot be seen at prism '
                f'angles ({t1:.4f}, {t2:.4f}) rad'
            )
        seen.append(p)
    projected = np.asarray(seen, float)
    jac, t, _, _ = _hit_jacobians(system, projected, angles, point[2])
    # hit(pixel, z) = (x, y): J d(pixel) + t dz = d(x, y).
    c = np.concatenate([np.broadcast_to(np.eye(2), (len(t), 2, 2)), -t[:, :, None]], axis=2)
    h = np.linalg.solve(jac, c)  # (N, 2, 3)
    return (pixels - projected).reshape(-1), h.reshape(-1, 3)


def distance_jacobian(system: System, observations, refine: bool = True, step: float = 1e-3):
    """
    Derive d D2 / d(u_i, v_i) [m/px], (N, 2), by central differences of `step` px.

    The differences are of the whole estimator `triangulate` (the check of its first-order
    uncertainty).
    """
    a = _as_arrays(observations)
    out = np.zeros((len(a), 2))
    for i in range(len(a)):
        for j in range(2):
            plus, minus = a.copy(), a.copy()
            plus[i, j] += step
            minus[i, j] -= step
            dp = triangulate(system, plus, refine=refine).distance
            dm = triangulate(system, minus, refine=refine).distance
            out[i, j] = (dp - dm) / (2 * step)
    return out


@dataclass
class _Segment:
    rows: list[tuple[float, float, float, float]] = field(default_factory=list)


class RangeAccumulator:
    """
    Running estimate of D2 from observations in segments, with a Gaussian prior.

    One segment per static target, all on one plane; the prior is `prior_distance` +-
    `prior_sigma` [m].

    `max_rows` observations are kept per segment (the newest are dropped beyond it:
    one orientation only adds noise averaging, not baseline); closed segments keep only
    their information on z.

    Parameters
    ----------
    system : System
        camera and prisms (its D2 is not used).
    prior_distance : float
        prior mean of D2 [m] (the configured distance).
    prior_sigma : float
        prior standard deviation [m].
    sigma_px : float
        detection noise [px] the observations are weighted by.
    max_rows : int
        observations kept per segment.

    Raises
    ------
    ValueError
        prior_sigma or sigma_px not > 0.

    """

    def __init__(
        self,
        system: System,
        prior_distance: float,
        prior_sigma: float,
        sigma_px: float = 0.1,
        max_rows: int = 200,
    ):
        if not (prior_sigma > 0.0 and sigma_px > 0.0):
            raise ValueError('prior_sigma and sigma_px must be > 0')
        self.system = system
        self.prior = (float(prior_distance), float(prior_sigma))
        self.sigma_px = float(sigma_px)
        self.max_rows = int(max_rows)
        self._closed_info = 0.0  # sum of information on z of closed segments [1/m^2]
        self._closed_rhs = 0.0  # sum of information * z
        self._open = _Segment()
        self._estimate = (float(prior_distance), float(prior_sigma))
        self.count = 0

    @property
    def distance(self) -> float:
        """Return the running estimate of D2 [m]."""
        return self._estimate[0]

    @property
    def sigma(self) -> float:
        """Its standard deviation [m]."""
        return self._estimate[1]

    def add(self, u: float, v: float, theta1: float, theta2: float) -> None:
        """
        Add the marker seen at pixel (u, v) [px] to the open segment and update the estimate.

        The marker was seen at prism angles theta1, theta2 [rad].
        """
        if len(self._open.rows) < self.max_rows:
            self._open.rows.append((float(u), float(v), float(theta1), float(theta2)))
            self.count += 1
            self._update()

    def new_segment(self) -> None:
        """
        Start a new segment: the target moved.

        Later observations see another point (same plane).
        """
        if self._open.rows:
            info, rhs = self._segment_information(self._open, self._z())
            self._closed_info += info
            self._closed_rhs += rhs
        self._open = _Segment()

    def _z(self) -> float:
        return self.system.prisms.plane_separation + self._estimate[0]

    def _segment_information(self, seg: _Segment, z_lin: float) -> tuple[float, float]:
        """Information on z and information * z of one segment, weights linearised at z_lin."""
        if len(seg.rows) < 2:
            return 0.0, 0.0
        a = np.asarray(seg.rows, float)
        try:
            jac, t, m4, _ = _hit_jacobians(self.system, a[:, :2], a[:, 2:], z_lin)
            g = np.linalg.inv(jac)  # pixel residual per metre on the plane
        except np.linalg.LinAlgError:
            return 0.0, 0.0
        if not np.all(np.isfinite(g)):
            return 0.0, 0.0
        d1 = self.system.prisms.plane_separation
        c = np.concatenate([np.broadcast_to(np.eye(2), (len(t), 2, 2)), -t[:, :, None]], axis=2)
        m = m4[:, :2] - d1 * t  # hit(z) = m + z t
        gc = g @ c  # (N, 2, 3)
        gm = np.einsum('nij,nj->ni', g, m)
        n = np.einsum('nki,nkj->ij', gc, gc) / self.sigma_px**2
        b = np.einsum('nki,nk->i', gc, gm) / self.sigma_px**2
        axy, c_z, d_z = n[:2, :2], n[:2, 2], n[2, 2]
        try:
            w = np.linalg.solve(axy, np.stack([c_z, b[:2]], axis=1))
        except np.linalg.LinAlgError:
            return 0.0, 0.0
        info = float(d_z - c_z @ w[:, 0])
        rhs = float(b[2] - c_z @ w[:, 1])
        return max(info, 0.0), rhs if info > 0.0 else 0.0

    def _update(self) -> None:
        d_prior, s_prior = self.prior
        d1 = self.system.prisms.plane_separation
        for _ in range(2):  # relinearise the weights once at the new estimate
            info, rhs = self._segment_information(self._open, self._z())
            total = 1.0 / s_prior**2 + self._closed_info + info
            z = ((d1 + d_prior) / s_prior**2 + self._closed_rhs + rhs) / total
            z = max(z, d1 + 1e-3)  # never at or behind surface 4
            self._estimate = (z - d1, 1.0 / math.sqrt(total))
