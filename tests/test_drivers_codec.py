"""The precompiled struct codec agrees with cantools reading drivers/box.dbc, on random frames."""

from __future__ import annotations

from typing import Any

import cantools
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers import codec
from drivers.errors import BoxError
from hil.loop.boxconfig import box_config_from_mapping

DB: Any = cantools.database.load_file(str(codec.DBC_PATH))
NODE = 1

int16 = st.integers(-32768, 32767)
uint16 = st.integers(0, 0xFFFF)

STATUS_SIGNALS = {
    "DacClipped": codec.Status.DAC_CLIPPED,
    "AdcClipped": codec.Status.ADC_CLIPPED,
    "AmpSaturated": codec.Status.AMP_SATURATED,
    "AmpSlewLimited": codec.Status.AMP_SLEW_LIMITED,
    "SensorFrozen": codec.Status.SENSOR_FROZEN,
    "StaleCommand": codec.Status.STALE_COMMAND,
    "NotOperational": codec.Status.NOT_OPERATIONAL,
}


def test_dbc_ids_and_lengths_are_the_codecs() -> None:
    ids = codec.cob_ids(NODE)
    by_name = {m.name: m for m in DB.messages}
    assert by_name["COMMAND"].frame_id == ids.command == 0x201
    assert by_name["SAMPLE"].frame_id == ids.sample == 0x181
    assert by_name["HEARTBEAT"].frame_id == ids.heartbeat == 0x701
    assert by_name["SYNC"].frame_id == ids.sync == 0x080
    assert by_name["NMT"].frame_id == ids.nmt == 0x000
    assert by_name["COMMAND"].length == codec.COMMAND.size == codec.COMMAND_DLC
    assert by_name["SAMPLE"].length == codec.SAMPLE.size == codec.SAMPLE_DLC
    assert by_name["HEARTBEAT"].length == codec.HEARTBEAT_DLC
    assert by_name["SYNC"].length == codec.SYNC_DLC == 0
    assert by_name["SDO_REQUEST"].frame_id == ids.sdo_request == 0x601
    assert by_name["SDO_RESPONSE"].frame_id == ids.sdo_response == 0x581
    assert by_name["SDO_REQUEST"].length == by_name["SDO_RESPONSE"].length == codec.SDO.size
    assert codec.cob_ids(42).sample == 0x180 + 42


@given(int16, uint16)
def test_command_codec_vs_dbc(wire: int, seq: int) -> None:
    data = codec.encode_command(wire, seq)
    assert DB.decode_message("COMMAND", data, scaling=False) == {"DacCode": wire,
                                                                 "CommandSeq": seq}
    assert codec.decode_command(DB.encode_message("COMMAND",
                                                  {"DacCode": wire, "CommandSeq": seq},
                                                  scaling=False)) == (wire, seq)


@given(st.binary(min_size=6, max_size=6))
def test_sample_codec_vs_dbc_on_random_bytes(data: bytes) -> None:
    wire, seq, status = codec.decode_sample(data)
    d = DB.decode_message("SAMPLE", data, scaling=False)
    assert (d["AdcCode"], d["SampleSeq"]) == (wire, seq)
    for name, bit in STATUS_SIGNALS.items():
        assert d[name] == int(bool(status & bit)), name
    assert d["StatusReserved"] == (status >> 5) & 1
    assert d["StatusHigh"] == status >> 8
    assert codec.encode_sample(wire, seq, status) == data


@given(int16, uint16, uint16)
def test_sample_encode_vs_dbc(wire: int, seq: int, status: int) -> None:
    sig = {name: int(bool(status & bit)) for name, bit in STATUS_SIGNALS.items()}
    sig.update(AdcCode=wire, SampleSeq=seq, StatusReserved=(status >> 5) & 1,
               StatusHigh=status >> 8)
    assert DB.encode_message("SAMPLE", sig, scaling=False) == codec.encode_sample(wire, seq,
                                                                                  status)


@given(st.binary(min_size=4, max_size=4))
def test_command_decode_vs_dbc_on_random_bytes(data: bytes) -> None:
    d = DB.decode_message("COMMAND", data, scaling=False)
    assert codec.decode_command(data) == (d["DacCode"], d["CommandSeq"])


@given(st.integers(0, 255))
def test_heartbeat_and_sync_vs_dbc(byte: int) -> None:
    data = bytes([byte])
    assert codec.decode_heartbeat(data) == DB.decode_message("HEARTBEAT", data,
                                                            decode_choices=False)["NmtState"]
    assert codec.decode_sync(data) == byte          # the counter byte (box.sync_counter)
    assert codec.decode_sync(b"") is None
    assert DB.decode_message("SYNC", b"") == {}


@given(st.integers(0, 255), st.integers(0, 127))
def test_nmt_vs_dbc(cmd: int, node: int) -> None:
    data = codec.encode_nmt(cmd, node)
    d = DB.decode_message("NMT", data, decode_choices=False)
    assert (d["NmtCommand"], d["NmtNode"]) == (cmd, node)


@given(st.integers(1, 16), st.data())
def test_converter_codes_round_trip_through_int16(bits: int, data: st.DataObject) -> None:
    code = data.draw(st.integers(0, (1 << bits) - 1))
    wire = codec.code_to_wire(code, bits)
    assert -32768 <= wire <= 32767
    assert codec.wire_to_code(wire, bits) == code
    # monotone, offset binary: mid-scale is 0 on the wire
    assert codec.code_to_wire(1 << (bits - 1), bits) == 0


def _offset_binary_int16(code: int, bits: int) -> int:
    """Independently: flip the code's MSB (offset binary -> two's complement), sign-extend
    the ``bits``-bit pattern, then left-justify it in 16 bits."""
    pattern = code ^ (1 << (bits - 1))
    signed = pattern - (1 << bits) if pattern & (1 << (bits - 1)) else pattern
    return signed * (1 << (16 - bits))


@given(st.integers(1, 16), st.integers(1, 16), st.data())
def test_wire_format_of_a_box_matches_offset_binary(dac_bits: int, adc_bits: int,
                                                    data: st.DataObject) -> None:
    cfg = box_config_from_mapping({"can": {"interface": "virtual", "channel": "x"},
                                   "dac": {"bits": dac_bits},
                                   "adc": {"min_v": -2.5, "max_v": 7.5, "bits": adc_bits}},
                                  "bench.yaml")
    w = codec.WireFormat.of_box(cfg)
    dac = data.draw(st.integers(0, (1 << dac_bits) - 1))
    adc = data.draw(st.integers(0, (1 << adc_bits) - 1))
    # the inline forms the driver and the emulator node use
    dac_wire = (dac - w.dac_offset) << w.dac_shift
    adc_wire = (adc - w.adc_offset) << w.adc_shift
    assert dac_wire == _offset_binary_int16(dac, dac_bits) == codec.code_to_wire(dac, dac_bits)
    assert adc_wire == _offset_binary_int16(adc, adc_bits) == codec.code_to_wire(adc, adc_bits)
    assert (dac_wire >> w.dac_shift) + w.dac_offset == dac
    assert (adc_wire >> w.adc_shift) + w.adc_offset == adc
    assert w.adc_min_v + 0 * w.adc_lsb_v == -2.5
    assert w.adc_min_v + ((1 << adc_bits) - 1) * w.adc_lsb_v == pytest.approx(7.5, abs=1e-12)


def test_sync_counter_runs_1_to_240() -> None:
    assert [codec.sync_counter(s) for s in (0, 1, 239, 240, 241)] == [1, 2, 240, 1, 2]


@pytest.mark.parametrize(("fn", "n", "name"), [
    (codec.decode_sample, 5, "SAMPLE"), (codec.decode_command, 3, "COMMAND"),
    (codec.decode_heartbeat, 2, "HEARTBEAT"), (codec.decode_sync, 2, "SYNC"),
])
def test_wrong_lengths_name_the_frame(fn: object, n: int, name: str) -> None:
    with pytest.raises(BoxError, match=rf"{name} frame: expected .* got {n}"):
        fn(bytes(n))  # type: ignore[operator]


def test_node_id_range() -> None:
    with pytest.raises(BoxError, match=r"node id must be in 1\.\.127, got 128"):
        codec.cob_ids(128)


@given(st.integers(0, 0xFFFF), st.booleans())
def test_dbc_volts_are_the_drivers_volts_on_the_default_bench(code: int, dac: bool) -> None:
    """The DBC's factor and offset (unit V) turn a wire value into what the driver computes."""
    import yaml

    raw = yaml.safe_load((codec.DBC_PATH.parents[1] / "benches" / "emulated.yaml").read_text())
    cfg = box_config_from_mapping(raw["box"], "benches/emulated.yaml")
    conv = cfg.dac if dac else cfg.adc
    msg, sig = ("COMMAND", "DacCode") if dac else ("SAMPLE", "AdcCode")
    s = DB.get_message_by_name(msg).get_signal_by_name(sig)
    assert s.unit == "V"
    scale, offset = codec.volts_scaling(conv.min_v, conv.max_v, conv.bits)
    assert s.scale == pytest.approx(scale, rel=1e-15)
    assert s.offset == pytest.approx(offset, rel=1e-15)
    wire = codec.code_to_wire(code, conv.bits)
    data = (codec.encode_command(wire, 7) if dac else codec.encode_sample(wire, 7, 0))
    volts = DB.decode_message(msg, data)[sig]
    fmt = codec.WireFormat.of_box(cfg)
    expect = conv.min_v + code * (conv.max_v - conv.min_v) / ((1 << conv.bits) - 1)
    assert volts == pytest.approx(expect, abs=1e-9)
    if not dac:
        assert volts == pytest.approx(fmt.adc_min_v + code * fmt.adc_lsb_v, abs=1e-9)


@given(st.integers(1, 16), st.floats(-10, 0), st.floats(0.5, 20), st.data())
def test_volts_scaling_matches_the_code_formula(bits: int, lo: float, span: float,
                                                data: st.DataObject) -> None:
    code = data.draw(st.integers(0, (1 << bits) - 1))
    scale, offset = codec.volts_scaling(lo, lo + span, bits)
    v = codec.code_to_wire(code, bits) * scale + offset
    assert v == pytest.approx(lo + code * span / ((1 << bits) - 1), abs=1e-9)
