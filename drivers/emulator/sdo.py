"""The emulator's SDO server: expedited uploads of its object dictionary, so that any CANopen
master (the ``canopen`` package, a CAN tool) can identify the box and read its PDO mapping.

The objects are :func:`drivers.objects.box_objects` of the bench's ``box:``
section; every object is read-only (a download is aborted with 0x06010002).
The node (:mod:`drivers.emulator.node`) hands each frame on 0x600+N to
:meth:`SdoServer.answer` and sends what it returns on 0x580+N, in the
pre-operational and operational states (CiA 301: not when stopped).
"""

from __future__ import annotations

from drivers import sdo
from drivers.codec import SDO
from drivers.objects import Objects


class SdoServer:
    """Answers SDO requests from ``objects`` ((index, sub) -> (value, size)); mutable, so
    a test can give the box another mapping."""

    def __init__(self, objects: Objects) -> None:
        self.objects = dict(objects)
        self.requests = 0

    def answer(self, data: bytes | bytearray) -> bytes | None:
        """The response to one request frame (None for a frame that is not one)."""
        if len(data) != SDO.size:
            return None
        self.requests += 1
        cmd, index, sub, _ = SDO.unpack(data)
        ccs = cmd >> 5
        if ccs == sdo.CCS_DOWNLOAD:
            code = sdo.ABORT_READ_ONLY if self._exists(index, sub) else self._missing(index)
            return sdo.abort(index, sub, code)
        if ccs != sdo.CCS_UPLOAD:
            return sdo.abort(index, sub, sdo.ABORT_COMMAND)
        found = self.objects.get((index, sub))
        if found is None:
            return sdo.abort(index, sub, self._missing(index))
        value, size = found
        return sdo.upload_response(index, sub, value, size)

    def _exists(self, index: int, sub: int) -> bool:
        return (index, sub) in self.objects

    def _missing(self, index: int) -> int:
        if any(i == index for i, _ in self.objects):
            return sdo.ABORT_NO_SUB
        return sdo.ABORT_NO_OBJECT
