"""The box's CANopen object dictionary: what a CiA 401 box with this protocol holds.

Shared by the two ends of the link: the emulator's SDO server
(:mod:`drivers.emulator.sdo`) answers from :func:`box_objects`, and the CAN
driver, with ``box.check_identity: true``, reads a box's objects at start
(:mod:`drivers.sdo`) and compares the PDO mapping with :func:`expected_pdo`,
the layout :mod:`drivers.codec` packs (``drivers/box.dbc``).

Objects (CiA 301 communication area, CiA 401 device profile):

========  ===  ====  ==========================================================
index     sub  size  value
========  ===  ====  ==========================================================
0x1000    0    4     device type: CiA 401 (0x0191), analog inputs and outputs
0x1001    0    1     error register (0)
0x1017    0    2     producer heartbeat time, ms (``box.heartbeat_period_s``)
0x1018    0-4  1/4   identity: vendor id, product code, revision, serial number
0x1400    0-2  1/4   RPDO1 communication: COB-ID 0x200+N, transmission type
0x1600    0-2  1/4   RPDO1 mapping: 0x6411:01 (16 bit), 0x2000:00 (16 bit)
0x1800    0-2  1/4   TPDO1 communication: COB-ID 0x180+N, transmission type
0x1A00    0-3  1/4   TPDO1 mapping: 0x6401:01, 0x2000:00, 0x2001:00 (16 bit each)
========  ===  ====  ==========================================================

0x6411:01 is CiA 401's "write analog output 16-bit" (the DAC code), 0x6401:01
"read analog input 16-bit" (the ADC code); 0x2000 (manufacturer area) is the
sequence number of the command in force and 0x2001 the status bits.
Transmission types: ``canopen`` cycle 1 (synchronous, every SYNC) both ways;
``compact`` cycle 255 (RPDO acts on arrival) and 254 (TPDO sent on that event).
"""

from __future__ import annotations

from drivers.codec import COMMAND_BASE, SAMPLE_BASE
from drivers.config import BoxConfig

#: CiA 401 device profile; bits 16-19 of the additional information: analog in (18), out (19)
DEVICE_TYPE = 0x0191 | (1 << 18) | (1 << 19)   # 0x000C0191
#: the emulator's identity (no CiA vendor id: it is not a product)
VENDOR_ID = 0x00000000
PRODUCT_CODE = 0x48494C31        # "HIL1"
REVISION = 0x00010000            # protocol 1.0 (drivers/box.dbc VERSION)
SERIAL = 1

#: manufacturer objects mapped into the PDOs
SEQUENCE_OBJECT = 0x2000
STATUS_OBJECT = 0x2001

#: (index, sub) -> (value, size in bytes)
Objects = dict[tuple[int, int], tuple[int, int]]

NAMES: dict[int, str] = {
    0x1000: "device type", 0x1001: "error register", 0x1017: "producer heartbeat time",
    0x1018: "identity", 0x1400: "RPDO1 communication parameter", 0x1600: "RPDO1 mapping",
    0x1800: "TPDO1 communication parameter", 0x1A00: "TPDO1 mapping",
}


def mapping_entry(index: int, sub: int, bits: int) -> int:
    """A PDO mapping entry (CiA 301): index << 16 | sub << 8 | length in bits."""
    return index << 16 | sub << 8 | bits


def transmission_types(cycle: str) -> tuple[int, int]:
    """(RPDO1, TPDO1) transmission types of a cycle (see the module docstring)."""
    return (1, 1) if cycle == "canopen" else (255, 254)


def expected_pdo(cfg: BoxConfig) -> Objects:
    """The PDO communication and mapping objects a box must hold for this protocol."""
    n = cfg.node_id
    rx_type, tx_type = transmission_types(cfg.cycle)
    rx = (mapping_entry(0x6411, 1, 16), mapping_entry(SEQUENCE_OBJECT, 0, 16))
    tx = (mapping_entry(0x6401, 1, 16), mapping_entry(SEQUENCE_OBJECT, 0, 16),
          mapping_entry(STATUS_OBJECT, 0, 16))
    out: Objects = {
        (0x1400, 0): (2, 1), (0x1400, 1): (COMMAND_BASE + n, 4), (0x1400, 2): (rx_type, 1),
        (0x1800, 0): (2, 1), (0x1800, 1): (SAMPLE_BASE + n, 4), (0x1800, 2): (tx_type, 1),
        (0x1600, 0): (len(rx), 1), (0x1A00, 0): (len(tx), 1),
    }
    for i, e in enumerate(rx, 1):
        out[(0x1600, i)] = (e, 4)
    for i, e in enumerate(tx, 1):
        out[(0x1A00, i)] = (e, 4)
    return out


def box_objects(cfg: BoxConfig) -> Objects:
    """Every object the emulated box answers (the PDO objects of :func:`expected_pdo`)."""
    objs: Objects = {
        (0x1000, 0): (DEVICE_TYPE, 4),
        (0x1001, 0): (0, 1),
        (0x1017, 0): (round(cfg.heartbeat_period_s * 1000), 2),
        (0x1018, 0): (4, 1), (0x1018, 1): (VENDOR_ID, 4), (0x1018, 2): (PRODUCT_CODE, 4),
        (0x1018, 3): (REVISION, 4), (0x1018, 4): (SERIAL, 4),
    }
    objs.update(expected_pdo(cfg))
    return objs


def name(index: int, sub: int) -> str:
    """``0x1A00:01 (TPDO1 mapping)``: an object as messages name it."""
    what = NAMES.get(index, "")
    return f"{index:#06x}:{sub:02x}" + (f" ({what})" if what else "")
