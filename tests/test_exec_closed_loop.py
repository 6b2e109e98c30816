"""The emulated closed loop (nonlinearities and noise off) against the design module's
discrete prediction (hil.design.predict_dt): white-noise bandwidth and step rise time within 2 %."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from exec_support import bench, paper_design
from scipy import signal

from hil.design.predict_ct import step_metrics
from hil.design.predict_dt import predict_discrete
from hil.log.reader import read_run
from hil.loop.bench import Bench
from hil.loop.executive import run
from hil.loop.experiments import make

CASES = [("pi+dpf", 0.3, 2800.0), ("pi", 0.3, 1500.0)]


def _prediction(b: Bench, ctrl: str, kp: float, ki: float) -> dict[str, Any]:
    d = paper_design(kp=kp, ki=ki)
    g, tau = (d.g, d.tau_s) if ctrl == "pi+dpf" else (0.0, 0.0)
    return predict_discrete(d.plant, g, tau, kp, ki, b.timing())


@pytest.mark.parametrize(("ctrl", "kp", "ki"), CASES)
def test_step_rise_time_matches_prediction(tmp_path: Path, ctrl: str, kp: float,
                                           ki: float) -> None:
    b = bench(tmp_path, emulator={"ideal": True})
    exp = make("step", {"settle_s": 0.05, "duration_s": 0.03})
    res = run(b, paper_design(kp=kp, ki=ki), exp, ctrl, out=tmp_path / "step.mcap")
    assert res.stop_reason == "completed" and res.exit_code == 0
    log = read_run(res.path)
    y, r = log.col("y_um"), log.col("r_um")
    ks = round(exp.params["t_step_s"] / b.ts_s)
    assert r[ks] - r[ks - 1] == pytest.approx(1.5)
    n = 600
    t = np.arange(n, dtype=np.float64) * b.ts_s
    meas = step_metrics(t, (y[ks:ks + n] - y[ks - 1]) / 1.5, 1.0)
    pred = _prediction(b, ctrl, kp, ki)
    assert meas.rise_s == pytest.approx(pred["rise_s"], rel=0.02)


@pytest.mark.parametrize(("ctrl", "kp", "ki"), CASES)
def test_noise_bandwidth_matches_prediction(tmp_path: Path, ctrl: str, kp: float,
                                            ki: float) -> None:
    b = bench(tmp_path, emulator={"ideal": True})
    exp = make("bandwidth", {"duration_s": 2.0})
    res = run(b, paper_design(kp=kp, ki=ki), exp, ctrl, out=tmp_path / "bw.mcap")
    assert res.exit_code == 0
    log = read_run(res.path)
    i0 = round(exp.t_start_s / b.ts_s)
    m = round(exp.duration_s / b.ts_s)
    x, y = log.col("r_um")[i0:i0 + m], log.col("y_um")[i0:i0 + m]
    # H1 estimate r -> y (Welch), then the first -3 dB crossing, interpolated
    f, pxy = signal.csd(x, y, fs=1 / b.ts_s, nperseg=8192)
    _, pxx = signal.welch(x, fs=1 / b.ts_s, nperseg=8192)
    h = np.abs(pxy / pxx)
    lvl = 10 ** (-3 / 20)
    i = int(np.flatnonzero((h < lvl) & (f > 5.0))[0])
    bw = float(np.interp(lvl, [h[i], h[i - 1]], [f[i], f[i - 1]]))
    pred = _prediction(b, ctrl, kp, ki)
    assert bw == pytest.approx(pred["bandwidth_hz"], rel=0.02)
