"""
Scoring the paper's experiments (Sec. 4) from tracker observations; plots.

Observations are rows (stamp [s], detected, error_u [px], error_v [px], status text).
The paper's figures of merit:

* static (Sec. 4.1, Fig. 15): after the one adjustment for each of the target points,
  the pixel deviation (du, dv) of the marker from the image centre; RMSE over the
  points of sqrt(du^2 + dv^2); the least-squares circle of the scatter.
* dynamic (Sec. 4.2, Fig. 18): the pixel deviation of every frame while the target
  moves; RMSE over the frames.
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
    'plot_static',
    'plot_dynamic',
]


@dataclass(frozen=True)
class Row:
    """
    One tracker observation as scored: stamp [s], detected, pixel error [px] (and the
    true pointing error [px] when known), status text.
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
    Per target point i (shown from start + i dwell for dwell s): the mean (du, dv)
    over the last `tail` s of its dwell, from frames taken after the adjustment
    ("holding after one adjustment"); the detected error, or with `truth` the true
    pointing error.  None where the tracker never got there.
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
    Total pixel deviation of each frame with start <= stamp <= end (NaN when the
    marker was not detected, counted as a miss by the caller).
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


def plot_static(errors: dict[str, list], path, paper_rmse: float = 4.0058) -> None:
    """Fig. 15-like: scatter of (du, dv) per point, RMSE circle, per-point totals."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.6))
    for (label, pts), marker in zip(errors.items(), 'os^v'):
        good = np.array([p for p in pts if p is not None])
        if not len(good):
            continue
        r = rmse(np.hypot(good[:, 0], good[:, 1]))
        ax1.scatter(good[:, 0], good[:, 1], marker=marker, label=f'{label}: RMSE {r:.2f} px')
        ax1.add_patch(plt.Circle((0, 0), r, fill=False, ls='--'))
        ax2.plot(
            np.arange(1, len(pts) + 1),
            [math.hypot(*p) if p else np.nan for p in pts],
            marker=marker,
            label=label,
        )
    ax1.set_xlabel('Δu [px]')
    ax1.set_ylabel('Δv [px]')
    ax1.set_aspect('equal', adjustable='datalim')
    ax1.set_title('Static test: deviation after one adjustment')
    ax1.legend(fontsize=8)
    ax2.axhline(paper_rmse, color='g', ls=':', label=f'paper RMSE {paper_rmse:.2f} px')
    ax2.set_xlabel('test point')
    ax2.set_ylabel('Δe [px]')
    ax2.set_title('Total deviation per point')
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_dynamic(
    series: dict[str, tuple], path, paper_rmse: float = 8.487, detail: str | None = None
) -> None:
    """
    Fig. 18-like.

    (a) the image-point deviations du, dv of the run `detail` against time; (b) the total deviation
    of every run.  `series` maps a label to (t, total) or (t, total, du, dv).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    if detail in series and len(series[detail]) == 4:
        t, _, du, dv = series[detail]
        ax1.plot(t, du, lw=1.0, label='u − u0')
        ax1.plot(t, dv, lw=1.0, label='v − v0')
        ax1.axhline(0.0, color='k', ls=':', lw=0.8)
        ax1.set_title(f'(a) image point of the target against the image centre, {detail}')
        ax1.set_ylabel('deviation [px]')
        ax1.legend(fontsize=8)
    for label, values in series.items():
        t, e = values[0], values[1]
        ax2.plot(t, e, lw=1.0, label=f'{label}: RMSE {rmse(e):.2f} px')
    ax2.axhline(paper_rmse, color='g', ls=':', label=f'paper RMSE {paper_rmse:.3f} px')
    ax2.set_xlabel('time since the target started [s]')
    ax2.set_ylabel('Δe [px]')
    ax2.set_title('(b) total pixel deviation of the target from the image centre')
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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
