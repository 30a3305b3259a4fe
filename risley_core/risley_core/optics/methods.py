"""
The inverse methods of Sec. 3.1 for the pair as designed and the paper's boresight.

`DesignMethods` holds them: ``exact`` (the hit radius as a function of u = cos(Delta / 2)
solved by a safeguarded secant), ``two_step`` (and its thin-prism ``first_order`` form: the
direction from the exit point), ``irm`` (the paper's iterative refinement of the two-step
exit point) and ``exact_batch`` (the exact method over arrays).  Each returns the two
solution sets with the design's status on its annulus (`reach.Annulus`); the public
interface, a posed camera and a tilted pair are `solve.Solver`'s.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
import math

import numpy as np
from risley_core.optics.numerics import (
    A4X,
    A4Y,
    DesignSweep,
    M4X,
    M4Y,
    M5X,
    M5Y,
    polar_miss,
    secant_increasing,
    secant_increasing_array,
    wrap_to_pi,
)
from risley_core.optics.reach import Annulus, design_status, Reach
from risley_core.optics.snell import ARRAY

__all__ = ['DesignMethods']


def _solution_sets(u: float, psi0: float, phi: float):
    """
    Return the two solution sets ((theta_r1, theta_r2), (theta_r1, theta_r2)) [rad].

    For u = cos(Delta / 2), `psi0` the azimuth of the design's boresight at common angle 0 and
    `phi` the azimuth wanted: set 1 is theta = c + Delta / 2, c - Delta / 2, set 2 its mirror.
    """
    half = math.atan2(math.sqrt(max(0.0, 1.0 - u * u)), u)  # Delta / 2
    c1, c2 = phi - psi0, phi + psi0
    return (c1 + half, c1 - half), (c2 - half, c2 + half)


class DesignMethods:
    """
    The inverse methods for one pair as designed.

    Parameters
    ----------
    sweep : DesignSweep
        the design's boresight as a function of u.
    plane_separation : float
        D1 [m].
    first_order_deviation : float
        the thin-prism deviation (n - 1) alpha of one prism [rad].
    tolerance : float
        the miss [m] at which the iterations stop.
    max_iterations : int
        their passes, or trace evaluations, at most.
    annulus
        the annulus at a distance D2 (`solve.Solver.annulus`, which caches it).

    """

    def __init__(
        self,
        sweep: DesignSweep,
        plane_separation: float,
        first_order_deviation: float,
        tolerance: float,
        max_iterations: int,
        annulus: Callable[[float], Annulus],
    ):
        self.sweep = sweep
        self.plane_separation = plane_separation
        self.first_order_deviation = first_order_deviation
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.annulus = annulus

    def exact(self, x, y, z):
        """
        Solve for the target's radius on the annulus, then the azimuth.

        Returns (sets, evaluations, residual [m], status); outside the annulus the closest
        reachable point's sets, with no evaluations.
        """
        annulus = self.annulus(z - self.plane_separation)
        radius = self.sweep.radius
        r_target = math.hypot(x, y)
        status = design_status(annulus, r_target)
        if status is Reach.OUT_OF_RANGE:
            u, iterations = 1.0, 0
            r, out = radius(1.0, z)
        elif status is Reach.BLIND_ZONE:
            u, iterations = annulus.inner_u, 0
            r, out = radius(u, z)
        else:
            # Start from the tabulated R(u): bracket and linear-interpolation guess.
            gu, gr = annulus.grid_u, annulus.grid_radius
            i = min(max(bisect.bisect_right(gr, r_target), 1), len(gr) - 1)
            guess = gu[i - 1] + (gu[i] - gu[i - 1]) * (r_target - gr[i - 1]) / (gr[i] - gr[i - 1])
            u, r, out, iterations = secant_increasing(
                lambda w: radius(w, z),
                r_target,
                gu[i - 1],
                gu[i],
                gr[i - 1],
                gr[i],
                guess,
                1e-2 * self.tolerance,
                self.max_iterations,
            )
        # The common rotation puts the hit on the target's azimuth, so only the radius
        # can miss (outside the annulus: the closest reachable point).
        psi0 = math.atan2(out[M5Y], out[M5X])
        return _solution_sets(u, psi0, math.atan2(y, x)), iterations, abs(r - r_target), status

    def two_step(self, x, y, z, exit_xy, first_order: bool):
        """
        Aim along the direction from exit point (x, y, D1) to the target.

        Returns (sets, residual, status, exit point (x, y) of the solution).
        """
        d1 = self.plane_separation
        sweep = self.sweep
        dx, dy, dz = x - exit_xy[0], y - exit_xy[1], z - d1
        pitch = math.atan2(math.hypot(dx, dy), dz)
        phi = math.atan2(dy, dx)
        annulus = self.annulus(z - d1)
        r_target = math.hypot(x, y)
        status = design_status(annulus, r_target)
        if first_order:
            u = min(1.0, pitch / (2.0 * self.first_order_deviation))
            psi0 = -math.pi  # thin-prism azimuth: common angle + pi
            out = sweep.boresight(u, z)
        elif pitch >= annulus.max_pitch:
            u = 1.0
            out = sweep.boresight(u, z)
            psi0 = math.atan2(out[A4Y], out[A4X])
        else:
            u, _, out, _ = secant_increasing(
                lambda w: sweep.pitch(w, z),
                pitch,
                0.0,
                1.0,
                0.0,
                annulus.max_pitch,
                pitch / annulus.max_pitch,
                1e-13,
                self.max_iterations,
            )
            psi0 = math.atan2(out[A4Y], out[A4X])
        sets = _solution_sets(u, psi0, phi)
        # Where the boresight really lands, the c = 0 hit rotated by phi - psi0.
        r_hit = math.hypot(out[M5X], out[M5Y])
        psi_hit = math.atan2(out[M5Y], out[M5X])
        residual = polar_miss(r_hit, psi_hit + phi - psi0, r_target, math.atan2(y, x))
        # Exit point M4 of solution set 1 (set 2 is its mirror image and hits the same).
        rot = phi - psi0
        cr, sr = math.cos(rot), math.sin(rot)
        exit_new = (cr * out[M4X] - sr * out[M4Y], sr * out[M4X] + cr * out[M4Y])
        return sets, residual, status, exit_new

    def irm(self, x, y, z):
        """IRM for solution set 1: (angles, iterations, residual, status)."""
        exit_xy = (0.0, 0.0)
        iteration = 0
        while True:
            iteration += 1
            sets, residual, status, exit_xy = self.two_step(x, y, z, exit_xy, False)
            if (
                residual <= self.tolerance
                or status != Reach.OK
                or iteration >= self.max_iterations
            ):
                break
        if status != Reach.OK:
            # Outside the annulus the fixed point does not exist: closest pointing.
            sets, _, residual, status = self.exact(x, y, z)
        return sets[0], iteration, residual, status

    def exact_batch(self, targets):
        """
        Return `exact` for N targets (N, 3) [m] at once.

        (theta1 (N, 2), theta2 (N, 2)) [rad] of sets 1 and 2 wrapped to [-pi, pi), evaluations
        (N,), residual (N,) [m] and status (N,); the targets are not checked.
        """
        x, y, z = targets.T
        d1 = self.plane_separation
        r_target = np.hypot(x, y)
        phi = np.arctan2(y, x)
        n = len(x)
        lo, hi, r_lo, r_hi, guess = (np.empty(n) for _ in range(5))
        r_in, r_out = np.empty(n), np.empty(n)
        distances = z - d1
        for distance in np.unique(distances):
            a = self.annulus(distance)
            sel = distances == distance
            gu, gr = np.asarray(a.grid_u), np.asarray(a.grid_radius)
            i = np.clip(np.searchsorted(gr, r_target[sel], side='right'), 1, len(gr) - 1)
            lo[sel], hi[sel], r_lo[sel], r_hi[sel] = gu[i - 1], gu[i], gr[i - 1], gr[i]
            guess[sel] = np.interp(r_target[sel], gr, gu)
            r_in[sel], r_out[sel] = a.inner_radius, a.outer_radius
        status = np.full(n, Reach.OK, dtype=object)
        status[r_target >= r_out] = Reach.OUT_OF_RANGE
        status[r_target <= r_in] = Reach.BLIND_ZONE
        r_goal = np.clip(r_target, r_lo, r_hi)
        u, r, out, iterations = secant_increasing_array(
            lambda w: self.sweep.radius(w, z, ARRAY),
            r_goal,
            lo,
            hi,
            r_lo,
            r_hi,
            guess,
            1e-2 * self.tolerance,
            self.max_iterations,
        )
        psi0 = np.arctan2(out[M5Y], out[M5X])
        half = np.arctan2(np.sqrt(np.maximum(0.0, 1.0 - u * u)), u)
        c1, c2 = phi - psi0, phi + psi0
        th1 = np.stack([c1 + half, c2 - half], axis=1)
        th2 = np.stack([c1 - half, c2 + half], axis=1)
        residual = np.abs(r - r_target)
        iterations = np.where(status == Reach.OK, iterations, 0)
        return wrap_to_pi(th1), wrap_to_pi(th2), iterations, residual, status
