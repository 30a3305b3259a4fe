"""
Scoring the paper's experiments (Sec. 4) from tracker observations.

Observations are rows (stamp [s], detected, error_u [px], error_v [px], status text).
The paper's figures of merit:

* static (Sec. 4.1, Fig. 15): after the one adjustment for each of the target points,
  the pixel deviation (du, dv) of the marker from the image centre; RMSE over the
  points of sqrt(du^2 + dv^2); the least-squares circle of the scatter.
* dynamic (Sec. 4.2, Fig. 18): the pixel deviation of every frame while the target
  moves; RMSE over the frames.

The figures of the experiments are `risley_tools.figures`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

__all__ = [
    'Row',
    'rmse',
    'static_point_errors',
    'dynamic_errors',
    'least_squares_circle',
    'path_start_time',
]


@dataclass(frozen=True)
class Row:
    """
    One tracker observation as scored.

    Stamp [s], detected, pixel error [px] (and the true pointing error [px] when known), status
    text.
    """

    stamp: float
    detected: bool
    error_u: float
    error_v: float
    status_text: str
    truth_u: float = math.nan  # true target image minus the true optical axis, when known
    truth_v: float = math.nan


def rmse(values) -> float:
    """Root mean square of the finite values; NaN if there are none."""
    v = np.asarray(list(values), float)
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


def static_point_errors(
    rows: list[Row], start: float, dwell: float, count: int, tail: float = 0.3, truth: bool = False
) -> list[tuple[float, float] | None]:
    """
    Return per target point the mean (du, dv) over the last `tail` s of its dwell.

    Target point i is shown from start + i dwell for dwell s; the mean is over frames taken
    after the adjustment ("holding after one adjustment"); the detected error, or with `truth`
    the true pointing error.  None where the tracker never got there.
    """
    out: list[tuple[float, float] | None] = []
    for i in range(count):
        t1 = start + (i + 1) * dwell
        held = [
            r
            for r in rows
            if t1 - tail <= r.stamp < t1 and r.detected and r.status_text.startswith('holding')
        ]
        if not held:
            out.append(None)
            continue
        du = [r.truth_u if truth else r.error_u for r in held]
        dv = [r.truth_v if truth else r.error_v for r in held]
        out.append((float(np.mean(du)), float(np.mean(dv))))
    return out


def dynamic_errors(rows: list[Row], start: float, end: float) -> np.ndarray:
    """
    Return the total pixel deviation of each frame with start <= stamp <= end.

    NaN when the marker was not detected, counted as a miss by the caller.
    """
    return np.array(
        [
            math.hypot(r.error_u, r.error_v) if r.detected else math.nan
            for r in rows
            if start <= r.stamp <= end
        ]
    )


def least_squares_circle(points) -> tuple[float, float, float]:
    """Centre (a, b) and radius of the least-squares (Kasa) circle through points."""
    p = np.asarray(points, float)
    if len(p) < 3:
        return math.nan, math.nan, math.nan
    a = np.column_stack([p[:, 0], p[:, 1], np.ones(len(p))])
    b = (p * p).sum(axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = sol[0] / 2, sol[1] / 2
    return float(cx), float(cy), float(math.sqrt(max(0.0, sol[2] + cx * cx + cy * cy)))


def path_start_time(samples, path) -> float:
    """
    When the target began `path`, from (t, x, y) samples of where it was.

    A listener may subscribe after the simulator started, so the first sample is no
    clock: for a moving path, the first sample off the start point, less the time the
    path takes to get that far; for a static one, the first sample at the second
    point less one dwell (to within a frame).  Raises ValueError if it never started.
    """
    x0, y0, _ = path.at(0.0)
    if path.mode == 'static':
        if len(path.waypoints) < 2:
            raise ValueError('a single static point has no visible start')
        x1, y1 = path.waypoints[1]
        for t, x, y in samples:
            if math.hypot(x - x1, y - y1) < 1e-9:
                return t - path.dwell
        raise ValueError('the target never reached its second point')
    for t, x, y in samples:
        d = math.hypot(x - x0, y - y0)
        if d > 1e-9:
            lo, hi = 0.0, path.duration  # time at which the path is d from its start
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                px, py, _ = path.at(mid)
                if math.hypot(px - x0, py - y0) < d:
                    lo = mid
                else:
                    hi = mid
            return t - 0.5 * (lo + hi)
    raise ValueError('the target never moved')
