"""e_m of triangles from the sampled-loop model (hil.design.tracking) against a simulation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hil.design import predict_dt
from hil.design.plant import load_plant
from hil.design.tracking import triangle, triangle_em, triangle_response
from hil.errors import DesignError

ROOT = Path(__file__).resolve().parents[1]
TIMING = predict_dt.BenchTiming(5e-5)


@pytest.mark.parametrize(("g", "tau", "kp", "ki", "f"), [
    (0.3292, 2.1721e-4, 0.3, 2800.0, 100.0),
    (0.3292, 2.1721e-4, 0.3, 2800.0, 250.0),
    (0.0, 0.0, 0.3, 1500.0, 100.0),
])
def test_steady_state_matches_the_simulated_recurrence(g: float, tau: float, kp: float,
                                                       ki: float, f: float) -> None:
    plant = load_plant(ROOT / "designs/stage-paper.yaml")
    model = predict_dt.discrete_model(plant, g, tau, TIMING)
    r, y = triangle_response(model, kp, ki, f)
    p = r.size
    cl = predict_dt.closed_loop(plant, g, tau, kp, ki, TIMING)
    ys = cl.simulate(np.tile(r, 60))
    np.testing.assert_allclose(ys[-p:], y, atol=1e-6)
    # e_m by the definition (every shift) on the simulated last periods
    last = ys[-p:]
    em = min(np.abs(last - np.roll(r, k)).max() for k in range(p + 1)) / (r.max() - r.min())
    assert triangle_em(model, kp, ki, f) == pytest.approx(100 * em, abs=1e-3)


def test_paper_gains_give_design_md_figures() -> None:
    # design.md: sampled loop, one sample of computation delay: 1.83 % / 4.53 %
    plant = load_plant(ROOT / "designs/stage-paper.yaml")
    model = predict_dt.discrete_model(plant, 0.3292, 2.1721e-4, TIMING)
    assert triangle_em(model, 0.3, 2800.0, 100.0) == pytest.approx(1.83, abs=0.01)
    assert triangle_em(model, 0.3, 2800.0, 250.0) == pytest.approx(4.53, abs=0.01)


def test_triangle_needs_a_whole_period() -> None:
    assert triangle(4).tolist() == [0.0, 0.5, 1.0, 0.5]
    plant = load_plant(ROOT / "designs/stage-paper.yaml")
    model = predict_dt.discrete_model(plant, 0.0, 0.0, TIMING)
    with pytest.raises(DesignError, match="whole number of samples"):
        triangle_em(model, 0.3, 1500.0, 300.0)
