"""
Sensitivity of the image-based inverse trace to f and alpha (Sec. 2.3, Fig. 4-6).

Derivatives are exact: complex-step differentiation, d f/d p = Im f(p + i h) / h with h = 1e-30,
through the same trace code (`trace.trace_components` with complex numpy values); it has no
subtractive cancellation, so it is exact to rounding.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from risley_core.optics.geometry import System
from risley_core.optics.trace import image_ray, pair_constants, trace_components

__all__ = ['COMPLEX', 'COMPLEX_STEP', 'A4', 'M4', 'M5', 'sensitivities']

COMPLEX_STEP = 1e-30
# The math of `trace_components` on complex numpy values (no atan2, no clipping).
COMPLEX = SimpleNamespace(
    sqrt=np.sqrt,
    sin=np.sin,
    cos=np.cos,
    atan2=None,
    hypot=lambda a, b: np.sqrt(a * a + b * b),
    clip_negative=lambda x: x,
)
# Where M4, M5 and A4 sit in the flat tuple `trace_components` returns.
M4, M5, A4 = slice(9, 12), slice(12, 15), slice(27, 30)


def _trace_image_point(system: System, theta1, theta2, xm, ym, f=None, alpha=None):
    """
    Trace image point(s) (x_m, y_m), f or alpha optionally complex.

    Returns the `trace_components` tuple (complex where the inputs are).
    """
    pr, cam = system.prisms, system.camera
    f = cam.focal_length if f is None else f
    alpha = pr.wedge_angle if alpha is None else alpha
    k = pair_constants(
        pr.refractive_index,
        alpha,
        pr.thin_end_thickness,
        pr.clear_aperture,
        pr.plane_separation,
        np.sin,
        np.cos,
        np.tan,
    )
    a0, m1 = image_ray(xm, ym, f, cam.sensor_to_prism)
    theta1, theta2 = np.asarray(theta1, float), np.asarray(theta2, float)
    return trace_components(
        k,
        np.cos(theta1),
        np.sin(theta1),
        np.cos(theta2),
        np.sin(theta2),
        a0[..., 0],
        a0[..., 1],
        a0[..., 2],
        m1[..., 0],
        m1[..., 1],
        system.target_plane_z,
        COMPLEX,
    )


def sensitivities(
    system: System, theta1, theta2, du: float, dv: float, wrt: str, f=None, alpha=None
):
    """
    Return the derivatives of the inverse trace of one pixel with respect to f or alpha.

    (d x_a4, d y_a4, d x_m4, d y_m4) / d `wrt` ("f" [per m] or "alpha" [per rad]) of the
    inverse trace of the pixel (c_x + du, c_y + dv), at prism angles theta1, theta2 [rad]
    (arrays broadcast); f, alpha override the system's.

    Raises
    ------
    ValueError
        `wrt` neither "f" nor "alpha".

    """
    cam = system.camera
    xm, ym = du * cam.pixel_size, dv * cam.pixel_size
    f = cam.focal_length if f is None else np.asarray(f, float)
    alpha = system.prisms.wedge_angle if alpha is None else np.asarray(alpha, float)
    h = COMPLEX_STEP
    if wrt == 'f':
        out = _trace_image_point(system, theta1, theta2, xm, ym, f=f + 1j * h, alpha=alpha)
    elif wrt == 'alpha':
        out = _trace_image_point(system, theta1, theta2, xm, ym, f=f, alpha=alpha + 1j * h)
    else:
        raise ValueError(f"wrt = {wrt!r} must be 'f' or 'alpha'")
    xa4, ya4 = out[A4][0], out[A4][1]
    xm4, ym4 = out[M4][0], out[M4][1]
    return tuple(np.imag(v) / h for v in (xa4, ya4, xm4, ym4))
