"""
`risley budget`: the error budget of a bench, per source, before and after calibration.

    risley budget [--tolerances FILE] [--samples N] [--seed S] [--no-calibration]
                  [--intrinsics-known] [--output DIR] [--config FILE] [--json]
    risley budget --errors SET [--tests T ...] [--seeds N] [--latency S] [--seed S]
                  [--no-calibration] [--intrinsics-known] [--output DIR] [--config FILE] [--json]

Reads 1-sigma tolerances of the simulator's error sources (default
config/tolerances.yaml: the sizes of the experiments' realistic errors plus the camera
pose), runs the Monte Carlo of `risley_core.studies.budget` and prints, per source
and in total, the static pointing RMS after one adjustment (median and 95th percentile
over the samples) before and after calibration, and each source's share of what remains.
Writes DIR/budget.json and DIR/budget.png (a bar chart) unless --output is ''.

With --errors (an error set of the experiments: realistic or bench) it measures the shares
of that one bench instead (`risley_core.studies.shares`): the static test and the
experiment's dynamic paths through the in-process loop, with each source alone and all
together, before and after calibration; each source's part of the mean square pointing
error, with its standard error over the seeds.  Writes DIR/shares.json and DIR/shares.png.
Exit status 0, or 2 with the reason for a bad flag or tolerance file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import sys

from risley_core.apps.arguments import add_common, error_set_argument, ERRORS_HELP, number
from risley_core.config.files import (
    ConfigError,
    default_config_path,
    load_config,
    load_parameters,
    strict_json,
)
from risley_core.control.tracking import settings_from_parameters
from risley_core.studies import Budget, BudgetError, error_set, load_tolerances, run_budget
from risley_core.studies import shares as bench_shares

__all__ = ['add_arguments', 'main', 'table']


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


TEST_NAMES = {'static': 'static', '50mm': 'dynamic 50 mm/s', '200mm': 'dynamic 200 mm/s'}


def shares_table(shares: bench_shares.Shares, calibrated: bool) -> str:
    """Return the shares of one bench, before or after calibration, as a text table."""
    head = f'{"source":30s}' + ''.join(
        f' | {TEST_NAMES[t]:>16s} {"share":>6s} {"+-":>4s}' for t in shares.tests
    )
    lines = [head, '-' * len(head)]
    names = [r.name for r in shares.rows if r.name != bench_shares.TOTAL]
    columns = [
        (t, shares.shares(t, calibrated), shares.part_errors(t, calibrated)) for t in shares.tests
    ]
    for name in [*names, 'interaction', bench_shares.TOTAL]:
        row = f'{name:30s}'
        for test, share, error in columns:
            alone = shares.row(name).rms(test, calibrated) if name != 'interaction' else None
            whole = shares.row(bench_shares.TOTAL).mean_square(test, calibrated)
            cell = '' if alone is None else f'{alone:.3f} px'
            if name == bench_shares.TOTAL:
                row += f' | {cell:>16s} {"100 %":>6s} {"":>4s}'
            else:
                se = error[name] / whole if whole > 0 else math.nan
                se_text = '' if math.isnan(se) else f'{100 * se:3.0f}'
                row += f' | {cell:>16s} {100 * share[name]:4.0f} % {se_text:>4s}'
        lines.append(row)
    when = 'after calibration' if calibrated else 'before calibration'
    lines.append(
        f'{when}; px: pointing RMS of the run with that source alone (and the detection '
        f"noise), every frame; share [%]: its part of the total's mean square, +- the "
        f'standard error over {shares.seeds} seeds; loop: a perfect bench without noise'
    )
    return '\n'.join(lines)


def plot_shares(shares: bench_shares.Shares, path: Path) -> None:
    """Write a bar chart of each part's share of the total, per test, to `path`."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    calibrated = shares.calibrated
    names = [*(r.name for r in shares.rows if r.name != bench_shares.TOTAL), 'interaction']
    fig, ax = plt.subplots(figsize=(8, 0.3 * len(names) + 1.5))
    height = 0.8 / len(shares.tests)
    for k, test in enumerate(shares.tests):
        share = shares.shares(test, calibrated)
        ax.barh([i + (k - (len(shares.tests) - 1) / 2) * height for i in range(len(names))],
                [100 * share[n] for n in names], height=height, label=TEST_NAMES[test])
    ax.set_yticks(range(len(names)), [n.removeprefix('errors.') for n in names])
    ax.invert_yaxis()
    ax.axvline(0.0, color='black', linewidth=0.8)
    ax.set_xlabel('share of the mean square pointing error '
                  + ('after' if calibrated else 'before') + ' calibration [%]')
    ax.legend()
    ax.grid(True, axis='x', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def shares_main(args, nominal, limits, law, progress) -> int:
    """Run `risley budget --errors SET`; return the exit status."""
    if args.seeds < 1:
        print(f'risley budget: --seeds {args.seeds}: must be >= 1', file=sys.stderr)
        return 2
    errors = error_set(args.errors)
    shares = bench_shares.run_shares(
        nominal, errors, args.tests, args.seeds, args.seed, not args.no_calibration,
        args.intrinsics_known, limits, args.latency, progress, law,
    )
    states = (False, True) if shares.calibrated else (False,)
    document = {
        'error_set': args.errors,
        'errors': errors,
        'seeds': shares.seeds,
        'seed': args.seed,
        'latency_s': args.latency,
        'intrinsics_known': args.intrinsics_known,
        'runs': [{'source': r.name, 'errors': r.errors, 'before_mean_square_px2': r.before,
                  'after_mean_square_px2': r.after} for r in shares.rows],
        'parts_px2': {
            ('after' if c else 'before'): {t: shares.parts(t, c) for t in shares.tests}
            for c in states
        },
        'part_standard_errors_px2': {
            ('after' if c else 'before'): {t: shares.part_errors(t, c) for t in shares.tests}
            for c in states
        },
    }
    if args.output:
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        (out / 'shares.json').write_text(json.dumps(strict_json(document), indent=1) + '\n')
        plot_shares(shares, out / 'shares.png')
    if args.json:
        print(json.dumps(strict_json(document)))
        return 0
    print(f"error set '{args.errors}'"
          + (", the camera file's f and principal point known" if args.intrinsics_known else '')
          + f'; latency {args.latency * 1e3:.0f} ms exposure -> motors')
    for calibrated in states:
        print()
        print(shares_table(shares, calibrated))
    if args.output:
        print(f'written: {Path(args.output) / "shares.json"}, shares.png')
    return 0


# Each mode's own flags (None when not given): given to the other mode they would do nothing.
MONTE_CARLO_FLAGS = {'tolerances': ('--tolerances', None), 'samples': ('--samples', 20)}
SHARES_FLAGS = {'tests': ('--tests', list(bench_shares.TESTS)), 'seeds': ('--seeds', 3),
                'latency': ('--latency', bench_shares.GRAPH_LATENCY)}


def _other_mode_flags(args) -> str | None:
    """Return why the flags given do not go together, or None; fill in the defaults."""
    mine, other = (SHARES_FLAGS, MONTE_CARLO_FLAGS) if args.errors else (
        MONTE_CARLO_FLAGS, SHARES_FLAGS)
    stray = [flag for name, (flag, _) in other.items() if getattr(args, name) is not None]
    if stray:
        what = 'the shares of one bench (--errors)' if args.errors else 'the Monte Carlo'
        return f'{", ".join(stray)}: not an option of {what}'
    for name, (_, default) in mine.items():
        if getattr(args, name) is None:
            setattr(args, name, default)
    return None


def main(args) -> int:
    """Run `risley budget`; return the exit status."""
    problem = _other_mode_flags(args)
    if problem:
        print(f'risley budget: {problem}', file=sys.stderr)
        return 2
    if args.errors is not None:
        try:
            nominal, _ = load_config(args.config)
            parameters = load_parameters(args.config or default_config_path(), 'tracker')
        except ConfigError as exc:
            print(f'risley budget: {exc}', file=sys.stderr)
            return 2

        def report(line: str) -> None:
            if not args.json:
                print(line, flush=True)

        limits = (math.radians(parameters.get('motor.max_velocity_deg', 150.0)),
                  math.radians(parameters.get('motor.max_acceleration_deg', 3000.0)))
        return shares_main(args, nominal, limits, settings_from_parameters(parameters), report)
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


HELP = 'error budget: static pointing error per tolerance, before and after calibration'
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    """Add the flags of `risley budget` to the parser `p`."""
    add_common(p)
    p.add_argument('--tolerances', metavar='FILE', default=None,
                   help='tolerance file (default: config/tolerances.yaml)')
    p.add_argument('--samples', type=int, default=None,
                   help='Monte Carlo draws per row (default 20)')
    p.add_argument('--seed', type=int, default=0, help='seed of every draw')
    p.add_argument('--no-calibration', action='store_true',
                   help='only before calibration (much faster)')
    p.add_argument('--intrinsics-known', action='store_true',
                   help='the tracker knows f and the principal point from a camera calibration '
                   '(risley calibrate --camera-file): held, the camera pose fitted')
    p.add_argument('--errors', type=error_set_argument, default=None, metavar='SET',
                   help='the shares of one bench, measured in process (instead of the Monte '
                   'Carlo over tolerances), with these errors: ' + ERRORS_HELP)
    p.add_argument('--tests', nargs='+', choices=bench_shares.TESTS, default=None,
                   help='with --errors: the tests to run (default: all)')
    p.add_argument('--seeds', type=int, default=None,
                   help='with --errors: runs of each test, each with its own noise draws '
                   '(default 3)')
    p.add_argument('--latency', type=number(0.0, 0.25), default=None,
                   help='with --errors: [s] exposure -> command at the motors in the dynamic '
                   f"tests (default {bench_shares.GRAPH_LATENCY:g}: the node graph's measured "
                   'latency)')
    p.add_argument('--output', default='output/budget',
                   help="folder for budget.json and budget.png ('' for none)")
