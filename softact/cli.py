"""The ``softact`` command line: parses arguments and dispatches to the library.

Subcommands live in :mod:`softact.commands` (one module each, discovered at start-up). The CLI
holds no logic of its own and imports heavy packages only inside the subcommand that needs them.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from collections.abc import Sequence

from softact import __version__


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every discovered subcommand registered."""
    import softact.commands as commands

    parser = argparse.ArgumentParser(prog="softact", description="Soft-hand retargeting, policies and rigid-hand tactile modules.")
    parser.add_argument("--version", action="version", version=f"softact {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"softact.commands.{info.name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``softact`` console script.

    Returns:
        Process exit code: 0 on success, 2 on bad input (the message names what was wrong).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(int(args.verbose), 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from softact.errors import InputError

    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"softact {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
