"""
Arguments of the `risley` subcommands: the common flags, and types with one check each.

`add_common` adds --config and --json.  Each type raises argparse.ArgumentTypeError saying
what was given and what is allowed, so argparse exits 2 naming the flag.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import math

__all__ = ['add_common', 'number']


def number(low: float, high: float, unit: str = '', integer: bool = False) -> Callable:
    """
    Return an argparse type for a number in [low, high] (an integer with `integer`).

    `unit` goes into the message, e.g. "must be in [0.1, 60] Hz".
    """
    kind = 'an integer' if integer else 'a number'
    span = f'[{low:g}, {high:g}]' + (f' {unit}' if unit else '')

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not {kind}') from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f'{text!r} must be in {span}')
        return value

    parse.__name__ = kind.replace(' ', '_')  # argparse names the type in some messages
    return parse


def error_set_argument(text: str) -> str:
    """Return `text` if it names an error set or a file of errors.* values; else refuse it."""
    from risley_core.studies import error_set

    try:
        error_set(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


ERRORS_HELP = ('realistic (what the calibration fits), bench (also the camera pose, lens, '
               'encoders, backlash, exposure; risley_core/studies/error_sets.py), or a '
               "parameter file of the sim node's errors.* values (a bench's own)")


def add_common(parser: argparse.ArgumentParser) -> None:
    """Add the flags of the subcommands that read the geometry: --config FILE, --json."""
    parser.add_argument(
        '--config',
        metavar='FILE',
        default=None,
        help='ROS 2 parameter file (default: config/risley.yaml)',
    )
    parser.add_argument('--json', action='store_true', help='print JSON instead of text')
