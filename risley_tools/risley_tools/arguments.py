"""
Argument types of the `risley` subcommands of this package (`number` is the core's).

Each raises argparse.ArgumentTypeError saying what was given and what is allowed, so
argparse exits 2 naming the flag.
"""

from __future__ import annotations

import argparse

from risley_core.apps.arguments import number

__all__ = ['number', 'ros_namespace']


def ros_namespace(text: str) -> str:
    """Return `text` as a ROS namespace ('/bench2'; '' for none), or refuse it."""
    parts = text.strip('/').split('/')
    if text.strip('/') and not all(
        p and (p[0].isalpha() or p[0] == '_') and all(c.isalnum() or c == '_' for c in p)
        for p in parts
    ):
        raise argparse.ArgumentTypeError(
            f'{text!r} is not a ROS namespace (e.g. /bench2: letters, digits, _)')
    return '/' + text.strip('/') if text.strip('/') else ''
