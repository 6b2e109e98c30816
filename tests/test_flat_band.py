"""The +/-1 dB flat band beside the -3 dB bandwidth (issue 10, Must 5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hil.design.locus import bandwidth, continuous_model, flat_band
from hil.design.plant import load_plant
from hil.review.signals import flat_band_hz, h1_estimate

ROOT = Path(__file__).resolve().parents[1]


def test_first_order_flat_band_is_analytic() -> None:
    # |T| = 1 / sqrt(1 + (f/fc)^2) is -1 dB at fc sqrt(10^0.1 - 1)
    f = np.linspace(0.0, 5000.0, 5001)
    mag_db = -10 * np.log10(1 + (f / 1000.0) ** 2)
    assert flat_band_hz(f, mag_db) == pytest.approx(1000.0 * np.sqrt(10**0.1 - 1), rel=1e-4)
    assert flat_band_hz(f, mag_db, tol_db=3.0) == pytest.approx(
        1000.0 * np.sqrt(10**0.3 - 1), rel=1e-4)


def test_a_shelf_between_minus_1_and_minus_3_db_ends_the_flat_band() -> None:
    # the joint design's old |T|: -1.5 dB from 300 Hz to 1400 Hz, then falling
    f = np.linspace(0.0, 3000.0, 3001)
    mag_db = np.interp(f, [0.0, 300.0, 1400.0, 1600.0, 3000.0], [0.0, -1.5, -1.5, -6.0, -20.0])
    assert flat_band_hz(f, mag_db) == pytest.approx(200.0, abs=1e-6)
    bw = f[np.flatnonzero(mag_db < -3.0)[0]]
    assert bw > 1400.0
    # a peak above +1 dB ends it as well
    peak = np.where((f > 500) & (f < 600), 2.0, 0.0)
    assert 499.0 <= flat_band_hz(f, peak) <= 501.0
    assert flat_band_hz(f, np.zeros_like(f)) is None


def test_h1_estimate_reports_the_flat_band() -> None:
    rng = np.random.default_rng(3)
    fs = 20_000.0
    r = rng.normal(size=2**16)
    # y = first-order low pass at 1 kHz (bilinear), so the flat band is ~509 Hz
    from scipy import signal

    b, a = signal.bilinear([2 * np.pi * 1000.0], [1.0, 2 * np.pi * 1000.0], fs)
    y = signal.lfilter(b, a, r)
    fr = h1_estimate(r, y, fs, (10.0, 5000.0))
    s = fr.summary()
    assert s["flat_band_1db_hz"] == pytest.approx(509.0, rel=0.05)
    assert s["flat_band_1db_hz"] < s["bandwidth_hz"]


def test_design_flat_band_below_the_bandwidth_and_on_the_curve() -> None:
    plant = load_plant(ROOT / "designs/stage-paper.yaml")
    model = continuous_model(plant, 0.3292, 2.1721e-4)
    w1 = flat_band(model, 0.3, 2800.0)
    assert w1 < bandwidth(model, 0.3, 2800.0)
    t = np.abs(model.closed(0.3, 2800.0, [w1 * 0.999, w1]))
    assert 20 * np.log10(t[1]) == pytest.approx(-1.0, abs=1e-6) or \
        20 * np.log10(t[1]) == pytest.approx(1.0, abs=1e-6)
    assert abs(20 * np.log10(t[0])) <= 1.0
