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
minimised over (theta_r1, theta_r2): the target is "ok" if it comes within `tolerance`,
else outside, "blind_zone" or "out_of_range" by the nearer edge, with the angles of the
closest pointing the true trace achieves and `residual` its miss.  That costs a few
passes more than Newton, near the edges and outside only.

Parametrisation: theta_r1 = c + Delta / 2, theta_r2 = c - Delta / 2 (solution set 1)
and theta_r1 = c' - Delta / 2, theta_r2 = c' + Delta / 2 (solution set 2, the mirror
image), Delta in [0, pi].  Delta = 0 gives the largest pitch; Delta = pi makes the
pair a tilted parallel plate whose boresight leaves parallel to Z_P but displaced,
which is why a disc around the axis of the target plane (region R2, the blind zone)
cannot be reached: see `Annulus`.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from enum import StrEnum
import math

import numpy as np
from risley_core.optics.geometry import PrismPair
from risley_core.optics.snell import ARRAY, SCALAR
from risley_core.optics.trace import boresight, prism_constants, trace_components

__all__ = [
    'METHODS',
    'Reach',
    'Annulus',
    'Solution',
    'BatchSolution',
    'Solver',
    'wrap_to_pi',
    'nearest_equivalent',
    'choose_solution',
]

METHODS = ('exact', 'irm', 'two-step', 'first-order')


class Reach(StrEnum):
    """
    Whether the boresight reaches a target: a solution's status.

    Its value is the name the command and the tracker print ("ok", ...); outside the region the
    solution is the closest pointing, and the status names the edge the target lies beyond.
    """

    OK = 'ok'
    BLIND_ZONE = 'blind_zone'  # inside the inner edge (region R2, `Annulus`)
    OUT_OF_RANGE = 'out_of_range'  # beyond the outer edge


TWO_PI = 2.0 * math.pi
# Indices into the tuple returned by trace_components.
_M4X, _M4Y, _M4Z, _M5X, _M5Y = 9, 10, 11, 12, 13
_A4X, _A4Y, _A4Z = 27, 28, 29


def wrap_to_pi(angle):
    """Angle in [-pi, pi); +pi maps to -pi so the 180-degree tie breaks one way."""
    return angle - TWO_PI * np.floor((np.asarray(angle) + math.pi) / TWO_PI)


def _wrap_scalar(angle: float) -> float:
    return angle - TWO_PI * math.floor((angle + math.pi) / TWO_PI)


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
        return _wrap_scalar(set1[0]), _wrap_scalar(set1[1]), 1
    c1, c2 = float(current[0]), float(current[1])
    best = None
    for index, (t1, t2) in enumerate((set1, set2), start=1):
        t1 = c1 + _wrap_scalar(t1 - c1)
        t2 = c2 + _wrap_scalar(t2 - c2)
        d1, d2 = abs(t1 - c1), abs(t2 - c2)
        cost = (max(d1, d2), d1 + d2)
        if best is None or cost < best[0]:
            best = (cost, t1, t2, index)
    assert best is not None
    return best[1], best[2], best[3]


@dataclass(frozen=True)
class Annulus:
    """
    Where the boresight can point on the plane at `distance` D2 beyond surface 4.

    Radii are measured on the target plane from the Z_P axis [m]; the pitch angles are
    those of the boresight's emergent direction at the edges [rad].  The inner disc of
    radius `inner_radius` is the blind zone: at Delta = pi the pair acts as a tilted
    parallel plate and shifts the boresight sideways by the exit-point offset
    d_m,min, and every other Delta pushes it further out.
    """

    distance: float
    inner_radius: float
    outer_radius: float
    inner_u: float  # u = cos(Delta / 2) at the inner edge
    max_pitch: float  # pitch of the boresight at Delta = 0 [rad]
    # R(u) tabulated on [inner_u, 1]: the solver's starting bracket.
    grid_u: tuple[float, ...] = field(default=(), repr=False)
    grid_radius: tuple[float, ...] = field(default=(), repr=False)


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
        self._strays: tuple[np.ndarray, np.ndarray] | None = None  # see `_stray_terms`
        self._margins: dict[float, float] = {}

    @classmethod
    def for_system(cls, system, tolerance: float = 1e-7, max_iterations: int = 50) -> Solver:
        """Return the solver of `system`'s prisms for its camera's boresight, as posed."""
        return cls(system.prisms, tolerance, max_iterations, boresight=boresight(system))

    # -- the boresight as a function of u = cos(Delta / 2), common angle 0 ----------
    def _boresight(self, u, z5, ops=SCALAR):
        s = ops.sqrt(1.0 - u * u)
        return trace_components(
            self._k, u, s, u, -s, 0.0 * u, 0.0 * u, 1.0 + 0.0 * u, 0.0 * u, 0.0 * u, z5, ops
        )

    def _radius(self, u, z5, ops=SCALAR):
        out = self._boresight(u, z5, ops)
        return ops.hypot(out[_M5X], out[_M5Y]), out

    def _pitch(self, u, z5, ops=SCALAR):
        out = self._boresight(u, z5, ops)
        return ops.atan2(ops.hypot(out[_A4X], out[_A4Y]), out[_A4Z]), out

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
            found = self._compute_annulus(distance)
            if len(self._annuli) > 4096:
                self._annuli.clear()
            self._annuli[distance] = found
        return found

    def _compute_annulus(self, distance: float) -> Annulus:
        if not (distance > 0.0 and math.isfinite(distance)):
            raise ValueError(f'target distance {distance!r} must be > 0 m beyond surface 4')
        z5 = self.prisms.plane_separation + distance
        # R(u) rises from the parallel-plate shift at u = 0; find its minimum on a grid
        # and refine by golden section so a non-monotone start cannot fool the solve.
        grid = np.linspace(0.0, 1.0, 65)
        radii, _ = self._radius(grid, z5, ARRAY)
        i = int(np.argmin(radii))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        g = (math.sqrt(5.0) - 1.0) / 2.0
        for _ in range(60):
            a, b = hi - g * (hi - lo), lo + g * (hi - lo)
            if self._radius(a, z5)[0] <= self._radius(b, z5)[0]:
                hi = b
            else:
                lo = a
        u_min = 0.5 * (lo + hi) if i > 0 else 0.0
        grid_u = np.linspace(u_min, 1.0, 129)
        grid_r, out = self._radius(grid_u, z5, ARRAY)
        if np.any(np.diff(grid_r) <= 0.0):
            raise ValueError(
                f'boresight radius is not monotone in the relative angle at '
                f'D2 = {distance:g} m; this geometry is not supported'
            )
        pitch = float(np.arctan2(np.hypot(out[_A4X][-1], out[_A4Y][-1]), out[_A4Z][-1]))
        return Annulus(
            distance,
            float(grid_r[0]),
            float(grid_r[-1]),
            u_min,
            pitch,
            tuple(grid_u.tolist()),
            tuple(grid_r.tolist()),
        )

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
            The `Solution`.  Outside the reachable region (status "blind_zone" or "out_of_range";
            the annulus, or for a refining solver the true trace's) the angles of the closest
            reachable pointing, with `residual` the miss [m].

        Raises
        ------
        ValueError
            a target that is not three finite numbers beyond surface 4, or an unknown method.

        """
        x, y, z = self._check_target(target)
        candidates: tuple[tuple, tuple]
        if method == 'irm':
            # IRM converges on one exit point, so each set gets its own iteration; set
            # 2 for (x, y) is the mirror image (y -> -y, angles negated) of set 1 for
            # (x, -y), by the mirror symmetry of the pair about the X_P Z_P plane.
            first = self._solve_irm(x, y, z)
            mirrored = self._solve_irm(x, -y, z)
            second = ((-mirrored[0][0], -mirrored[0][1]),) + mirrored[1:]
            candidates = (first, second)
        elif method == 'exact':
            sets, iterations, residual, status = self._solve_exact(x, y, z)
            candidates = (
                (sets[0], iterations, residual, status),
                (sets[1], iterations, residual, status),
            )
        elif method in ('two-step', 'first-order'):
            sets, residual, status, _ = self._solve_two_step(
                x, y, z, (0.0, 0.0), method == 'first-order'
            )
            candidates = ((sets[0], 1, residual, status), (sets[1], 1, residual, status))
        else:
            raise ValueError(f'method {method!r} is not one of {", ".join(METHODS)}')
        if self.refines:
            candidates = self._refine_all(candidates, x, y, z)
        t1, t2, branch = choose_solution(candidates[0][0], candidates[1][0], current)
        other = candidates[2 - branch][0]
        if current is not None:
            c1, c2 = float(current[0]), float(current[1])
            other = (c1 + _wrap_scalar(other[0] - c1), c2 + _wrap_scalar(other[1] - c2))
        else:
            other = (_wrap_scalar(other[0]), _wrap_scalar(other[1]))
        _, iterations, residual, status = candidates[branch - 1]
        return Solution(t1, t2, iterations, residual, status, other, branch, method)

    def _refine_all(self, candidates, x, y, z):
        """
        Refine both solution sets through the true trace and give the true region's status.

        Farther than `margin` inside the design's annulus the target is reachable and Newton
        from the design's solution is all it takes; nearer an edge, or outside, the true miss
        is minimised (`_closest`) and decides.
        """
        distance = z - self.prisms.plane_separation
        annulus = self.annulus(distance)
        margin = self.margin(distance)
        r_target = math.hypot(x, y)
        inside = annulus.inner_radius + margin < r_target < annulus.outer_radius - margin
        if inside and candidates[0][3] == Reach.OK == candidates[1][3]:
            refined = tuple(self._refine(c, x, y, z) for c in candidates)
            if all(c[2] <= self.tolerance for c in refined):
                return refined
            # Newton did not converge (not seen): minimise instead, from the design's answer.
        edge = (
            Reach.BLIND_ZONE
            if r_target - annulus.inner_radius < annulus.outer_radius - r_target
            else Reach.OUT_OF_RANGE
        )
        found: list[tuple] = []
        passes = 0
        for angles, iterations, _, status in candidates:
            if found and found[0][3] != Reach.OK and passes < self.max_iterations:
                # Outside, both sets end at the one closest pointing: where the region has
                # the target beyond its edge the miss has no other local minimum.
                found.append(found[0])
                continue
            if found and found[0][3] == Reach.OK and status != Reach.OK:
                # Reached, though not by the design: both sets started on the design's fold
                # and would meet; start this one mirrored across it from the first's solution.
                (a, b), fold = found[0][0], angles[0] - angles[1]
                c, delta = 0.5 * (a + b), fold - _wrap_scalar(a - b - fold)
                angles = (c + 0.5 * delta, c - 0.5 * delta)
            elif status == Reach.BLIND_ZONE and edge == Reach.BLIND_ZONE:
                angles = self._along_edge(angles, x, y, z)
            angles, residual, passes = self._closest(angles, x, y, z)
            status = Reach.OK if residual <= self.tolerance else edge
            found.append((angles, iterations + passes, residual, status))
        first, second = found
        # A set that stalled (not seen) takes the other's answer: the sets meet at the edges.
        if first[3] != Reach.OK or second[3] != Reach.OK:
            ok = [c for c in found if c[3] == Reach.OK]
            first = second = ok[0] if ok else min(found, key=lambda c: c[2])
        return first, second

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
            offset, slope = self._stray_terms()
            z5 = self.prisms.plane_separation + distance
            stray = offset + z5 * slope  # (2, n, n): true hit - design hit, over the grid
            size = np.hypot(stray[0], stray[1])
            # Between grid nodes the stray moves by at most about one node-to-node change
            # along each axis (it varies over a radian; nodes 0.1 rad apart).
            steps = [
                np.hypot(*(stray - np.roll(stray, 1, axis=axis))).max() for axis in (1, 2)
            ]
            found = float(size.max() + steps[0] + steps[1])
            if len(self._margins) > 4096:
                self._margins.clear()
            self._margins[distance] = found
        return found

    def _stray_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the true hit minus the design's as offset + z5 * slope over a grid of angles.

        A ray leaving M4 along A4 meets z = z5 at M4 + (z5 - M4_z) A4 / A4_z, linear in z5,
        so one trace of the grid serves every distance.
        """
        if self._strays is None:
            grid = np.linspace(-math.pi, math.pi, 64, endpoint=False)
            t1, t2 = np.meshgrid(grid, grid, indexing='ij')
            c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
            zero = 0.0 * t1
            (ax, ay, az), (mx, my) = self._ray
            terms = []
            for k, ray in (
                (self._k_true, (ax + zero, ay + zero, az + zero, mx + zero, my + zero)),
                (self._k, (zero, zero, 1.0 + zero, zero, zero)),
            ):
                out = trace_components(k, c1, s1, c2, s2, *ray, zero, ARRAY)
                slope = np.stack([out[_A4X] / out[_A4Z], out[_A4Y] / out[_A4Z]])
                offset = np.stack([out[_M4X], out[_M4Y]]) - out[_M4Z] * slope
                terms.append((offset, slope))
            self._strays = (terms[0][0] - terms[1][0], terms[0][1] - terms[1][1])
        return self._strays

    def _along_edge(self, start, x, y, z):
        """
        Return the start for `_closest` from the design's closest pointing `start`.

        The design's closest pointing lies on its edge at the target's azimuth; the true
        edge is shifted (by as much as the blind zone's radius, for a camera tilted 0.1 deg),
        so its closest point can lie at another azimuth: try the edge's relative angle all
        round (16 traces) and start from the point nearest the target.
        """
        miss = self._miss(x, y, z)
        best = (math.inf, start)
        for i in range(16):
            a, b = start[0] + i * TWO_PI / 16, start[1] + i * TWO_PI / 16
            best = min(best, (math.hypot(*miss(a, b)), (a, b)))
        return best[1]

    def _miss(self, x, y, z):
        """Return f(theta_r1, theta_r2): the true boresight's hit minus (x, y) on z [m]."""
        (ax, ay, az), (mx, my) = self._ray
        k = self._k_true

        def miss(a: float, b: float) -> tuple[float, float]:
            out = trace_components(
                k, math.cos(a), math.sin(a), math.cos(b), math.sin(b), ax, ay, az, mx, my, z
            )
            return out[_M5X] - x, out[_M5Y] - y

        return miss

    def _closest(self, start, x, y, z):
        """
        Minimise the true miss f = hit - target over (theta_r1, theta_r2) from `start`.

        Each pass takes the first of three steps that pays: Newton's on the hit (kept if |f|
        at least halves: a solution ahead); Newton's on |f| where its Hessian is
        positive definite (outside the region the closest pointing lies on the fold of the
        map, where |f| is smooth but |f|^2 flat to fourth order); else `_descent` on |f|^2.
        Derivatives by central differences.  Returns ((theta_r1, theta_r2), |f| [m], passes).
        """
        miss = self._miss(x, y, z)
        t1, t2 = start
        f = miss(t1, t2)
        f2 = f[0] * f[0] + f[1] * f[1]
        tol2 = self.tolerance * self.tolerance
        n = 0
        outside = False  # the last step was towards the closest pointing: try that first
        while f2 > tol2 and n < self.max_iterations:
            n += 1
            (j11, j21, j12, j22), g, hess = _derivatives(miss, t1, t2, f)
            trials = []
            det = j11 * j22 - j12 * j21
            if det != 0.0 and math.isfinite(det):
                newton = (-(j22 * f[0] - j12 * f[1]) / det, -(-j21 * f[0] + j11 * f[1]) / det)
                trials.append((_capped(*newton), 0.25 * f2, False))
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
                    1e-3 * self.tolerance
                )
                if last:
                    trials = []
                trials.insert(0 if outside or last else len(trials), (step, f2, True))
            taken = None
            for step, bound, closest in trials:
                new = miss(t1 + step[0], t2 + step[1])
                if new[0] * new[0] + new[1] * new[1] < bound:
                    taken, outside = step, closest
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
            if last or ((outside or convex) and decrease <= 1e-3 * self.tolerance):
                break  # nothing more to gain where the miss is convex: the closest pointing
        return (t1, t2), math.sqrt(f2), n

    def _refine(self, candidate, x, y, z):
        """Newton on (theta_r1, theta_r2) for the true boresight and pair from `candidate`."""
        (t1, t2), iterations, residual, status = candidate
        if status != Reach.OK:
            return candidate
        miss = self._miss(x, y, z)
        h = 1e-7  # [rad]: the hit moves ~0.1 um, far above rounding, far below curvature
        for n in range(1, self.max_iterations + 1):
            fx, fy = miss(t1, t2)
            residual = math.hypot(fx, fy)
            if residual <= self.tolerance:
                return (t1, t2), iterations + n, residual, status
            ax1, ay1 = miss(t1 + h, t2)
            ax2, ay2 = miss(t1, t2 + h)
            j11, j21, j12, j22 = (ax1 - fx) / h, (ay1 - fy) / h, (ax2 - fx) / h, (ay2 - fy) / h
            det = j11 * j22 - j12 * j21
            if det == 0.0 or not math.isfinite(det):
                break
            t1 -= (j22 * fx - j12 * fy) / det
            t2 -= (-j21 * fx + j11 * fy) / det
        return (t1, t2), iterations + n, residual, status

    def _angles(self, u: float, psi0: float, phi: float):
        half = math.atan2(math.sqrt(max(0.0, 1.0 - u * u)), u)  # Delta / 2
        c1, c2 = phi - psi0, phi + psi0
        return (c1 + half, c1 - half), (c2 - half, c2 + half)

    def _solve_exact(self, x, y, z):
        annulus = self.annulus(z - self.prisms.plane_separation)
        r_target = math.hypot(x, y)
        if r_target >= annulus.outer_radius:
            u, status, iterations = 1.0, Reach.OUT_OF_RANGE, 0
            r, out = self._radius(1.0, z)
        elif r_target <= annulus.inner_radius:
            u, status, iterations = annulus.inner_u, Reach.BLIND_ZONE, 0
            r, out = self._radius(u, z)
        else:
            status = Reach.OK
            # Start from the tabulated R(u): bracket and linear-interpolation guess.
            gu, gr = annulus.grid_u, annulus.grid_radius
            i = min(max(bisect.bisect_right(gr, r_target), 1), len(gr) - 1)
            guess = gu[i - 1] + (gu[i] - gu[i - 1]) * (r_target - gr[i - 1]) / (gr[i] - gr[i - 1])
            u, r, out, iterations = _secant_increasing(
                lambda w: self._radius(w, z),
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
        psi0 = math.atan2(out[_M5Y], out[_M5X])
        return self._angles(u, psi0, math.atan2(y, x)), iterations, abs(r - r_target), status

    def _solve_two_step(self, x, y, z, exit_xy, first_order: bool):
        """
        Aim along the direction from exit point (x, y, D1) to the target.

        Returns (sets, residual, status, exit point (x, y) of the solution).
        """
        d1 = self.prisms.plane_separation
        dx, dy, dz = x - exit_xy[0], y - exit_xy[1], z - d1
        pitch = math.atan2(math.hypot(dx, dy), dz)
        phi = math.atan2(dy, dx)
        annulus = self.annulus(z - d1)
        status = Reach.OK
        r_target = math.hypot(x, y)
        if r_target >= annulus.outer_radius:
            status = Reach.OUT_OF_RANGE
        elif r_target <= annulus.inner_radius:
            status = Reach.BLIND_ZONE
        if first_order:
            u = min(1.0, pitch / (2.0 * self.prisms.first_order_deviation))
            psi0 = -math.pi  # thin-prism azimuth: common angle + pi
            out = self._boresight(u, z)
        elif pitch >= annulus.max_pitch:
            u = 1.0
            out = self._boresight(u, z)
            psi0 = math.atan2(out[_A4Y], out[_A4X])
        else:
            u, _, out, _ = _secant_increasing(
                lambda w: self._pitch(w, z),
                pitch,
                0.0,
                1.0,
                0.0,
                annulus.max_pitch,
                pitch / annulus.max_pitch,
                1e-13,
                self.max_iterations,
            )
            psi0 = math.atan2(out[_A4Y], out[_A4X])
        sets = self._angles(u, psi0, phi)
        # Where the boresight really lands, the c = 0 hit rotated by phi - psi0.
        r_hit = math.hypot(out[_M5X], out[_M5Y])
        psi_hit = math.atan2(out[_M5Y], out[_M5X])
        residual = _miss(r_hit, psi_hit + phi - psi0, r_target, math.atan2(y, x))
        # Exit point M4 of solution set 1 (set 2 is its mirror image and hits the same).
        rot = phi - psi0
        cr, sr = math.cos(rot), math.sin(rot)
        exit_new = (cr * out[_M4X] - sr * out[_M4Y], sr * out[_M4X] + cr * out[_M4Y])
        return sets, residual, status, exit_new

    def _solve_irm(self, x, y, z):
        """IRM for solution set 1: (angles, iterations, residual, status)."""
        exit_xy = (0.0, 0.0)
        iteration = 0
        while True:
            iteration += 1
            sets, residual, status, exit_xy = self._solve_two_step(x, y, z, exit_xy, False)
            if (
                residual <= self.tolerance
                or status != Reach.OK
                or iteration >= self.max_iterations
            ):
                break
        if status != Reach.OK:
            # Outside the annulus the fixed point does not exist: closest pointing.
            sets, _, residual, status = self._solve_exact(x, y, z)
        return sets[0], iteration, residual, status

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
        return self._solve_exact_batch(targets)

    def _solve_exact_batch(self, targets) -> BatchSolution:
        for t in targets:
            self._check_target(t)
        x, y, z = targets.T
        d1 = self.prisms.plane_separation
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
        u, r, out, iterations = _secant_increasing_array(
            lambda w: self._radius(w, z, ARRAY),
            r_goal,
            lo,
            hi,
            r_lo,
            r_hi,
            guess,
            1e-2 * self.tolerance,
            self.max_iterations,
        )
        psi0 = np.arctan2(out[_M5Y], out[_M5X])
        half = np.arctan2(np.sqrt(np.maximum(0.0, 1.0 - u * u)), u)
        c1, c2 = phi - psi0, phi + psi0
        th1 = np.stack([c1 + half, c2 - half], axis=1)
        th2 = np.stack([c1 - half, c2 + half], axis=1)
        residual = np.abs(r - r_target)
        iterations = np.where(status == Reach.OK, iterations, 0)
        return BatchSolution(wrap_to_pi(th1), wrap_to_pi(th2), iterations, residual, status)


_MAX_STEP = 0.5  # [rad] a step of `_closest` at most: it stays on the sheet it started on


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


def _miss(r_hit: float, psi_hit: float, r_target: float, phi_target: float) -> float:
    """Distance between two points of the target plane given in polar form [m]."""
    dx = r_hit * math.cos(psi_hit) - r_target * math.cos(phi_target)
    dy = r_hit * math.sin(psi_hit) - r_target * math.sin(phi_target)
    return math.hypot(dx, dy)


def _secant_increasing(f, goal, lo, hi, f_lo, f_hi, guess, tol, max_iterations):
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


def _secant_increasing_array(f, goal, lo, hi, f_lo, f_hi, guess, tol, max_iterations):
    """Elementwise `_secant_increasing` over numpy arrays."""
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
