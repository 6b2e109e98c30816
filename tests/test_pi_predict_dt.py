"""Discrete prediction against independent references.

* ZOH plant vs python-control's ``sample_system``;
* the sampled closed loop vs a difference-equation simulation written here from the
  contract (sample at SYNC k, command applied at SYNC k+1, Tustin PI, DPF taps);
* the discrete loop gain's margins vs python-control on the same loop built from
  transfer functions;
* eigenvalues vs the decay (or growth) of a simulated impulse response.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import control
import numpy as np
import pytest

from hil.design import predict_dt
from hil.design.fracdelay import delay_taps
from hil.design.locus import loop_margins
from hil.design.plant import Plant, load_plant
from hil.design.predict_dt import BenchTiming
from hil.errors import DesignError
from hil.loop.bench import load_bench

ROOT = Path(__file__).resolve().parents[1]
G_PAPER, TAU_PAPER = 0.3292, 2.1721e-4
TS = 5e-5


@pytest.fixture(scope="module")
def plant() -> Plant:
    return load_plant(ROOT / "designs/stage-paper.yaml")


def bench_sim(plant: Plant, g: float, tau: float, kp: float, ki: float, timing: BenchTiming,
              r: np.ndarray) -> np.ndarray:
    """The loop as the contract describes it, from python-control's ZOH transfer function."""
    gz = control.sample_system(control.tf(plant.num, plant.den), timing.ts_s, method="zoh")
    num = np.asarray(gz.num[0][0], float)
    den = np.asarray(gz.den[0][0], float)
    num = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    den = den / den[0]
    n = den.size - 1
    taps = delay_taps(tau, timing.ts_s, timing.interp_order) if g else None
    d = timing.link_delay_samples + timing.compute_delay_samples
    steps = r.size
    y = np.zeros(steps)
    u = np.zeros(steps)
    v = np.zeros(steps)
    integ, e_prev = 0.0, 0.0
    for k in range(steps):
        acc = 0.0
        for i in range(1, n + 1):
            if k - i >= 0:
                acc += num[i] * v[k - i] - den[i] * y[k - i]
        y[k] = acc
        e = r[k] - y[k]
        integ += ki * timing.ts_s / 2 * (e + e_prev)
        e_prev = e
        yd = 0.0
        if taps is not None:
            for i, c in enumerate(taps.taps):
                j = k - taps.first - i
                yd += c * (y[j] if j >= 0 else 0.0)
        u[k] = kp * e + integ + (g * (y[k] - yd) if taps is not None else 0.0)
        v[k] = u[k - d] if k - d >= 0 else 0.0   # held from SYNC k to SYNC k+1
    return y


def test_zoh_matches_python_control(plant: Plant) -> None:
    zd = predict_dt.zoh(plant, TS)
    gz = control.sample_system(control.tf(plant.num, plant.den), TS, method="zoh")
    f = np.array([1.0, 100.0, 1000.0, 1600.0, 5000.0, 9999.0])
    z = np.exp(2j * np.pi * f * TS)
    ref = np.array([complex(gz(zz)) for zz in z])
    np.testing.assert_allclose(predict_dt.zoh_response(zd, z), ref, rtol=1e-9)


@pytest.mark.parametrize("timing", [BenchTiming(TS), BenchTiming(TS, 3, 0), BenchTiming(TS, 1, 2),
                                    BenchTiming(TS, 1, 0, 0), BenchTiming(TS, 3, 2, 0)])
@pytest.mark.parametrize(("g", "tau", "kp", "ki"),
                         [(G_PAPER, TAU_PAPER, 0.3, 2800.0), (0.0, 0.0, 0.3, 1500.0)])
def test_closed_loop_matches_difference_equations(plant: Plant, timing: BenchTiming, g: float,
                                                  tau: float, kp: float, ki: float) -> None:
    cl = predict_dt.closed_loop(plant, g, tau, kp, ki, timing)
    rng = np.random.default_rng(5)
    r = np.concatenate([np.ones(200), rng.normal(size=300)])
    y_ref = bench_sim(plant, g, tau, kp, ki, timing, r)
    np.testing.assert_allclose(cl.simulate(r), y_ref, atol=1e-9 * np.max(np.abs(y_ref)))


@pytest.mark.parametrize("cdelay", [1, 0])
def test_state_space_and_loop_gain_agree(plant: Plant, cdelay: int) -> None:
    timing = BenchTiming(TS, compute_delay_samples=cdelay)
    cl = predict_dt.closed_loop(plant, G_PAPER, TAU_PAPER, 0.3, 2800.0, timing)
    model = predict_dt.discrete_model(plant, G_PAPER, TAU_PAPER, timing)
    w = 2 * np.pi * np.array([10.0, 300.0, 766.0, 1500.0, 4000.0, 9000.0])
    z = np.exp(1j * w * TS)
    eye = np.eye(cl.a.shape[0])
    t_ss = np.array([cl.c @ np.linalg.solve(zz * eye - cl.a, cl.b) for zz in z])
    np.testing.assert_allclose(model.closed(0.3, 2800.0, w), t_ss, rtol=1e-8)


@pytest.mark.filterwarnings("ignore:stability_margins")
def test_discrete_margins_match_python_control(plant: Plant) -> None:
    timing = BenchTiming(TS)
    kp, ki = 0.3, 2800.0
    z = control.tf([1, 0], [1], TS)
    gz = control.sample_system(control.tf(plant.num, plant.den), TS, method="zoh")
    taps = delay_taps(TAU_PAPER, TS, 1)
    fd = 1.0
    for i, c in enumerate(taps.taps):
        fd = fd - c * z ** (-(taps.first + i))
    fd = G_PAPER * fd
    gd = gz / z
    p = control.minreal(gd / (1 - gd * fd), verbose=False)
    cz = kp + ki * TS / 2 * (z + 1) / (z - 1)
    gm, pm, _, _ = control.margin(cz * p)
    m = loop_margins(predict_dt.discrete_model(plant, G_PAPER, TAU_PAPER, timing), kp, ki)
    assert m.gm_db == pytest.approx(20 * np.log10(gm), abs=1e-3)
    assert m.pm_deg == pytest.approx(pm, abs=1e-2)


@pytest.mark.parametrize(("kp", "ki"), [(0.3, 2800.0), (1.2, 9000.0)])
def test_eigenvalues_match_impulse_response_decay(plant: Plant, kp: float, ki: float) -> None:
    cl = predict_dt.closed_loop(plant, G_PAPER, TAU_PAPER, kp, ki, BenchTiming(TS))
    rho = cl.spectral_radius()
    r = np.zeros(600)
    r[0] = 1.0
    y = cl.simulate(r)
    win = 40
    ks = np.arange(100, 500, win)
    peaks = np.array([np.max(np.abs(y[k:k + win])) for k in ks])
    slope = np.polyfit(ks, np.log(peaks), 1)[0]
    assert slope == pytest.approx(np.log(rho), rel=0.03, abs=2e-3)
    assert (rho < 1.0) == (kp == 0.3)


def test_discrete_predictions_of_the_paper_gains(plant: Plant) -> None:
    timing = load_bench(ROOT / "benches/emulated.yaml").timing()
    d = predict_dt.predict_discrete(plant, G_PAPER, TAU_PAPER, 0.3, 2800.0, timing)
    assert d["stable"] and d["spectral_abscissa"] < 0
    # the sampled loop has less phase margin than the continuous one (1.5 samples of lag)
    assert 45 < d["pm_deg"] < 64
    # step figures from an independent simulation of the same loop
    y = bench_sim(plant, G_PAPER, TAU_PAPER, 0.3, 2800.0, timing, np.ones(2000))
    t = np.arange(2000) * TS
    over = (y.max() - 1) * 100
    assert d["overshoot_pct"] == pytest.approx(over, rel=1e-6)
    i10, i90 = np.argmax(y >= 0.1), np.argmax(y >= 0.9)
    assert t[i90] - t[i10] - TS <= d["rise_s"] <= t[i90] - t[i10] + TS


def test_link_delay_from_bench(tmp_path: Path) -> None:
    bench = load_bench(ROOT / "benches/emulated.yaml")
    box = dict(bench.box)
    box["link"] = {**box.get("link", {}), "delay_samples": 2}
    assert replace(bench, box=box).timing().link_delay_samples == 2
    box["link"] = {"delay_samples": -1}
    with pytest.raises(DesignError, match=r"box\.link\.delay_samples"):
        replace(bench, box=box).timing()


@pytest.mark.parametrize("compute", [1, 0])
def test_plant_input_margins_against_the_closed_loop_eigenvalues(plant: Plant,
                                                                 compute: int) -> None:
    """The loop broken at the plant input: design.md gives GM 5.9 dB, PM 48.8 deg for the
    paper's gains with one sample of computation delay. Independently, the plant scaled by
    the gain margin (an actuator gain error, which both PI and DPF see) puts the sampled
    closed loop's spectral radius on the unit circle: just below it stable, above unstable."""
    timing = BenchTiming(TS, compute_delay_samples=compute)
    out = predict_dt.predict_discrete(plant, G_PAPER, TAU_PAPER, 0.3, 2800.0, timing)
    if compute == 1:
        assert out["gm_plant_input_db"] == pytest.approx(5.9, abs=0.05)
        assert out["pm_plant_input_deg"] == pytest.approx(48.8, abs=0.05)
    k = 10 ** (out["gm_plant_input_db"] / 20)
    rho = []
    for scale in (k * 0.999, k * 1.001):
        p = Plant(np.asarray(plant.num) * scale, plant.den, name="scaled")
        rho.append(predict_dt.closed_loop(p, G_PAPER, TAU_PAPER, 0.3, 2800.0,
                                          timing).spectral_radius())
    assert rho[0] < 1.0 < rho[1]
    # the outer-loop margin (DPF loop closed) is a different, larger figure here
    assert out["gm_db"] > out["gm_plant_input_db"] + 1.0
