"""The ``hil`` command: one console script with subcommands.

Each subcommand lives in its own module under :mod:`hil.cli` with a
``register(subparsers)`` function that adds its parser and sets ``func``.
A :class:`~hil.errors.HilError` becomes one line on stderr and its exit code;
no traceback reaches the operator.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from hil import __version__
from hil.errors import HilError

#: subcommand modules, in the order ``hil --help`` lists them
SUBCOMMANDS: tuple[str, ...] = (
    "design", "link", "emulator", "run", "metrics", "report", "compare", "suite",
)


def build_parser() -> argparse.ArgumentParser:
    """The whole argument parser."""
    parser = argparse.ArgumentParser(
        prog="hil",
        description="HIL bench for DPF + PI control of piezo nanopositioning stages.",
    )
    parser.add_argument("--version", action="version", version=f"hil {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f"hil.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hil`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        rc = args.func(args)
    except HilError as exc:
        print(f"hil: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("hil: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
