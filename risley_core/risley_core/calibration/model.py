"""
The calibration's model of the images: where a candidate bench sees the targets.

`predict` is a vectorised `trace.project` over rows of the parameter vector
(`parameters.PARAMETERS`): the pixel at which target (x, y) on the plane at D2 is seen at
encoder angles (theta1, theta2), true angle = encoder + offset (as the simulator and the
tracker node define it), the camera posed as `trace.posed_ray` does it, the lens the nominal
camera's (never fitted).  `_residuals_and_jacobian` is the fit's: the pixel residuals of the
observations and their central-difference Jacobian, all in one projection.
"""

from __future__ import annotations

import numpy as np
from risley_core.calibration.parameters import _POSE_INDEX, _STEPS, _with_pose, INDEX
from risley_core.optics import distortion as lens
from risley_core.optics.geometry import System
from risley_core.optics.snell import ARRAY
from risley_core.optics.trace import tilt_constants, trace_components

__all__ = ['predict']


def predict(
    nominal: System,
    params: np.ndarray,
    x,
    y,
    theta1,
    theta2,
    guess=None,
    iterations: int = 30,
    tolerance: float = 1e-10,
):
    """
    Predict the pixels at which the targets are seen: a vectorised `trace.project`.

    Pixels (u, v) [px] at which target (x, y) on the plane at D2 is seen at encoder
    angles theta1, theta2, for parameter rows `params` (M, 15) (or one row for all; 10 columns:
    the nominal's pose).  The camera posed as `trace.posed_ray` does it (rotation R_z R_y R_x
    of the ray, optical centre moved across Z_P).  Newton on the ideal pixel, from `guess`
    (u, v) (undistorted) or the principal point, then distorted by the nominal camera's lens
    (not fitted).  Returns u, v and a mask of
    rays that converged, are not vignetted or totally reflected, and land on the sensor.
    """
    params = _with_pose(nominal, np.atleast_2d(np.asarray(params, float)))
    x, y, theta1, theta2 = (np.asarray(a, float) for a in (x, y, theta1, theta2))
    m = np.broadcast_shapes(params.shape[:1], x.shape, theta1.shape)[0]
    p = np.broadcast_to(params, (m, params.shape[1]))
    col = {name: p[:, j] for name, j in INDEX.items()}
    off1, off2 = col['encoder_offset1'], col['encoder_offset2']
    f, cx, cy = col['focal_length'], col['principal_point_x'], col['principal_point_y']
    alpha, n, d1 = col['wedge_angle'], col['refractive_index'], col['plane_separation']
    dt, d2 = col['sensor_to_prism'], col['target_distance']
    rx, ry, rz = col['pose_rotation_x'], col['pose_rotation_y'], col['pose_rotation_z']
    ox, oy = col['pose_offset_x'], col['pose_offset_y']
    posed = bool(np.any(p[:, _POSE_INDEX] != 0.0))
    if posed:  # R = R_z R_y R_x (`CameraPose.matrix`), row by row
        cxr, sxr, cyr, syr = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry)
        czr, szr = np.cos(rz), np.sin(rz)
    depth = dt - f
    pr, cam = nominal.prisms, nominal.camera
    pix = cam.pixel_size
    sa, ca = np.sin(alpha), np.cos(alpha)
    half_tan = 0.5 * pr.clear_aperture * np.tan(alpha)
    k: tuple = (
        n,
        sa,
        ca,
        pr.thin_end_thickness + half_tan,
        d1 - pr.thin_end_thickness - half_tan,
        d1,
        (0.5 * pr.clear_aperture) ** 2,
    )
    if pr.tilted:  # the nominal's tilts (not fitted): the general planes
        k = k + (tilt_constants(pr),)
    t1, t2 = np.broadcast_to(theta1, (m,)) + off1, np.broadcast_to(theta2, (m,)) + off2
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    z5 = d1 + d2
    scale = (dt - f) / f
    tx, ty = np.broadcast_to(x, (m,)), np.broadcast_to(y, (m,))

    def hit(u, v):
        xm, ym = (u - cx) * pix, (v - cy) * pix
        norm = np.sqrt(xm * xm + ym * ym + f * f)
        ax, ay, az = -ym / norm, xm / norm, f / norm
        if posed:
            ay, az = cxr * ay - sxr * az, sxr * ay + cxr * az
            ax, az = cyr * ax + syr * az, -syr * ax + cyr * az
            ax, ay = czr * ax - szr * ay, szr * ax + czr * ay
            mx, my = ox + depth * ax / az, oy + depth * ay / az
        else:
            mx, my = -ym * scale, xm * scale
        out = trace_components(k, c1, s1, c2, s2, ax, ay, az, mx, my, z5, ARRAY)
        return out[12] - tx, out[13] - ty, out[30] | out[31]

    if guess is None:
        u, v = cx.copy(), cy.copy()
    else:
        u = np.broadcast_to(np.asarray(guess[0], float), (m,)).copy()
        v = np.broadcast_to(np.asarray(guess[1], float), (m,)).copy()
        if cam.distorted:  # the guess is a (distorted) pixel; Newton runs on the ideal one
            fxp = f / pix
            xi, yi = lens.undistort((u - cx) / fxp, (v - cy) / fxp, cam.distortion)
            u, v = cx + fxp * xi, cy + fxp * yi
    h = 0.5
    done = np.zeros(m, bool)
    with np.errstate(invalid='ignore', divide='ignore'):
        for _ in range(iterations):
            fx, fy, _ = hit(u, v)
            ax, ay, _ = hit(u + h, v)
            bx, by, _ = hit(u, v + h)
            j11, j21, j12, j22 = (ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h
            det = j11 * j22 - j12 * j21
            du = (j22 * fx - j12 * fy) / det
            dv = (-j21 * fx + j11 * fy) / det
            du, dv = np.where(done, 0.0, du), np.where(done, 0.0, dv)
            u, v = u - du, v - dv
            done |= (np.abs(du) < tolerance) & (np.abs(dv) < tolerance)
            if done.all():
                break
        _, _, bad = hit(u, v)
        if cam.distorted:  # the ideal pixel -> the pixel, with the nominal's lens
            fxp = f / pix
            xd, yd = lens.distort((u - cx) / fxp, (v - cy) / fxp, cam.distortion)
            u, v = cx + fxp * xd, cy + fxp * yd
    ok = done & ~bad & np.isfinite(u) & np.isfinite(v)
    ok &= (u >= -0.5) & (u <= cam.width - 0.5) & (v >= -0.5) & (v <= cam.height - 0.5)
    return u, v, ok


def _residuals_and_jacobian(nominal, p, xy, th, uv, free_idx):
    """
    Compute the pixel residuals (2N,) and their Jacobian (2N, len(free_idx)).

    Central differences over the free parameters, all in one vectorised projection.
    """
    nobs = len(xy)
    rows = [p]
    for j in free_idx:
        for sgn in (1.0, -1.0):
            q = p.copy()
            q[j] += sgn * _STEPS[j]
            rows.append(q)
    r = len(rows)
    params = np.repeat(np.array(rows), nobs, axis=0)
    tile = lambda a: np.tile(a, r)  # noqa: E731
    u, v, ok = predict(
        nominal,
        params,
        tile(xy[:, 0]),
        tile(xy[:, 1]),
        tile(th[:, 0]),
        tile(th[:, 1]),
        guess=(tile(uv[:, 0]), tile(uv[:, 1])),
    )
    u, v = u.reshape(r, nobs), v.reshape(r, nobs)
    ok = ok.reshape(r, nobs)
    res = np.concatenate([u[0] - uv[:, 0], v[0] - uv[:, 1]])
    res = np.where(np.concatenate([ok[0], ok[0]]), res, 1e3)  # an unseen prediction: a big miss
    jac = np.empty((2 * nobs, len(free_idx)))
    for k, j in enumerate(free_idx):
        a, b = 1 + 2 * k, 2 + 2 * k
        jac[:, k] = np.concatenate([u[a] - u[b], v[a] - v[b]]) / (2 * _STEPS[j])
    return res, np.nan_to_num(jac)
