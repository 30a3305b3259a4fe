"""`risley solve`: the prism angles that point the boresight at a target point."""

from __future__ import annotations

import argparse

from risley_core.apps import pointing
from risley_core.optics.solve import METHODS

HELP = 'prism angles that point the boresight at a target point'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of `risley solve` to `parser`."""
    pointing.add_arguments(parser)
    parser.add_argument(
        '--target',
        type=float,
        nargs=3,
        metavar=('X', 'Y', 'Z'),
        help='target in the prism frame [m]',
    )
    parser.add_argument(
        '--current',
        type=float,
        nargs=2,
        metavar=('THETA1', 'THETA2'),
        help='current prism angles [rad], to choose and unwrap the solution',
    )
    parser.add_argument('--method', choices=METHODS, help='inverse method (default: exact)')


def main(args: argparse.Namespace) -> int:
    """Run `risley solve`; return the exit status (0, 1, 2 or 3: docs/command.md)."""
    return pointing.main('solve', args)
