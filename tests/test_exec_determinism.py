"""Lockstep runs depend on their inputs only; the log reads back with mcap's own reader."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from exec_support import bench, paper_design
from mcap.reader import make_reader

from hil.log.schema import LOOP_SCHEMA_NAME, TIMING_TOPIC, unpack_loop
from hil.loop.executive import run
from hil.loop.experiments import make


def _read(path: Path) -> tuple[bytes, dict, list, list]:
    with open(path, "rb") as f:
        rd = make_reader(f)
        loop = b"".join(m.data for _, _, m in rd.iter_messages(topics=["/loop"]))
        meta = {m.name: dict(m.metadata) for m in rd.iter_metadata()}
        atts = [(a.name, a.media_type) for a in rd.iter_attachments()]
        events = [json.loads(m.data) for _, _, m in rd.iter_messages(topics=["/events"])]
        summary = rd.get_summary()
        assert summary is not None
        schemas = {s.name for s in summary.schemas.values()}
        assert LOOP_SCHEMA_NAME in schemas and "foxglove.Log" in schemas
        assert not list(rd.iter_messages(topics=[TIMING_TOPIC]))   # lockstep: no /timing
    return loop, meta, atts, events


def test_two_lockstep_runs_give_the_same_bytes(tmp_path: Path) -> None:
    b = bench(tmp_path)                       # hysteresis, seeded noise, converters on
    d = paper_design(tmp_path)
    exp = make("triangle", {"freq_hz": 50.0, "cycles": 2})
    a = run(b, d, exp, "pi+dpf", out=tmp_path / "a.mcap")
    c = run(b, d, exp, "pi+dpf", out=tmp_path / "b.mcap")
    la, ma, atts, ev = _read(a.path)
    lc, _, _, _ = _read(c.path)
    assert a.exit_code == c.exit_code == 0
    assert len(la) == a.steps * 92 and la == lc
    rows = unpack_loop(la)
    np.testing.assert_array_equal(rows["k"], np.arange(a.steps))
    assert rows["t_ns"][1] == 50_000
    assert np.ptp(rows["y_um"][-2000:-200]) > 5.0    # it tracked the triangle
    # another seed changes the emulator's noise, so the bytes
    e = run(b, d, exp, "pi+dpf", out=tmp_path / "e.mcap", seed=7)
    assert _read(e.path)[0] != la
    run_meta = ma["hil.run"]
    assert run_meta["experiment"] == "triangle" and run_meta["controller"] == "pi+dpf"
    assert json.loads(run_meta["params"])["freq_hz"] == 50.0
    assert json.loads(run_meta["design"])["pi"]["kp"] == 0.3
    assert json.loads(run_meta["bench"])["ts_s"] == pytest.approx(5e-5)
    for key in ("software_version", "git_commit", "host", "start_utc", "seed", "ts_s"):
        assert run_meta[key]
    assert ma["hil.result"]["stop_reason"] == "completed"
    assert ma["hil.result"]["steps"] == str(a.steps)
    assert ("design.yaml", "application/yaml") in atts and ("bench.yaml",
                                                            "application/yaml") in atts
    assert ev[-1]["message"].startswith("stop: completed")
