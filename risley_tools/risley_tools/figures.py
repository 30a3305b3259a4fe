"""The figures of the paper's experiments (Fig. 15, 18) from the scores of `risley experiment`."""

from __future__ import annotations

import math

import numpy as np
from risley_core.studies.scoring import rmse

__all__ = ['plot_static', 'plot_dynamic']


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
