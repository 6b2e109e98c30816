"""A faster python-can ``virtual`` bus for the in-process lockstep loop.

:class:`FastVirtualBus` is a :class:`can.interfaces.virtual.VirtualBus` (so a
real python-can ``Bus``, on python-can's own channel registry): it joins the
same channels as every other ``virtual`` bus in the process and talks to
them, but between two fast buses it skips the per-receiver ``deepcopy`` of
the message and the lock of :class:`queue.Queue`. A received message is
shared by the fast receivers; python-can code does not modify received
messages, and neither do the drivers.

Receiving blocks on a condition variable only when the queue is empty, so
another thread (or a standard ``virtual`` bus) can still feed it.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from copy import deepcopy
from typing import Any

import can
from can.interfaces.virtual import VirtualBus, channels_lock


class FastQueue:
    """The part of :class:`queue.Queue` that ``VirtualBus`` uses, on a deque."""

    def __init__(self) -> None:
        self._items: deque[can.Message] = deque()
        self._cond = threading.Condition(threading.Lock())
        self._waiters = 0

    def put(self, item: can.Message, block: bool = True, timeout: float | None = None) -> None:
        """Append (never full)."""
        self._items.append(item)
        if self._waiters:
            with self._cond:
                self._cond.notify()

    def put_nowait(self, item: can.Message) -> None:
        """Append."""
        self.put(item)

    def get(self, block: bool = True, timeout: float | None = None) -> can.Message:
        """Pop the oldest message; wait up to ``timeout`` when empty."""
        try:
            return self._items.popleft()
        except IndexError:
            if not block or (timeout is not None and timeout <= 0):
                raise queue.Empty from None
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            self._waiters += 1
            try:
                while not self._items:
                    if deadline is None:
                        self._cond.wait()
                    else:
                        left = deadline - time.monotonic()
                        if left <= 0:
                            raise queue.Empty
                        self._cond.wait(left)
                return self._items.popleft()
            finally:
                self._waiters -= 1

    def get_nowait(self) -> can.Message:
        """Pop without waiting."""
        return self.get(block=False)

    def qsize(self) -> int:
        """Messages waiting."""
        return len(self._items)

    def empty(self) -> bool:
        """No message waiting."""
        return not self._items


class FastVirtualBus(VirtualBus):
    """python-can's virtual bus without per-message deep copies between fast buses."""

    def __init__(self, channel: Any = "channel-0", **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        fast = FastQueue()
        with channels_lock:
            self.channel.remove(self.queue)
            self.queue = fast  # type: ignore[assignment]
            self.channel.append(fast)  # type: ignore[arg-type]

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver ``msg`` to every other bus on the channel."""
        self._check_if_open()
        if not self.preserve_timestamps:
            msg.timestamp = time.time()
        msg.channel = self.channel_id
        msg.is_rx = True
        own = self.queue
        for q in self.channel:
            if q is own and not self.receive_own_messages:
                continue
            if type(q) is FastQueue:
                q.put(msg)
            else:
                q.put(deepcopy(msg), block=True, timeout=timeout)

    def recv_nowait(self) -> can.Message | None:
        """The next message if one is waiting, else None (no filtering, no waiting).

        The lockstep hot path: the emulator is stepped in this thread, so after
        stepping it there is nothing to wait for.
        """
        try:
            return self.queue.get(False)
        except queue.Empty:
            return None
