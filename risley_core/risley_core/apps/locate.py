"""`risley locate`: the image-based inverse trace, where the target seen at a pixel is."""

from __future__ import annotations

import argparse

from risley_core.apps import pointing

HELP = 'image-based inverse trace: where the target seen at a pixel is'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of `risley locate` to `parser`."""
    pointing.add_arguments(parser)
    parser.add_argument('--pixel', type=float, nargs=2, metavar=('U', 'V'), help='pixel [px]')
    parser.add_argument('--theta1', type=float, help='theta_r1 [rad]')
    parser.add_argument('--theta2', type=float, help='theta_r2 [rad]')
    parser.add_argument('--distance', type=float, help='D2 [m] (default: target.distance)')


def main(args: argparse.Namespace) -> int:
    """Run `risley locate`; return the exit status (0, 1, 2 or 3: docs/command.md)."""
    return pointing.main('locate', args)
