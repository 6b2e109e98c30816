"""Plant variants (the loaded stage) and the resonance sweep."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hil.design import variants
from hil.design.plant import Plant, load_plant
from hil.design.predict_dt import BenchTiming, closed_loop
from hil.errors import DesignError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plant() -> Plant:
    return load_plant(ROOT / "designs/stage-paper.yaml")


def test_resonance_definition(plant: Plant) -> None:
    res = variants.resonance(plant)
    # |p| of -1556.885 +/- j9768.712 (design.md), over 2 pi
    assert res.natural_hz == pytest.approx(np.hypot(1556.885, 9768.712) / (2 * np.pi), rel=1e-6)
    assert res.zeta == pytest.approx(1556.885 / np.hypot(1556.885, 9768.712), rel=1e-6)
    f = np.linspace(1000, 2000, 100001)
    assert res.peak_hz == pytest.approx(f[np.argmax(np.abs(plant.freqresp(f)))], abs=0.5)


def test_loaded_plant_file_is_the_documented_move(plant: Plant) -> None:
    loaded = load_plant(ROOT / "designs/stage-loaded.yaml")
    k = 1415.0 / 1616.0
    r0, r1 = variants.resonance(plant), variants.resonance(loaded)
    assert r1.natural_hz / r0.natural_hz == pytest.approx(k, rel=1e-9)
    # an added mass: the damping coefficient 2 zeta w_n / (1 / m) stays, so zeta falls by k
    assert r1.zeta == pytest.approx(r0.zeta * k, rel=1e-9)
    c0 = -2 * r0.pole.real   # 2 zeta w_n of the monic pair = c / m; m grows by 1 / k^2
    assert -2 * r1.pole.real == pytest.approx(c0 * k * k, rel=1e-9)
    assert loaded.dc_gain() == pytest.approx(plant.dc_gain(), rel=1e-12)
    # the real pole and the zeros stay
    assert np.min(np.abs(loaded.poles() - plant.poles()[2])) < 1e-6
    z0 = np.sort_complex(np.roots(np.trim_zeros(plant.num, "f")))
    z1 = np.sort_complex(np.roots(np.trim_zeros(loaded.num, "f")))
    np.testing.assert_allclose(z1, z0, rtol=1e-9)
    again = variants.loaded_plant(plant)
    np.testing.assert_allclose(again.den, loaded.den, rtol=1e-12)
    np.testing.assert_allclose(again.num, loaded.num, rtol=1e-12)


def test_gain_loss_variant_file(plant: Plant) -> None:
    gl = load_plant(ROOT / "designs/stage-loaded-gainloss.yaml")
    loaded = load_plant(ROOT / "designs/stage-loaded.yaml")
    np.testing.assert_allclose(gl.den, loaded.den, rtol=1e-12)
    assert gl.dc_gain() == pytest.approx(variants.LOADED_GAIN_LOSS * plant.dc_gain(),
                                         rel=1e-12)
    again = variants.loaded_plant(plant, variants.LOADED_GAIN_LOSS)
    np.testing.assert_allclose(again.num, gl.num, rtol=1e-12)


def test_continuous_loop_lost_near_991_hz(plant: Plant) -> None:
    """design.md: with the added mass the continuous loop loses stability near a 991 Hz
    resonance; checked by a second method, the loop sampled at 500 kHz without delay."""
    args = (0.3292, 2.1721e-4, 0.3, 2800.0)
    low = variants.lowest_stable(plant, *args, BenchTiming(5e-5), "continuous", tol=1e-4)
    assert low["paper_hz"] == pytest.approx(991.0, abs=1.5)
    fine = BenchTiming(2e-6, interp_order=3, compute_delay_samples=0)
    for scale, stable in ((low["scale"] + 0.004, True), (low["scale"] - 0.004, False)):
        cl = closed_loop(variants.move_resonance(plant, scale), *args, fine)
        assert (cl.spectral_radius() < 1.0) == stable


def test_lowest_stable_resonance_bracketed_by_simulation(plant: Plant) -> None:
    """The discrete stability boundary of the paper's design, checked by simulated growth."""
    timing = BenchTiming(5e-5)
    args = (0.3292, 2.1721e-4, 0.3, 2800.0)
    low = variants.lowest_stable(plant, *args, timing, "discrete", tol=1e-3)
    assert low["scale"] is not None and 0.3 < low["scale"] < 1.0
    for scale, grows in ((low["scale"] + 0.01, False), (low["scale"] - 0.01, True)):
        cl = closed_loop(variants.move_resonance(plant, scale), *args, timing)
        r = np.zeros(4000)
        r[0] = 1.0
        y = cl.simulate(r)
        late, early = np.max(np.abs(y[3000:])), np.max(np.abs(y[500:1000]))
        assert (late > early) == grows


def test_sweep_rows(plant: Plant) -> None:
    res = variants.resonance_sweep(plant, 0.3292, 2.1721e-4, 0.3, 2800.0, BenchTiming(5e-5),
                                   [1.0, 0.8756])
    r0, r1 = res["rows"]
    assert r0["paper_hz"] == pytest.approx(1616.0)
    assert r1["paper_hz"] == pytest.approx(1415.0, abs=0.1)
    assert r0["continuous"]["bandwidth_hz"] == pytest.approx(721, rel=0.01)
    assert r0["continuous"]["stable"] and r1["discrete"]["stable"]
    lows = res["lowest_stable"]
    assert lows["continuous"]["paper_hz"] < 1415 and lows["discrete"]["paper_hz"] < 1415


def test_no_resonance_is_an_error() -> None:
    with pytest.raises(DesignError, match="no complex pole pair"):
        variants.move_resonance(Plant.from_coeffs([1.0], [1.0, 3.0, 2.0]), 0.9)
    with pytest.raises(DesignError, match="scale must be > 0"):
        variants.move_resonance(Plant.from_coeffs([1.0], [1.0, 1.0, 100.0]), 0.0)
