"""``drivers/box.dbc`` for one box: the node's COB-IDs and its converters' volts.

The shipped DBC is written for node 1 and the default converters (0..10 V, 16
bits). :func:`box_dbc` gives the same database for another box: COMMAND,
SAMPLE, HEARTBEAT and the SDO frames at the node's COB-IDs, and ``DacCode`` /
``AdcCode`` scaled to the bench's ``box.dac`` / ``box.adc`` ranges
(:func:`drivers.codec.volts_scaling`), so that a CAN tool shows volts for that
box (``hil export --dbc --bench FILE --out box.dbc``).
"""

from __future__ import annotations

from drivers import codec
from drivers.config import BoxConfig, Converter


def box_dbc(cfg: BoxConfig) -> str:
    """The DBC text for the box ``cfg`` describes."""
    import cantools
    from cantools.database.conversion import BaseConversion

    db = cantools.database.can.Database()
    db.add_dbc_file(str(codec.DBC_PATH))
    ids = codec.cob_ids(cfg.node_id)
    for name, fid in (("COMMAND", ids.command), ("SAMPLE", ids.sample),
                      ("HEARTBEAT", ids.heartbeat), ("SDO_REQUEST", ids.sdo_request),
                      ("SDO_RESPONSE", ids.sdo_response)):
        db.get_message_by_name(name).frame_id = fid
    for msg, sig, conv, what in (("COMMAND", "DacCode", cfg.dac, "DAC command"),
                                 ("SAMPLE", "AdcCode", cfg.adc, "ADC sample")):
        s = db.get_message_by_name(msg).get_signal_by_name(sig)
        scale, offset = codec.volts_scaling(conv.min_v, conv.max_v, conv.bits)
        s.conversion = BaseConversion.factory(scale=scale, offset=offset, is_float=False)
        s.minimum, s.maximum = conv.min_v, conv.max_v
        s.comment = f"{what} in volts: {_describe(conv)} ({cfg.source}, node {cfg.node_id})."
    return str(db.as_dbc_string())


def _describe(conv: Converter) -> str:
    return f"{conv.min_v:g}..{conv.max_v:g} V, {conv.bits} bits"
