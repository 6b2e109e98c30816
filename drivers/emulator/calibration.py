"""Open-loop triangle runs on the bare :class:`StageModel` and the hysteresis width h/H.

Used to calibrate the input hysteresis against the paper's Table II (open loop,
100 Hz triangle over the travel: 21.7859 %) and by ``benchmarks/bench_emulator.py``.
The width follows the bench's one definition (``/work/notes/contracts.md``):
x = reference (um), y = measured position (um) over whole periods; rising and
falling branches interpolated on a common x grid over their overlap;
h = max |y_rise - y_fall|, H = max(y) - min(y), width = 100 h / H.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from drivers.emulator.config import EmulatorConfig
from drivers.emulator.stage import StageModel

#: paper, Table II / section IV.C: open-loop hysteresis width at 100 Hz, %
PAPER_OPEN_LOOP_WIDTH_100HZ_PCT = 21.7859


def triangle(n: int, ts_s: float, freq_hz: float, lo: float, hi: float) -> NDArray[np.float64]:
    """Samples k = 0..n-1 of a triangle from ``lo`` (phase 0) up to ``hi`` (half period)."""
    ph = (np.arange(n) * ts_s * freq_hz) % 1.0
    tri = np.where(ph < 0.5, 2.0 * ph, 2.0 - 2.0 * ph)
    out: NDArray[np.float64] = lo + (hi - lo) * tri
    return out


def open_loop_triangle(
    cfg: EmulatorConfig,
    ts_s: float,
    freq_hz: float,
    periods: int = 2,
    settle_periods: int = 5,
    lo_v: float | None = None,
    hi_v: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Open-loop triangle over the DAC range (the travel); returns (r_um, y_um) of the
    measured periods.

    The command is the offset-free feedforward u_k = r_k / G(0) (DAC volts), timed
    as the bench runs it: the host computes u_k after receiving y_k, and u_k is
    applied at SYNC k + 1 (one sample of computation delay, contracts.md), so
    from r_k to the sample the stage is z^-1 G_zoh(z).
    """
    model = StageModel(cfg, ts_s)
    g0 = cfg.plant.dc_gain()
    lo = cfg.dac.min_v if lo_v is None else lo_v
    hi = cfg.dac.max_v if hi_v is None else hi_v
    per = 1.0 / freq_hz / ts_s
    n_settle = round(settle_periods * per)
    n = n_settle + round(periods * per)
    u = triangle(n, ts_s, freq_hz, lo, hi)
    y = np.empty(n)
    step = model.sample_and_apply_volts
    held = 0.0                         # SYNC 0 applies the safe 0 V (no command yet)
    for k, uk in enumerate(u.tolist()):
        y[k] = step(held)              # SYNC k: sample y_k, then apply u_{k-1}
        held = uk
    v_per_um = cfg.plant.sensor_v_per_um
    r_um = u[n_settle:] * g0 / v_per_um
    y_um = y[n_settle:] / v_per_um
    return r_um, y_um


class StepController(Protocol):
    """A loop controller: ``step(r, y) -> (u_pi, u_dpf, u, held)``, volts (hil.loop.controllers)."""

    def step(self, r: float, y: float) -> tuple[float, float, float, bool]:
        """One step."""
        ...


def closed_loop_triangle(
    cfg: EmulatorConfig,
    ts_s: float,
    controller: StepController,
    freq_hz: float,
    lo_um: float,
    hi_um: float,
    periods: int = 2,
    settle_periods: int = 5,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A triangle tracked by ``controller`` on the bare stage (no bus), with the bench's
    timing (u_k applied at SYNC k + 1); returns (r_um, y_um) of the measured periods.

    The stage starts at rest at 0 V; the settling periods absorb the start.
    """
    model = StageModel(cfg, ts_s)
    v_per_um = cfg.plant.sensor_v_per_um
    per = 1.0 / freq_hz / ts_s
    n_settle = round(settle_periods * per)
    n = n_settle + round(periods * per)
    r = triangle(n, ts_s, freq_hz, lo_um * v_per_um, hi_um * v_per_um)
    y = np.empty(n)
    step = model.sample_and_apply_volts
    held = 0.0
    ctrl = controller.step
    for k, rk in enumerate(r.tolist()):
        yk = step(held)
        y[k] = yk
        held = ctrl(rk, yk)[2]
    return r[n_settle:] / v_per_um, y[n_settle:] / v_per_um


def shifted_width(
    x: NDArray[np.float64], y: NDArray[np.float64], max_shift: int
) -> tuple[float, int]:
    """The smallest width over reference delays k = 0..max_shift samples (the tracking lag
    removed as in eqs. 26-28), and that k. ``x`` must hold whole periods (it is rolled)."""
    best = (math.inf, 0)
    for k in range(max_shift + 1):
        w = hysteresis_width(np.roll(x, k)[max_shift:], y[max_shift:])
        if w < best[0]:
            best = (w, k)
    return best


def hysteresis_width(x: NDArray[np.float64], y: NDArray[np.float64], grid: int = 2000) -> float:
    """The width 100 h / H (%) of the loop traced by reference ``x`` and position ``y``."""
    dx = np.diff(x)
    xr, yr = x[1:][dx > 0], y[1:][dx > 0]
    xf, yf = x[1:][dx < 0], y[1:][dx < 0]
    lo = max(xr.min(), xf.min())
    hi = min(xr.max(), xf.max())
    g = np.linspace(lo, hi, grid)
    o_r = np.argsort(xr, kind="stable")
    o_f = np.argsort(xf, kind="stable")
    h = float(np.max(np.abs(np.interp(g, xr[o_r], yr[o_r]) - np.interp(g, xf[o_f], yf[o_f]))))
    big_h = float(y.max() - y.min())
    return 100.0 * h / big_h


def open_loop_width(cfg: EmulatorConfig, ts_s: float, freq_hz: float, periods: int = 2) -> float:
    """Hysteresis width (%) of an open-loop triangle over the travel at ``freq_hz``."""
    r, y = open_loop_triangle(cfg, ts_s, freq_hz, periods=periods)
    return hysteresis_width(r, y)


def calibrate_alpha(
    cfg: EmulatorConfig,
    ts_s: float,
    target_pct: float = PAPER_OPEN_LOOP_WIDTH_100HZ_PCT,
    freq_hz: float = 100.0,
    tol_pct: float = 1e-3,
) -> float:
    """The Bouc-Wen ``alpha`` (beta, gamma kept) that gives ``target_pct`` at ``freq_hz``,
    by bisection (the width grows monotonically with alpha)."""
    p = dict(cfg.hysteresis.parameters)

    def width(alpha: float) -> float:
        hc = replace(cfg.hysteresis, enabled=True, model="bouc-wen",
                     parameters={**p, "alpha": alpha})
        return open_loop_width(replace(cfg, hysteresis=hc), ts_s, freq_hz)

    lo, hi = 0.0, 0.9
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        w = width(mid)
        if abs(w - target_pct) < tol_pct:
            return mid
        if w < target_pct:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
