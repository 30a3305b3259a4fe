"""
The least pointing error the stages' limits allow on a path: a lower bound for any tracker.

A target path asks for prism angles theta*(t) (the exact inverse solution, one branch
followed continuously).  Stages limited to `max_velocity` and `max_acceleration` cannot
follow it where it turns faster, above all at instantaneous corners, where theta* has a
kink.  The bound is the smallest RMS image error over every stage trajectory within the
limits, knowing the whole path in advance (no tracker does better; a causal one, which
learns of a corner only after it, does worse):

    minimise  sum_k |J_k (theta_k - theta*_k)|^2
    over      |theta_k+1 - theta_k| <= v_max h,  |theta_k+1 - 2 theta_k + theta_k-1| <= a_max h^2,

on a uniform grid of step h, with the stages starting at theta*(0) at rest, as the
experiments start them.  J_k is the 2 x 2 Jacobian of the target's image point [px]
against the prism angles at theta*_k (central differences of `trace.project`): the image
error is linearised about the ideal pointing.  A convex quadratic programme, sparse,
solved by Clarabel's interior-point method (docs/install.md#why-these-dependencies).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from risley_core.optics.geometry import System
from risley_core.optics.reach import Reach
from risley_core.optics.solve import Solver
from risley_core.optics.trace import project

__all__ = ['LowerBound', 'causal_corner_bound', 'ideal_angles', 'pointing_lower_bound']


@dataclass(frozen=True)
class LowerBound:
    """The bound and the trajectory that attains it."""

    rmse_px: float  # RMS image error over the grid [px]
    max_px: float  # its largest error [px]
    times: np.ndarray  # grid [s]
    errors_px: np.ndarray  # image error at each grid time [px]
    angles: np.ndarray  # the stages' trajectory (N, 2) [rad] (the ideal outside corner windows)
    peak_velocity: float  # fastest stage speed of the optimum [rad/s] (<= the limit)
    peak_required_velocity: float  # fastest stage speed of theta* itself [rad/s]


def _bound(times, errors, trajectory, ideal) -> LowerBound:
    h = float(times[1] - times[0])
    return LowerBound(
        rmse_px=float(math.sqrt(np.mean(errors**2))),
        max_px=float(errors.max()),
        times=times,
        errors_px=errors,
        angles=trajectory,
        peak_velocity=float(np.abs(np.diff(trajectory, axis=0) / h).max()),
        peak_required_velocity=float(np.abs(np.diff(ideal, axis=0) / h).max()),
    )


def ideal_angles(
    solver: Solver, z: float, points: np.ndarray, start=None, strict: bool = True
) -> np.ndarray:
    """
    Return theta*(t_k) (N, 2) [rad], continuous, for target points (N, 2) on the plane at z [m].

    The branch nearest `start` (theta1, theta2), if given, is followed.  Not `strict`: a
    point out of reach gets the closest pointing, as the tracker commands it.

    Raises
    ------
    ValueError
        a point the pair cannot point at (blind zone or beyond the outer edge).

    """
    angles = np.empty((len(points), 2))
    current = None if start is None else (float(start[0]), float(start[1]))
    for k, (x, y) in enumerate(points):
        sol = solver.solve((float(x), float(y), z), current=current)
        if sol.status != Reach.OK and (strict or not math.isfinite(sol.theta1 + sol.theta2)):
            raise ValueError(f'path point {k} ({x:.4f}, {y:.4f}) m is not reachable: {sol.status}')
        angles[k] = sol.theta1, sol.theta2
        current = (sol.theta1, sol.theta2)
    return angles


def _jacobians(system: System, points: np.ndarray, angles: np.ndarray, step: float = 1e-6):
    """d(u, v)/d(theta1, theta2) [px/rad] at each (point, angles), (N, 2, 2)."""
    z = system.target_plane_z
    jac = np.empty((len(points), 2, 2))
    for k, ((x, y), (t1, t2)) in enumerate(zip(points, angles)):
        for j in range(2):
            d = np.zeros(2)
            d[j] = step
            hi = project(system, (x, y, z), t1 + d[0], t2 + d[1])
            lo = project(system, (x, y, z), t1 - d[0], t2 - d[1])
            if hi is None or lo is None:
                raise ValueError(f'path point {k} is not imaged near its ideal pointing')
            jac[k, :, j] = (np.asarray(hi) - np.asarray(lo)) / (2.0 * step)
    return jac


def pointing_lower_bound(
    system: System,
    solver: Solver,
    times: np.ndarray,
    points: np.ndarray,
    max_velocity: float,
    max_acceleration: float,
    start_velocity=(0.0, 0.0),
    start_angles=None,
    strict: bool = True,
) -> LowerBound:
    """
    Return the lower bound of the module docstring for a path sampled on a uniform grid.

    Parameters
    ----------
    system : System
        camera, prisms and target plane.
    solver : Solver
        the inverse solver of its prisms.
    times : np.ndarray
        uniform grid (N,) [s] from the path's start.
    points : np.ndarray
        the target (N, 2) [m] on the plane at each time.
    max_velocity : float
        of each stage [rad/s].
    max_acceleration : float
        of each stage [rad/s^2].
    start_velocity
        of the stages at the first time [rad/s]; (0, 0): at rest.
    start_angles
        of the stages at the first time [rad]; None: theta*(0) (the solver's branch; given,
        theta* follows the branch nearest them).
    strict
        False: points out of reach are allowed (`ideal_angles`).

    Returns
    -------
    LowerBound
        The bound, its errors over the grid and the speeds.

    Raises
    ------
    ValueError
        a grid that is not uniform, or a path point that cannot be pointed at.
    RuntimeError
        the solver did not converge.

    """
    import clarabel
    from scipy import sparse

    times = np.asarray(times, float)
    points = np.asarray(points, float)
    steps = np.diff(times)
    h = float(steps.mean())
    if len(times) < 3 or not np.allclose(steps, h, rtol=1e-6, atol=1e-12):
        raise ValueError('times must be a uniform grid of at least 3 points')
    ideal = ideal_angles(solver, system.target_plane_z, points, start_angles, strict)
    start = ideal[0] if start_angles is None else np.asarray(start_angles, float)
    jac = _jacobians(system, points, ideal)
    n = len(times)
    # Unknowns: the deviations d = theta - theta* [rad], theta1 at 0..n-1, theta2 at n..2n-1.
    # Objective sum_k d_k' (J_k' J_k) d_k, scaled to px^2 per sample.
    jtj = np.einsum('kai,kaj->kij', jac, jac) / n
    rows, cols, vals = [], [], []
    for i in range(2):
        for j in range(2):
            rows.append(np.arange(n) + i * n)
            cols.append(np.arange(n) + j * n)
            vals.append(2.0 * jtj[:, i, j])
    p = sparse.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), (2 * n, 2 * n)
    )
    p = sparse.triu(p, format='csc')
    q = np.zeros(2 * n)
    # Constraints on theta = theta* + d, as rows of A d + s = b: first the start (equalities),
    # then |first differences| and |second differences|.
    first = sparse.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], (n - 1, n))
    second = sparse.diags([np.ones(n - 2), -2.0 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2],
                          (n - 2, n))
    begin = sparse.csr_matrix(([1.0, -1.0, 1.0], ([0, 1, 1], [0, 0, 1])), (2, n))
    bounds_eq, bounds_v, bounds_a = [], [], []
    for j in range(2):
        th = ideal[:, j]
        # theta_0 = start, theta_1 = theta_0 + w0 h: d_0 = start - th_0,
        # d_1 - d_0 = th_0 - th_1 + w0 h.
        bounds_eq.append(np.array([start[j] - th[0], th[0] - th[1] + start_velocity[j] * h]))
        bounds_v.append((max_velocity * h, first @ th))
        bounds_a.append((max_acceleration * h * h, second @ th))
    z = sparse.csr_matrix((2, n))
    zf, zs = sparse.csr_matrix((n - 1, n)), sparse.csr_matrix((n - 2, n))
    eq = sparse.vstack([sparse.hstack([begin, z]), sparse.hstack([z, begin])])
    eq_b = np.concatenate(bounds_eq)
    f = sparse.vstack([sparse.hstack([first, zf]), sparse.hstack([zf, first])])
    s2 = sparse.vstack([sparse.hstack([second, zs]), sparse.hstack([zs, second])])
    # |D (theta* + d)| <= c  <=>  D d <= c - D theta*  and  -D d <= c + D theta*.
    dv = np.concatenate([b for _, b in bounds_v])
    da = np.concatenate([b for _, b in bounds_a])
    cv = np.concatenate([np.full(n - 1, c) for c, _ in bounds_v])
    ca = np.concatenate([np.full(n - 2, c) for c, _ in bounds_a])
    a = sparse.vstack([eq, f, -f, s2, -s2], format='csc')
    b = np.concatenate([eq_b, cv - dv, cv + dv, ca - da, ca + da])
    cones = [clarabel.ZeroConeT(len(eq_b)), clarabel.NonnegativeConeT(len(b) - len(eq_b))]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_iter = 1000
    # In units of one step's acceleration a_max h^2 the constraints are of order one (in
    # radians they are 1e-5 and the interior-point iterations crawl).
    unit = max_acceleration * h * h
    result = clarabel.DefaultSolver(p * unit**2, q, a, b / unit, cones, settings).solve()
    if str(result.status) not in ('Solved', 'AlmostSolved'):
        raise RuntimeError(f'the lower-bound programme was not solved: {result.status}')
    d = unit * np.asarray(result.x).reshape(2, n).T
    residual = np.einsum('kij,kj->ki', jac, d)
    errors = np.hypot(residual[:, 0], residual[:, 1])
    return _bound(times, errors, ideal + d, ideal)


def causal_corner_bound(
    system: System,
    solver: Solver,
    times: np.ndarray,
    points: np.ndarray,
    corners,
    max_velocity: float,
    max_acceleration: float,
    delay: float = 0.0,
) -> LowerBound:
    """
    Return the bound for a tracker that cannot know of an instantaneous corner before it.

    The path is straight between its corners (times `corners` [s] on the grid's clock; the
    start of a path that sets off at speed and the stop at its end count as corners).  The
    tracker of this bound knows each segment exactly from its first instant, never before:
    from corner c to the next, the optimum (`pointing_lower_bound`) for segment c, from the
    stages' state at the corner.  No tracker that follows a straight
    segment exactly until it turns does better.  A path without such corners gets
    `pointing_lower_bound`.  With `delay` > 0 the tracker learns of
    each corner that late and goes straight on meanwhile (before the first one is known it
    holds still): a model of a slow tracker, pessimistic, no bound (a real one reacts to the
    turn it sees before knowing the new segment).  Each window is evaluated against the true
    path by exact projection.

    Raises
    ------
    ValueError
        a grid that is not uniform, or a point that cannot be pointed at.

    """
    times = np.asarray(times, float)
    points = np.asarray(points, float)
    corners = sorted(float(c) for c in corners)
    if not corners:  # nothing to know of in advance
        return pointing_lower_bound(system, solver, times, points, max_velocity,
                                    max_acceleration)
    h = float(np.diff(times).mean())
    ideal = ideal_angles(solver, system.target_plane_z, points)
    trajectory = np.repeat(ideal[:1], len(times), axis=0)  # at rest until the first is known
    known = [int(np.searchsorted(times, c + delay)) for c in corners] + [len(times)]
    for c in range(len(corners)):
        k0, k1 = known[c], known[c + 1]
        if k1 - k0 < 3:
            if 0 < k0 < len(times) and k1 > k0:
                trajectory[k0:k1] = trajectory[k0 - 1]
            continue
        # What the tracker believes in the window: segment c as it is, and past the next
        # corner (not known yet while delay > 0) continued straight.
        window = times[k0:k1]
        believed = points[k0:k1].copy()
        if c + 1 < len(corners):
            kn = int(np.searchsorted(times, corners[c + 1]))
            if k0 < kn < k1:
                velocity = (points[kn - 1] - points[kn - 2]) / h
                believed[kn - k0:] = points[kn - 1] + np.outer(times[kn:k1] - times[kn - 1],
                                                               velocity)
        if k0 < 2:  # known at once: from rest
            start, rate = trajectory[0], np.zeros(2)
        else:
            rate = (trajectory[k0 - 1] - trajectory[k0 - 2]) / h
            start = trajectory[k0 - 1] + rate * h
        part = pointing_lower_bound(
            system, solver, window, believed, max_velocity, max_acceleration,
            start_velocity=rate, start_angles=start, strict=False,
        )
        trajectory[k0:k1] = part.angles
    z = system.target_plane_z
    cx, cy = system.camera.principal_point
    errors = np.empty(len(times))
    for k, ((x, y), (t1, t2)) in enumerate(zip(points, trajectory)):
        pix = project(system, (x, y, z), t1, t2)
        errors[k] = math.inf if pix is None else math.hypot(pix[0] - cx, pix[1] - cy)
    return _bound(times, errors, trajectory, ideal)
