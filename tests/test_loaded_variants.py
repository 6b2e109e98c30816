"""The two loaded-stage variants on the emulated bench agree with the design module's
prediction within 2 %, and the gain-loss variant gives the paper's loaded 552 Hz."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil.design.designfile import load_design
from hil.design.predict_dt import predict_discrete
from hil.log.reader import read_run
from hil.loop import experiments
from hil.loop.bench import load_bench
from hil.loop.emulatorconfig import emulator_config_from_bench
from hil.loop.executive import run
from hil.review.metrics import run_metrics

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(("bench", "paper_hz"), [("emulated-loaded", None),
                                                 ("emulated-loaded-gainloss", 552.0)])
def test_loaded_bench_bandwidth(tmp_path: Path, bench: str, paper_hz: float | None) -> None:
    b = load_bench(ROOT / "benches" / f"{bench}.yaml")
    d = load_design(ROOT / "designs/paper-pi-dpf.yaml")
    plant = emulator_config_from_bench(b).plant
    pred = predict_discrete(plant, d.g, d.tau_s, d.kp, d.ki, b.timing())["bandwidth_hz"]
    res = run(b, d, experiments.make("bandwidth", {"duration_s": 1.5}), "pi+dpf",
              logs_dir=tmp_path)
    got = run_metrics(read_run(res.path))["frequency_response"]["bandwidth_hz"]
    assert got == pytest.approx(pred, rel=0.02)
    if paper_hz is not None:
        assert pred == pytest.approx(paper_hz, rel=0.002)
    else:   # the added mass alone raises the bandwidth (a less damped, lower resonance)
        assert pred > 900.0
