"""
The numerics of the inverse solutions: the functions the solvers iterate on, and the iterations.

Two functions of the prism angles, both through `trace.trace_components`:

* `DesignSweep`: the boresight of the pair as designed (the paper's symmetric planes, the
  paper's boresight) as a function of u = cos(Delta / 2) alone at common angle 0: its hit
  radius and pitch on a target plane.  The pair is rotationally symmetric about Z_P, so
  this one variable is all the design's inverse methods (`methods`) and its annulus
  (`reach`) need.
* `boresight_miss`: the true boresight's hit (posed camera, tilted pair) minus a target, as a
  function of (theta_r1, theta_r2).

And the iterations on them: the safeguarded secant for an increasing function of u
(`secant_increasing`, and elementwise over arrays), Newton's method on the miss (`newton`),
and the closest-pointing search, which minimises |miss| where the target cannot be hit
(`closest`).  Nothing here knows about reachability; `reach` does.
"""

from __future__ import annotations

import math

import numpy as np
from risley_core.optics.snell import SCALAR
from risley_core.optics.trace import trace_components

__all__ = [
    'TWO_PI',
    'M4X',
    'M4Y',
    'M4Z',
    'M5X',
    'M5Y',
    'A4X',
    'A4Y',
    'A4Z',
    'wrap_to_pi',
    'wrap_scalar',
    'DesignSweep',
    'boresight_miss',
    'polar_miss',
    'secant_increasing',
    'secant_increasing_array',
    'newton',
    'closest',
]

TWO_PI = 2.0 * math.pi
# Indices into the tuple returned by trace_components.
M4X, M4Y, M4Z, M5X, M5Y = 9, 10, 11, 12, 13
A4X, A4Y, A4Z = 27, 28, 29


def wrap_to_pi(angle):
    """Angle in [-pi, pi); +pi maps to -pi so the 180-degree tie breaks one way."""
    return angle - TWO_PI * np.floor((np.asarray(angle) + math.pi) / TWO_PI)


def wrap_scalar(angle: float) -> float:
    """Return `wrap_to_pi` of a float, as a float (math, not numpy: the solvers' inner loops)."""
    return angle - TWO_PI * math.floor((angle + math.pi) / TWO_PI)


class DesignSweep:
    """
    The design's boresight as a function of u = cos(Delta / 2), at common angle 0.

    Parameters
    ----------
    k : tuple
        the pair's constants as designed (`trace.prism_constants`, the seven of an untilted
        pair).

    """

    def __init__(self, k: tuple):
        self.k = k

    def boresight(self, u, z5, ops=SCALAR):
        """Return `trace_components` of the paper's boresight at u to the plane z = `z5`."""
        s = ops.sqrt(1.0 - u * u)
        return trace_components(
            self.k, u, s, u, -s, 0.0 * u, 0.0 * u, 1.0 + 0.0 * u, 0.0 * u, 0.0 * u, z5, ops
        )

    def radius(self, u, z5, ops=SCALAR):
        """Return (the hit's distance from Z_P on z = `z5` [m], the trace)."""
        out = self.boresight(u, z5, ops)
        return ops.hypot(out[M5X], out[M5Y]), out

    def pitch(self, u, z5, ops=SCALAR):
        """Return (the emergent direction's angle to Z_P [rad], the trace)."""
        out = self.boresight(u, z5, ops)
        return ops.atan2(ops.hypot(out[A4X], out[A4Y]), out[A4Z]), out


def boresight_miss(k: tuple, ray, x: float, y: float, z: float):
    """
    Return f(theta_r1, theta_r2): the boresight's hit minus (x, y) on the plane z [m].

    `k` the pair's constants (`trace.prism_constants`, tilts included), `ray` the boresight
    ((A0), (M1 x, y)) (`trace.boresight`).
    """
    (ax, ay, az), (mx, my) = ray

    def miss(a: float, b: float) -> tuple[float, float]:
        out = trace_components(
            k, math.cos(a), math.sin(a), math.cos(b), math.sin(b), ax, ay, az, mx, my, z
        )
        return out[M5X] - x, out[M5Y] - y

    return miss


def polar_miss(r_hit: float, psi_hit: float, r_target: float, phi_target: float) -> float:
    """Distance between two points of the target plane given in polar form [m]."""
    dx = r_hit * math.cos(psi_hit) - r_target * math.cos(phi_target)
    dy = r_hit * math.sin(psi_hit) - r_target * math.sin(phi_target)
    return math.hypot(dx, dy)


def secant_increasing(f, goal, lo, hi, f_lo, f_hi, guess, tol, max_iterations):
    """
    Root of f(u) = goal for f increasing on [lo, hi], f(lo) <= goal <= f(hi).

    Secant steps from `guess`, falling back to bisection whenever a step would leave
    the bracket.  f returns (value, aux).  Returns (u, f(u), aux, evaluations).
    """
    g_lo, g_hi = f_lo - goal, f_hi - goal
    u = min(max(guess, lo), hi)
    u_prev = g_prev = None
    value, aux = f(u)
    for evaluations in range(1, max_iterations + 1):
        g = value - goal
        if abs(g) <= tol or hi - lo <= 1e-15:
            return u, value, aux, evaluations
        if g < 0.0:
            lo, g_lo = u, g
        else:
            hi, g_hi = u, g
        if u_prev is not None and g != g_prev:
            step = u - g * (u - u_prev) / (g - g_prev)
        else:
            step = lo - g_lo * (hi - lo) / (g_hi - g_lo)
        if not lo < step < hi:
            step = 0.5 * (lo + hi)
        u_prev, g_prev, u = u, g, step
        value, aux = f(u)
    return u, value, aux, max_iterations


def secant_increasing_array(f, goal, lo, hi, f_lo, f_hi, guess, tol, max_iterations):
    """Elementwise `secant_increasing` over numpy arrays; evaluations per element."""
    lo, hi = lo.astype(float).copy(), hi.astype(float).copy()
    g_lo, g_hi = f_lo - goal, f_hi - goal
    u = np.clip(guess, lo, hi)
    u_prev = np.full_like(u, np.nan)
    g_prev = np.full_like(u, np.nan)
    iterations = np.zeros(u.shape, int)
    done = np.zeros(u.shape, bool)
    value, aux = f(u)
    for evaluation in range(1, max_iterations + 1):
        g = value - goal
        newly = ~done & ((np.abs(g) <= tol) | (hi - lo <= 1e-15))
        iterations[newly] = evaluation
        done |= newly
        if done.all():
            break
        below = g < 0.0
        lo = np.where(below & ~done, u, lo)
        g_lo = np.where(below & ~done, g, g_lo)
        hi = np.where(~below & ~done, u, hi)
        g_hi = np.where(~below & ~done, g, g_hi)
        with np.errstate(invalid='ignore', divide='ignore'):
            secant = u - g * (u - u_prev) / (g - g_prev)
            falsi = lo - g_lo * (hi - lo) / (g_hi - g_lo)
        step = np.where(np.isfinite(secant), secant, falsi)
        step = np.where((step > lo) & (step < hi), step, 0.5 * (lo + hi))
        step = np.where(done, u, step)
        u_prev, g_prev, u = u, g, step
        value, aux = f(u)
    iterations[~done] = max_iterations
    return u, value, aux, iterations


def newton(miss, start, tolerance: float, max_iterations: int):
    """
    Newton's method on (theta_r1, theta_r2) for miss(theta_r1, theta_r2) = 0 from `start`.

    Forward-difference Jacobian; stops at |miss| <= `tolerance` [m], after `max_iterations`
    passes, or at a singular Jacobian.

    Returns
    -------
    tuple
        ((theta_r1, theta_r2) [rad], passes, |miss| [m] at the last angles evaluated).

    """
    t1, t2 = start
    h = 1e-7  # [rad]: the hit moves ~0.1 um, far above rounding, far below curvature
    residual = math.inf
    for n in range(1, max_iterations + 1):
        fx, fy = miss(t1, t2)
        residual = math.hypot(fx, fy)
        if residual <= tolerance:
            return (t1, t2), n, residual
        ax1, ay1 = miss(t1 + h, t2)
        ax2, ay2 = miss(t1, t2 + h)
        j11, j21, j12, j22 = (ax1 - fx) / h, (ay1 - fy) / h, (ax2 - fx) / h, (ay2 - fy) / h
        det = j11 * j22 - j12 * j21
        if det == 0.0 or not math.isfinite(det):
            break
        t1 -= (j22 * fx - j12 * fy) / det
        t2 -= (-j21 * fx + j11 * fy) / det
    return (t1, t2), n, residual


def closest(miss, start, tolerance: float, max_iterations: int):
    """
    Minimise the true miss f = hit - target over (theta_r1, theta_r2) from `start`.

    Each pass takes the first of three steps that pays: Newton's on the hit (kept if |f|
    at least halves: a solution ahead); Newton's on |f| where its Hessian is
    positive definite (outside the region the closest pointing lies on the fold of the
    map, where |f| is smooth but |f|^2 flat to fourth order); else `_descent` on |f|^2.
    Derivatives by central differences.  `miss` is f(theta_r1, theta_r2) (`boresight_miss`),
    `tolerance` [m] the miss at which it stops, `max_iterations` its passes at most.

    Returns
    -------
    tuple
        ((theta_r1, theta_r2) [rad], |f| [m], passes).

    """
    t1, t2 = start
    f = miss(t1, t2)
    f2 = f[0] * f[0] + f[1] * f[1]
    tol2 = tolerance * tolerance
    n = 0
    outside = False  # the last step was towards the closest pointing: try that first
    while f2 > tol2 and n < max_iterations:
        n += 1
        (j11, j21, j12, j22), g, hess = _derivatives(miss, t1, t2, f)
        trials = []
        det = j11 * j22 - j12 * j21
        if det != 0.0 and math.isfinite(det):
            full = (-(j22 * f[0] - j12 * f[1]) / det, -(-j21 * f[0] + j11 * f[1]) / det)
            trials.append((_capped(*full), 0.25 * f2, False))
        # The Hessian of |f| is this over |f|.
        m11 = hess[0] - g[0] * g[0] / f2
        m12, m22 = hess[1] - g[0] * g[1] / f2, hess[2] - g[1] * g[1] / f2
        last = False
        if m11 > 0.0 and m11 * m22 - m12 * m12 > 0.0:
            det = m11 * m22 - m12 * m12
            step = _capped(-(m22 * g[0] - m12 * g[1]) / det, -(m11 * g[1] - m12 * g[0]) / det)
            # The decrease of |f| the step promises: next to nothing at the closest
            # pointing, which this step then polishes.
            last = -0.5 * (g[0] * step[0] + g[1] * step[1]) / math.sqrt(f2) <= (
                1e-3 * tolerance
            )
            if last:
                trials = []
            trials.insert(0 if outside or last else len(trials), (step, f2, True))
        taken = None
        for step, bound, towards in trials:
            new = miss(t1 + step[0], t2 + step[1])
            if new[0] * new[0] + new[1] * new[1] < bound:
                taken, outside = step, towards
                break
        convex, decrease = False, math.inf
        if taken is None and not last:
            taken, new, convex = _descent(miss, t1, t2, f2, g, hess)
            outside = False
            if taken is None:
                break  # no descent left: a minimum, to rounding
        if taken is not None:
            decrease = math.sqrt(f2) - math.hypot(*new)
            t1, t2, f = t1 + taken[0], t2 + taken[1], new
            f2 = f[0] * f[0] + f[1] * f[1]
        if last or ((outside or convex) and decrease <= 1e-3 * tolerance):
            break  # nothing more to gain where the miss is convex: the closest pointing
    return (t1, t2), math.sqrt(f2), n


_MAX_STEP = 0.5  # [rad] a step of `closest` at most: it stays on the sheet it started on


def _capped(s1: float, s2: float) -> tuple[float, float]:
    norm = math.hypot(s1, s2)
    return (s1, s2) if norm <= _MAX_STEP else (_MAX_STEP * s1 / norm, _MAX_STEP * s2 / norm)


def _derivatives(miss, t1: float, t2: float, f):
    """
    Return the Jacobian of `miss` at (t1, t2), the gradient and Hessian of |miss|^2 / 2.

    Central differences (5 traces); the Hessian is J^T J plus f . the hit's second
    derivatives, as (h11, h12, h22).
    """
    h = 1e-5  # [rad]: second differences of the hit well above rounding (1e-16 m / h^2)
    fx, fy = f
    px1, py1 = miss(t1 + h, t2)
    qx1, qy1 = miss(t1 - h, t2)
    px2, py2 = miss(t1, t2 + h)
    qx2, qy2 = miss(t1, t2 - h)
    rx, ry = miss(t1 + h, t2 + h)
    j11, j21 = (px1 - qx1) / (2.0 * h), (py1 - qy1) / (2.0 * h)
    j12, j22 = (px2 - qx2) / (2.0 * h), (py2 - qy2) / (2.0 * h)
    hh = h * h
    h11 = j11 * j11 + j21 * j21 + (fx * (px1 - 2.0 * fx + qx1) + fy * (py1 - 2.0 * fy + qy1)) / hh
    h22 = j12 * j12 + j22 * j22 + (fx * (px2 - 2.0 * fx + qx2) + fy * (py2 - 2.0 * fy + qy2)) / hh
    h12 = j11 * j12 + j21 * j22 + (fx * (rx - px1 - px2 + fx) + fy * (ry - py1 - py2 + fy)) / hh
    return (j11, j21, j12, j22), (j11 * fx + j21 * fy, j12 * fx + j22 * fy), (h11, h12, h22)


def _descent(miss, t1: float, t2: float, f2: float, g, hess):
    """
    Return a step decreasing |miss|^2 from (t1, t2), the miss there, and whether it is convex.

    Along each eigenvector of the Hessian -g / |lambda|; along negative curvature (a saddle
    between two solutions) at least as far as the quadratic model takes |f|^2 to zero; halved
    until |f| decreases.  No step (None) where none does.
    """
    h11, h12, h22 = hess
    mean, half = 0.5 * (h11 + h22), math.hypot(0.5 * (h11 - h22), h12)
    angle = 0.5 * math.atan2(2.0 * h12, h11 - h22)
    ca, sa = math.cos(angle), math.sin(angle)
    floor = 1e-12 * (abs(mean) + half) + 1e-300
    along = []
    for lam, grad in ((mean + half, ca * g[0] + sa * g[1]), (mean - half, -sa * g[0] + ca * g[1])):
        step = -grad / max(abs(lam), floor)
        if lam < 0.0:
            step = math.copysign(max(abs(step), math.sqrt(f2 / -lam)), -grad)
        along.append(step)
    s1, s2 = _capped(ca * along[0] - sa * along[1], sa * along[0] + ca * along[1])
    for _ in range(40):
        new = miss(t1 + s1, t2 + s2)
        if new[0] * new[0] + new[1] * new[1] < f2:
            return (s1, s2), new, mean - half > 0.0
        s1, s2 = 0.5 * s1, 0.5 * s2
    return None, None, False
