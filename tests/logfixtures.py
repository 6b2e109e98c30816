"""Synthetic run logs written with the ``mcap`` writer, exactly in the layout of
notes/contracts.md (the recorder's layout): used by the review engineer's tests and
benchmark to feed the reader signals with known answers."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from hil.log import schema as loopschema

UM_PER_V = 1.0 / 0.148
TIMING_SCHEMA_TEXT = (
    "uint64 k\nint64 t_start_ns\nint64 compute_ns\nint64 lateness_ns\nuint64 overruns\n"
)
LOG_SCHEMA = {
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"},
                                                       "nsec": {"type": "integer"}}},
        "level": {"type": "integer"}, "message": {"type": "string"},
        "name": {"type": "string"},
    },
}


def write_run(
    path: Path,
    r_um: np.ndarray,
    y_um: np.ndarray,
    *,
    ts_s: float = 5e-5,
    params: dict[str, Any],
    experiment: str = "triangle",
    controller: str = "pi+dpf",
    u: np.ndarray | None = None,
    timing: dict[str, np.ndarray] | None = None,
    events: Sequence[tuple[int, int, str]] = (),
    result: bool = True,
    chunk_size: int = 64 * 1024,
    compression: CompressionType = CompressionType.LZ4,
    design: dict[str, Any] | None = None,
    start_unix_ns: int = 1_765_000_000_000_000_000,
) -> Path:
    """Write one run; returns ``path``."""
    n = len(r_um)
    ts_ns = round(ts_s * 1e9)
    r = np.asarray(r_um) / UM_PER_V
    y = np.asarray(y_um) / UM_PER_V
    uu = np.zeros(n) if u is None else np.asarray(u)
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=compression)
        w.start(profile="ros2", library="test-fixture")
        w.add_metadata("hil.run", {
            "run_id": path.stem, "experiment": experiment, "controller": controller,
            "params": json.dumps(params), "ts_s": repr(ts_s), "pacing": "lockstep",
            "seed": "1", "design": json.dumps(design or {}), "bench": json.dumps({}),
            "software_version": "test", "git_commit": "0" * 7, "host": "test",
            "start_utc": "2026-12-14T16:00:00Z",
        })
        w.add_attachment(0, 0, "design.yaml", "application/yaml", b"kind: hil-design\n")
        sid = w.register_schema(loopschema.LOOP_SCHEMA_NAME, "ros2msg",
                                loopschema.LOOP_SCHEMA_TEXT.encode())
        loop_ch = w.register_channel(loopschema.LOOP_TOPIC, "cdr", sid)
        tim_ch = -1
        if timing is not None:
            tsid = w.register_schema("hil_msgs/msg/Timing", "ros2msg", TIMING_SCHEMA_TEXT.encode())
            tim_ch = w.register_channel("/timing", "cdr", tsid)
        lsid = w.register_schema("foxglove.Log", "jsonschema", json.dumps(LOG_SCHEMA).encode())
        ev_ch = w.register_channel("/events", "json", lsid)
        ev = sorted(events)
        ei = 0
        for k in range(n):
            t = start_unix_ns + k * ts_ns
            while ei < len(ev) and ev[ei][0] <= k:
                _, level, msg = ev[ei]
                body = {"timestamp": {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000},
                        "level": level, "message": msg, "name": "executive"}
                w.add_message(ev_ch, t, json.dumps(body).encode(), t)
                ei += 1
            payload = loopschema.pack_loop(
                k, k * ts_ns, float(r[k]), float(y[k]), float(r[k] - y[k]), 0.0, 0.0,
                float(uu[k]), float(r_um[k]), float(y_um[k]), 0, 0)
            w.add_message(loop_ch, t, payload, t, sequence=k)
            if timing is not None:
                tp = b"\x00\x01\x00\x00" + np.array(
                    (k, int(timing["t_start_ns"][k]), int(timing["compute_ns"][k]),
                     int(timing["lateness_ns"][k]), int(timing["overruns"][k])),
                    dtype=np.dtype("<u8,<i8,<i8,<i8,<u8")).tobytes()
                w.add_message(tim_ch, t, tp, t)
        if result:
            w.add_metadata("hil.result", {
                "stop_reason": "completed", "exit_code": "0", "steps": str(n),
                "overruns": "0", "missing_samples": "0", "late_samples": "0"})
        w.finish()
    return path


def triangle(n: int, period_samples: int, pp: float, offset: float = 0.0,
             shift: int = 0) -> np.ndarray:
    """A triangle of ``pp`` peak to peak around ``offset``, starting at its minimum,
    delayed by ``shift`` samples (so ``triangle(shift=d)[k] = triangle()[k - d]``)."""
    k = np.arange(n) - shift
    phase = np.mod(k, period_samples) / period_samples
    return offset - pp / 2 + pp * (1.0 - np.abs(2.0 * phase - 1.0))
