"""DPF pole placement: the paper's target, other plants, unreachable targets.

The placed (tau, g) is checked with the independent Chebyshev-collocation
reference (hil.design.spectral) and with eq. (3) evaluated from the transfer function.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hil.design import spectral
from hil.design.dde import dpf_dde
from hil.design.placement import eq13_objective, place_dpf
from hil.design.plant import Plant, load_plant
from hil.errors import DesignError

ROOT = Path(__file__).resolve().parents[1]
TARGET = -3000 + 9769.9j
PAPER_TAU, PAPER_G = 2.1721e-4, 0.3292


@pytest.fixture(scope="module")
def stage() -> Plant:
    return load_plant(ROOT / "designs/stage-paper.yaml")


def reference_rightmost(plant: Plant, g: float, tau: float) -> complex:
    A, B = dpf_dde(plant, g)
    return complex(spectral.reference_roots(A, B, tau, count=1, N=48)[0])


def test_paper_target(stage: Plant) -> None:
    p = place_dpf(stage, TARGET)
    assert p.tau_s == pytest.approx(2.1734e-4, rel=2e-4)
    assert p.g == pytest.approx(0.32912, rel=2e-5)
    assert abs(p.tau_s / PAPER_TAU - 1) < 1e-3
    assert abs(p.g / PAPER_G - 1) < 1e-3
    assert p.residual < 1e-3
    assert p.rightmost_confirmed
    assert p.root == pytest.approx(TARGET, abs=1e-3)
    ref = reference_rightmost(stage, p.g, p.tau_s)
    assert abs(ref - TARGET) < 1e-6
    char = 1 - p.g * stage(TARGET) * (1 - np.exp(-TARGET * p.tau_s))
    assert abs(complex(char)) < 1e-10
    assert p.method["name"] == "direct"
    assert {"m", "tolerances", "starts", "box"} <= set(p.method)
    assert p.method["m"] == 20 and p.method["starts"] >= 1


def test_conjugate_target_gives_the_same_dpf(stage: Plant) -> None:
    a, b = place_dpf(stage, TARGET), place_dpf(stage, np.conj(TARGET))
    assert (a.tau_s, a.g) == pytest.approx((b.tau_s, b.g), rel=1e-12)
    assert b.root == pytest.approx(np.conj(TARGET), abs=1e-3)


def test_global_search_alone_reaches_the_same_point(stage: Plant) -> None:
    p = place_dpf(stage, TARGET, strategy="global")
    assert p.residual < 1e-3 and p.rightmost_confirmed
    assert p.tau_s == pytest.approx(2.17337e-4, rel=1e-5)
    assert eq13_objective(stage, TARGET, p.tau_s, p.g) < 1e-6


def test_unreachable_target_reports_closest_root(stage: Plant) -> None:
    with pytest.raises(DesignError, match=r"not reachable.*closest rightmost root reached is "
                                          r"-?\d.*rad/s \(tau = .* g = "):
        place_dpf(stage, -30000 + 9769.9j, strategy="direct")


def test_bad_targets(stage: Plant) -> None:
    with pytest.raises(DesignError, match="left half plane"):
        place_dpf(stage, 100 + 9000j)
    with pytest.raises(DesignError, match="strategy"):
        place_dpf(stage, TARGET, strategy="swarm")


def _two_resonances() -> Plant:
    """A 5th-order stage: modes at 1616 Hz and 4200 Hz plus an 8 kHz amplifier lag."""
    w1, w2 = 2 * np.pi * 1616, 2 * np.pi * 4200
    d1, d2 = np.array([1, 2 * 0.05 * w1, w1**2]), np.array([1, 2 * 0.03 * w2, w2**2])
    num = np.polyadd(np.polymul([0.6 * w1**2], d2), np.polymul([0.2 * w2**2], d1))
    lag = 2 * np.pi * 8000
    return Plant.from_coeffs(np.polymul(num, [lag]), np.polymul(np.polymul(d1, d2), [1, lag]),
                             name="two-resonance")


@pytest.mark.parametrize(
    ("plant", "g0", "tau0"),
    [
        (_two_resonances(), -0.2, 3e-4),
        (Plant.from_coeffs([1e8], [1.0, 200.0, 1e8], name="2nd-order"), -1.0, 4e-5),
        (Plant.from_coeffs([3e3], [1.0, 2e3], name="1st-order"), 0.5, 1e-3),
    ],
)
def test_other_plants(plant: Plant, g0: float, tau0: float) -> None:
    # a target known to be reachable: the rightmost root of a given (tau0, g0)
    target = reference_rightmost(plant, g0, tau0)
    p = place_dpf(plant, target)
    assert p.rightmost_confirmed and p.residual < 1e-3
    assert abs(reference_rightmost(plant, p.g, p.tau_s) - target) < 1e-5
