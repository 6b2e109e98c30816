"""Real-time pacing of the loop thread: scheduling, timer slack, the GC, signals.

What the executive holds around a run's loop: :func:`realtime_sched`
(SCHED_FIFO at the bench's ``realtime.priority``, a short interpreter switch
interval, a 1 ns timer slack, all restored after), :func:`gc_paused` (no
collection inside the loop) and :class:`Signals` (SIGINT/SIGTERM/SIGHUP become a flag
the loop polls). The sleep-then-spin constants are the executive's pacing of
step k to ``t0 + k*Ts``.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

from hil.log.recorder import INFO, WARNING, Recorder
from hil.loop.safety import StopReason

#: real time: with more than this to a deadline, sleep (a blocking sleep also keeps a
#: SCHED_FIFO thread under the kernel's RT throttling, 95 % of each second) ...
SLEEP_MIN_NS = 25_000
#: ... for the time left minus this (a sleep overshoots by ~25 us on this VM), then spin
SLEEP_MARGIN_NS = 22_000
#: real time: the interpreter's thread switch interval during the loop, s (default 5 ms:
#: the recorder's writer thread could otherwise hold the GIL for 5 ms)
SWITCH_INTERVAL_S = 2e-5
#: real time: the loop thread's timer slack, ns (the kernel's default is 50 us)
TIMER_SLACK_NS = 1
#: real time: the first deadline is this long after the loop is ready
LEAD_NS = 2_000_000

_PR_SET_TIMERSLACK, _PR_GET_TIMERSLACK = 29, 30


def timer_slack(ns: int | None) -> int | None:
    """Set the calling thread's timer slack (Linux ``prctl``; None: read only); returns the
    old value, or None where there is no ``prctl``."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        old = int(libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0))
        if old < 0:
            return None
        if ns is not None:
            libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0)
    except (OSError, AttributeError):
        return None
    return old


@contextlib.contextmanager
def realtime_sched(priority: int, rec: Recorder) -> Iterator[None]:
    """SCHED_FIFO at ``priority`` for the calling thread (if > 0 and allowed), a short
    thread switch interval and a timer slack of 1 ns; all restored on exit.

    Without the slack, a normal thread's short sleep ends up to 50 us late (the kernel's
    default slack): 44 % overruns at 20 kHz under normal scheduling, 2 % with it."""
    old_switch = sys.getswitchinterval()
    old_slack = timer_slack(TIMER_SLACK_NS)
    old: tuple[int, os.sched_param] | None = None
    if priority > 0:
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            rec.event(INFO, f"real time: loop thread SCHED_FIFO priority {priority}")
        except (OSError, AttributeError) as exc:
            old = None
            rec.event(WARNING, f"real time: SCHED_FIFO priority {priority} refused ({exc});"
                               " running at normal priority")
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    try:
        yield
    finally:
        sys.setswitchinterval(old_switch)
        if old_slack is not None:
            timer_slack(old_slack)
        if old is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, old[0], old[1])


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """The garbage collector collected, frozen and disabled for the block; restored after."""
    was = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was:
            gc.enable()


class Signals:
    """SIGINT/SIGTERM/SIGHUP -> a flag the loop polls (only where handlers can be set)."""

    def __init__(self) -> None:
        self.got: list[StopReason] = []
        self._old: dict[int, Any] = {}

    def __enter__(self) -> Signals:
        if threading.current_thread() is threading.main_thread():
            for sig, reason in ((signal.SIGINT, StopReason.INTERRUPTED),
                                (signal.SIGTERM, StopReason.TERMINATED),
                                (signal.SIGHUP, StopReason.HANGUP)):
                self._old[sig] = signal.signal(sig, self._handler(reason))
        return self

    def _handler(self, reason: StopReason) -> Callable[[int, Any], None]:
        def h(signum: int, frame: Any) -> None:
            self.got.append(reason)
        return h

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
