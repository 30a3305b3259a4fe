"""
The `risley` command: one module per subcommand, every one found through one entry-point group.

A subcommand is a module listed in the entry-point group `risley.commands` of the package
that holds it (`NAME = package.module` in its setup.py): the library's here in
`risley_core.apps` (trace, locate, solve, demo, budget, bench, analyze, ranging, loop), and
those that need ROS in `risley_tools` (launch, record, experiment, calibrate, score, view, soak),
so this core stays free of ROS.  The module provides:

    HELP                 str, its line in `risley --help`
    DESCRIPTION          str, optional: the text atop `risley NAME --help` (default: HELP)
    RAW_DESCRIPTION      bool, optional: keep DESCRIPTION's own line breaks (a table)
    add_arguments(parser)  add its flags to its argparse parser
    main(args)           run it with the parsed flags; return the exit status

A subcommand's module is imported only when that subcommand runs (`risley trace` imports
no ROS), or when `risley --help` lists them all.  A module that fails to import or lacks the
interface leaves its subcommand listed as unavailable; the others work.
"""

from __future__ import annotations

import argparse
from importlib.metadata import entry_points, EntryPoint
import os
import sys

from risley_core import __version__
from risley_core.config.files import ConfigError

GROUP = 'risley.commands'
# The order of `risley --help`: the library's subcommands from the optics to the studies,
# then every other one by name.
LISTING_ORDER = ('trace', 'locate', 'solve', 'demo', 'budget', 'bench', 'analyze', 'ranging',
                 'loop')


def commands() -> dict[str, EntryPoint]:
    """Return {name: entry point} of every installed subcommand, in the order of the help."""
    found = {entry.name: entry for entry in entry_points(group=GROUP)}
    rank = {name: i for i, name in enumerate(LISTING_ORDER)}
    return {n: found[n] for n in sorted(found, key=lambda n: (rank.get(n, len(rank)), n))}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """
    Build the argument parser of `risley`.

    With every subcommand, or with the subcommand `only` alone (its module the only one
    imported) when that is one.
    """
    parser = argparse.ArgumentParser(
        prog='risley', description='Risley-prism imaging tracker (Li et al., Opt. Express 2020).'
    )
    parser.add_argument('--version', action='version', version=f'risley {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    found = commands()
    for name, entry in found.items():
        if only not in found or name == only:
            _add_command(sub, name, entry)
    return parser


def _add_command(sub, name: str, entry: EntryPoint) -> None:
    try:
        module = entry.load()
        help_text, run = module.HELP, module.main
        if not (isinstance(help_text, str) and callable(run)):
            raise TypeError('HELP must be a str and main a function')
        # Its flags first on a parser of their own: a module that fails there adds nothing.
        flags = argparse.ArgumentParser(add_help=False)
        module.add_arguments(flags)
    except Exception as exc:  # noqa: BLE001 - a broken plugin must not break the core
        message = f"command '{name}' is unavailable: {type(exc).__name__}: {exc}"

        def unavailable(args, message=message) -> int:
            print(f'risley: {message}', file=sys.stderr)
            return 2

        # No flag is one to it (no prefix character): whatever follows, it says why.
        p = sub.add_parser(name, help=f'(unavailable: {exc})', prefix_chars='\0', add_help=False)
        p.add_argument('ignored', nargs='*')
        p.set_defaults(func=unavailable)
        return
    raw = getattr(module, 'RAW_DESCRIPTION', False)
    parser = sub.add_parser(
        name,
        help=help_text,
        description=getattr(module, 'DESCRIPTION', help_text),
        formatter_class=argparse.RawDescriptionHelpFormatter if raw else argparse.HelpFormatter,
        parents=[flags],
    )
    parser.set_defaults(func=run)


def main(argv: list[str] | None = None) -> int:
    """Run `risley` with `argv` (default: sys.argv[1:]); return the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=argv[0] if argv else None)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f'risley: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader went away (`risley analyze | head`): stop quietly as cat does, the
        # status a SIGPIPE gives; stdout to /dev/null so the interpreter's flush at exit
        # does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + 13


if __name__ == '__main__':
    sys.exit(main())
