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
    'frame_rows',
    'interpolate_angles',
    'frame_counts',
    'spread',
    'rmse',
    'static_point_errors',
    'static_point_pointing',
    'truth_dwells',
    'settle_time',
    'point_settle_times',
    'dynamic_errors',
    'least_squares_circle',
    'path_start_time',
]


@dataclass(frozen=True)
class Row:
    """
    One camera frame as scored.

    Stamp [s] (the exposure), detected, the tracker's pixel error [px] and status text (for a
    frame the tracker processed), the true pointing error [px] when known, whether the tracker
    processed the frame, and the latency [s] from exposure to its observation's arrival.
    """

    stamp: float
    detected: bool
    error_u: float
    error_v: float
    status_text: str
    truth_u: float = math.nan  # true target image minus the true optical axis, when known
    truth_v: float = math.nan
    processed: bool = True  # the tracker published an observation of this frame
    latency: float = math.nan  # [s]
    target: tuple[float, float, float] | None = None  # where the target was [m], when known


def frame_rows(frames, observations: dict, pointing) -> list[Row]:
    """
    Return one row per frame the camera produced, processed by the tracker or not.

    Parameters
    ----------
    frames
        (stamp [ns], target (x, y, z) [m]) of every frame, as the simulator published its truth.
    observations : dict
        stamp [ns] -> (detected, error_u, error_v, status_text, arrival [s]) of the frames the
        tracker processed.
    pointing
        (stamp [ns], target) -> the true pointing error (du, dv) [px], or None if unknown
        (the stamp exact, as the frame's truth is keyed by it).

    """
    rows = []
    for ns, target in sorted(frames):
        t = ns * 1e-9
        du, dv = pointing(ns, target) or (math.nan, math.nan)
        where = (float(target[0]), float(target[1]), float(target[2]))
        seen = observations.get(ns)
        if seen is None:
            rows.append(Row(t, False, math.nan, math.nan, '', truth_u=du, truth_v=dv,
                            processed=False, target=where))
        else:
            detected, eu, ev, status, arrival = seen
            rows.append(Row(t, bool(detected), eu, ev, status, truth_u=du, truth_v=dv,
                            latency=arrival - t, target=where))
    return rows


def interpolate_angles(stamps, angles, t: float, max_gap: float = 0.05):
    """
    Return the two angles at time t [s], linear between the samples that bracket it.

    `stamps` [s] ascending, `angles` of shape (n, 2) [rad]; None where no two samples at most
    `max_gap` s apart bracket t (an exact sample counts).
    """
    i = int(np.searchsorted(stamps, t))
    if i < len(stamps) and stamps[i] == t:
        return float(angles[i][0]), float(angles[i][1])
    if i == 0 or i == len(stamps) or stamps[i] - stamps[i - 1] > max_gap:
        return None
    w = (t - stamps[i - 1]) / (stamps[i] - stamps[i - 1])
    a = (1.0 - w) * np.asarray(angles[i - 1], float) + w * np.asarray(angles[i], float)
    return float(a[0]), float(a[1])


def spread(values) -> dict:
    """Return the median, 95th percentile and largest of the finite `values` (NaN if none)."""
    v = np.asarray([x for x in values if math.isfinite(x)], float)
    if not v.size:
        return {'p50': math.nan, 'p95': math.nan, 'max': math.nan}
    return {'p50': float(np.percentile(v, 50)), 'p95': float(np.percentile(v, 95)),
            'max': float(v.max())}


def frame_counts(rows: list[Row]) -> dict:
    """
    Return what happened to the frames of `rows`: produced, processed, not processed.

    With the latency [s] from exposure to the observation's arrival (p50, p95, max) and the
    frames whose true pointing error is unknown (no joint states bracketing the exposure).
    """
    processed = [r for r in rows if r.processed]
    latency = spread(r.latency for r in processed)
    return {
        'frames_produced': len(rows),
        'frames_processed': len(processed),
        'frames_not_processed': len(rows) - len(processed),
        'latency_p50_s': latency['p50'],
        'latency_p95_s': latency['p95'],
        'latency_max_s': latency['max'],
        'truth_unknown': sum(1 for r in rows if not math.isfinite(r.truth_u)),
    }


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


def truth_dwells(rows: list[Row]) -> list[list[Row]]:
    """Return the frames in runs showing the target at one place, in time order."""
    dwells: list[list[Row]] = []
    for r in sorted((r for r in rows if r.target is not None), key=lambda r: r.stamp):
        if dwells and dwells[-1][-1].target == r.target:
            dwells[-1].append(r)
        else:
            dwells.append([r])
    return dwells


def static_point_pointing(
    rows: list[Row], count: int, tail: float = 0.3
) -> list[tuple[float, float] | None]:
    """
    Return per target point the mean true pointing error (du, dv) [px] over its dwell's tail.

    The dwells are found from the truth itself: each run of consecutive frames showing the
    target at one place is the dwell on one point, the k-th run the k-th point (so a frame
    exposed just after a jump never counts for the point before).  Every frame of the last
    `tail` s of a dwell counts, processed by the tracker or not (`static_point_errors` takes
    the tracker's own held frames); None for a point never shown or without a known truth.
    """
    dwells = truth_dwells(rows)
    out: list[tuple[float, float] | None] = []
    for i in range(count):
        if i >= len(dwells):
            out.append(None)
            continue
        end = dwells[i][-1].stamp
        held = [r for r in dwells[i] if r.stamp > end - tail and math.isfinite(r.truth_u)]
        out.append((float(np.mean([r.truth_u for r in held])),
                    float(np.mean([r.truth_v for r in held]))) if held else None)
    return out


def settle_time(stamps, errors, start: float, threshold: float = 1.0) -> float:
    """
    Return how long after `start` [s] the error stayed below `threshold` for good [s].

    `stamps` [s] ascending and `errors` [px] of the frames after `start`; the time of the first
    frame from which every later finite error is below `threshold` (frames of unknown error
    say nothing either way).  NaN if the last finite error is not below it, or none is known.
    """
    t = np.asarray(stamps, float)
    e = np.asarray(errors, float)
    known = np.isfinite(e)
    t, e = t[known], e[known]
    if not e.size or e[-1] >= threshold:
        return math.nan
    above = np.flatnonzero(e >= threshold)
    first = 0 if not above.size else int(above[-1]) + 1
    return float(t[first] - start)


def point_settle_times(rows: list[Row], start: float, dwell: float, count: int,
                       threshold: float = 1.0) -> list[float]:
    """
    Return per target point after the first how long the true pointing error took to settle.

    Point i (1 .. count - 1) is shown from its jump at start + i dwell; its frames are found
    from the truth (`truth_dwells`: the i-th run of frames showing the target at one place), so
    a frame exposed just after the next jump never counts for it.  Each entry is
    `settle_time` of the true pointing error of every frame of that dwell, processed by the
    tracker or not; NaN for a point never shown.
    """
    dwells = truth_dwells(rows)
    out = []
    for i in range(1, count):
        if i >= len(dwells):
            out.append(math.nan)
            continue
        jump = min(start + i * dwell, dwells[i][0].stamp)
        out.append(settle_time([r.stamp for r in dwells[i]],
                               [math.hypot(r.truth_u, r.truth_v) for r in dwells[i]],
                               jump, threshold))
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
