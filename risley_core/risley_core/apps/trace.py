"""`risley trace`: the boresight traced forward for prism angles theta1, theta2."""

from __future__ import annotations

import argparse

from risley_core.apps import pointing

HELP = 'forward trace of the boresight for prism angles theta1, theta2'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of `risley trace` to `parser`."""
    pointing.add_arguments(parser)
    parser.add_argument('--theta1', type=float, help='theta_r1 [rad]')
    parser.add_argument('--theta2', type=float, help='theta_r2 [rad]')
    parser.add_argument('--distance', type=float, help='D2 [m] (default: target.distance)')


def main(args: argparse.Namespace) -> int:
    """Run `risley trace`; return the exit status (0, 1, 2 or 3: docs/command.md)."""
    return pointing.main('trace', args)
