"""The bench file's ``box:`` section, validated into a :class:`drivers.config.BoxConfig`.

The keys and their defaults are listed in :mod:`drivers.config`; every error
is a :class:`~hil.errors.BenchError` naming the bench file and the dotted key
(``box.can.bitrate_bps``).
"""

from __future__ import annotations

from typing import Any

import can

from drivers.config import (
    CYCLES,
    LINK_KINDS,
    SIMULATED_INTERFACES,
    BoxConfig,
    CanConfig,
    CanFilter,
    Converter,
    LinkConfig,
    PhysicalLink,
)
from hil.errors import BenchError
from hil.loop.bench import Bench
from hil.yamlio import Section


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
