"""
What the calibration's images tell of each parameter: identifiability, held parameters.

`identifiability` gives the singular values of the pixel Jacobian with its columns scaled
by the prior sigmas (the encoder offsets by 0.1 deg, c_x and c_y by 10 px: `Parameter.scale`
in `PARAMETER_TABLE`), so a singular value is the RSS pixel change per sigma, with the
weakest direction and the data-only correlations; `output.report` prints them.  What the
images can and cannot separate, and why:

* The deviation of a prism is (n - 1) alpha to first order, so n trades against
  alpha; only the exact trace at a 10 deg wedge and pixels spread over the field
  separate them, and only partly.  This is the weakest direction, with dt and D2.
* D1 and D2 enter the target's depth D1 + D2 together; f trades against D2 (the
  far-field image scale is f / (D1 + D2)), dt against D2 and D1 (dt moves the pinhole
  along the axis by mm at a metre), f against n.
* The encoder offsets and the principal point are well determined and nearly
  uncorrelated with the rest.  A common encoder offset would be degenerate with the
  targets' azimuth; here the target positions are known.
* With only boresight observations (marker at the image centre) f and dt do not
  enter at all (a null direction; test_calibration.py).
* The camera's tilt r_x, r_y is, to first order, a principal-point shift of f tan(r) / pixel
  (r_x moves c_x: X_P is the image's -v); measured data-only correlations -0.99992 and
  -0.99997, 4.38 px of c per 0.1 deg.  The offset o_x, o_y across the axis is one too
  (|r| 0.9997, 1.13 px per 0.5 mm).  Held (the default), a tilt moves the fitted c, which is
  where the tracker then centres the target; freed, c takes its uncertainty (SE 0.8-1.2 px
  instead of 0.012 px).  Given the intrinsics (`camera_file`, f and c held) they separate
  and are fitted (`CAMERA_FILE_FREE_POSE`).  The roll r_z is not degenerate with a common
  encoder offset, the target positions being known (correlation 0.55; SE 0.003 deg).
* The lens coefficients come out no better than a checkerboard gives them (k1 SE 0.0096,
  correlation 0.95 with f; k2 0.13, k3 2.1): `identify` measures them, the fit holds them.

`identify` measures, for every parameter the fit holds (a pose element not freed, a lens
coefficient), how much the images would tell of it (`Held`); `output.unidentifiable_lines`
says it in words.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np
from risley_core.calibration.model import _residuals_and_jacobian, predict
from risley_core.calibration.observe import _arrays
from risley_core.calibration.parameters import (
    _DISTORTION_SCALES,
    _DISTORTION_STEPS,
    _SCALES,
    DISTORTION_NAMES,
    PARAMETERS,
)
from risley_core.optics.geometry import System

__all__ = ['identifiability', 'Held', 'identify']


def _correlation(cov: np.ndarray) -> np.ndarray:
    """Return the correlation matrix of covariance `cov`."""
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    return cov / np.outer(d, d)


def identifiability(jacobian: np.ndarray, scales: np.ndarray, sigma: float = 1.0):
    """
    Return the singular values, weakest direction and data-only correlations of a Jacobian.

    Of a pixel Jacobian (2N, p): singular values of J diag(scales) [px per scale], the
    right singular vector of the smallest, and the data-only correlation matrix (from
    (J^T J)^-1).
    """
    js = jacobian * scales
    _, s, vt = np.linalg.svd(js, full_matrices=False)
    cov = np.linalg.pinv(js.T @ js) * sigma**2
    return s, vt[-1], _correlation(cov)


@dataclass
class Held:
    """
    What the images tell of one parameter the fit holds (a pose element, a lens coefficient).

    `scale` is its size (prior sigma, SI/rad); `seen` [px] the RSS pixel change of that much of
    it alone, `left` [px] what remains of that change when the free parameters take up all
    they can (the component orthogonal to their columns); `data_se` [SI/rad] the standard
    error it would have, freed with them, from the images alone (no prior on it); `partner`
    the free parameter it correlates with most in that case and `correlation` that
    correlation; `absorbed` [partner's SI unit per `scale`] how much of the partner takes up
    `scale` of it to first order.
    """

    name: str
    scale: float
    seen: float
    left: float
    data_se: float
    partner: str
    correlation: float
    absorbed: float

    @property
    def identifiable(self) -> bool:
        """Tell whether the images alone would determine it better than its prior sigma."""
        return self.data_se < self.scale


def _distortion_columns(nominal: System, p, xy, th, uv) -> np.ndarray:
    """Return d(u, v)/dD [px per unit] (2N, 5) of the plumb_bob coefficients at vector `p`."""
    cam = nominal.camera
    base = list(cam.distortion) if cam.distortion_model != 'none' else [0.0] * 5
    model = cam.distortion_model if cam.distortion_model != 'none' else 'plumb_bob'
    cols = []
    for j, h in enumerate(_DISTORTION_STEPS):
        pair = []
        for sgn in (1.0, -1.0):
            d = list(base)
            d[j] += sgn * h
            lens_j = replace(cam, distortion_model=model, distortion=tuple(d))
            moved = replace(nominal, camera=lens_j)
            u, v, _ = predict(moved, p, xy[:, 0], xy[:, 1], th[:, 0], th[:, 1],
                              guess=(uv[:, 0], uv[:, 1]))
            pair.append(np.concatenate([u, v]))
        cols.append((pair[0] - pair[1]) / (2 * h))
    return np.nan_to_num(np.column_stack(cols))


def identify(nominal: System, p, observations, targets, free, sigma: float) -> list[Held]:
    """
    Measure what the images tell of each parameter the fit holds, at the estimate `p`.

    `free` (one bool per `PARAMETERS` name) marks the fitted ones; `sigma` [px] is the pixel
    noise.  Every held parameter of `PARAMETERS` and the lens coefficients (`DISTORTION_NAMES`,
    plumb_bob's; for a rational_polynomial lens its first five) get a `Held`, their columns
    scaled by their `Parameter.scale`.
    """
    xy, th, uv = _arrays(observations, targets)
    every = list(range(len(PARAMETERS)))
    _, jac = _residuals_and_jacobian(nominal, np.asarray(p, float), xy, th, uv, every)
    jac = np.column_stack([jac, _distortion_columns(nominal, p, xy, th, uv)])
    names = PARAMETERS + DISTORTION_NAMES
    scales = np.concatenate([_SCALES, _DISTORTION_SCALES])
    js = jac * scales
    free_idx = [j for j in every if free[j]]
    a = js[:, free_idx]
    out = []
    for j in range(len(names)):
        if j in free_idx:
            continue
        col = js[:, j]
        coef, *_ = np.linalg.lstsq(a, col, rcond=None)
        left = float(np.linalg.norm(col - a @ coef))
        both = np.column_stack([a, col])
        cov = np.linalg.pinv(both.T @ both)
        corr = _correlation(cov)[-1, :-1]
        k = int(np.argmax(np.abs(corr)))
        out.append(
            Held(
                name=names[j],
                scale=float(scales[j]),
                seen=float(np.linalg.norm(col)),
                left=left,
                data_se=float(sigma * math.sqrt(max(cov[-1, -1], 0.0)) * scales[j]),
                partner=PARAMETERS[free_idx[k]],
                correlation=float(corr[k]),
                absorbed=float(coef[k] * scales[free_idx[k]]),
            )
        )
    return out
