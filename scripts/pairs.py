"""
What the paired benchmarks share: one pytest run read back from its figures, and statistics.

A graph test writes its figures to output/faults/figures.json (test/suite.py's record_figure);
a benchmark runs such a test many times and compares the two figures each run holds (a run and
the baseline run beside it), since one run's RMSE scatters with the frames' timing more than
the differences asked about.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import statistics
import subprocess
import sys

from scipy import stats

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / 'output' / 'faults' / 'figures.json'
# [s] the busy processes (risley_tools.load) end by themselves after this: longer than any run
BUSY_SECONDS = 24 * 3600.0


def graph_env() -> dict:
    """Return the environment for the graph runs: loopback only, a domain of this process's."""
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    env.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
    return env


def run_test(args: list[str], env: dict) -> tuple[dict, bool, str]:
    """Run pytest with `args`; return the figures it wrote, whether it passed, and its tail."""
    if FIGURES.exists():
        FIGURES.unlink()
    done = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', *args],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    figures = json.loads(FIGURES.read_text()) if FIGURES.exists() else {}
    return figures, done.returncode == 0, (done.stdout[-2000:] + done.stderr[-2000:])


def parse_args(ap: argparse.ArgumentParser, pairs: int, per: str = '') -> argparse.Namespace:
    """Add `--pairs` (default `pairs`) and `--load` to `ap`; parse, at least 2 pairs."""
    ap.add_argument('--pairs', type=int, default=pairs,
                    help=f'pairs of runs{per} (default {pairs})')
    ap.add_argument('--load', type=int, default=0, help='busy processes beside (default 0)')
    args = ap.parse_args()
    if args.pairs < 2:
        ap.error('--pairs must be at least 2')
    return args


def summary(values: list[float]) -> str:
    """Return mean, standard deviation and range of `values` as text."""
    if len(values) < 2:
        return ', '.join(f'{v:.3g}' for v in values)
    mean, sd = statistics.mean(values), statistics.stdev(values)
    return f'mean {mean:.3f}, sd {sd:.3f}, range {min(values):.3f}..{max(values):.3f}'


def mean_interval(values: list[float], level: float = 0.95) -> tuple[float, float, float, float]:
    """Return the mean, its standard error and the `level` interval (Student's t) of `values`."""
    n = len(values)
    mean, se = statistics.mean(values), statistics.stdev(values) / math.sqrt(n)
    t = stats.t.ppf(0.5 + level / 2.0, n - 1)
    return mean, se, mean - t * se, mean + t * se
