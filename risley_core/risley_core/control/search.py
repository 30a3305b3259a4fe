"""
Searching for a marker that is not in view, with the geometry of camera and prisms.

The field of regard is the annulus of the target plane the pair can point at
(`Solver.annulus`; the design's: a posed camera's or tilted pair's region differs by
`Solver.margin`, millimetres, far less than a footprint, and the looks are kept by the
solver's true status); the camera sees a patch of the plane around where it points, its
footprint: the image border (less `margin_px`, so that a marker found there is whole)
traced through the prisms onto the plane (`trace.locate_batch`).  `FieldOfRegard`
samples the annulus and holds candidate looks, prism orientations pointing at rings
of the annulus in both solution sets, each with the samples its footprint covers.

`Search` plans greedily: from the present orientation it takes the look that covers
the most samples not yet seen per second of stage motion (velocity and acceleration
limits, both stages at once, either way round), goes there, looks for `dwell_frames`
frames at rest, and plans again with what it has seen.  Every frame of the search
marks the samples its footprint covers as seen.  When everything has been seen it
starts over, until `search_time`.

Where the camera's field is wider than the pair's deflection (the paper's bench:
+-11.7 x +-15.3 deg against 10.5 deg) one look near zero deflection sees the whole
field of regard; the planner finds that itself, and on a narrow-field bench it tiles.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
from risley_core.optics.geometry import System
from risley_core.optics.reach import Reach
from risley_core.optics.solve import Solver
from risley_core.optics.trace import locate_batch, TraceStatus

__all__ = ['FieldOfRegard', 'Search', 'move_time']


def move_time(start, goal, max_velocity: float, max_acceleration: float) -> float:
    """
    Return the least time [s] for both stages to move from `start` to `goal` (theta1, theta2).

    Rest to rest, each stage time-optimally within its limits and by the shorter way round
    (only the angle modulo 2 pi matters to the optics).
    """
    worst = 0.0
    for a, b in zip(start, goal):
        d = abs(math.remainder(b - a, 2.0 * math.pi))
        if d >= max_velocity**2 / max_acceleration:
            t = d / max_velocity + max_velocity / max_acceleration
        else:
            t = 2.0 * math.sqrt(d / max_acceleration)
        worst = max(worst, t)
    return worst


def _inside(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test of (N, 2) points against a closed (M, 2) polygon."""
    x, y = points[:, 0:1], points[:, 1:2]
    x0, y0 = polygon[:, 0], polygon[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide='ignore', invalid='ignore'):
        at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (crosses & (x < at)).sum(axis=1) % 2 == 1


class FieldOfRegard:
    """
    The reachable annulus at D2, sampled, with candidate looks; see the module docstring.

    Parameters
    ----------
    system : System
        the model (camera, prisms).
    solver : Solver
        the inverse solver of its prisms.
    distance : float
        D2 [m] of the plane searched.
    margin_px : float
        footprints end this far inside the image border [px] (a marker's radius and more).
    bounds : tuple[float, float, float, float] | None
        the sensor pixels the images show, u0, v0, u1, v1 (`SensorWindow.bounds`: a region
        of interest); None: the whole sensor.
    samples : int
        points spread over the annulus.
    rings : int
        radii of the candidate looks between the axis and the outer edge.
    azimuths : int
        candidate looks per ring (each in both solution sets).

    """

    def __init__(
        self,
        system: System,
        solver: Solver,
        distance: float,
        margin_px: float = 48.0,
        bounds: tuple[float, float, float, float] | None = None,
        samples: int = 400,
        rings: int = 5,
        azimuths: int = 12,
    ):
        self.system, self.distance, self.margin_px = system, distance, margin_px
        cam = system.camera
        self.bounds = bounds if bounds is not None else (0, 0, cam.width - 1, cam.height - 1)
        self.z = system.prisms.plane_separation + distance
        annulus = solver.annulus(distance)
        self.annulus = annulus
        golden = math.pi * (3.0 - math.sqrt(5.0))
        k = np.arange(samples)
        r = np.sqrt(
            annulus.inner_radius**2
            + (annulus.outer_radius**2 - annulus.inner_radius**2) * (k + 0.5) / samples
        )
        self.samples = np.column_stack([r * np.cos(k * golden), r * np.sin(k * golden)])
        looks: list[tuple[float, float]] = []
        for i in range(rings + 1):
            radius = annulus.outer_radius * i / rings
            for j in range(1 if i == 0 else azimuths):
                a = 2.0 * math.pi * j / azimuths
                sol = solver.solve((radius * math.cos(a), radius * math.sin(a), self.z))
                if sol.status == Reach.OK:
                    looks.append((sol.theta1, sol.theta2))
                    looks.append(sol.alternative)
        self.looks = looks
        self.covers = np.array([self.view(*look) for look in looks])

    def _grid(self) -> tuple[np.ndarray, np.ndarray]:
        (u0, v0, u1, v1), m = self.bounds, self.margin_px
        # A window narrower than twice the margin: its centre line.
        mu, mv = min(m, (u1 - u0) / 2.0), min(m, (v1 - v0) / 2.0)
        u = np.linspace(u0 + mu, u1 - mu, 17)
        v = np.linspace(v0 + mv, v1 - mv, 13)
        uu, vv = np.meshgrid(u, v)
        return uu.ravel(), vv.ravel()

    def footprint(self, theta1: float, theta2: float) -> np.ndarray:
        """
        Return the footprint's outline on the plane, (M, 2) [m].

        The convex hull of a grid of image points traced to the plane; points whose rays are
        vignetted or reflected are left out.
        """
        u, v = self._grid()
        traced = locate_batch(self.system, u, v, theta1, theta2, distance=self.distance)
        points = traced.target_point[:, :2]
        keep = (traced.status == TraceStatus.OK) & np.all(np.isfinite(points), axis=1)
        if keep.sum() < 3:
            return np.empty((0, 2))
        hull = cv2.convexHull(points[keep].astype(np.float32))
        return hull[:, 0, :].astype(np.float64)

    def view(self, theta1: float, theta2: float) -> np.ndarray:
        """Return which samples the camera sees at theta1, theta2 [rad] (bool per sample)."""
        outline = self.footprint(theta1, theta2)
        if len(outline) < 3:
            return np.zeros(len(self.samples), bool)
        return _inside(self.samples, outline)


@dataclass
class _Goal:
    angles: tuple[float, float]
    arrived: int = 0  # frames at rest at the look


class Search:
    """
    The search policy: where to point next while the marker is not in view.

    Parameters
    ----------
    field : FieldOfRegard
        samples and candidate looks.
    max_velocity, max_acceleration : float
        the stages' limits [rad/s, rad/s^2], for the time of each move.
    dwell_frames : int
        frames looked at rest at each look.
    arrival_tolerance : float
        a look is reached within this [rad] on both stages.
    settle_velocity : float
        stages at rest below [rad/s].

    """

    def __init__(
        self,
        field: FieldOfRegard,
        max_velocity: float,
        max_acceleration: float,
        dwell_frames: int = 2,
        arrival_tolerance: float = math.radians(0.5),
        settle_velocity: float = math.radians(5.0),
    ):
        self.field = field
        self.max_velocity, self.max_acceleration = max_velocity, max_acceleration
        self.dwell_frames = dwell_frames
        self.arrival_tolerance = arrival_tolerance
        self.settle_velocity = settle_velocity
        self.seen = np.zeros(len(field.samples), bool)
        self.goal: _Goal | None = None
        self.looks_made = 0
        self.passes = 0  # times the whole field was seen without finding the marker

    def restart(self) -> None:
        """Forget what was seen (a new search)."""
        self.seen[:] = False
        self.goal = None
        self.looks_made = 0
        self.passes = 0

    @property
    def coverage(self) -> float:
        """Fraction of the field of regard seen so far in this pass."""
        return float(self.seen.mean())

    def next_look(
        self, current: tuple[float, float], frame_period: float = 1.0 / 30.0
    ) -> tuple[float, float] | None:
        """
        Return the look worth most from `current`: new samples per second of motion.

        None when no look adds anything.
        """
        gain = (self.field.covers & ~self.seen).sum(axis=1)
        if gain.max() == 0:
            return None
        cost = np.array([
            move_time(current, look, self.max_velocity, self.max_acceleration)
            + self.dwell_frames * frame_period
            for look in self.field.looks
        ])
        best = int(np.argmax(gain / cost))
        theta1, theta2 = self.field.looks[best]
        # The same orientation nearest the present angles (the stages turn continuously).
        return (
            current[0] + math.remainder(theta1 - current[0], 2.0 * math.pi),
            current[1] + math.remainder(theta2 - current[1], 2.0 * math.pi),
        )

    def step(self, angles, frame_period: float = 1.0 / 30.0) -> tuple[float, float]:
        """
        Return the angles to command for a frame without the marker.

        `angles` = (theta1, theta2, omega1, omega2) at the frame's exposure; its footprint
        counts as seen; `frame_period` [s] prices the dwell at each look.
        """
        t1, t2, w1, w2 = angles
        self.seen |= self.field.view(t1, t2)
        goal = self.goal
        if goal is not None:
            there = max(abs(t1 - goal.angles[0]), abs(t2 - goal.angles[1]))
            if there <= self.arrival_tolerance and max(abs(w1), abs(w2)) <= self.settle_velocity:
                goal.arrived += 1
            if goal.arrived < self.dwell_frames:
                return goal.angles
        look = self.next_look((t1, t2), frame_period)
        if look is None:  # all seen: the marker moved meanwhile, or hides; start over
            self.passes += 1
            self.seen[:] = False
            self.seen |= self.field.view(t1, t2)
            look = self.next_look((t1, t2), frame_period)
        if look is None:
            look = (t1, t2)
        self.goal = _Goal(look)
        self.looks_made += 1
        return look
