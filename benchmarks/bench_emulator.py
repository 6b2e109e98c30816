"""Stage emulator hot path: SYNCs per second of StageModel.sample_and_apply, effects on/off.

Run: .venv/bin/python benchmarks/bench_emulator.py

The drivers benchmark needs >= 40,000 lockstep cycles/s through driver + bus +
emulator (25 us a cycle); the physics should take a few microseconds of it.
Also prints the open-loop hysteresis calibration (h/H at 1 and 100 Hz).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.signal as sig

from drivers.emulator import EmulatorConfig, StageModel
from drivers.emulator.calibration import (
    PAPER_OPEN_LOOP_WIDTH_100HZ_PCT,
    StepController,
    closed_loop_triangle,
    hysteresis_width,
    open_loop_triangle,
    open_loop_width,
    shifted_width,
)
from hil.design.fracdelay import delay_taps
from hil.loop.bench import load_bench
from hil.loop.controllers import DPF, PIDPF, OpenLoop
from hil.loop.emulatorconfig import emulator_config_from_bench

#: paper Table II at 100 Hz (section IV.C), %
PAPER_TABLE2_100HZ = {"open-loop": 21.7859, "pi": 3.6391, "pi+dpf": 1.4249}

ROOT = Path(__file__).resolve().parents[1]
N = 200_000
BUDGET_US = 1e6 / 40_000


def rate(cfg: EmulatorConfig, ts_s: float, codes: list[int]) -> float:
    """Best of 3 runs, SYNCs per second."""
    best = 0.0
    for _ in range(3):
        model = StageModel(cfg, ts_s)
        step = model.sample_and_apply
        t0 = time.perf_counter()
        for c in codes:
            step(c)
        best = max(best, len(codes) / (time.perf_counter() - t0))
    return best


def main() -> None:
    bench = load_bench(ROOT / "benches/emulated.yaml")
    cfg = emulator_config_from_bench(bench)
    ts = bench.ts_s
    # a 100 Hz triangle over the travel in DAC codes: every step moves the command
    k = np.arange(N)
    ph = (k * ts * 100.0) % 1.0
    codes = np.round(65535 * np.where(ph < 0.5, 2 * ph, 2 - 2 * ph)).astype(int).tolist()
    cases = [
        ("all effects on (bench default)", cfg),
        ("ideal (all effects off)", cfg.ideal_copy()),
        ("hysteresis only", cfg.ideal_copy().with_effects(hysteresis=True)),
        ("noise only", cfg.ideal_copy().with_effects(noise=True)),
        ("converters + amplifier only", cfg.ideal_copy().with_effects(
            dac=True, adc=True, amplifier=True)),
        ("all on, hysteresis RK4 substeps=8",
         replace(cfg, hysteresis=replace(cfg.hysteresis, substeps=8))),
    ]
    print(f"StageModel.sample_and_apply, {N} SYNCs of a 100 Hz triangle, best of 3")
    print(f"{'case':38s} {'SYNC/s':>12s} {'us/SYNC':>9s} {'share of 25 us':>15s}")
    for name, c in cases:
        r = rate(c, ts, codes)
        print(f"{name:38s} {r:12,.0f} {1e6 / r:9.2f} {100 * (1e6 / r) / BUDGET_US:14.1f}%")
    print()
    t0 = time.perf_counter()
    noiseless = cfg.with_effects(noise=False)
    w100 = open_loop_width(cfg, ts, 100.0, periods=3)
    w1 = open_loop_width(noiseless, ts, 1.0, periods=1)
    w100_lin = open_loop_width(cfg.ideal_copy(), ts, 100.0, periods=2)
    print("open-loop hysteresis width h/H (triangle over the DAC range, u = r / G(0)):")
    print(f"  100 Hz: {w100:6.2f} %   (paper Table II: {PAPER_OPEN_LOOP_WIDTH_100HZ_PCT} %; "
          f"ratio {w100 / PAPER_OPEN_LOOP_WIDTH_100HZ_PCT:.3f})")
    print(f"    1 Hz: {w1:6.2f} %")
    print(f"  100 Hz linear plant alone (lag, ZOH, computation delay): {w100_lin:6.2f} %")
    # the executive's `hysteresis` experiment: 40 um peak to peak about 25 um (5 .. 45 um)
    g0 = cfg.plant.dc_gain()
    lo_v, hi_v = (x * cfg.plant.sensor_v_per_um / g0 for x in (5.0, 45.0))
    for f, periods in ((100.0, 3), (1.0, 1)):
        r_um, y_um = open_loop_triangle(cfg, ts, f, periods=periods, lo_v=lo_v, hi_v=hi_v)
        print(f"  {f:5.0f} Hz, 5 .. 45 um (hil experiment 'hysteresis'): "
              f"{hysteresis_width(r_um, y_um):6.2f} %")
    print(f"  ({time.perf_counter() - t0:.2f} s)")
    table2(cfg, ts)
    small_signal_bandwidth(cfg, ts)


def table2(cfg: EmulatorConfig, ts: float) -> None:
    """Table II on the bare stage (no bus): the paper's gains, 100 Hz, 5 .. 45 um."""
    g0 = cfg.plant.dc_gain()
    ctrls: list[tuple[str, StepController]] = [
        ("open-loop", OpenLoop(g0)),
        ("pi", PIDPF(0.3, 1500.0, ts, 0.0, 10.0)),
        ("pi+dpf", PIDPF(0.3, 2800.0, ts, 0.0, 10.0,
                         dpf=DPF(0.3292, delay_taps(2.1721e-4, ts, 1)))),
    ]
    print()
    print("Table II on the emulated stage, 100 Hz triangle 5 .. 45 um (paper gains, Tustin PI,")
    print("DPF with linear interpolation, u_k applied at SYNC k+1), width h/H in %:")
    print(f"  {'controller':10s} {'x = r (contract)':>17s} {'x = r shifted k*':>17s} "
          f"{'k*':>4s} {'paper':>8s}")
    for name, ctrl in ctrls:
        r_um, y_um = closed_loop_triangle(cfg, ts, ctrl, 100.0, 5.0, 45.0, periods=3)
        raw = hysteresis_width(r_um, y_um)
        sh, k = shifted_width(r_um, y_um, 100)
        print(f"  {name:10s} {raw:17.2f} {sh:17.2f} {k:4d} {PAPER_TABLE2_100HZ[name]:8.2f}")


def _bandwidth_hz(cfg: EmulatorConfig, ts: float, ctrl: StepController) -> float:
    """-3 dB of r -> y (H1 estimate) for 0.2 um rms band-limited noise about 25 um."""
    model = StageModel(cfg, ts)
    n = round(3.0 / ts)
    rng = np.random.default_rng(1)
    bb, aa = sig.butter(4, [1.0, 5000.0], btype="band", fs=1 / ts)
    w = sig.lfilter(bb, aa, rng.standard_normal(n))
    r = 25.0 * 0.148 + w * (0.2 * 0.148 / np.std(w))
    y = np.empty(n)
    held = 0.0
    for k, rk in enumerate(r.tolist()):
        yk = model.sample_and_apply_volts(held)
        y[k] = yk
        held = ctrl.step(rk, yk)[2]
    s0 = round(0.5 / ts)
    f, pxy = sig.csd(r[s0:], y[s0:], fs=1 / ts, nperseg=4096)
    _, pxx = sig.welch(r[s0:], fs=1 / ts, nperseg=4096)
    mag = np.abs(pxy / pxx)
    mag /= mag[(f > 5) & (f < 20)].mean()
    return float(f[np.argmax((mag < 10 ** (-3 / 20)) & (f > 20))])


def small_signal_bandwidth(cfg: EmulatorConfig, ts: float) -> None:
    """PI+DPF bandwidth from a white-noise run: does the hysteresis change the small signal?"""
    def ctrl() -> StepController:
        return PIDPF(0.3, 2800.0, ts, 0.0, 10.0, dpf=DPF(0.3292, delay_taps(2.1721e-4, ts, 1)))

    raw = replace(cfg, hysteresis=replace(cfg.hysteresis, unit_small_signal=False))
    print()
    print("PI+DPF bandwidth, 0.2 um rms noise about 25 um (H1, 4.9 Hz bins), Hz:")
    for name, c in (("ideal stage", cfg.ideal_copy()), ("all effects, unit_small_signal", cfg),
                    ("all effects, raw v = u - h", raw)):
        print(f"  {name:32s} {_bandwidth_hz(c, ts, ctrl()):8.1f}")


if __name__ == "__main__":
    main()
