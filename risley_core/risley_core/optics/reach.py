"""
Where the boresight can point: the design's annulus, the true region near its edges, the status.

The pair as designed reaches an annulus of the target plane (`Annulus`, `annulus_at`): at
Delta = pi it acts as a tilted parallel plate and shifts the boresight sideways by the
exit-point offset d_m,min, so a disc around the axis cannot be reached (region R2, the blind
zone); at Delta = 0 it deflects most (the outer edge).  `design_status` places a target on
it (`Reach`).

A posed camera or a tilted pair reaches a region within `margin_of` of the annulus: the
largest distance between the true hit and the design's at the same prism angles
(`stray_terms`).  `true_region` decides for such a pair: farther than the margin inside the
annulus Newton's method from the design's solution is all it takes; nearer an edge, or
outside, the true miss is minimised (`numerics.closest`) and the target is reached if it
comes within the tolerance, else it lies beyond the nearer edge, pointed at as closely as the
true trace allows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
import math

import numpy as np
from risley_core.optics.numerics import (
    A4X,
    A4Y,
    A4Z,
    closest,
    DesignSweep,
    M4X,
    M4Y,
    M4Z,
    newton,
    TWO_PI,
    wrap_scalar,
)
from risley_core.optics.snell import ARRAY
from risley_core.optics.trace import trace_components

__all__ = [
    'Reach',
    'Annulus',
    'annulus_at',
    'design_status',
    'stray_terms',
    'margin_of',
    'true_region',
]


class Reach(StrEnum):
    """
    Whether the boresight reaches a target: a solution's status.

    Its value is the name the command and the tracker print ("ok", ...); outside the region the
    solution is the closest pointing, and the status names the edge the target lies beyond.
    """

    OK = 'ok'
    BLIND_ZONE = 'blind_zone'  # inside the inner edge (region R2, `Annulus`)
    OUT_OF_RANGE = 'out_of_range'  # beyond the outer edge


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


def annulus_at(sweep: DesignSweep, plane_separation: float, distance: float) -> Annulus:
    """
    Return the design's annulus on the plane at D2 = `distance` [m] beyond surface 4.

    Raises
    ------
    ValueError
        distance not > 0, or a geometry whose boresight radius is not monotone in Delta
        (not supported).

    """
    if not (distance > 0.0 and math.isfinite(distance)):
        raise ValueError(f'target distance {distance!r} must be > 0 m beyond surface 4')
    z5 = plane_separation + distance
    # R(u) rises from the parallel-plate shift at u = 0; find its minimum on a grid
    # and refine by golden section so a non-monotone start cannot fool the solve.
    grid = np.linspace(0.0, 1.0, 65)
    radii, _ = sweep.radius(grid, z5, ARRAY)
    i = int(np.argmin(radii))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    g = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        if sweep.radius(a, z5)[0] <= sweep.radius(b, z5)[0]:
            hi = b
        else:
            lo = a
    u_min = 0.5 * (lo + hi) if i > 0 else 0.0
    grid_u = np.linspace(u_min, 1.0, 129)
    grid_r, out = sweep.radius(grid_u, z5, ARRAY)
    if np.any(np.diff(grid_r) <= 0.0):
        raise ValueError(
            f'boresight radius is not monotone in the relative angle at '
            f'D2 = {distance:g} m; this geometry is not supported'
        )
    pitch = float(np.arctan2(np.hypot(out[A4X][-1], out[A4Y][-1]), out[A4Z][-1]))
    return Annulus(
        distance,
        float(grid_r[0]),
        float(grid_r[-1]),
        u_min,
        pitch,
        tuple(grid_u.tolist()),
        tuple(grid_r.tolist()),
    )


def design_status(annulus: Annulus, r_target: float) -> Reach:
    """Return where a target `r_target` [m] from Z_P lies on the design's `annulus`."""
    if r_target >= annulus.outer_radius:
        return Reach.OUT_OF_RANGE
    if r_target <= annulus.inner_radius:
        return Reach.BLIND_ZONE
    return Reach.OK


def stray_terms(k_true: tuple, k_design: tuple, ray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the true hit minus the design's as offset + z5 * slope over a grid of angles.

    `k_true`, `ray`: the true pair's constants and boresight; `k_design`: the design's, traced
    for the paper's boresight.  A ray leaving M4 along A4 meets z = z5 at
    M4 + (z5 - M4_z) A4 / A4_z, linear in z5, so one trace of the grid serves every distance.
    """
    grid = np.linspace(-math.pi, math.pi, 64, endpoint=False)
    t1, t2 = np.meshgrid(grid, grid, indexing='ij')
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    zero = 0.0 * t1
    (ax, ay, az), (mx, my) = ray
    terms = []
    for k, (rx, ry, rz, sx, sy) in (
        (k_true, (ax + zero, ay + zero, az + zero, mx + zero, my + zero)),
        (k_design, (zero, zero, 1.0 + zero, zero, zero)),
    ):
        out = trace_components(k, c1, s1, c2, s2, rx, ry, rz, sx, sy, zero, ARRAY)
        slope = np.stack([out[A4X] / out[A4Z], out[A4Y] / out[A4Z]])
        offset = np.stack([out[M4X], out[M4Y]]) - out[M4Z] * slope
        terms.append((offset, slope))
    return terms[0][0] - terms[1][0], terms[0][1] - terms[1][1]


def margin_of(strays: tuple[np.ndarray, np.ndarray], z5: float) -> float:
    """
    Bound [m] on how far the true region's edges lie from the annulus' on the plane z = `z5`.

    The largest distance between the true hit and the design's (`stray_terms`) over all prism
    angles.  The true hit map is the design's moved by less than this everywhere, so a target
    farther than it inside the annulus is reached (the map's degree about it does not change)
    and one farther outside is not.
    """
    offset, slope = strays
    stray = offset + z5 * slope  # (2, n, n): true hit - design hit, over the grid
    size = np.hypot(stray[0], stray[1])
    # Between grid nodes the stray moves by at most about one node-to-node change
    # along each axis (it varies over a radian; nodes 0.1 rad apart).
    steps = [np.hypot(*(stray - np.roll(stray, 1, axis=axis))).max() for axis in (1, 2)]
    return float(size.max() + steps[0] + steps[1])


def true_region(
    candidates, miss, r_target: float, annulus: Annulus, margin: float, tolerance: float,
    max_iterations: int,
):
    """
    Refine both solution sets through the true trace and give the true region's status.

    `candidates` are the design's two solution sets, each (angles, iterations, residual,
    status); `miss` the true boresight's miss (`numerics.boresight_miss`) for the target at
    `r_target` [m] from Z_P; `annulus` and `margin` [m] the design's annulus and the bound on
    the true region's edges at its distance.  Farther than `margin` inside the annulus the
    target is reachable and Newton from the design's solution is all it takes; nearer an
    edge, or outside, the true miss is minimised (`numerics.closest`) and decides.  Returns
    the two sets, refined, in the same form.
    """
    inside = annulus.inner_radius + margin < r_target < annulus.outer_radius - margin
    if inside and candidates[0][3] == Reach.OK == candidates[1][3]:
        refined = tuple(_newton(c, miss, tolerance, max_iterations) for c in candidates)
        if all(c[2] <= tolerance for c in refined):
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
        if found and found[0][3] != Reach.OK and passes < max_iterations:
            # Outside, both sets end at the one closest pointing: where the region has
            # the target beyond its edge the miss has no other local minimum.
            found.append(found[0])
            continue
        if found and found[0][3] == Reach.OK and status != Reach.OK:
            # Reached, though not by the design: both sets started on the design's fold
            # and would meet; start this one mirrored across it from the first's solution.
            (a, b), fold = found[0][0], angles[0] - angles[1]
            c, delta = 0.5 * (a + b), fold - wrap_scalar(a - b - fold)
            angles = (c + 0.5 * delta, c - 0.5 * delta)
        elif status == Reach.BLIND_ZONE and edge == Reach.BLIND_ZONE:
            angles = _along_edge(angles, miss)
        angles, residual, passes = closest(miss, angles, tolerance, max_iterations)
        status = Reach.OK if residual <= tolerance else edge
        found.append((angles, iterations + passes, residual, status))
    first, second = found
    # A set that stalled (not seen) takes the other's answer: the sets meet at the edges.
    if first[3] != Reach.OK or second[3] != Reach.OK:
        ok = [c for c in found if c[3] == Reach.OK]
        first = second = ok[0] if ok else min(found, key=lambda c: c[2])
    return first, second


def _newton(candidate, miss, tolerance: float, max_iterations: int):
    """Refine a reached `candidate` by Newton on the true miss; others are returned as they are."""
    angles, iterations, _, status = candidate
    if status != Reach.OK:
        return candidate
    angles, passes, residual = newton(miss, angles, tolerance, max_iterations)
    return angles, iterations + passes, residual, status


def _along_edge(start, miss):
    """
    Return the start for `closest` from the design's closest pointing `start`.

    The design's closest pointing lies on its edge at the target's azimuth; the true
    edge is shifted (by as much as the blind zone's radius, for a camera tilted 0.1 deg),
    so its closest point can lie at another azimuth: try the edge's relative angle all
    round (16 traces) and start from the point nearest the target.
    """
    best = (math.inf, start)
    for i in range(16):
        a, b = start[0] + i * TWO_PI / 16, start[1] + i * TWO_PI / 16
        best = min(best, (math.hypot(*miss(a, b)), (a, b)))
    return best[1]
