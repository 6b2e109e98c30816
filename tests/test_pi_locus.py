"""Stability boundary locus, critical frequency, margins and region, against independent methods.

References: the paper's closed forms (eqs. 17-18, 23-25, 50, 56-59) for the third-order
plant, python-control for the delay-free PI loop, and a brute-force dense-grid
evaluation of the loop gain coded here.
"""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from hil.design import locus, pi
from hil.design.plant import Plant, load_plant
from hil.design.predict_dt import BenchTiming, discrete_model
from hil.errors import DesignError

ROOT = Path(__file__).resolve().parents[1]
G_PAPER, TAU_PAPER = 0.3292, 2.1721e-4


@pytest.fixture(scope="module")
def plant() -> Plant:
    return load_plant(ROOT / "designs/stage-paper.yaml")


@pytest.fixture(scope="module")
def model(plant: Plant) -> locus.FreqModel:
    return locus.continuous_model(plant, G_PAPER, TAU_PAPER)


def _paper_xy(plant: Plant, g: float, tau: float, w: np.ndarray) -> tuple[np.ndarray, ...]:
    """X, Y of eq. (50) written out for the third-order plant."""
    b2, b1, b0 = plant.num[-3:]
    a2, a1, a0 = plant.den[1:]
    c, s = np.cos(tau * w), np.sin(tau * w)
    x = g * b1 * w**2 * c + (g * b2 * w**3 - g * b0 * w) * s - w**4 + (a1 - g * b1) * w**2
    y = (-g * b1 * w**2 * s + (g * b2 * w**3 - g * b0 * w) * c + (a2 - g * b2) * w**3
         - (a0 - g * b0) * w)
    return x, y, b2, b1, b0


@pytest.mark.parametrize(("a", "phi_deg"), [(1.0, 0.0), (2.0, 0.0), (1.0, 60.0), (1.5, 30.0)])
def test_boundary_matches_paper_closed_form(plant: Plant, model: locus.FreqModel, a: float,
                                            phi_deg: float) -> None:
    w = np.linspace(50.0, 12000.0, 400)
    x, y, b2, b1, b0 = _paper_xy(plant, G_PAPER, TAU_PAPER, w)
    phi = np.radians(phi_deg)
    m = x * np.cos(phi) - y * np.sin(phi)          # eq. (25)
    n = x * np.sin(phi) + y * np.cos(phi)
    den = -w * a * ((b2 * w**2 - b0) ** 2 + b1**2 * w**2)
    kp_ref = (b1 * w * m + (b2 * w**2 - b0) * n) / den            # eq. (23)
    ki_ref = ((b2 * w**2 - b0) * w * m - b1 * w**2 * n) / den     # eq. (24)
    kp, ki = locus.boundary(model, w, a, phi)
    np.testing.assert_allclose(kp, kp_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ki, ki_ref, rtol=1e-9, atol=1e-6)


def test_critical_frequency_matches_eq21(plant: Plant, model: locus.FreqModel) -> None:
    b2, b1, b0 = plant.num[-3:]
    a2, a1, a0 = plant.den[1:]
    g, tau = G_PAPER, TAU_PAPER

    def eq21(w: float) -> float:  # Appendix C, eqs. (56)-(59)
        nr, ni = -b2 * w**2 + b0, b1 * w
        dr = g * (b2 * w**2 - b0) * (1 - np.cos(tau * w)) + g * b1 * w * np.sin(tau * w) + (
            -a2 * w**2 + a0)
        di = (g * (b2 * w**2 - b0) * np.sin(tau * w) + g * b1 * w * np.cos(tau * w)
              - g * b1 * w + (-(w**3) + a1 * w))
        return float(ni * dr - di * nr)

    grid = np.linspace(100.0, 20000.0, 20000)
    vals = np.array([eq21(w) for w in grid])
    i = int(np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0])
    w_ref = brentq(eq21, grid[i], grid[i + 1], xtol=1e-10)
    w_c = locus.critical_frequency(model)
    assert w_c == pytest.approx(w_ref, rel=1e-9)
    p = locus.outer_plant(plant, g, tau, 1j * w_c)
    assert np.degrees(np.angle(p)) == pytest.approx(-180.0, abs=1e-6) or np.degrees(
        np.angle(p)) == pytest.approx(180.0, abs=1e-6)
    gw, hw = locus.critical_curves(plant, g, tau, np.array([w_c]))
    assert gw[0] == pytest.approx(hw[0], rel=1e-6)


def test_pi_alone_margins_and_bandwidth_match_python_control(plant: Plant) -> None:
    kp, ki = 0.3, 1500.0
    gs = control.tf(plant.num, plant.den)
    lg = control.tf([kp, ki], [1, 0]) * gs
    gm, pm, _wpc, _wgc = control.margin(lg)
    bw_ref = control.bandwidth(control.feedback(lg, 1))
    m0 = locus.continuous_model(plant)
    mine = locus.loop_margins(m0, kp, ki)
    assert mine.gm_db == pytest.approx(20 * np.log10(gm), abs=1e-4)
    assert mine.pm_deg == pytest.approx(pm, abs=1e-4)
    assert locus.bandwidth(m0, kp, ki) == pytest.approx(bw_ref, rel=1e-4)
    # design.md facts
    assert locus.bandwidth(m0, kp, ki) / (2 * np.pi) == pytest.approx(218, rel=0.01)
    assert mine.gm_db == pytest.approx(11.5, abs=0.2)
    assert mine.pm_deg == pytest.approx(79, abs=1.0)


def test_pi_dpf_margins_against_dense_grid(plant: Plant, model: locus.FreqModel) -> None:
    kp, ki = 0.3, 2800.0
    w = np.linspace(10.0, 60000.0, 2_000_001)
    s = 1j * w
    gs = np.polyval(plant.num, s) / np.polyval(plant.den, s)
    lg = (kp + ki / s) * gs / (1 - gs * G_PAPER * (1 - np.exp(-s * TAU_PAPER)))
    ph = np.angle(lg)
    i_pc = np.flatnonzero((np.sign(lg.imag[:-1]) != np.sign(lg.imag[1:])) & (lg.real[:-1] < 0))
    gm_ref = -20 * np.log10(np.abs(lg[i_pc[0]]))
    i_gc = np.flatnonzero(np.diff(np.sign(np.abs(lg) - 1)) != 0)
    pm_ref = 180 + np.degrees(ph[i_gc[0]])
    m = locus.loop_margins(model, kp, ki)
    assert m.gm_db == pytest.approx(gm_ref, abs=1e-3)
    assert m.pm_deg == pytest.approx(pm_ref, abs=1e-2)
    t = np.abs(lg / (1 + lg))
    bw_ref = w[np.argmax(t < 10 ** (-3 / 20))]
    assert locus.bandwidth(model, kp, ki) == pytest.approx(bw_ref, abs=0.05)
    # design.md facts
    assert locus.bandwidth(model, kp, ki) / (2 * np.pi) == pytest.approx(721, rel=0.01)
    assert m.gm_db == pytest.approx(9.5, abs=0.2)
    assert m.pm_deg == pytest.approx(64, abs=1.0)


def _region_consistency(model: locus.FreqModel, region: locus.Region, seed: int) -> None:
    """The polygon test and the direct margins agree away from the boundary."""
    rng = np.random.default_rng(seed)
    kp_lo, kp_hi, _, ki_hi = region.bbox()
    pts = np.column_stack([rng.uniform(kp_lo, kp_hi, 120), rng.uniform(1.0, ki_hi, 120)])
    inside = region.contains(pts[:, 0], pts[:, 1])
    agree = 0
    for (kp, ki), ins in zip(pts, inside, strict=True):
        m = locus.loop_margins(model, float(kp), float(ki))
        slack = min(m.gm_db - region.gm_db, m.pm_deg - region.pm_deg)
        if abs(m.gm_db - region.gm_db) < 0.05 or abs(m.pm_deg - region.pm_deg) < 0.2:
            continue  # on the boundary: either answer is fine
        assert ins == (slack > 0), (kp, ki, m)
        agree += 1
    assert agree > 60
    assert inside.any()


def test_region_agrees_with_direct_margins(model: locus.FreqModel) -> None:
    region = locus.margin_region(model, 6.0, 60.0)
    _region_consistency(model, region, 1)
    res = locus.inside(0.3, 2800.0, region, model)
    assert res.in_region and res.margins_ok
    out = locus.inside(0.8, 3500.0, region, model)
    assert not out.in_region and not out.margins_ok


def test_discrete_region_agrees_with_direct_margins(plant: Plant) -> None:
    dm = discrete_model(plant, G_PAPER, TAU_PAPER, BenchTiming(5e-5), n=2000)
    _region_consistency(dm, locus.margin_region(dm, 6.0, 45.0), 2)


def test_any_order_plant_two_resonances() -> None:
    """A fifth-order stage (second resonance at 4.5 kHz): the locus solves Delta(jw) = 0."""
    base = load_plant(ROOT / "designs/stage-paper.yaml")
    wn2, z2 = 2 * np.pi * 4500, 0.05
    p5 = Plant.from_coeffs(np.polymul(base.num, [wn2**2]),
                           np.polymul(base.den, [1, 2 * z2 * wn2, wn2**2]), name="two-res")
    mod = locus.continuous_model(p5, G_PAPER, TAU_PAPER)
    w = np.linspace(100, locus.critical_frequency(mod), 50)
    a, phi = 2.0, np.radians(20)
    kp, ki = locus.boundary(mod, w, a, phi)
    s = 1j * w
    gs = p5(s)
    delta = 1 + a * np.exp(-1j * phi) * (kp + ki / s) * gs / (
        1 - gs * G_PAPER * (1 - np.exp(-s * TAU_PAPER)))
    assert np.max(np.abs(delta)) < 1e-9
    _region_consistency(mod, locus.margin_region(mod, 6.0, 60.0), 3)


def test_best_in_region_respects_peak_and_margins(model: locus.FreqModel) -> None:
    region = locus.margin_region(model, 6.0, 60.0)
    c = pi.best_in_region(model, region, peak_db_max=1.0)
    assert c.peak_db <= 1.0 + 1e-9
    m = locus.loop_margins(model, c.kp, c.ki)
    assert m.gm_db >= 6.0 - 1e-9 and m.pm_deg >= 60.0 - 1e-9
    # better than the paper's trial-and-error point
    assert c.bandwidth_hz > locus.bandwidth(model, 0.3, 2800.0) / (2 * np.pi)


def test_bad_margins_and_no_crossing(plant: Plant) -> None:
    with pytest.raises(DesignError, match="pm_deg < 180"):
        locus.margin_region(locus.continuous_model(plant), 6.0, 200.0)
    first_order = Plant.from_coeffs([1.0], [1.0, 10.0])
    with pytest.raises(DesignError, match="no critical frequency"):
        locus.critical_frequency(locus.continuous_model(first_order))


def test_passband_ripple_sees_a_resonance_on_a_dip() -> None:
    db = np.array([[0.0, -1.0, -2.5, -1.0, -4.0, 2.0],    # dip, re-rise 1.5 dB, then -3 dB
                   [0.0, 0.5, 0.8, -1.0, -3.5, -9.0]])    # monotone after a 0.8 dB peak
    mag = 10 ** (db / 20)
    below = mag < 10 ** (-3 / 20)
    i = np.argmax(below, axis=1)
    r = locus._ripple(mag, i, below[np.arange(2), i])
    np.testing.assert_allclose(r, [1.5, 0.8], atol=1e-12)
