"""The Foxglove layout plots fields that the recorder's schemas really have."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil.log import schema as loopschema
from hil.log.reader import ros2msg_dtype

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["hil-run.json", "hil-run-realtime.json"])
def test_layout_paths_name_real_fields(name: str) -> None:
    layout = json.loads((ROOT / "foxglove" / name).read_text())
    cfg = layout["configById"]
    fields = {
        "/loop": set(loopschema.LOOP_DTYPE.names or ()),
        "/timing": set(loopschema.TIMING_DTYPE.names or ()),
    }
    paths = [p["value"] for k, v in cfg.items() if k.startswith("Plot!") for p in v["paths"]]
    assert {"/loop.r_um", "/loop.y_um", "/loop.e", "/loop.u"} <= set(paths)
    for path in paths:
        topic, field = path.split(".", 1)
        assert field in fields[topic], path
    assert cfg["RawMessages!loop"]["topicPath"] == "/loop"
    assert cfg["RosOut!events"]["topicToRender"] == "/events"

    def leaves(node: object) -> list[str]:
        if isinstance(node, str):
            return [node]
        assert isinstance(node, dict)
        return leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(cfg)
    timing = ros2msg_dtype(loopschema.TIMING_SCHEMA_TEXT)
    assert timing is not None and timing.itemsize == loopschema.TIMING_STRUCT.size


def _topics(layout: dict) -> set[str]:
    cfg = layout["configById"]
    out = {p["value"].split(".", 1)[0] for k, v in cfg.items() if k.startswith("Plot!")
           for p in v["paths"]}
    out |= {v["topicPath"] for k, v in cfg.items() if k.startswith("RawMessages!")}
    out |= {v["topicToRender"] for k, v in cfg.items() if k.startswith("RosOut!")}
    return out


def test_every_panel_has_data_in_the_runs_its_layout_is_for(tmp_path: Path) -> None:
    """hil-run.json shows data in lockstep and real-time runs alike; hil-run-realtime.json
    (with /timing) in real-time runs."""
    from collections import Counter

    from exec_support import bench, paper_design
    from mcap.reader import make_reader

    from hil.loop.executive import run
    from hil.loop.experiments import make

    exp = make("hold", {"duration_s": 0.01, "ramp_s": 0.002, "settle_s": 0.002})
    counts = {}
    for pacing in ("lockstep", "realtime"):
        b = bench(tmp_path, pacing, pacing=pacing, ts_s=2e-4)
        res = run(b, paper_design(), exp, "pi", out=tmp_path / f"{pacing}.mcap")
        assert res.exit_code == 0
        with open(res.path, "rb") as f:
            counts[pacing] = Counter(ch.topic for _, ch, _ in make_reader(f).iter_messages())
    every = json.loads((ROOT / "foxglove/hil-run.json").read_text())
    realtime = json.loads((ROOT / "foxglove/hil-run-realtime.json").read_text())
    assert "/timing" not in _topics(every) and "/timing" in _topics(realtime)
    for pacing in ("lockstep", "realtime"):
        for topic in _topics(every):
            assert counts[pacing][topic] > 0, (pacing, topic)
    for topic in _topics(realtime):
        assert counts["realtime"][topic] > 0, topic
