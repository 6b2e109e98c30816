"""A lockstep run that SIGKILLs itself inside cycle ``K`` (for the steps-lost checks).

``python tests/exec_kill.py OUT.mcap K [SECONDS]``: the default bench and the paper's
design, a hold of SECONDS (default 60); the box kills the process in its K-th cycle, i.e.
after steps 0 .. K-2 have run and been handed to the recorder. Steps lost = K - 1 minus
the ``/loop`` messages the file holds.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from exec_support import bench, paper_design

from hil.loop.boxes import open_box
from hil.loop.executive import run
from hil.loop.experiments import make


class KillingBox:
    """The bench's box, killing its own process in cycle ``at``."""

    def __init__(self, inner: Any, at: int) -> None:
        self.inner, self.at, self.k = inner, at, 0

    def __enter__(self) -> KillingBox:
        self.inner.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.inner.__exit__(*exc)

    def cycle(self, seq: int, volts: float, timeout_s: float) -> Any:
        self.k += 1
        if self.k == self.at:
            os.kill(os.getpid(), signal.SIGKILL)
        return self.inner.cycle(seq, volts, timeout_s)

    def health(self) -> Any:
        return self.inner.health()


def main() -> None:
    out, at = Path(sys.argv[1]), int(sys.argv[2])
    seconds = float(sys.argv[3]) if len(sys.argv) > 3 else 60.0
    with tempfile.TemporaryDirectory() as td:
        b = bench(Path(td))
        run(b, paper_design(), make("hold", {"duration_s": seconds}), "pi+dpf", out=out,
            box=KillingBox(open_box(b), at))


if __name__ == "__main__":
    main()
