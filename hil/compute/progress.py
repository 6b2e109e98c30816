"""A progress bar on stderr for long jobs.

On a terminal the bar redraws in place (``\\r``) at most ten times a second; into a
file or a pipe (only with ``enabled=True``, e.g. ``--progress``) it writes one plain
line at every tenth of the job, never a ``\\r``. The percentage is rounded down, so
100 % means every item is done: a job that stops (an error, Ctrl-C) ends with a
``stopped at`` line that says how far it got.
"""

from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import TextIO


class Progress:
    """Counts finished items of a job and shows it (a context manager).

    Parameters
    ----------
    total : int
        Items of the whole job.
    label : str
        What the job is, first on the line.
    enabled : bool or None
        Show it; ``None`` = only when ``stream`` is a terminal.
    done : int
        Items already done before this run (a resumed job).
    stream : file, optional
        Where to write (default ``sys.stderr``).
    """

    def __init__(self, total: int, label: str, enabled: bool | None = None, done: int = 0,
                 stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = self.tty if enabled is None else enabled
        self.total = max(int(total), 0)
        self.done = int(done)
        self.label = label
        self._t0 = time.perf_counter()
        self._last_draw = 0.0
        self._last_tenth = self._tenth()

    def percent(self) -> int:
        """Whole percent done, rounded down (100 only when every item is done)."""
        if self.total == 0:
            return 100
        return min(100, (100 * self.done) // self.total)

    def _tenth(self) -> int:
        return self.percent() // 10

    def _line(self) -> str:
        el = time.perf_counter() - self._t0
        return f"{self.label}: {self.done}/{self.total} ({self.percent()} %) {el:.1f} s"

    def advance(self, n: int = 1) -> None:
        """``n`` more items done."""
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            if now - self._last_draw >= 0.1 or self.done >= self.total:
                width = 30
                fill = width * self.percent() // 100
                bar = "#" * fill + "." * (width - fill)
                self.stream.write(f"\r[{bar}] {self._line()}")
                self.stream.flush()
                self._last_draw = now
        else:
            tenth = self._tenth()
            if tenth > self._last_tenth:
                self._last_tenth = tenth
                self.stream.write(self._line() + "\n")
                self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if not self.enabled:
            return
        end = "\n" if self.tty else ""
        if exc_type is not None or self.done < self.total:
            self.stream.write(f"{end}{self.label}: stopped at {self.done}/{self.total} "
                              f"({self.percent()} %)\n")
        elif self.tty:
            self.stream.write("\n")
        self.stream.flush()
