"""
Calibration of the bench from images of a marker at known positions (ROS-free).

The paper says the system must be calibrated but gives no procedure; this is one.

Data: `observe.Observation`s of known targets (`observe`) at planned orientations (`plan`).

Model: the pixel at which the camera sees target i is `trace.project` of the
candidate `System` at angles encoder + zero offset (true angle = encoder + offset, as
the simulator and the tracker node define it).  Parameters (`PARAMETERS`, SI/rad):
encoder offsets of both prisms, f, c_x, c_y, wedge angle alpha, refractive index n,
D1, dt, D2 and the camera pose r_x, r_y, r_z, o_x, o_y (`geometry.CameraPose`; of it only
the roll r_z is fitted by default, `fit(free_pose=...)`).  The lens distortion is the
nominal camera's, never fitted.  The fit is `scipy.optimize.least_squares` of the
reprojection error [px], plus Gaussian priors (`DEFAULT_PRIORS`, stated sigmas) on the
parameters the images cannot separate.  Standard errors: the posterior covariance
(J_w^T J_w)^-1 with the pixel residuals weighted by the residual standard deviation
s = sqrt(RSS / (2N - p)) estimated from the fit and the priors by their sigmas.

Plan: `plan.orientations`.

Identifiability: `identifiability` (what the images can and cannot separate, and why).

From the images alone alpha, n, dt and D2 come out no better than their
manufacturing tolerances.  Hence priors (`DEFAULT_PRIORS`, mean = nominal): f
0.16 mm (1 %), alpha 0.05 deg, n 0.002, D1 1 mm, dt 2 mm, D2 5 mm; the encoder
offsets and the principal point are free.  What the tracker needs is then well
determined.  The measured figures (singular values, correlations, standard errors
with and without the priors, the tracking error before and after the calibration)
are in docs/results.md#calibration; `risley calibrate` prints
those of its own run (`report`: the standard errors with the priors, both
correlation matrices, the data-only singular values and the weakest direction, and for
every held parameter what the images tell of it: `identify`, `unidentifiable_lines`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np
from risley_core.calibration.identifiability import _correlation, Held, identifiability, identify
from risley_core.calibration.model import _residuals_and_jacobian, predict
from risley_core.calibration.observe import _arrays, Observation, observe_rendered, synthesize
from risley_core.calibration.parameters import (
    _SCALES,
    CAMERA_FILE_FREE_POSE,
    DEFAULT_FREE_POSE,
    DEFAULT_PRIORS,
    DISTORTION_NAMES,
    INDEX,
    INTRINSICS,
    offsets_from_vector,
    parameter,
    PARAMETER_TABLE,
    parameter_vector,
    PARAMETERS,
    POSE_PARAMETERS,
    system_from_vector,
)
from risley_core.calibration.plan import orientations, Planned, SIM_TARGETS
from risley_core.config.files import dump_parameter_document
from risley_core.optics.geometry import System

__all__ = [
    'PARAMETER_TABLE',
    'PARAMETERS',
    'INDEX',
    'parameter',
    'DEFAULT_PRIORS',
    'POSE_PARAMETERS',
    'DEFAULT_FREE_POSE',
    'CAMERA_FILE_FREE_POSE',
    'INTRINSICS',
    'DISTORTION_NAMES',
    'SIM_TARGETS',
    'Held',
    'Observation',
    'Planned',
    'CalibrationResult',
    'parameter_vector',
    'system_from_vector',
    'offsets_from_vector',
    'predict',
    'orientations',
    'synthesize',
    'observe_rendered',
    'fit',
    'identifiability',
    'identify',
    'unidentifiable_lines',
    'parameter_file',
    'write_parameter_file',
    'report',
]


# --- the fit ----------------------------------------------------------------------------
@dataclass
class CalibrationResult:
    """
    What `fit` found.

    The estimate [SI/rad, `PARAMETERS` order] with standard errors and correlations,
    the residuals [px], and the data-only identifiability.
    """

    nominal: System
    names: tuple[str, ...]
    estimate: np.ndarray  # (15,) SI/rad
    start: np.ndarray  # the nominal vector the fit started from (prior means)
    standard_error: np.ndarray  # (15,), 0 for fixed parameters
    correlation: np.ndarray  # (15, 15) posterior
    free: tuple[bool, ...]
    residual_rms: float  # [px]
    residual_sigma: float  # s = sqrt(RSS / (2N - p)) [px]
    observations: int
    priors: dict[str, float] = field(default_factory=dict)
    data_singular_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    data_correlation: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    weakest_direction: np.ndarray = field(default_factory=lambda: np.zeros(0))
    data_standard_error: np.ndarray = field(default_factory=lambda: np.zeros(0))  # no priors
    held: list[Held] = field(default_factory=list)  # what the images tell of the held ones

    @property
    def system(self) -> System:
        """Return the calibrated `System`."""
        return system_from_vector(self.nominal, self.estimate)

    @property
    def encoder_offsets(self) -> tuple[float, float]:
        """Return the calibrated encoder offsets [rad] (true angle = encoder + offset)."""
        return offsets_from_vector(self.estimate)

    def z_scores(self, truth: np.ndarray) -> np.ndarray:
        """Return (estimate - truth) / standard error per parameter; NaN for fixed ones."""
        se = np.where(self.standard_error > 0, self.standard_error, np.nan)
        return (self.estimate - truth) / se


def fit(
    observations: Sequence[Observation],
    targets,
    nominal: System,
    priors: dict[str, float] | None = None,
    fixed: Sequence[str] = (),
    start_offsets: Sequence[float] = (0.0, 0.0),
    pixel_sigma: float = 0.1,
    free_pose: bool | Sequence[str] = DEFAULT_FREE_POSE,
) -> CalibrationResult:
    """
    Run the least-squares calibration.

    `priors` {name: sigma} (default `DEFAULT_PRIORS`; the prior mean is the nominal value), `fixed`
    names held at nominal; of the camera pose only the names in `free_pose` are fitted.  The
    pixel residuals are weighted by `pixel_sigma` during the fit; the covariance uses the
    residual standard deviation estimated from the fit instead.

    Parameters
    ----------
    observations : Sequence[Observation]
        frames at rest (at least 6).
    targets
        the known positions (x, y) [m] on the plane, indexed by `Observation.target`.
    nominal : System
        the model the fit starts from and the priors are centred on.
    priors : dict[str, float] | None
        prior sigmas [SI/rad] by parameter name; None: `DEFAULT_PRIORS`.
    fixed : Sequence[str]
        names of `PARAMETERS` held at their nominal values.
    start_offsets : Sequence[float]
        encoder offsets [rad] to start from (and hold, if fixed).
    pixel_sigma : float
        pixel noise [px] the residuals are weighted by in the fit.
    free_pose : bool | Sequence[str]
        the `POSE_PARAMETERS` to fit (with their priors): True all, False none; by default
        `DEFAULT_FREE_POSE`, the roll (the tilt and the offset are degenerate with the
        principal point unless it is held: `identify`, docs/theory.md#calibration).

    Returns
    -------
    CalibrationResult
        The `CalibrationResult`.

    Raises
    ------
    ValueError
        an unknown parameter name, or fewer than 6 observations.

    """
    from scipy.optimize import least_squares

    priors = dict(DEFAULT_PRIORS if priors is None else priors)
    freed = POSE_PARAMETERS if free_pose is True else tuple(free_pose or ())
    unknown = sorted((set(priors) | set(fixed) | set(freed)) - set(PARAMETERS))
    if unknown:
        raise ValueError(f'unknown parameter(s) {unknown}; known: {", ".join(PARAMETERS)}')
    if not set(freed) <= set(POSE_PARAMETERS):
        raise ValueError(f'free_pose names {sorted(set(freed) - set(POSE_PARAMETERS))}: '
                         f'only {", ".join(POSE_PARAMETERS)}')
    if len(observations) < 6:
        raise ValueError(f'{len(observations)} observations are too few for a calibration')
    fixed = tuple(fixed) + tuple(n for n in POSE_PARAMETERS if n not in freed)
    start = parameter_vector(nominal, start_offsets)
    free_idx = [j for j, name in enumerate(PARAMETERS) if name not in fixed]
    prior_idx = [k for k, j in enumerate(free_idx) if PARAMETERS[j] in priors]
    prior_sig = np.array([priors[PARAMETERS[free_idx[k]]] for k in prior_idx])
    xy, th, uv = _arrays(observations, targets)
    scales = _SCALES[free_idx]
    cache: dict = {}

    def full(z):
        p = start.copy()
        p[free_idx] = start[free_idx] + z * scales
        return p

    def evaluate(z):
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            res, jac = _residuals_and_jacobian(nominal, full(z), xy, th, uv, free_idx)
            pr = (z[prior_idx] * scales[prior_idx]) / prior_sig
            jp = np.zeros((len(prior_idx), len(free_idx)))
            jp[np.arange(len(prior_idx)), prior_idx] = scales[prior_idx] / prior_sig
            cache[key] = (
                np.concatenate([res / pixel_sigma, pr]),
                np.vstack([jac * scales / pixel_sigma, jp]),
            )
        return cache[key]

    sol = least_squares(
        lambda z: evaluate(z)[0],
        np.zeros(len(free_idx)),
        jac=lambda z: evaluate(z)[1],
        method='trf',
        x_scale=1.0,
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=200,
    )
    p = full(sol.x)
    res, jac = _residuals_and_jacobian(nominal, p, xy, th, uv, free_idx)
    nres = res.size
    dof = max(1, nres - len(free_idx))
    s = float(np.sqrt(res @ res / dof))
    info = jac.T @ jac / s**2
    for k, sig in zip(prior_idx, prior_sig):
        info[k, k] += 1.0 / sig**2
    cov_free = np.linalg.inv(info)
    npar = len(PARAMETERS)
    cov = np.zeros((npar, npar))
    cov[np.ix_(free_idx, free_idx)] = cov_free
    se = np.sqrt(np.diag(cov))
    corr = np.eye(npar)
    corr[np.ix_(free_idx, free_idx)] = _correlation(cov_free)
    sv, weak, dcorr_free = identifiability(jac, scales, s)
    weakest = np.zeros(npar)
    weakest[free_idx] = weak
    dcorr = np.eye(npar)
    dcorr[np.ix_(free_idx, free_idx)] = dcorr_free
    free = tuple(name not in fixed for name in PARAMETERS)
    held = identify(nominal, p, observations, targets, free, s)
    dse = np.zeros(npar)
    dse[free_idx] = s * np.sqrt(np.clip(np.diag(np.linalg.pinv(jac.T @ jac)), 0.0, None))
    return CalibrationResult(
        nominal=nominal,
        names=PARAMETERS,
        estimate=p,
        start=start,
        standard_error=se,
        correlation=corr,
        free=free,
        residual_rms=float(np.sqrt(np.mean(res**2))),
        residual_sigma=s,
        observations=len(observations),
        priors={PARAMETERS[free_idx[k]]: float(sig) for k, sig in zip(prior_idx, prior_sig)},
        data_singular_values=sv,
        data_correlation=dcorr,
        weakest_direction=weakest,
        data_standard_error=dse,
        held=held,
    )


# --- output -----------------------------------------------------------------------------
TRACKER_NODE = 'tracker'  # the node that uses the calibration (risley_tracker_node)
CAMERA_NODE = 'camera'  # publishes CameraInfo from camera.* (risley_camera_node)


def parameter_file(result: CalibrationResult) -> dict:
    """
    Return the calibrated geometry as a ROS 2 parameter file document.

    For the tracker node (`/**/tracker` / `ros__parameters`) the keys of
    config/risley.yaml plus motor.encoder_offset_deg, for the camera node the camera.*
    keys (its CameraInfo).  Not for every node (`/**`): a simulator given the same file
    would build its true bench from the calibrated one.
    """
    s, (o1, o2) = result.system, result.encoder_offsets
    pr, cam = s.prisms, s.camera
    camera = {
        'focal_length': float(cam.focal_length),
        'pixel_size': float(cam.pixel_size),
        'width': int(cam.width),
        'height': int(cam.height),
        'principal_point': [float(c) for c in cam.principal_point],
        'sensor_to_prism': float(cam.sensor_to_prism),
        # Fitted where freed (`fit(free_pose=...)`), else carried through as configured.
        'pose_rotation_deg': [math.degrees(r) for r in s.camera_pose.rotation],
        'pose_offset': [float(o) for o in s.camera_pose.offset],
        # Not fitted: the nominal's, as the intrinsic calibration gave them.
        'distortion_model': cam.distortion_model,
        'distortion': [float(c) for c in cam.distortion] or [0.0] * 5,
    }
    tree = {
        'prism': {
            'refractive_index': float(pr.refractive_index),
            'wedge_angle_deg': math.degrees(pr.wedge_angle),
            'thin_end_thickness': float(pr.thin_end_thickness),
            'clear_aperture': float(pr.clear_aperture),
            'plane_separation': float(pr.plane_separation),
            # Carried through as configured (the calibration does not fit the tilts).
            'axis_tilt_deg': [math.degrees(a) for a in pr.axis_tilt],
            'face_tilt_deg': [math.degrees(a) for a in pr.face_tilt],
        },
        'camera': camera,
        'target': {'distance': float(s.target_distance)},
        'motor': {'encoder_offset_deg': [math.degrees(o1), math.degrees(o2)]},
    }
    return {
        # In any namespace (a tracker launched under /bench2 is /bench2/tracker).
        f'/**/{TRACKER_NODE}': {'ros__parameters': tree},
        f'/**/{CAMERA_NODE}': {'ros__parameters': {'camera': camera}},
    }


def write_parameter_file(result: CalibrationResult, path: str | Path) -> Path:
    """
    Write `parameter_file(result)` to `path` (folders created); return the path.

    The file is headed by comments with the estimates and standard errors.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [
        f'# risley calibration: {result.observations} observations, reprojection RMS '
        f'{result.residual_rms:.3f} px.  Load after config/risley.yaml:',
        '#   --params-file config/risley.yaml --params-file THIS_FILE',
        '# estimate +- standard error:',
    ]
    for j, name in enumerate(result.names):
        factor, unit = parameter(name).display
        se = result.standard_error[j] * factor
        lines.append(f'#   {name:<18} {result.estimate[j] * factor:.8g} +- {se:.3g} {unit}')
    text = '\n'.join(lines) + '\n' + dump_parameter_document(parameter_file(result))
    path.write_text(text)
    return path


def _size(name: str, value: float) -> str:
    """Format `value` [SI/rad] of parameter or lens coefficient `name` in its display unit."""
    if name in INDEX:
        factor, unit = parameter(name).display
        return f'{value * factor:.3g} {unit}'.rstrip()
    return f'{value:.3g}'  # a lens coefficient


def unidentifiable_lines(result: CalibrationResult) -> list[str]:
    """
    Say which parameters the images leave undetermined and why, from the measured numbers.

    The free ones whose data-only standard error exceeds their prior sigma (held by the prior),
    then every held one (`CalibrationResult.held`): degenerate (|data-only correlation| >=
    0.999 with a free parameter, which then takes up a bench error in it), seen less well than
    its prior sigma, or identifiable but held.
    """
    out = ['free, held by their priors (data-only SE > prior sigma):']
    weak = [
        f'{name} (data-only SE {_size(name, result.data_standard_error[j])} > prior '
        f'{_size(name, result.priors[name])})'
        for j, name in enumerate(result.names)
        if result.free[j] and name in result.priors
        and result.data_standard_error[j] > result.priors[name]
    ]
    out.append('  ' + (', '.join(weak) if weak else 'none'))
    out.append('held (not fitted): what the images tell of each, per prior sigma / typical size')
    for h in result.held:
        if abs(h.correlation) >= 0.999:
            verdict = (
                f'unidentifiable: degenerate with {h.partner} (data-only correlation '
                f'{h.correlation:+.5f}); a bench error of {_size(h.name, h.scale)} is taken up as '
                f'{h.partner} {_size(h.partner, h.absorbed)} (freed, its data-only SE would be '
                f'{_size(h.name, h.data_se)}, and {h.partner} would share it)'
            )
        elif not h.identifiable:
            verdict = (
                f'unidentifiable: the images tell less than its size (data-only SE '
                f'{_size(h.name, h.data_se)}; most with {h.partner}, {h.correlation:+.2f})'
            )
        else:
            verdict = (
                f'identifiable but held: freed its data-only SE would be '
                f'{_size(h.name, h.data_se)} (most correlated: {h.partner}, {h.correlation:+.2f})'
            )
        out.append(
            f'  {h.name:<18} {_size(h.name, h.scale):>9}: moves the pixels {h.seen:.3g} px RSS, '
            f'{h.left:.3g} px not taken up by the free parameters; {verdict}'
        )
    return out


def report(result: CalibrationResult, truth: np.ndarray | None = None) -> str:
    """
    Report the calibration `result` as text.

    Estimates with standard errors (and z-scores against `truth`), correlations and
    the data-only singular values.
    """
    out = [
        f'{result.observations} observations, reprojection RMS {result.residual_rms:.3f} px, '
        f'residual sigma {result.residual_sigma:.3f} px'
    ]
    z = None if truth is None else result.z_scores(truth)
    head = f'{"parameter":<18} {"nominal":>12} {"estimate":>12} {"SE":>9} {"unit":<4} {"prior":>8}'
    out.append(head + ('' if truth is None else f' {"true":>12} {"z":>6}'))
    for j, name in enumerate(result.names):
        factor, unit = parameter(name).display
        prior = result.priors.get(name)
        line = (
            f'{name:<18} {result.start[j] * factor:>12.6f} {result.estimate[j] * factor:>12.6f} '
            f'{result.standard_error[j] * factor:>9.2g} {unit:<4} '
            f'{"-" if prior is None else f"{prior * factor:.2g}":>8}'
        )
        if truth is not None and z is not None:
            line += f' {truth[j] * factor:>12.6f} {z[j]:>6.2f}'
        out.append(line)
    free = [j for j, f in enumerate(result.free) if f]
    short = [parameter(name).short for name in result.names]
    out.append('posterior correlation (free parameters):')
    out.append('       ' + ' '.join(f'{short[j]:>6}' for j in free))
    for i in free:
        out.append(f'{short[i]:>6} ' + ' '.join(f'{result.correlation[i, j]:>6.2f}' for j in free))
    out.append('data-only (no priors) correlation:')
    for i in free:
        out.append(
            f'{short[i]:>6} ' + ' '.join(f'{result.data_correlation[i, j]:>6.2f}' for j in free)
        )
    out.append(
        'data-only singular values [px per prior sigma / typical size]: '
        + ' '.join(f'{v:.2g}' for v in result.data_singular_values)
    )
    out.append(
        'weakest direction: '
        + ', '.join(
            f'{short[j]} {c:+.2f}' for j, c in enumerate(result.weakest_direction) if abs(c) > 0.05
        )
    )
    out.extend(unidentifiable_lines(result))
    return '\n'.join(out)
