"""The ``box:`` section of a bench file, validated.

::

    box:
      backend: can                 # registry name (drivers.registry)
      cycle: compact               # canopen: COMMAND, SYNC, SAMPLE | compact: COMMAND=SYNC, SAMPLE
      node_id: 1                   # CANopen node id, 1..127
      sync_counter: false          # canopen cycle: send the CiA 301 SYNC counter byte
      can:                         # passed to can.Bus explicitly
        interface: virtual         # any python-can interface: socketcan, pcan, kvaser, vector,
                                   # virtual, udp_multicast, ...
        channel: hil-bench
        fd: false
        bitrate_bps: 1000000       # nominal bit rate (required for hardware interfaces)
        data_bitrate_bps: 5000000  # CAN FD data phase (fd: true)
        options: {}                # interface-specific keyword arguments of can.Bus
        filters: auto              # auto (this node's SAMPLE + HEARTBEAT) | none |
                                   # [{can_id: 0x181, can_mask: 0x7FF, extended: false}, ...]
      link:
        stands_for: ideal          # simulated buses only: ideal | {kind: classic|fd,
                                   #   bitrate_bps, data_bitrate_bps}
        delay_samples: 0           # whole samples of extra delay command -> sample
        max_bus_load: 0.9          # the budget's limit for "fits"
      timeout_s: 0.01              # wait for a sample
      heartbeat_timeout_s: 1.0     # no heartbeat for this long = box lost
      heartbeat_period_s: 0.1      # the box's producer heartbeat time
      dac: {min_v: 0.0, max_v: 10.0, bits: 16}
      adc: {min_v: 0.0, max_v: 10.0, bits: 16}

Every error names the bench file and the dotted key.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import can

from hil.bench import Bench
from hil.errors import BenchError
from hil.yamlio import Section

#: interfaces that have no wire: their timing is what ``link.stands_for`` says
SIMULATED_INTERFACES: frozenset[str] = frozenset({"virtual", "udp_multicast"})

CYCLES = ("canopen", "compact")
LINK_KINDS = ("classic", "fd")


@dataclass(frozen=True)
class CanFilter:
    """One acceptance filter, as python-can takes it."""

    can_id: int
    can_mask: int
    extended: bool = False

    def as_dict(self) -> dict[str, Any]:
        """The python-can filter mapping."""
        return {"can_id": self.can_id, "can_mask": self.can_mask, "extended": self.extended}


@dataclass(frozen=True)
class CanConfig:
    """How to open the python-can bus."""

    interface: str
    channel: str | int
    fd: bool
    bitrate_bps: int | None
    data_bitrate_bps: int | None
    options: dict[str, Any]
    filters: tuple[CanFilter, ...] | None   #: None = auto (the node's own frames)

    @property
    def simulated(self) -> bool:
        """True for buses without a wire (virtual, udp_multicast)."""
        return self.interface in SIMULATED_INTERFACES


@dataclass(frozen=True)
class PhysicalLink:
    """A CAN wire: frame format and bit rates."""

    kind: str                     #: classic | fd
    bitrate_bps: int
    data_bitrate_bps: int | None  #: fd only

    @property
    def fd(self) -> bool:
        """CAN FD frames with bit rate switching."""
        return self.kind == "fd"


@dataclass(frozen=True)
class LinkConfig:
    """What the link stands for and its extra delay."""

    stands_for: PhysicalLink | None   #: None = ideal (no bus time)
    delay_samples: int
    max_bus_load: float


@dataclass(frozen=True)
class Converter:
    """A DAC or ADC: range and resolution."""

    min_v: float
    max_v: float
    bits: int


@dataclass(frozen=True)
class BoxConfig:
    """A validated ``box:`` section."""

    backend: str
    cycle: str
    node_id: int
    sync_counter: bool
    can: CanConfig
    link: LinkConfig
    timeout_s: float
    heartbeat_timeout_s: float
    heartbeat_period_s: float
    dac: Converter
    adc: Converter
    source: str

    @property
    def wire(self) -> PhysicalLink | None:
        """The physical link whose timing applies (None = ideal)."""
        if self.can.simulated:
            return self.link.stands_for
        assert self.can.bitrate_bps is not None
        kind = "fd" if self.can.fd else "classic"
        return PhysicalLink(kind, self.can.bitrate_bps, self.can.data_bitrate_bps)

    def bus_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``can.Bus`` (explicit; ``options`` added last)."""
        c = self.can
        kw: dict[str, Any] = {"interface": c.interface, "channel": c.channel}
        if c.interface != "virtual":
            kw["fd"] = c.fd
        if not c.simulated:
            kw["bitrate"] = c.bitrate_bps
            if c.fd:
                kw["data_bitrate"] = c.data_bitrate_bps
        kw.update(c.options)
        return kw


def _converter(sec: Section, name: str) -> Converter:
    s = sec.section(name, {})
    conv = Converter(
        min_v=s.number("min_v", 0.0),
        max_v=s.number("max_v", 10.0),
        bits=s.integer("bits", 16, lo=1),
    )
    if conv.bits > 16:
        raise s.fail("bits", "an integer in 1..16 (int16 on the wire)", conv.bits)
    if not conv.min_v < conv.max_v:
        raise s.fail("max_v", f"a value > min_v = {conv.min_v}", conv.max_v)
    s.check_unknown()
    return conv


def _bitrate(sec: Section, name: str, required: bool, why: str) -> int | None:
    if not sec.has(name):
        if required:
            raise sec.error(f"{sec.source}: missing key '{sec.key(name)}': expected {why}")
        sec.raw(name, None)
        return None
    v = sec.raw(name)
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
        raise sec.fail(name, "a bit rate in bit/s, an integer > 0", v)
    return v


def _filters(sec: Section) -> tuple[CanFilter, ...] | None:
    v = sec.raw("filters", "auto")
    if v == "auto":
        return None
    if v == "none":
        return ()
    if not isinstance(v, list):
        raise sec.fail("filters", "auto, none or a list of {can_id, can_mask, extended}", v)
    out = []
    for i, item in enumerate(v):
        f = Section(item, sec.source, sec.key(f"filters[{i}]"), BenchError)
        can_id = f.integer("can_id", lo=0)
        extended = f.boolean("extended", False)
        top = 0x1FFFFFFF if extended else 0x7FF
        if can_id > top:
            raise f.fail("can_id", f"an identifier <= {top:#x}", can_id)
        out.append(CanFilter(can_id, f.integer("can_mask", top, lo=0), extended))
        f.check_unknown()
    return tuple(out)


def _can(sec: Section) -> CanConfig:
    s = sec.section("can")
    valid = sorted(can.interfaces.VALID_INTERFACES)
    interface = s.string("interface", choices=valid)
    channel = s.raw("channel", expected="the interface's channel (a name or number)")
    if isinstance(channel, bool) or not isinstance(channel, str | int):
        raise s.fail("channel", "a channel name or number", channel)
    fd = s.boolean("fd", False)
    simulated = interface in SIMULATED_INTERFACES
    bitrate = _bitrate(s, "bitrate_bps", not simulated,
                       f"the nominal bit rate of the {interface} interface, bit/s")
    data_bitrate = _bitrate(s, "data_bitrate_bps", fd and not simulated,
                            "the CAN FD data-phase bit rate, bit/s (can.fd is true)")
    options = s.raw("options", {})
    if options is None:
        options = {}
    if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
        raise s.fail("options", "a mapping of can.Bus keyword arguments", options)
    taken = {"interface", "channel", "fd", "bitrate", "data_bitrate", "can_filters"}
    for k in options:
        if k in taken:
            raise s.fail(f"options.{k}", f"no key set elsewhere in '{s.path}' ({sorted(taken)})",
                         options[k])
    filters = _filters(s)
    s.check_unknown()
    return CanConfig(interface, channel, fd, bitrate, data_bitrate, dict(options), filters)


def _link(sec: Section, can_cfg: CanConfig) -> LinkConfig:
    s = sec.section("link", {})
    raw = s.raw("stands_for", "ideal")
    stands: PhysicalLink | None = None
    if raw == "ideal":
        stands = None
    elif isinstance(raw, dict):
        p = Section(raw, s.source, s.key("stands_for"), BenchError)
        kind = p.string("kind", choices=LINK_KINDS)
        rate = _bitrate(p, "bitrate_bps", True, "the nominal bit rate, bit/s")
        data = _bitrate(p, "data_bitrate_bps", kind == "fd", "the CAN FD data-phase bit rate")
        p.check_unknown()
        assert rate is not None
        stands = PhysicalLink(kind, rate, data if kind == "fd" else None)
    else:
        raise s.fail("stands_for", "ideal or {kind: classic|fd, bitrate_bps, data_bitrate_bps}",
                     raw)
    if stands is not None and stands.fd != can_cfg.fd:
        raise s.fail("stands_for", f"kind: {'fd' if can_cfg.fd else 'classic'} (box.can.fd is "
                     f"{str(can_cfg.fd).lower()})", raw)
    if stands is not None and not can_cfg.simulated:
        raise s.fail("stands_for", f"no key: a {can_cfg.interface} bus is a real wire, its "
                     "bit rates are box.can.bitrate_bps / data_bitrate_bps", raw)
    cfg = LinkConfig(
        stands_for=stands,
        delay_samples=s.integer("delay_samples", 0, lo=0),
        max_bus_load=s.number("max_bus_load", 0.9, positive=True, hi=1.0),
    )
    s.check_unknown()
    return cfg


def box_config_from_mapping(data: Any, source: str) -> BoxConfig:
    """Validate a ``box:`` mapping read from ``source``."""
    sec = Section(data, source, "box", BenchError)
    backend = sec.string("backend", "can")
    cycle = sec.string("cycle", "compact", choices=CYCLES)
    node_id = sec.integer("node_id", 1, lo=1)
    if node_id > 127:
        raise sec.fail("node_id", "a CANopen node id in 1..127", node_id)
    sync_counter = sec.boolean("sync_counter", False)
    can_cfg = _can(sec)
    link = _link(sec, can_cfg)
    timeout_s = sec.number("timeout_s", 0.01, positive=True, hi=60.0)
    hb_timeout = sec.number("heartbeat_timeout_s", 1.0, positive=True, hi=600.0)
    hb_period = sec.number("heartbeat_period_s", 0.1, positive=True)
    if hb_period >= hb_timeout:
        raise sec.fail("heartbeat_period_s", f"a value < heartbeat_timeout_s = {hb_timeout}",
                       hb_period)
    dac = _converter(sec, "dac")
    adc = _converter(sec, "adc")
    sec.check_unknown()
    return BoxConfig(backend, cycle, node_id, sync_counter, can_cfg, link, timeout_s, hb_timeout,
                     hb_period, dac, adc, source)


def box_config(bench: Bench) -> BoxConfig:
    """The validated ``box:`` section of ``bench``."""
    return box_config_from_mapping(bench.box, bench.source)
