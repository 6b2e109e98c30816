"""Input hysteresis: the closed-form Bouc-Wen step, Prandtl-Ishlinskii, and the calibration."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from drivers.emulator import EmulatorConfig, HysteresisConfig, StageModel
from drivers.emulator.calibration import (
    closed_loop_triangle,
    hysteresis_width,
    open_loop_triangle,
    shifted_width,
)
from drivers.emulator.config import DEFAULT_PI
from drivers.emulator.hysteresis import BoucWen, BoucWenParams, PrandtlIshlinskii
from hil.loop.bench import load_bench
from hil.loop.controllers import OpenLoop
from hil.loop.emulatorconfig import emulator_config, emulator_config_from_bench

ROOT = Path(__file__).resolve().parents[1]
TS = 5.0e-5
PAPER_100HZ = 21.7859      # Table II, open loop, 100 Hz
TOL_PCT = 0.5              # stated calibration tolerance, percentage points


def _bench_cfg(noise: bool = True) -> EmulatorConfig:
    cfg = emulator_config_from_bench(load_bench(ROOT / "benches/emulated.yaml"))
    return cfg.with_effects(noise=noise)


def _width(r: np.ndarray, y: np.ndarray) -> float:
    """Width h/H per period-by-period branches (independent of calibration.hysteresis_width):
    each half period's branch is resampled at the reference's own sample values."""
    per = 200                           # 100 Hz at 20 kHz
    best = 0.0
    for p0 in range(0, r.size - per + 1, per):
        rr, yy = r[p0:p0 + per], y[p0:p0 + per]
        up_r, up_y = rr[: per // 2 + 1], yy[: per // 2 + 1]    # rising: phase 0 .. 1/2
        dn_r, dn_y = rr[per // 2:][::-1], yy[per // 2:][::-1]  # falling, reversed
        grid = up_r[(up_r >= dn_r.min()) & (up_r <= dn_r.max())]
        best = max(best, float(np.max(np.abs(np.interp(grid, up_r, up_y)
                                             - np.interp(grid, dn_r, dn_y)))))
    return 100.0 * best / float(y.max() - y.min())


@pytest.mark.parametrize("du_list", [[3.0, -1.0, -4.0, 2.5, 0.1, -0.05],
                                     [10.0, -10.0, 10.0], [0.5] * 10 + [-0.7] * 10])
def test_bouc_wen_closed_form_matches_rk4(du_list: list[float]) -> None:
    p = BoucWenParams(alpha=0.3, beta=0.2, gamma=0.05)
    exact, rk = BoucWen(p), BoucWen(p, substeps=2000)
    u = 0.0
    for du in du_list:
        u += du
        assert exact.apply(u) == pytest.approx(rk.apply(u), abs=1e-8)


def test_bouc_wen_saturates_and_is_rate_independent() -> None:
    p = BoucWenParams(alpha=0.2, beta=0.1, gamma=0.1)
    one, many = BoucWen(p), BoucWen(p)
    one.apply(200.0)
    for k in range(1, 20001):
        many.apply(k * 0.01)
    assert one.h == pytest.approx(many.h, abs=1e-12)
    assert one.h == pytest.approx(0.2 / 0.2, abs=1e-6)   # alpha / (beta + gamma)


def test_prandtl_ishlinskii_play_operators() -> None:
    pi = PrandtlIshlinskii(0.5, [0.0, 1.0], [0.25, 0.25])
    assert pi.apply(2.0) == pytest.approx(0.5 * 2 + 0.25 * 2 + 0.25 * 1)
    # reversal by less than the threshold: the r = 1 play holds
    assert pi.apply(1.5) == pytest.approx(0.5 * 1.5 + 0.25 * 1.5 + 0.25 * 1)
    assert pi.apply(0.0) == pytest.approx(0.0 + 0.0 + 0.25 * 1.0)


def test_calibration_100hz_open_loop_width_near_paper() -> None:
    cfg = _bench_cfg()
    r, y = open_loop_triangle(cfg, TS, 100.0, periods=3)
    w = _width(r, y)
    assert abs(w - PAPER_100HZ) <= TOL_PCT, w
    # the module's width (the contract's definition) agrees with the per-period one
    assert hysteresis_width(r, y) == pytest.approx(w, abs=0.15)
    # no clipping anywhere over the travel
    assert y.min() > 0.0 and y.max() < 10.0 / 0.148


def test_1hz_width_reported_and_hysteresis_is_what_makes_it() -> None:
    cfg = _bench_cfg(noise=False)
    r, y = open_loop_triangle(cfg, TS, 1.0, periods=1)
    w1 = hysteresis_width(r, y)
    print(f"open-loop 1 Hz width: {w1:.2f} %")
    assert 2.0 < w1 < 4.0
    r0, y0 = open_loop_triangle(cfg.with_effects(hysteresis=False), TS, 1.0, periods=1)
    assert hysteresis_width(r0, y0) < 0.3       # the linear lag alone at 1 Hz
    # the loop runs counter-clockwise: falling branch above the rising one
    mid = np.argmin(np.abs(r - r.mean()))
    assert y[mid] < y[mid + r.size // 2]


def test_linear_lag_alone_at_100hz() -> None:
    cfg = _bench_cfg().ideal_copy()
    r, y = open_loop_triangle(cfg, TS, 100.0, periods=2)
    # plant lag + ZOH + one sample of computation delay
    assert _width(r, y) == pytest.approx(19.29, abs=0.05)


def test_prandtl_ishlinskii_default_calibration() -> None:
    cfg = _bench_cfg(noise=False)
    cfg = replace(cfg, hysteresis=HysteresisConfig(True, "prandtl-ishlinskii", dict(DEFAULT_PI)))
    r, y = open_loop_triangle(cfg, TS, 100.0, periods=2)
    assert abs(_width(r, y) - PAPER_100HZ) <= TOL_PCT


def test_hysteresis_from_bench_section_and_switch() -> None:
    data = {"plant": "designs/stage-paper.yaml",
            "hysteresis": {"enabled": False, "model": "bouc-wen"},
            "noise": {"enabled": False}, "dac": {"enabled": False}}
    cfg = emulator_config(data, "b.yaml", ROOT)
    model = StageModel(cfg, TS)
    model.sample_and_apply_volts(5.0)
    assert model.plant_input_v == 5.0
    on = StageModel(cfg.with_effects(hysteresis=True), TS)
    on.sample_and_apply_volts(5.0)
    assert abs(on.plant_input_v - 5.0) > 0.2
    raw = emulator_config({**data, "hysteresis": {"unit_small_signal": False}}, "b.yaml", ROOT)
    assert raw.hysteresis.gain == 1.0
    m_raw = StageModel(raw, TS)
    m_raw.sample_and_apply_volts(5.0)
    assert m_raw.plant_input_v < 5.0 - 0.2          # v = u - h, h > 0 on the way up


@pytest.mark.parametrize("model", ["bouc-wen", "prandtl-ishlinskii"])
def test_small_signal_slope_after_a_reversal_is_one(model: str) -> None:
    """unit_small_signal: small signals about an operating point see the identified G."""
    cfg = emulator_config({"plant": "designs/stage-paper.yaml",
                           "hysteresis": {"model": model}}, "b.yaml", ROOT)
    hc = cfg.hysteresis
    p = hc.parameters
    hyst = (BoucWen(BoucWenParams(p["alpha"], p["beta"], p["gamma"]), gain=hc.gain)
            if model == "bouc-wen"
            else PrandtlIshlinskii(p["w0"], p["thresholds"], p["weights"], gain=hc.gain))
    for u in np.linspace(0.0, 8.0, 81):
        hyst.apply(float(u))
    v0 = hyst.apply(8.0)
    v1 = hyst.apply(8.0 - 1e-4)                 # reversal, then a small step down
    assert (v0 - v1) / 1e-4 == pytest.approx(1.0, rel=1e-3)
    # while the large-signal slope over the sweep is not 1 (the loop is there)
    assert v0 / 8.0 != pytest.approx(1.0, rel=0.02)


def test_closed_loop_helper_open_loop_equals_open_loop_run_and_shift_removes_lag() -> None:
    cfg = _bench_cfg(noise=False)
    g0 = cfg.plant.dc_gain()
    lo_v, hi_v = 5.0 * 0.148 / g0, 45.0 * 0.148 / g0
    r1, y1 = open_loop_triangle(cfg, TS, 100.0, periods=2, lo_v=lo_v, hi_v=hi_v)
    r2, y2 = closed_loop_triangle(cfg, TS, OpenLoop(g0), 100.0, 5.0, 45.0, periods=2)
    np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(y1, y2, rtol=0, atol=1e-12)
    # a pure delay of the reference is found and removed exactly
    y_delayed = np.roll(r1, 7)
    w, k = shifted_width(r1, y_delayed, 20)
    assert k == 7 and w < 1e-9
