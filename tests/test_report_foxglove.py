"""The Foxglove layout plots fields that the recorder's schemas really have."""

from __future__ import annotations

import json
from pathlib import Path

from hil.log import schema as loopschema
from hil.log.reader import ros2msg_dtype

ROOT = Path(__file__).resolve().parents[1]


def test_layout_paths_name_real_fields() -> None:
    layout = json.loads((ROOT / "foxglove/hil-run.json").read_text())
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
