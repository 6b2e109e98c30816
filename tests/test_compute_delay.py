"""loop.compute_delay_samples: the bench key, the prediction (design.md's facts) and the
emulator, which must agree with each other for both settings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from exec_support import bench, bench_file, paper_design

from drivers.emulator.stage import StageModel
from hil.design.plant import load_plant
from hil.design.predict_dt import BenchTiming, closed_loop, predict_discrete
from hil.errors import BenchError
from hil.loop.bench import load_bench
from hil.loop.emulatorconfig import emulator_config_from_bench
from hil.review.signals import best_shift

ROOT = Path(__file__).resolve().parents[1]
TS = 5e-5
G, TAU = 0.3292, 2.1721e-4


def test_bench_key_defaults_and_refusals(tmp_path: Path) -> None:
    assert load_bench(ROOT / "benches/emulated.yaml").compute_delay_samples == 0
    assert load_bench(ROOT / "benches/emulated-can1m.yaml").compute_delay_samples == 1
    raw = yaml.safe_load(bench_file(tmp_path, "nokey").read_text())
    del raw["loop"]
    (tmp_path / "nokey.yaml").write_text(yaml.safe_dump(raw))
    b = load_bench(tmp_path / "nokey.yaml")
    assert b.compute_delay_samples == 1 and b.timing().compute_delay_samples == 1
    with pytest.raises(BenchError, match=r"key 'loop\.compute_delay_samples': expected 0 or 1"):
        bench(tmp_path, "two", loop={"compute_delay_samples": 2})
    with pytest.raises(BenchError, match=r"loop\.compute_delay_samples.*stands_for is ideal"):
        bench(tmp_path, "link", loop={"compute_delay_samples": 0},
              box={"link": {"stands_for": {"kind": "classic", "bitrate_bps": 1000000}}})
    with pytest.raises(BenchError, match=r"key 'loop\.spare'"):
        bench(tmp_path, "unknown", loop={"spare": 1})


@pytest.mark.parametrize(("cdelay", "peak_db", "em100", "em250"),
                         [(1, 1.08, 1.83, 4.53), (0, 0.01, 2.23, 5.58)])
def test_paper_gains_against_design_md(cdelay: int, peak_db: float, em100: float,
                                       em250: float) -> None:
    """design.md: sampled PI+DPF peak and the linear loop's triangle e_m (best shift)."""
    plant = load_plant(ROOT / "designs/stage-paper.yaml")
    timing = BenchTiming(TS, compute_delay_samples=cdelay)
    d = predict_discrete(plant, G, TAU, 0.3, 2800.0, timing)
    assert d["peak_db"] == pytest.approx(peak_db, abs=0.006)
    cl = closed_loop(plant, G, TAU, 0.3, 2800.0, timing)
    for f, want in ((100.0, em100), (250.0, em250)):
        p = round(1 / f / TS)
        ph = (np.arange(12 * p) % p) / p
        r = np.where(ph < 0.5, 2 * ph, 2 - 2 * ph)
        y = cl.simulate(r)[-4 * p:]
        assert best_shift(r[-4 * p:], y, p).e_m_pct == pytest.approx(want, abs=0.006)


@pytest.mark.parametrize("cdelay", [1, 0])
def test_emulator_follows_the_prediction(tmp_path: Path, cdelay: int) -> None:
    """The bare ideal emulator in a loop (volts) against the closed-loop recurrence."""
    plant = load_plant(ROOT / "designs/stage-paper.yaml")
    b = load_bench(bench_file(tmp_path, loop={"compute_delay_samples": cdelay}))
    cfg = emulator_config_from_bench(b).ideal_copy()
    stage = StageModel(cfg, TS, compute_delay_samples=cdelay)
    from hil.loop.controllers import make_controller

    ctrl, _ = make_controller("pi+dpf", paper_design(), TS, -1e9, 1e9, 1)
    rng = np.random.default_rng(3)
    r = np.concatenate([np.ones(300), rng.normal(size=300)])
    y = np.empty(r.size)
    held = 0.0
    for k, rk in enumerate(r.tolist()):
        y[k] = stage.sample_and_apply_volts(held)
        held = ctrl.step(rk, y[k])[2]
    ref = closed_loop(plant, G, TAU, 0.3, 2800.0, b.timing()).simulate(r)
    np.testing.assert_allclose(y, ref, atol=1e-9 * np.abs(ref).max())
