"""
The calibration's plan: the prism orientations at which to image each known target.

For each known target (`SIM_TARGETS` for the simulated bench), both solution sets of the
boresight solve (`solve.Solver`), then, from each, prism angles that put the target at pixels
spread over the image (a ring of points well inside the frame), found by Newton on the prism
angles with `project` and kept only if the marker is in view with a margin and the ray is
neither vignetted nor totally reflected.  A far-out pixel of the ring that needs more pitch
than the prisms give for a target is skipped for one further in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
from risley_core.calibration.model import predict
from risley_core.calibration.parameters import parameter_vector
from risley_core.optics.geometry import Camera, System
from risley_core.optics.solve import Solver
from risley_core.optics.trace import project

__all__ = ['SIM_TARGETS', 'Planned', 'orientations']

# [m] on the plane at D2: where `risley calibrate --sim` puts the target, and the budget.
SIM_TARGETS = ((0.06, 0.0), (-0.055, 0.095), (-0.075, -0.13))


@dataclass(frozen=True)
class Planned:
    """An orientation to visit: encoder angles [rad] and the target it images."""

    theta1: float
    theta2: float
    target: int
    pixel: tuple[float, float]  # where the nominal model expects the marker [px]


def _pixel_pattern(camera: Camera, count: int, margin: float) -> list[list[tuple[float, float]]]:
    """
    Return `count` places spread over the image inside `margin`.

    The centre, then directions around it, each a list of candidate pixels from far
    out (0.9 of the usable half size; 0.5 for every other direction) inwards, tried in
    order.
    """
    cx, cy = 0.5 * (camera.width - 1), 0.5 * (camera.height - 1)
    ax, ay = 0.5 * camera.width - margin, 0.5 * camera.height - margin
    places = [[(cx, cy)]]
    ring = max(1, count - 1)
    for i in range(ring):
        a = 2 * math.pi * i / ring
        scales = (0.9, 0.7, 0.5, 0.3) if i % 2 == 0 else (0.5, 0.3)
        places.append([(cx + s * ax * math.cos(a), cy + s * ay * math.sin(a)) for s in scales])
    return places[:count]


def _aim_pixel(system: System, point, start, pixel, iterations: int = 25):
    """
    Find prism angles near `start` at which `point` is seen at `pixel`; None if not found.

    Newton on the angles with a finite-difference Jacobian and step halving.
    """
    t = np.array(start, float)
    goal = np.array(pixel, float)
    guess = None

    def seen(angles, g):
        return project(system, point, float(angles[0]), float(angles[1]), guess=g, tolerance=1e-8)

    cur = seen(t, guess)
    if cur is None:
        return None
    h = 1e-4
    for _ in range(iterations):
        err = np.array(cur) - goal
        if np.hypot(*err) < 1e-3:
            return float(t[0]), float(t[1])
        a = seen(t + (h, 0.0), cur)
        b = seen(t + (0.0, h), cur)
        if a is None or b is None:
            return None
        jac = np.column_stack([(np.array(a) - cur) / h, (np.array(b) - cur) / h])
        try:
            step = np.linalg.solve(jac, -err)
        except np.linalg.LinAlgError:
            return None
        step *= min(1.0, 0.3 / max(1e-12, float(np.abs(step).max())))  # at most 0.3 rad a step
        for _ in range(12):
            trial = seen(t + step, cur)
            if trial is not None and np.hypot(*(np.array(trial) - goal)) < np.hypot(*err):
                t, cur = t + step, trial
                break
            step *= 0.5
        else:
            return None
    return None


def orientations(
    system: System,
    targets: Sequence[Sequence[float]],
    n: int = 13,
    margin: float = 80.0,
    solver: Solver | None = None,
) -> list[Planned]:
    """
    Plan the prism orientations to visit (encoder = model angles, offsets taken as 0).

    For each target (x, y) on the plane at D2, from each of the two boresight solution
    sets, up to `n` orientations that put the marker at spread-out pixels at least
    `margin` px inside the frame (the marker must stay in view and whole).
    """
    solver = solver or Solver.for_system(system)
    z = system.target_plane_z
    cam = system.camera
    plan: list[Planned] = []
    base = parameter_vector(system)
    for index, (x, y) in enumerate(targets):
        sol = solver.solve((x, y, z))
        for start in ((sol.theta1, sol.theta2), sol.alternative):
            current = start
            for candidates in _pixel_pattern(cam, n, margin):
                angles = None
                for pixel in candidates:
                    angles = _aim_pixel(system, (x, y, z), current, pixel)
                    if angles is None:
                        angles = _aim_pixel(system, (x, y, z), start, pixel)
                    if angles is not None:
                        break
                if angles is None:
                    continue
                u, v, ok = predict(system, base, x, y, angles[0], angles[1])
                inside = (
                    margin <= u[0] <= cam.width - 1 - margin
                    and margin <= v[0] <= cam.height - 1 - margin
                )
                if ok[0] and inside:
                    plan.append(Planned(angles[0], angles[1], index, (float(u[0]), float(v[0]))))
                    current = angles
    return plan
