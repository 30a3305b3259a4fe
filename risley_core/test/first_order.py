"""
First-order prediction of the static test's pointing errors, without risley_core.calibration.

The static test (`budget.static_pointing_errors`, module doc of `risley_core.studies.budget`)
visits the 35 points in azimuth order; at each the prisms rest at the previous point's
command (theta0), the tracker sees the target at a pixel, locates it through its model and
commands the model's solution (theta1).  For a small bench error, linearise the forward
model P(theta, X) = pixel of the target X seen at encoder angles theta (optics.trace.project):

    seen   p  = P(theta0, T) + D(theta0) + dc
    located L = T + H0^-1 (D(theta0) + dc)           H = dP/dX on the target plane
    after     = P(theta1, T) + D(theta1) + dc = c - H1 H0^-1 (D(theta0) + dc) + D(theta1) + dc

so the error against the true principal point c + dc is

    e = D(theta1) - H1 H0^-1 (D(theta0) + dc)

with D(theta) = P_true(theta + encoder offset, T) - P(theta, T) - dc, the image shift the
bench's error causes.  A principal-point error alone (D = 0) gives e = -H1 H0^-1 dc: about
the offset itself (the tracker centres the target on the wrong image centre).  A detection
error n enters as dc does in the seen pixel only: e = -H1 H0^-1 n.

Only the optics (project, Solver, perturbed_from_parameters) are used: they have their own
tests against independent references (test_trace.py, test_solve.py).
"""

from dataclasses import dataclass
import math

import numpy as np
from risley_core.control import paper_static_points
from risley_core.optics import perturbed_from_parameters, project, Solver, System


@dataclass
class Visit:
    """One static point: target (x, y), the angles seen from and commanded, H1 H0^-1."""

    x: float
    y: float
    seen_from: tuple[float, float]
    commanded: tuple[float, float]
    gain: np.ndarray


def _pixel(system: System, theta, x: float, y: float) -> np.ndarray:
    pixel = project(system, (x, y, system.target_plane_z), *theta)
    assert pixel is not None, (x, y, theta)
    return np.array(pixel, dtype=float)


def _plane_jacobian(system: System, theta, x: float, y: float, h: float = 1e-5) -> np.ndarray:
    """DP/d(x, y) [px/m], central differences."""
    columns = []
    for dx, dy in ((h, 0.0), (0.0, h)):
        plus = _pixel(system, theta, x + dx, y + dy)
        minus = _pixel(system, theta, x - dx, y - dy)
        columns.append((plus - minus) / (2 * h))
    return np.column_stack(columns)


def visits(nominal: System) -> list[Visit]:
    """Return the perfect bench's static test: where each point is seen from, commanded."""
    z = nominal.target_plane_z
    points = sorted(paper_static_points(35), key=lambda p: math.atan2(p[1], p[0]))
    solver = Solver.for_system(nominal)
    last = solver.solve((points[-1][0], points[-1][1], z))
    previous = (last.theta1, last.theta2)
    out = []
    for x, y in points:
        sol = solver.solve((x, y, z), current=previous)
        commanded = (sol.theta1, sol.theta2)
        seen = project(nominal, (x, y, z), *previous)
        # Not in view from the previous point: the test starts from the model's solution.
        start = previous if seen is not None and nominal.camera.in_image(seen) else commanded
        gain = (_plane_jacobian(nominal, commanded, x, y)
                @ np.linalg.inv(_plane_jacobian(nominal, start, x, y)))
        out.append(Visit(x, y, start, commanded, gain))
        previous = commanded
    return out


def static_errors(nominal: System, errors: dict, path: list[Visit] | None = None) -> np.ndarray:
    """Predicted error vectors [px] (35 x 2) of a bench with `errors` (errors.* values)."""
    path = visits(nominal) if path is None else path
    true = perturbed_from_parameters(nominal, errors)
    offsets = np.radians(errors.get('errors.encoder_offset_deg', [0.0, 0.0]))
    dc = np.subtract(true.camera.principal_point, nominal.camera.principal_point)

    def shift(theta, x, y):
        bench = (theta[0] + offsets[0], theta[1] + offsets[1])
        return _pixel(true, bench, x, y) - _pixel(nominal, theta, x, y) - dc

    return np.array([
        shift(v.commanded, v.x, v.y) - v.gain @ (shift(v.seen_from, v.x, v.y) + dc)
        for v in path
    ])


def mean_square(vectors: np.ndarray) -> float:
    """Mean over the points of |e|^2 [px^2]."""
    return float(np.mean(np.sum(np.square(vectors), axis=1)))


def noise_gain(path: list[Visit]) -> float:
    """Mean square error per px^2 of detection noise variance: mean |H1 H0^-1|_F^2."""
    return float(np.mean([np.sum(np.square(v.gain)) for v in path]))
