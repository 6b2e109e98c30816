"""The emulator node as a process of its own (``hil emulator --bench FILE``).

The node needs a bus between processes: ``udp_multicast`` (no kernel support
needed) or ``socketcan`` (``vcan0`` or a real interface). It prints one line
starting with :data:`READY` on stdout once it is on the bus, then serves until
SIGINT or SIGTERM.

:class:`EmulatorProcess` starts that command as a child process and stops it
again; :func:`drivers.canbox.from_bench` uses it for ``emulator.run: process``
so that a bench file alone brings up its emulator.
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType, TracebackType

from drivers.config import BoxConfig, box_config
from drivers.emulator.node import node_for_bench
from hil.bench import Bench, load_bench
from hil.errors import BoxError, LinkError

#: first word of the line the emulator prints when it is on the bus
READY = "emulator-ready"

#: the ``hil`` console script's entry, for ``python -c`` (works without the script on PATH)
_HIL_MAIN = "import sys; from hil.cli import main; sys.exit(main())"

#: how long a child emulator may take to start (imports, plant discretisation), s
START_TIMEOUT_S = 60.0


def check_process_bus(cfg: BoxConfig) -> None:
    """A process emulator needs a bus other processes can reach."""
    if cfg.can.interface == "virtual":
        raise LinkError(
            f"{cfg.source}: key 'box.can.interface': expected a bus between processes "
            "(udp_multicast or socketcan) for the emulator as a process, got 'virtual' "
            "(a virtual bus lives inside one process: use emulator.run: inprocess)"
        )


def run_emulator(bench: Bench, stop: threading.Event,
                 ready: Callable[[str], None] | None = None) -> dict[str, int]:
    """Serve the bench's emulator node until ``stop`` is set; returns its counters."""
    cfg = box_config(bench)
    check_process_bus(cfg)
    node = node_for_bench(bench, cfg)
    with node:
        if ready is not None:
            ready(f"{READY} node {cfg.node_id} on {cfg.can.interface}:{cfg.can.channel} "
                  f"cycle {cfg.cycle} pid {os.getpid()}")
        node.serve(stop)
        return {"cycles": node.cycles, "bad": node.bad}


def main_loop(bench_path: Path) -> int:
    """``hil emulator``: load the bench, serve, stop cleanly on SIGINT/SIGTERM."""
    bench = load_bench(bench_path)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        counts = run_emulator(bench, stop, lambda line: print(line, flush=True))
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    print(f"emulator stopped after {counts['cycles']} cycles ({counts['bad']} bad frames)",
          flush=True)
    return 0


class EmulatorProcess:
    """``hil emulator --bench FILE`` as a child process, for the life of a ``with`` block."""

    def __init__(self, bench_path: str | Path, start_timeout_s: float = START_TIMEOUT_S) -> None:
        self.bench_path = Path(bench_path)
        self.start_timeout_s = start_timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self.ready_line = ""

    def __enter__(self) -> EmulatorProcess:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def start(self) -> None:
        """Start the child and wait for its ready line."""
        cmd = [sys.executable, "-c", _HIL_MAIN, "emulator", "--bench", str(self.bench_path)]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        deadline = time.monotonic() + self.start_timeout_s
        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            while True:
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    break
                if sel.select(min(left, 0.5)):
                    line = self.proc.stdout.readline()
                    if line.startswith(READY):
                        self.ready_line = line.strip()
                        return
                    if not line:
                        break
        what = ("exited before it was ready" if self.proc.poll() is not None
                else f"was not ready within {self.start_timeout_s:g} s")
        err = self._stop_and_collect()
        raise BoxError(f"{self.bench_path}: the emulator process {what}: {err or 'no output'}")

    def _stop_and_collect(self) -> str:
        proc, self.proc = self.proc, None
        if proc is None:
            return ""
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        lines = [s for s in (err or "").strip().splitlines() if s]
        return lines[-1] if lines else ""

    def stop(self) -> None:
        """SIGTERM the child, wait for it (kill after 10 s). Idempotent."""
        self._stop_and_collect()
