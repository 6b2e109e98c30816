"""The emulator's linear plant against scipy's ZOH discretisation of the transfer function."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.signal as sig

from drivers.emulator import StageModel
from hil.design.plant import Plant, save_plant
from hil.loop.bench import load_bench
from hil.loop.emulatorconfig import emulator_config, emulator_config_from_bench

ROOT = Path(__file__).resolve().parents[1]
TS = 5.0e-5


def _cfg(plant_file: Path, **extra: Any) -> Any:
    data = {"plant": str(plant_file), "seed": 3, "ideal": True, **extra}
    return emulator_config(data, "test-bench.yaml", ROOT)


def _reference(plant: Plant, u: np.ndarray) -> np.ndarray:
    """y_k of the contract (u_k applied after y_k is sampled) from cont2discrete + lfilter."""
    num = np.trim_zeros(plant.num, "f")
    numd, dend, _ = sig.cont2discrete((num, plant.den), TS, method="zoh")
    out: np.ndarray = sig.lfilter(np.ravel(numd), dend, u)
    return out


def _run(model: StageModel, u: np.ndarray) -> np.ndarray:
    return np.array([model.sample_and_apply_volts(float(x)) for x in u])


PLANTS = ["designs/stage-paper.yaml", "designs/stage-loaded.yaml"]


@pytest.mark.parametrize("plant_file", PLANTS)
def test_step_response_equals_zoh_discretisation(plant_file: str) -> None:
    cfg = _cfg(ROOT / plant_file)
    model = StageModel(cfg, TS)
    u = np.full(3000, 2.5)
    y = _run(model, u)
    ref = _reference(cfg.plant, u)
    assert y[0] == 0.0                      # nothing seen yet at the first SYNC
    assert np.max(np.abs(y - ref)) <= 1e-9 * np.max(np.abs(ref))
    # settles to G(0) * 2.5
    assert y[-1] == pytest.approx(2.5 * cfg.plant.dc_gain(), rel=1e-9)


@pytest.mark.parametrize("plant_file", PLANTS)
def test_frequency_response_equals_zoh_discretisation(plant_file: str) -> None:
    cfg = _cfg(ROOT / plant_file)
    model = StageModel(cfg, TS)
    n = 8000                                 # 0.4 s: the impulse response has died out
    u = np.zeros(n)
    u[0] = 1.0
    h = _run(model, u)
    assert abs(h[-1]) < 1e-12 * np.max(np.abs(h))
    f = np.linspace(1.0, 4000.0, 200)
    w = 2 * np.pi * f * TS
    h_model = np.exp(-1j * np.outer(w, np.arange(n))) @ h
    num = np.trim_zeros(cfg.plant.num, "f")
    numd, dend, _ = sig.cont2discrete((num, cfg.plant.den), TS, method="zoh")
    _, h_ref = sig.freqz(np.ravel(numd), dend, worN=w)
    assert np.max(np.abs(h_model - h_ref) / np.abs(h_ref)) <= 1e-9
    # and the ZOH response tracks the continuous plant at low frequency
    assert abs(h_model[0] / cfg.plant.freqresp(1.0)[()] - 1) < 1e-3


def test_random_input_two_resonance_plant(tmp_path: Path) -> None:
    """A 5th-order plant (two resonances) exercises the generated update for any n."""
    z1, w1, z2, w2 = 0.05, 2 * np.pi * 1600, 0.03, 2 * np.pi * 4200
    den = np.polymul(np.polymul([1, 2 * z1 * w1, w1**2], [1, 2 * z2 * w2, w2**2]), [1, 5000])
    num = [0.0, 0.0, 0.0, 1e3, 0.0, 0.736 * den[-1]]
    save_plant(Plant.from_coeffs(num, den, name="two-res"), tmp_path / "p.yaml")
    cfg = _cfg(tmp_path / "p.yaml")
    model = StageModel(cfg, TS)
    u = np.random.default_rng(0).uniform(0, 10, 4000)
    y = _run(model, u)
    # reference: partial fractions, each simple pole r/(s - p) held exactly over Ts
    # (the direct-form filter of cont2discrete's 5th-order polynomial loses ~1e-8 here)
    r, p, _ = sig.residue(np.trim_zeros(cfg.plant.num, "f"), cfg.plant.den)
    e = np.exp(p * TS)
    g = (e - 1.0) / p
    x = np.zeros(p.size, dtype=complex)
    ref = np.empty(u.size)
    for k, uk in enumerate(u):
        ref[k] = (r * x).sum().real
        x = e * x + g * uk
    assert np.max(np.abs(y - ref)) <= 1e-9 * np.max(np.abs(ref))
    # and cont2discrete agrees to its own accuracy
    assert np.max(np.abs(_reference(cfg.plant, u) - ref)) <= 1e-7 * np.max(np.abs(ref))


def test_biproper_plant_samples_the_held_input(tmp_path: Path) -> None:
    """G = (s + 2a)/(s + a): D = 1; the sample at SYNC k sees u_{k-1} (held until then)."""
    a = 3000.0
    save_plant(Plant.from_coeffs([1.0, 2 * a], [1.0, a], name="lead"), tmp_path / "p.yaml")
    cfg = _cfg(tmp_path / "p.yaml")
    model = StageModel(cfg, TS)
    u = np.random.default_rng(1).uniform(0, 5, 500)
    y = _run(model, u)
    numd, dend, _ = sig.cont2discrete(([1.0, 2 * a], [1.0, a]), TS, method="zoh")
    ref = sig.lfilter(np.ravel(numd), dend, u)   # y_k = C x_k + D u_k
    d = 1.0
    u_held = np.concatenate([[0.0], u[:-1]])
    expected = ref - d * u + d * u_held            # the sample sees the command held before
    assert np.max(np.abs(y - expected)) <= 1e-9 * np.max(np.abs(ref))


def test_codes_are_the_quantised_linear_response() -> None:
    """Through the code interface (the frames' int16 codes) with effects off."""
    cfg = _cfg(ROOT / "designs/stage-paper.yaml")
    model = StageModel(cfg, TS)
    lsb = 10.0 / 65535
    codes = np.random.default_rng(2).integers(1000, 60000, 3000)
    y_codes = np.array([model.sample_and_apply(int(c)) for c in codes])
    ref = _reference(cfg.plant, codes * lsb)
    expected = np.clip(np.floor(ref / lsb + 0.5), 0, 65535)
    assert np.array_equal(y_codes, expected)


def test_loaded_bench_moves_the_resonance_down() -> None:
    """The loaded bench's stage peaks lower, by the paper's ratio 1415/1616 (IV.D)."""
    peaks = []
    for name in ("emulated", "emulated-loaded"):
        cfg = emulator_config_from_bench(load_bench(ROOT / f"benches/{name}.yaml")).ideal_copy()
        model = StageModel(cfg, TS)
        u = np.zeros(3000)
        u[0] = 1.0
        h = _run(model, u)
        f = np.arange(800.0, 2500.0, 2.0)
        mag = np.abs(np.exp(-2j * np.pi * np.outer(f * TS, np.arange(h.size))) @ h)
        peaks.append(f[np.argmax(mag)])
    assert peaks[1] / peaks[0] == pytest.approx(1415 / 1616, rel=0.015)
