"""
Inverse solutions: prism angles that point the camera boresight at a target point.

Methods (Sec. 3.1 of the paper):

* ``"two-step"``: the classical two-step method made exact for the direction: the
  pitch of the direction from the centre of surface 4 to the target fixes the relative
  angle of the prisms by a 1-D solve of the exact trace, the azimuth fixes their
  common rotation.  It ignores that the exit point M4 moves with the prism angles,
  which is the near-distance error of the paper's Fig. 9.
* ``"first-order"``: the same two steps with the thin-prism closed form
  rho = 2 (n - 1) alpha cos(Delta / 2), azimuth = common angle + pi.
* ``"irm"``: the paper's iterative refinement method: aim the two-step direction from
  the current exit point M4, trace forward to the new M4, repeat until the boresight
  hits the target within `tolerance` (default 0.1 um).  `iterations` counts passes.
* ``"exact"`` (default): the boresight hit point on the target plane, as a function of
  the relative angle Delta alone (the pair is rotationally symmetric about Z_P), is
  solved for the target's radius by a safeguarded secant in u = cos(Delta / 2), then
  the common angle is set from the azimuth.  It reaches the same tolerance as IRM in
  a few traces; `iterations` counts trace evaluations.

A camera posed against the pair (`geometry.CameraPose`: tilted, rolled or moved off Z_P)
has a boresight that is not Z_P from the centre of surface 1, and the pair's symmetry no
longer holds for it: given `boresight` (`trace.boresight`), each method's solution for the
paper's boresight is refined by Newton's method on (theta_r1, theta_r2) until the posed
boresight hits the target within `tolerance` (`iterations` adds its passes).
A tilted pair (`geometry.PrismPair.tilted`: a rotation axis or a plane face tilted) breaks
the symmetry too: the methods solve the pair as designed (no tilts) and the same Newton
refinement then traces the tilted pair, for the posed boresight or else the paper's.
Either way the reachable region is the design's annulus (`Solver.annulus`) shifted and
deformed by up to `Solver.margin` (at D2 = 1 m: 2 mm for a camera tilted 0.1 deg, half
the blind zone's radius; 0.5 mm for one moved 0.5 mm; 0.6 mm for faces tilted 0.02 deg),
so the true trace decides the status.  Farther than the margin inside the annulus the
target is reached (Newton as above); nearer an edge, or outside, the true miss is
minimised over (theta_r1, theta_r2): the target is reached (`Reach.OK`) if it comes within
`tolerance`, else outside, `Reach.BLIND_ZONE` or `Reach.OUT_OF_RANGE` by the nearer edge, with
the angles of the closest pointing the true trace achieves and `residual` its miss.  That
costs a few passes more than Newton, near the edges and outside only.

Parametrisation: theta_r1 = c + Delta / 2, theta_r2 = c - Delta / 2 (solution set 1)
and theta_r1 = c' - Delta / 2, theta_r2 = c' + Delta / 2 (solution set 2, the mirror
image), Delta in [0, pi].  Delta = 0 gives the largest pitch; Delta = pi makes the
pair a tilted parallel plate whose boresight leaves parallel to Z_P but displaced,
which is why a disc around the axis of the target plane (region R2, the blind zone)
cannot be reached: see `reach.Annulus`.

The rooms: this module is the interface (`Solver`, `Solution`, choosing and unwrapping the
solution set); the methods on the pair as designed are `methods`, the annulus, the margin and
the true region near the edges `reach`, the functions iterated on and the iterations
(secant, Newton, the closest-pointing search) `numerics`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from risley_core.optics.geometry import PrismPair
from risley_core.optics.methods import DesignMethods
from risley_core.optics.numerics import boresight_miss, DesignSweep, wrap_scalar, wrap_to_pi
from risley_core.optics.reach import (
    Annulus,
    annulus_at,
    margin_of,
    Reach,
    stray_terms,
    true_region,
)
from risley_core.optics.trace import boresight, prism_constants

__all__ = [
    'METHODS',
    'Solution',
    'BatchSolution',
    'Solver',
    'nearest_equivalent',
    'choose_solution',
]

METHODS = ('exact', 'irm', 'two-step', 'first-order')


def nearest_equivalent(angle, reference):
    """Return the angle equal to `angle` modulo 2 pi that is nearest `reference`."""
    return reference + wrap_to_pi(np.asarray(angle) - reference)


def choose_solution(set1, set2, current=None):
    """
    Pick the solution set needing the least motion from `current`.

    Each set is (theta1, theta2).  With `current` both are first unwrapped to the
    nearest equivalent angles (continuous rotation: no full turn at +-pi); the cost is
    the larger of the two axis moves (equal motors move in parallel), then their sum;
    exact ties go to set 1.  Without `current` set 1 is returned wrapped to [-pi, pi).
    Returns (theta1, theta2, index) with index 1 or 2.
    """
    if current is None:
        return wrap_scalar(set1[0]), wrap_scalar(set1[1]), 1
    c1, c2 = float(current[0]), float(current[1])
    best = None
    for index, (t1, t2) in enumerate((set1, set2), start=1):
        t1 = c1 + wrap_scalar(t1 - c1)
        t2 = c2 + wrap_scalar(t2 - c2)
        d1, d2 = abs(t1 - c1), abs(t2 - c2)
        cost = (max(d1, d2), d1 + d2)
        if best is None or cost < best[0]:
            best = (cost, t1, t2, index)
    assert best is not None
    return best[1], best[2], best[3]


@dataclass(frozen=True)
class Solution:
    """Prism angles [rad] for one target; `alternative` is the other solution set."""

    theta1: float
    theta2: float
    iterations: int
    residual: float  # distance on the target plane from boresight hit to target [m]
    status: Reach
    alternative: tuple[float, float]
    branch: int  # which solution set theta1, theta2 belong to (1 or 2)
    method: str


@dataclass(frozen=True)
class BatchSolution:
    """
    `Solver.solve_batch` result for N targets.

    Angles [rad] of sets 1 and 2 (N, 2), iterations, residual [m] and status (N,).
    """

    theta1: np.ndarray  # (N, 2): column 0 solution set 1, column 1 set 2
    theta2: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    status: np.ndarray  # Reach, dtype object


class Solver:
    """
    Inverse solutions for one prism pair; see the module docstring for methods.

    Parameters
    ----------
    prisms : PrismPair
        the prism pair.
    tolerance : float
        miss on the target plane [m] at which IRM and the exact solver stop.
    max_iterations : int
        IRM passes, or trace evaluations of the exact solver, at most.
    boresight
        the camera's boresight ((A0), (M1 x, y)) when it is posed (`trace.boresight`); None:
        the paper's, Z_P from the centre of surface 1.  With a posed boresight or a tilted
        pair the solutions are refined (`refines`) and the status is the true region's.

    Raises
    ------
    ValueError
        tolerance not > 0 or max_iterations < 1.

    """

    def __init__(
        self, prisms: PrismPair, tolerance: float = 1e-7, max_iterations: int = 50,
        boresight=None,
    ):
        if not (tolerance > 0.0 and math.isfinite(tolerance)):
            raise ValueError(f'tolerance = {tolerance!r} must be > 0 m')
        if int(max_iterations) < 1:
            raise ValueError(f'max_iterations = {max_iterations!r} must be >= 1')
        self.prisms = prisms
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        # The methods solve the pair as designed (the paper's symmetric planes); a posed
        # boresight or a tilted pair is then refined through the true trace.
        self._k_true = prism_constants(prisms)
        self._k = self._k_true[:7]
        self._annuli: dict[float, Annulus] = {}
        self.boresight = boresight
        self.refines = boresight is not None or prisms.tilted
        self._ray = boresight if boresight is not None else ((0.0, 0.0, 1.0), (0.0, 0.0))
        self._strays: tuple[np.ndarray, np.ndarray] | None = None  # `reach.stray_terms`
        self._margins: dict[float, float] = {}
        self._sweep = DesignSweep(self._k)
        self._design = DesignMethods(
            self._sweep, prisms.plane_separation, prisms.first_order_deviation,
            self.tolerance, self.max_iterations, self.annulus,
        )

    @classmethod
    def for_system(cls, system, tolerance: float = 1e-7, max_iterations: int = 50) -> Solver:
        """Return the solver of `system`'s prisms for its camera's boresight, as posed."""
        return cls(system.prisms, tolerance, max_iterations, boresight=boresight(system))

    def annulus(self, distance: float) -> Annulus:
        """
        Reachable annulus on the plane at D2 = `distance` [m] (cached).

        For the pair as designed and the paper's boresight; a refining solver's true region
        lies within `margin` of it.

        Raises
        ------
        ValueError
            distance not > 0, or a geometry whose boresight radius is not monotone in Delta
            (not supported).

        """
        distance = float(distance)
        found = self._annuli.get(distance)
        if found is None:
            found = annulus_at(self._sweep, self.prisms.plane_separation, distance)
            if len(self._annuli) > 4096:
                self._annuli.clear()
            self._annuli[distance] = found
        return found

    # -- solving ---------------------------------------------------------------------
    def _check_target(self, target) -> tuple[float, float, float]:
        try:
            x, y, z = (float(c) for c in target)
        except (TypeError, ValueError):
            raise ValueError(
                f'target {target!r} must be three numbers [x, y, z] in metres'
            ) from None
        if not all(math.isfinite(c) for c in (x, y, z)):
            raise ValueError(f'target {target!r} must be finite')
        if z <= self.prisms.plane_separation:
            raise ValueError(
                f'target z = {z:g} m must lie beyond surface 4 '
                f'(z > D1 = {self.prisms.plane_separation:g} m)'
            )
        return x, y, z

    def solve(self, target, current=None, method: str = 'exact') -> Solution:
        """
        Prism angles for the boresight to hit `target` [x, y, z] (prism frame, m).

        `current` (theta1, theta2) picks the solution set needing least motion and
        unwraps it against the current angles.

        Parameters
        ----------
        target
            (x, y, z) [m], z beyond surface 4 (z > D1).
        current
            present prism angles (theta1, theta2) [rad]; None: solution set 1, wrapped to [-pi,
            pi) (`choose_solution`).
        method : str
            one of `METHODS` (Sec. 3.1; see the module docstring).

        Returns
        -------
        Solution
            The `Solution`.  Outside the reachable region (status `Reach.BLIND_ZONE` or
            `Reach.OUT_OF_RANGE`;
            the annulus, or for a refining solver the true trace's) the angles of the closest
            reachable pointing, with `residual` the miss [m].

        Raises
        ------
        ValueError
            a target that is not three finite numbers beyond surface 4, or an unknown method.

        Examples
        --------
        The paper's pair, a target 1 m beyond surface 4 (z = D1 + 1 m):

        >>> import math
        >>> from risley_core.optics import PrismPair, Solver, trace
        >>> prisms = PrismPair(1.517, math.radians(10.0), 0.005, 0.080, 0.067)
        >>> solver = Solver(prisms)
        >>> sol = solver.solve((0.05, 0.02, 1.067))
        >>> sol.status, sol.residual < 1e-7
        (<Reach.OK: 'ok'>, True)
        >>> round(sol.theta1, 6), round(sol.theta2, 6)
        (-1.552294, 2.164554)
        >>> trace(prisms, sol.theta1, sol.theta2, 1.0).target_point.round(9).tolist()
        [0.05, 0.02, 1.067]

        With `current`, the set needing the least motion, next to the current angles:

        >>> near = solver.solve((0.05, 0.02, 1.067), current=(7.0, 7.0))
        >>> near.branch, round(near.theta1, 4), round(near.theta2, 4)
        (2, 8.5965, 4.8796)

        Beyond the outer edge, the closest pointing and its miss [m]:

        >>> far = solver.solve((0.3, 0.0, 1.067))
        >>> far.status, round(far.residual, 4)
        (<Reach.OUT_OF_RANGE: 'out_of_range'>, 0.1096)

        """
        x, y, z = self._check_target(target)
        candidates: tuple[tuple, tuple]
        if method == 'irm':
            # IRM converges on one exit point, so each set gets its own iteration; set
            # 2 for (x, y) is the mirror image (y -> -y, angles negated) of set 1 for
            # (x, -y), by the mirror symmetry of the pair about the X_P Z_P plane.
            first = self._design.irm(x, y, z)
            mirrored = self._design.irm(x, -y, z)
            second = ((-mirrored[0][0], -mirrored[0][1]),) + mirrored[1:]
            candidates = (first, second)
        elif method == 'exact':
            sets, iterations, residual, status = self._design.exact(x, y, z)
            candidates = (
                (sets[0], iterations, residual, status),
                (sets[1], iterations, residual, status),
            )
        elif method in ('two-step', 'first-order'):
            sets, residual, status, _ = self._design.two_step(
                x, y, z, (0.0, 0.0), method == 'first-order'
            )
            candidates = ((sets[0], 1, residual, status), (sets[1], 1, residual, status))
        else:
            raise ValueError(f'method {method!r} is not one of {", ".join(METHODS)}')
        if self.refines:
            candidates = self._true_region(candidates, x, y, z)
        t1, t2, branch = choose_solution(candidates[0][0], candidates[1][0], current)
        other = candidates[2 - branch][0]
        if current is not None:
            c1, c2 = float(current[0]), float(current[1])
            other = (c1 + wrap_scalar(other[0] - c1), c2 + wrap_scalar(other[1] - c2))
        else:
            other = (wrap_scalar(other[0]), wrap_scalar(other[1]))
        _, iterations, residual, status = candidates[branch - 1]
        return Solution(t1, t2, iterations, residual, status, other, branch, method)

    def _true_region(self, candidates, x, y, z):
        """Refine both solution sets through the true trace (`reach.true_region`)."""
        distance = z - self.prisms.plane_separation
        return true_region(
            candidates,
            boresight_miss(self._k_true, self._ray, x, y, z),
            math.hypot(x, y),
            self.annulus(distance),
            self.margin(distance),
            self.tolerance,
            self.max_iterations,
        )

    def margin(self, distance: float) -> float:
        """
        Bound [m] on how far the true region's edges lie from the annulus' at D2 = `distance`.

        The largest distance between the hit of the true trace (posed boresight, tilted pair)
        and the design's at the same prism angles, over all angles; 0 for a solver that does
        not refine.  The true hit map is the design's moved by less than this everywhere, so a
        target farther than it inside the annulus is reached (the map's degree about it does
        not change) and one farther outside is not.
        """
        if not self.refines:
            return 0.0
        distance = float(distance)
        found = self._margins.get(distance)
        if found is None:
            if self._strays is None:
                self._strays = stray_terms(self._k_true, self._k, self._ray)
            found = margin_of(self._strays, self.prisms.plane_separation + distance)
            if len(self._margins) > 4096:
                self._margins.clear()
            self._margins[distance] = found
        return found

    def solve_batch(self, targets, method: str = 'exact') -> BatchSolution:
        """
        Solve N targets (N, 3) [m]; `method` "exact" is vectorised, others loop.

        Returns
        -------
        BatchSolution
            A `BatchSolution`: sets 1 and 2 wrapped to [-pi, pi), no `current`.

        Raises
        ------
        ValueError
            targets not of shape (N, 3), or as `solve`.

        """
        targets = np.atleast_2d(np.asarray(targets, float))
        if targets.ndim != 2 or targets.shape[1] != 3:
            raise ValueError(f'targets must have shape (N, 3), not {targets.shape}')
        if method != 'exact' or self.refines:
            sols = [self.solve(t, method=method) for t in targets]
            th1 = np.array([[s.theta1, s.alternative[0]] for s in sols]).reshape(-1, 2)
            th2 = np.array([[s.theta2, s.alternative[1]] for s in sols]).reshape(-1, 2)
            return BatchSolution(
                th1,
                th2,
                np.array([s.iterations for s in sols], int),
                np.array([s.residual for s in sols]),
                np.array([s.status for s in sols], dtype=object),
            )
        for t in targets:
            self._check_target(t)
        return BatchSolution(*self._design.exact_batch(targets))
