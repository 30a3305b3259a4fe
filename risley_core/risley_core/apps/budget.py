"""
`risley budget`: the error budget of a bench, per source, before and after calibration.

    risley budget [--tolerances FILE] [--samples N] [--seed S] [--no-calibration]
                  [--output DIR] [--config FILE] [--json]

Reads 1-sigma tolerances of the simulator's error sources (default
config/tolerances.yaml: the sizes of the experiments' realistic errors plus the camera
pose), runs the Monte Carlo of `risley_core.calibration.budget` and prints, per source
and in total, the static pointing RMS after one adjustment (median and 95th percentile
over the samples) before and after calibration, and each source's share of what remains.
Writes DIR/budget.json and DIR/budget.png (a bar chart) unless --output is ''.
Exit status 0, or 2 with the reason for a bad flag or tolerance file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import sys

from risley_core.calibration.budget import Budget, BudgetError, load_tolerances, run_budget
from risley_core.config.files import ConfigError, default_config_path, load_config

__all__ = ['register', 'main', 'table']


def default_tolerances_path() -> Path:
    """Return config/tolerances.yaml beside the default parameter file."""
    return default_config_path().parent / 'tolerances.yaml'


def table(budget: Budget) -> str:
    """Return the budget as a text table."""
    shares = budget.shares()
    head = f'{"source":30s} {"1 sigma":>22s} | {"before: median":>14s} {"p95":>6s}'
    if budget.calibrated:
        head += f' | {"after: median":>13s} {"p95":>6s} | share'
    lines = [head, '-' * len(head)]
    for result in [*budget.sources, budget.total]:
        s = result.summary()
        sigma = ', '.join(f'{t:g}' for t in result.tolerance)
        if not s.get('before_median_px') and not result.before:
            lines.append(f'{result.name:30s} {sigma:>22s} | no sample within the geometry')
            continue
        row = f'{result.name:30s} {sigma:>22s} | {s["before_median_px"]:14.3f} ' \
              f'{s["before_p95_px"]:6.3f}'
        if budget.calibrated:
            row += f' | {s["after_median_px"]:13.3f} {s["after_p95_px"]:6.3f}'
            share = shares.get(result.name)
            row += f' | {100 * share:4.0f} %' if share is not None else ' |'
        lines.append(row)
    lines.append(
        f'{budget.samples} samples per row; pointing RMS [px] over the 35 points of the static '
        'test after one adjustment each; share: of the mean square after calibration, beyond '
        "the detection noise's own"
    )
    return '\n'.join(lines)


def plot(budget: Budget, path: Path) -> None:
    """Write a horizontal bar chart of the medians, before and after, to `path`."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    rows = [*budget.sources, budget.total]
    names = [r.name.removeprefix('errors.') for r in rows]
    before = [r.summary().get('before_median_px', math.nan) for r in rows]
    fig, ax = plt.subplots(figsize=(8, 0.4 * len(rows) + 1.5))
    y = range(len(rows))
    ax.barh([i + 0.2 for i in y], before, height=0.4, label='before calibration')
    if budget.calibrated:
        after = [r.summary().get('after_median_px', math.nan) for r in rows]
        ax.barh([i - 0.2 for i in y], after, height=0.4, label='after calibration')
    ax.set_yticks(list(y), names)
    ax.invert_yaxis()
    ax.set_xscale('log')
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # crowded labels
    ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.set_xlabel('static pointing RMS after one adjustment, median over samples [px]')
    ax.legend()
    ax.grid(True, axis='x', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(args) -> int:
    """Run `risley budget`; return the exit status."""
    if args.samples < 1:
        print(f'risley budget: --samples {args.samples}: must be >= 1', file=sys.stderr)
        return 2
    path = Path(args.tolerances) if args.tolerances else default_tolerances_path()
    try:
        nominal, _ = load_config(args.config)
        tolerances = load_tolerances(path)
    except (BudgetError, ConfigError) as exc:
        print(f'risley budget: {exc}', file=sys.stderr)
        return 2
    quiet = args.json

    def progress(line: str) -> None:
        if not quiet:
            print(line, flush=True)

    budget = run_budget(
        nominal, tolerances, args.samples, not args.no_calibration, args.seed, progress,
        known_intrinsics=args.intrinsics_known,
    )
    document = {
        'tolerances': str(path),
        'samples': budget.samples,
        'seed': args.seed,
        'calibrated': budget.calibrated,
        'intrinsics_known': args.intrinsics_known,
        'sources': [r.summary() for r in budget.sources],
        'total': budget.total.summary(),
        'shares': budget.shares() if budget.calibrated else {},
    }
    if args.output:
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        (out / 'budget.json').write_text(json.dumps(document, indent=1) + '\n')
        plot(budget, out / 'budget.png')
    if args.json:
        print(json.dumps(document))
    else:
        print(table(budget))
        if args.output:
            print(f'written: {Path(args.output) / "budget.json"}, budget.png')
    return 0


def register(sub, add_common) -> None:
    """Add the `budget` subcommand to the subparsers `sub` (`add_common`: --config, --json)."""
    p = sub.add_parser(
        'budget',
        help='error budget: static pointing error per tolerance, before and after calibration',
        description=__doc__,
    )
    add_common(p)
    p.add_argument('--tolerances', metavar='FILE', default=None,
                   help='tolerance file (default: config/tolerances.yaml)')
    p.add_argument('--samples', type=int, default=20, help='Monte Carlo draws per row')
    p.add_argument('--seed', type=int, default=0, help='seed of every draw')
    p.add_argument('--no-calibration', action='store_true',
                   help='only before calibration (much faster)')
    p.add_argument('--intrinsics-known', action='store_true',
                   help='the tracker knows f and the principal point from a camera calibration '
                   '(risley calibrate --camera-file): held, the camera pose fitted')
    p.add_argument('--output', default='output/budget',
                   help="folder for budget.json and budget.png ('' for none)")
    p.set_defaults(func=main)
