"""The ``hil`` command: one console script with subcommands.

Each subcommand lives in its own module under :mod:`hil.cli` with a
``register(subparsers)`` function that adds its parser and sets ``func``.
A :class:`~hil.errors.HilError` or :class:`~drivers.errors.DriverError` becomes
one line on stderr and its exit code; no traceback reaches the operator.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from drivers.errors import DriverError
from hil import __version__
from hil.errors import HilError

#: subcommand modules, in the order ``hil --help`` lists them
SUBCOMMANDS: tuple[str, ...] = (
    "design", "link", "emulator", "run", "metrics", "report", "compare", "suite", "schema",
    "review", "export",
)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; with ``only``, just that subcommand's module is imported.

    Importing every subcommand pulls in scipy, matplotlib and python-can (about
    1.5 s); a command line that names its subcommand loads only what it runs.
    The others stay as bare entries so that the usage message still lists them.
    """
    parser = argparse.ArgumentParser(
        prog="hil",
        description="HIL bench for DPF + PI control of piezo nanopositioning stages.",
    )
    parser.add_argument("--version", action="version", version=f"hil {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS:
        if only is None or name == only:
            importlib.import_module(f"hil.cli.{name}").register(sub)
        else:
            sub.add_parser(name)
    return parser


def _command_in(argv: Sequence[str]) -> str | None:
    """The subcommand an argument list names (the first non-option word), if known."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in SUBCOMMANDS else None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hil`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_command_in(argv))
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        rc = args.func(args)
    except (HilError, DriverError) as exc:
        print(f"hil: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("hil: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
