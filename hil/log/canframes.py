"""The ``/can`` channel: every CAN frame of a run (bench key ``record.can_frames: true``).

One fixed ROS 2 CDR layout (``hil_msgs/msg/CanFrame``, ros2msg schema) that
Foxglove decodes, plots and shows in its raw-message panel, written by
:meth:`hil.log.recorder.Recorder.can_frame` and read back by
:func:`read_can_frames` (``hil export --can`` turns it into .asc/.blf/.log).
The flag bits are those of :class:`drivers.tap.FrameFlags` (the driver that
sees the frames sets them; this package does not import the drivers).

Time stamps: ``t_ns`` and the message's log time are the frame's time on the
bus (wall clock, Unix ns): in real time they fall between the ``/loop`` steps
they belong to; a lockstep run's ``/loop`` times are its simulated times
``start + k*Ts``, so there the frames keep their own (faster or slower) clock.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from hil.errors import LogError
from hil.log.messages import read_records

CAN_TOPIC = "/can"
CAN_SCHEMA_NAME = "hil_msgs/msg/CanFrame"
#: bytes of data a record holds (CAN FD's largest frame)
CAN_DATA_MAX = 64
CAN_SCHEMA_TEXT = (
    "int64 t_ns  # time stamp of the frame on the bus, Unix ns\n"
    "uint32 id  # arbitration id (11 bit, or 29 bit with flag 0x01)\n"
    "uint32 flags  # 0x01 extended id, 0x02 received by the host (sent by the box; "
    "else sent by the host), 0x04 CAN FD, 0x08 bit rate switch, 0x10 error state "
    "indicator, 0x20 error frame, 0x40 remote frame\n"
    "uint32 dlc  # data length, bytes (0..64)\n"
    f"uint8[{CAN_DATA_MAX}] data  # the first dlc bytes are the frame's data\n"
)
_CDR = b"\x00\x01\x00\x00"
CAN_STRUCT = struct.Struct(f"<4sqIII{CAN_DATA_MAX}s")
CAN_DTYPE = np.dtype([("_hdr", "V4"), ("t_ns", "<i8"), ("id", "<u4"), ("flags", "<u4"),
                      ("dlc", "<u4"), ("data", "u1", (CAN_DATA_MAX,))])
assert CAN_DTYPE.itemsize == CAN_STRUCT.size


def pack_can(t_ns: int, can_id: int, flags: int, data: bytes) -> bytes:
    """One ``/can`` payload."""
    return CAN_STRUCT.pack(_CDR, t_ns, can_id, flags, len(data), data)


def read_can_frames(path: str | Path) -> np.ndarray:
    """Every ``/can`` record of a log, in file order (a killed run's complete chunks too).

    A log without the channel, or one whose ``/can`` schema is not this one, is a
    :class:`~hil.errors.LogError` naming the file.
    """
    p = Path(path)
    payloads: list[bytes] = []
    try:
        for schema, _, msg in read_records(p, CAN_TOPIC):
            if schema is None or schema.name != CAN_SCHEMA_NAME or \
                    schema.data.decode("utf-8", "replace") != CAN_SCHEMA_TEXT:
                raise LogError(f"{p}: channel {CAN_TOPIC}: expected schema "
                               f"{CAN_SCHEMA_NAME} as hil.log.canframes writes it")
            if len(msg.data) != CAN_STRUCT.size:
                raise LogError(f"{p}: a {CAN_TOPIC} message of {len(msg.data)} bytes, "
                               f"expected {CAN_STRUCT.size}")
            payloads.append(msg.data)
    except FileNotFoundError:
        raise LogError(f"{p}: no such log file") from None
    except OSError as exc:
        raise LogError(f"{p}: cannot read ({exc.strerror})") from None
    if not payloads:
        raise LogError(f"{p}: no {CAN_TOPIC} messages (record the run with bench key "
                       "record.can_frames: true)")
    rows = np.frombuffer(b"".join(payloads), dtype=CAN_DTYPE)
    if np.any(rows["dlc"] > CAN_DATA_MAX):
        raise LogError(f"{p}: a {CAN_TOPIC} record with dlc > {CAN_DATA_MAX}")
    return rows
