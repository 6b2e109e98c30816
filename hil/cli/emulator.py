"""``hil emulator --bench FILE``: the stage emulator as a CAN node in a process of its own."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def _run(args: argparse.Namespace) -> int:
    from hil.loop.boxes import serve_bench

    return serve_bench(Path(args.bench))


def register(sub: Any) -> None:
    """Add ``hil emulator``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "emulator",
        help="run the stage emulator as a CAN node (udp_multicast or socketcan)",
        description="Run the bench's stage emulator as a CAN node of its own, on the bench's "
        "bus (udp_multicast or socketcan), until SIGINT or SIGTERM. Prints one line "
        "'emulator-ready ...' once it is on the bus.",
    )
    p.add_argument("--bench", required=True, metavar="FILE", help="bench file (box: + emulator:)")
    p.set_defaults(func=_run, streams=True)   # no --json envelope: it prints as it serves
