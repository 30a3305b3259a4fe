"""
The calibration's fit: least squares of the reprojection error with priors.

The parameters (`parameters.PARAMETER_TABLE`, SI/rad): encoder offsets of both prisms, f,
c_x, c_y, wedge angle alpha, refractive index n, D1, dt, D2 and the camera pose r_x, r_y,
r_z, o_x, o_y (`geometry.CameraPose`; of it only the roll r_z is fitted by default,
`fit(free_pose=...)`).  The lens distortion is the nominal camera's, never fitted.  The
model of the pixels is `model.predict`.  The fit is `scipy.optimize.least_squares` of the
reprojection error [px], plus Gaussian priors (`DEFAULT_PRIORS`, stated sigmas) on the
parameters the images cannot separate (`identifiability` module doc).  Standard errors: the
posterior covariance (J_w^T J_w)^-1 with the pixel residuals weighted by the residual
standard deviation s = sqrt(RSS / (2N - p)) estimated from the fit and the priors by their
sigmas.

From the images alone alpha, n, dt and D2 come out no better than their manufacturing
tolerances.  Hence priors (`DEFAULT_PRIORS`, mean = nominal): f 0.16 mm (1 %), alpha 0.05
deg, n 0.002, D1 1 mm, dt 2 mm, D2 5 mm; the encoder offsets and the principal point are
free.  What the tracker needs is then well determined.  The measured figures (singular
values, correlations, standard errors with and without the priors, the tracking error before
and after the calibration) are in docs/results.md#calibration; `risley calibrate` prints
those of its own run (`output.report`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from risley_core.calibration.identifiability import _correlation, Held, identifiability, identify
from risley_core.calibration.model import _residuals_and_jacobian
from risley_core.calibration.observe import _arrays, Sighting
from risley_core.calibration.parameters import (
    _SCALES,
    DEFAULT_FREE_POSE,
    DEFAULT_PRIORS,
    offsets_from_vector,
    parameter_vector,
    PARAMETERS,
    POSE_PARAMETERS,
    system_from_vector,
)
from risley_core.optics.geometry import System

__all__ = ['CalibrationResult', 'fit']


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
    observations: Sequence[Sighting],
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
    observations : Sequence[Sighting]
        frames at rest (at least 6).
    targets
        the known positions (x, y) [m] on the plane, indexed by `Sighting.target`.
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

    Examples
    --------
    A bench whose encoder zeros are 0.05 and -0.04 deg off, the rest as designed, seen at
    one known target from the planned orientations (exact pixels, no noise):

    >>> import math
    >>> from risley_core.calibration import fit, orientations, synthesize
    >>> from risley_core.config.files import load_system
    >>> nominal = load_system()  # config/risley.yaml: the paper's bench
    >>> targets = [(0.06, 0.0)]  # [m] on the target plane
    >>> plan = orientations(nominal, targets, n=7)
    >>> zeros = (math.radians(0.05), math.radians(-0.04))
    >>> sightings = synthesize(nominal, zeros, targets, plan, noise=0.0)
    >>> result = fit(sightings, targets, nominal)
    >>> [round(math.degrees(o), 6) for o in result.encoder_offsets]
    [0.05, -0.04]
    >>> result.residual_rms < 1e-6  # [px]
    True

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
