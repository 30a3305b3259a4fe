"""
Lens distortion of the camera: OpenCV's plumb_bob and rational_polynomial models.

The conventions are OpenCV's exactly, as ROS `image_geometry` and `camera_calibration` use
them (sensor_msgs/CameraInfo `distortion_model` and `D`).  The coefficients act on normalized
image coordinates x = (u - c_x) / f_x, y = (v - c_y) / f_y (here f_x = f_y = f / pixel_size):
with r^2 = x^2 + y^2 and the radial factor

    g = (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)

the distorted point is

    x' = x g + 2 p1 x y + p2 (r^2 + 2 x^2),
    y' = y g + p1 (r^2 + 2 y^2) + 2 p2 x y,

and the pixel u = f_x x' + c_x, v = f_y y' + c_y.  `plumb_bob` has D = (k1, k2, p1, p2, k3)
and k4 = k5 = k6 = 0; `rational_polynomial` D = (k1, k2, p1, p2, k3, k4, k5, k6); `none` is the
paper's pinhole (no coefficients).

Undistortion (a pixel's ideal pinhole position, what `cv2.undistortPoints` gives) has no closed
form: `undistort` solves x' (x, y) = (x'_0, y'_0) by Newton's method with the analytic Jacobian,
started where OpenCV starts (the distorted point divided by its radial factor; OpenCV then
iterates the fixed point x = (x'_0 - tangential) / g; both converge to the same root where the
map is one-to-one, Newton quadratically).  With k1 = -0.25, k2 = 0.1, p1 = 1e-3, p2 = -5e-4 on
this bench's sensor (normalized radius up to 0.34) it takes 4 passes to a step below 1e-12 px;
it stops after `max_iterations` and gives NaN where it has not converged.
It is valid where the distortion map is one-to-one: `geometry.Camera` checks that it is over the
sensor (its Jacobian determinant positive over a disc holding every pixel's ideal position).

The functions are plain arithmetic, so they take Python floats (the tracker's one pixel, fast)
or numpy arrays of any shape (the renderer's grids).
"""

from __future__ import annotations

import numpy as np

__all__ = ['DISTORTION_MODELS', 'distort', 'distortion_jacobian', 'undistort']

# Model name -> number of coefficients D (sensor_msgs/CameraInfo distortion_model names).
DISTORTION_MODELS = {'none': 0, 'plumb_bob': 5, 'rational_polynomial': 8}


def _coefficients(d) -> tuple[float, ...]:
    k = tuple(float(c) for c in d) + (0.0,) * (8 - len(d))
    return k[:8]


def distort(x, y, d):
    """
    Return the distorted normalized coordinates (x', y') of ideal ones (x, y).

    Parameters
    ----------
    x, y
        ideal (pinhole) normalized image coordinates, floats or arrays.
    d
        coefficients D (k1, k2, p1, p2[, k3[, k4, k5, k6]]); missing ones are 0.

    Returns
    -------
    (x', y'), of the broadcast shape of x and y.

    """
    k1, k2, p1, p2, k3, k4, k5, k6 = _coefficients(d)
    r2 = x * x + y * y
    g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    if k4 != 0.0 or k5 != 0.0 or k6 != 0.0:
        g = g / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xy2 = 2.0 * x * y
    return (
        x * g + p1 * xy2 + p2 * (r2 + 2.0 * x * x),
        y * g + p1 * (r2 + 2.0 * y * y) + p2 * xy2,
    )


def distortion_jacobian(x, y, d):
    """
    Return the distorted point and the Jacobian of `distort` at (x, y).

    Returns
    -------
    (x', y', dx'/dx, dx'/dy, dy'/dy): the map's Jacobian is symmetric (dy'/dx = dx'/dy).

    """
    k1, k2, p1, p2, k3, k4, k5, k6 = _coefficients(d)
    r2 = x * x + y * y
    g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dg = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d g / d r^2
    if k4 != 0.0 or k5 != 0.0 or k6 != 0.0:  # rational_polynomial: g = a / b
        b = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        db = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
        g = g / b
        dg = (dg - g * db) / b
    xy2 = 2.0 * x * y
    xd = x * g + p1 * xy2 + p2 * (r2 + 2.0 * x * x)
    yd = y * g + p1 * (r2 + 2.0 * y * y) + p2 * xy2
    jxx = g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x
    jxy = xy2 * dg + 2.0 * p1 * x + 2.0 * p2 * y
    jyy = g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, jxx, jxy, jyy


def undistort(xd, yd, d, tolerance: float = 1e-14, max_iterations: int = 20):
    """
    Return the ideal normalized coordinates (x, y) whose distorted image is (xd, yd).

    Newton's method on `distort` (see the module's docstring).

    Parameters
    ----------
    xd, yd
        distorted normalized coordinates, floats or arrays.
    d
        coefficients D.
    tolerance : float
        largest Newton step (normalized units) at which it has converged; 1e-14 is 2.5e-11 px
        at f_x = 2481 px.
    max_iterations : int
        Newton passes at most.

    Returns
    -------
    (x, y); NaN where it did not converge within `max_iterations`.

    """
    if not (isinstance(xd, np.ndarray) or isinstance(yd, np.ndarray)):
        return _undistort_scalar(float(xd), float(yd), d, tolerance, max_iterations)
    xd, yd = np.asarray(xd, float), np.asarray(yd, float)
    with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
        x, y = _start(xd, yd, d)
        for _ in range(max_iterations):
            dx, dy = _newton_step(x, y, xd, yd, d)
            x, y = x - dx, y - dy
            converged = (np.abs(dx) < tolerance) & (np.abs(dy) < tolerance)
            if (converged | ~(np.isfinite(x) & np.isfinite(y))).all():
                break
        if not converged.all():
            x, y = np.where(converged, x, np.nan), np.where(converged, y, np.nan)
    return x, y


def _start(xd, yd, d):
    """Return the distorted point with the radial factor there divided out (OpenCV's start)."""
    k1, k2, _, _, k3, k4, k5, k6 = _coefficients(d)
    r2 = xd * xd + yd * yd
    g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    if k4 != 0.0 or k5 != 0.0 or k6 != 0.0:
        g = g / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    return xd / g, yd / g


def _newton_step(x, y, xd, yd, d):
    fx, fy, jxx, jxy, jyy = distortion_jacobian(x, y, d)
    fx, fy = fx - xd, fy - yd
    det = jxx * jyy - jxy * jxy
    return (jyy * fx - jxy * fy) / det, (jxx * fy - jxy * fx) / det


def _undistort_scalar(xd: float, yd: float, d, tolerance: float, max_iterations: int):
    try:
        x, y = _start(xd, yd, d)
        for _ in range(max_iterations):
            dx, dy = _newton_step(x, y, xd, yd, d)
            x, y = x - dx, y - dy
            if abs(dx) < tolerance and abs(dy) < tolerance:
                return x, y
    except (ZeroDivisionError, OverflowError):
        pass
    return float('nan'), float('nan')
