"""Every frame a driver sends or receives, handed to a sink (the run log's ``/can`` channel).

:class:`TappedBus` wraps an open python-can bus: ``send`` and ``recv`` go to
the bus as before and, for each frame, call ``sink(t_ns, can_id, flags, data)``
with the frame's time stamp (the interface's receive time; the send time for a
frame the driver sent), its identifier, :class:`FrameFlags` and its data bytes.
The driver wraps its bus only when a sink is set (``CanBox.frame_sink``), so a
run that records no frames pays nothing for it.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable
from typing import Any

import can

#: ``sink(t_ns, can_id, flags, data)``
FrameSink = Callable[[int, int, int, bytes], None]


class FrameFlags(enum.IntFlag):
    """Flag bits of one recorded frame (the ``flags`` field of ``/can``)."""

    EXTENDED = 0x01       #: 29-bit identifier
    RX = 0x02             #: received by the host (sent by the box); else sent by the host
    FD = 0x04             #: CAN FD frame
    BRS = 0x08            #: CAN FD bit rate switch
    ESI = 0x10            #: CAN FD error state indicator
    ERROR = 0x20          #: error frame
    REMOTE = 0x40         #: remote frame


def frame_flags(msg: can.Message, rx: bool) -> int:
    """The :class:`FrameFlags` of ``msg``."""
    f = FrameFlags.RX if rx else FrameFlags(0)
    if msg.is_extended_id:
        f |= FrameFlags.EXTENDED
    if msg.is_fd:
        f |= FrameFlags.FD
    if msg.bitrate_switch:
        f |= FrameFlags.BRS
    if msg.error_state_indicator:
        f |= FrameFlags.ESI
    if msg.is_error_frame:
        f |= FrameFlags.ERROR
    if msg.is_remote_frame:
        f |= FrameFlags.REMOTE
    return int(f)


class TappedBus:
    """A python-can bus whose every sent and received frame also goes to ``sink``."""

    def __init__(self, bus: can.BusABC, sink: FrameSink) -> None:
        self.bus = bus
        self.sink = sink

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send, then record (with the send time)."""
        self.bus.send(msg, timeout)
        ts = msg.timestamp
        t_ns = round(ts * 1e9) if ts else time.time_ns()
        self.sink(t_ns, msg.arbitration_id, frame_flags(msg, False), bytes(msg.data))

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Receive, and record what came (with the interface's time stamp)."""
        msg = self.bus.recv(timeout)
        if msg is not None:
            ts = msg.timestamp
            t_ns = round(ts * 1e9) if ts else time.time_ns()
            self.sink(t_ns, msg.arbitration_id, frame_flags(msg, True), bytes(msg.data))
        return msg

    def shutdown(self) -> None:
        """Shut the bus down."""
        self.bus.shutdown()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.bus, name)
