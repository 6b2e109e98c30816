"""CANopen SDO expedited transfers (CiA 301 7.2.4): the frames both ends build and read.

A request to node ``N`` goes on 0x600+N, the answer on 0x580+N; both are 8
bytes: command specifier, index (u16), sub-index (u8), 4 data bytes. Only
expedited transfers (values of up to 4 bytes) are used here: every object the
box protocol needs fits (:mod:`drivers.objects`). The emulator's server is
:mod:`drivers.emulator.sdo`; the CAN driver reads objects with
:func:`upload_request` / :func:`parse_upload`.
"""

from __future__ import annotations

from drivers.codec import SDO
from drivers.errors import BoxError

#: client command specifiers (byte 0 of a request, top 3 bits)
CCS_DOWNLOAD = 1
CCS_UPLOAD = 2
#: server: expedited upload response with the size indicated (n = 4 - bytes in bits 2-3)
SCS_UPLOAD = 2
ABORT = 0x80

#: CiA 301 abort codes
ABORT_COMMAND = 0x05040001        #: command specifier not valid or unknown
ABORT_READ_ONLY = 0x06010002      #: attempt to write a read-only object
ABORT_NO_OBJECT = 0x06020000      #: object does not exist in the object dictionary
ABORT_NO_SUB = 0x06090011         #: sub-index does not exist

ABORT_TEXT = {
    ABORT_COMMAND: "command specifier not valid",
    ABORT_READ_ONLY: "attempt to write a read-only object",
    ABORT_NO_OBJECT: "object does not exist",
    ABORT_NO_SUB: "sub-index does not exist",
}


class SdoAbort(BoxError):
    """The server aborted the transfer (its CiA 301 abort code in ``code``)."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


def upload_request(index: int, sub: int) -> bytes:
    """An initiate-upload request for ``index:sub``."""
    return SDO.pack(CCS_UPLOAD << 5, index, sub, 0)


def upload_response(index: int, sub: int, value: int, size: int) -> bytes:
    """An expedited upload response carrying ``size`` (1..4) bytes of ``value``."""
    return SDO.pack(SCS_UPLOAD << 5 | (4 - size) << 2 | 0x3, index, sub,
                    value & ((1 << (8 * size)) - 1))


def abort(index: int, sub: int, code: int) -> bytes:
    """An abort-transfer frame."""
    return SDO.pack(ABORT, index, sub, code)


def parse_upload(data: bytes | bytearray, index: int, sub: int, where: str) -> int | None:
    """The value of an expedited upload response to ``index:sub``; None if it answers
    another object. An abort is an :class:`SdoAbort`, anything else a :class:`BoxError`."""
    if len(data) != SDO.size:
        raise BoxError(f"{where}: SDO response of {len(data)} bytes, expected {SDO.size}")
    cmd, idx, s, value = SDO.unpack(data)
    if (idx, s) != (index, sub):
        return None
    if cmd == ABORT:
        text = ABORT_TEXT.get(value, "abort")
        raise SdoAbort(f"{where}: object {index:#06x}:{sub:02x}: SDO abort {value:#010x} "
                       f"({text})", value)
    if cmd >> 5 != SCS_UPLOAD or cmd & 0x3 != 0x3:
        raise BoxError(f"{where}: object {index:#06x}:{sub:02x}: SDO response command "
                       f"{cmd:#04x} is not an expedited upload with its size (0x43..0x4f)")
    size = 4 - (cmd >> 2 & 0x3)
    return value & ((1 << (8 * size)) - 1)
