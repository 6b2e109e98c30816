"""The emulator answers a generic CANopen master: the ``canopen`` package's RemoteNode reads
its identity, heartbeat time and PDO mapping by SDO over the virtual bus (Must 5 of issue 15);
the CAN driver checks the mapping at start when the bench asks."""

from __future__ import annotations

import struct
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import canopen
import pytest
from exec_support import bench

from drivers import objects
from drivers.canbox import CanBox
from drivers.emulator.node import EmulatorNode
from drivers.errors import BoxError
from hil.loop.bench import Bench
from hil.loop.boxconfig import box_config
from hil.loop.boxes import node_for_bench, open_box


@contextmanager
def served(node: EmulatorNode) -> Iterator[EmulatorNode]:
    """The node on its bus, served by a thread of its own (as ``hil emulator`` does)."""
    stop = threading.Event()
    with node:
        t = threading.Thread(target=node.serve, args=(stop,), daemon=True)
        t.start()
        try:
            yield node
        finally:
            stop.set()
            t.join(5)


@contextmanager
def master(channel: str) -> Iterator[canopen.Network]:
    net = canopen.Network()
    net.connect(interface="virtual", channel=channel)
    try:
        yield net
    finally:
        net.disconnect()


def can_box(b: Bench) -> tuple[CanBox, EmulatorNode]:
    """The bench's CAN box and its in-process emulator node."""
    box = open_box(b)
    assert isinstance(box, CanBox) and isinstance(box.peer, EmulatorNode)
    return box, box.peer


def u(data: bytes) -> int:
    return int.from_bytes(data, "little")


@pytest.mark.parametrize("cycle", ["canopen", "compact"])
def test_remote_node_reads_identity_and_pdo_mapping(tmp_path: Path, cycle: str) -> None:
    ch = f"sdo-{cycle}"
    b = bench(tmp_path, box={"cycle": cycle, "node_id": 5, "heartbeat_period_s": 0.05,
                             "can": {"channel": ch}})
    with served(node_for_bench(b, box_config(b))), master(ch) as net:
        rn = net.add_node(canopen.RemoteNode(5, canopen.ObjectDictionary()))
        up = rn.sdo.upload
        dev = u(up(0x1000, 0))
        assert dev & 0xFFFF == 401                       # CiA 401 generic I/O
        assert dev >> 16 & 0b1100 == 0b1100              # analog inputs and outputs
        assert u(up(0x1017, 0)) == 50                    # heartbeat_period_s 0.05 -> 50 ms
        assert len(up(0x1017, 0)) == 2
        assert u(up(0x1018, 0)) == 4
        ident = [u(up(0x1018, s)) for s in (1, 2, 3, 4)]
        assert ident == [objects.VENDOR_ID, objects.PRODUCT_CODE, objects.REVISION,
                         objects.SERIAL]
        # communication parameters: the COB-IDs of node 5 and the cycle's transmission type
        assert u(up(0x1400, 1)) == 0x205
        assert u(up(0x1800, 1)) == 0x185
        sync = cycle == "canopen"
        assert u(up(0x1400, 2)) == (1 if sync else 255)
        assert u(up(0x1800, 2)) == (1 if sync else 254)
        # the mapping is the layout drivers/codec.py packs: int16 code, u16 seq (+ u16 status)
        rx = [u(up(0x1600, s)) for s in range(1, u(up(0x1600, 0)) + 1)]
        tx = [u(up(0x1A00, s)) for s in range(1, u(up(0x1A00, 0)) + 1)]
        assert rx == [0x64110110, 0x20000010]
        assert tx == [0x64010110, 0x20000010, 0x20010010]
        assert sum(e & 0xFF for e in rx) == 8 * struct.calcsize("<hH")
        assert sum(e & 0xFF for e in tx) == 8 * struct.calcsize("<hHH")
        # what it does not have, and writes, are refused with the CiA 301 abort codes
        with pytest.raises(canopen.SdoAbortedError) as err:
            up(0x1008, 0)
        assert err.value.code == 0x06020000
        with pytest.raises(canopen.SdoAbortedError) as err:
            up(0x1A00, 9)
        assert err.value.code == 0x06090011
        with pytest.raises(canopen.SdoAbortedError) as err:
            rn.sdo.download(0x1017, 0, b"\x00\x00")
        assert err.value.code == 0x06010002


def test_driver_checks_the_mapping_and_names_the_object_that_differs(tmp_path: Path) -> None:
    b = bench(tmp_path, box={"check_identity": True, "can": {"channel": "sdo-check"}})
    box, _ = can_box(b)
    with box:                                            # the emulator's mapping is the codec's
        assert box.identity["product_code"] == objects.PRODUCT_CODE
    box2, node = can_box(b)
    node.sdo.objects[(0x1A00, 2)] = (0x20000008, 4)      # an 8-bit sequence number
    with pytest.raises(BoxError, match=r"0x1a00:02 \(TPDO1 mapping\): expected 0x20000010, "
                                       r"got 0x20000008"):
        box2.__enter__()
    # off by default: the same box opens without reading anything
    b3 = bench(tmp_path, "plain", box={"can": {"channel": "sdo-check"}})
    box3, node3 = can_box(b3)
    node3.sdo.objects[(0x1A00, 2)] = (0x20000008, 4)
    with box3:
        assert node3.sdo.requests == 0


def test_driver_refuses_a_box_whose_heartbeat_is_slower_than_its_timeout(tmp_path: Path) -> None:
    b = bench(tmp_path, box={"check_identity": True, "can": {"channel": "sdo-hb"}})
    box, node = can_box(b)
    node.sdo.objects[(0x1017, 0)] = (1500, 2)
    with pytest.raises(BoxError, match=r"0x1017:00 .*1500 ms.*heartbeat_timeout_s = 1.0 s"):
        box.__enter__()
