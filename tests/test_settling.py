"""A triangle's e_m is taken in its periodic steady state, and a run that is not there
says so (``not_settled``).

The emulator's Bouc-Wen hysteresis forgets where the run started by about a third per
10 um cycle, whatever the frequency, so one settling period leaves the first measured
periods' error high: the flag catches the drift between the first and the last measured
period, and the triangle's default of 10 settling periods reads the steady figure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from hil.design.designfile import load_design
from hil.loop import executive, experiments
from hil.loop.bench import load_bench
from hil.review.flags import SETTLED_SHARE, settling
from hil.review.metrics import metrics_of

ROOT = Path(__file__).resolve().parents[1]
FLOOR = {"e_m_pct": 0.06, "e_rms_pct": 0.02}


def test_settling_judges_the_first_against_the_last_period() -> None:
    assert settling([1.0, 1.0, 1.0], FLOOR) is None
    assert settling([1.3], FLOOR) is None                 # one period: nothing to compare
    d = settling([1.30, 1.25, 1.20], FLOOR)
    assert d is not None and d["change_pct_of_larger"] == pytest.approx(100 * 0.1 / 1.3)
    assert d["first_period_e_m_pct"] == 1.30 and d["last_period_e_m_pct"] == 1.20
    # within the share, or within 3 noise rms (0.06 %), is settled
    assert settling([1.0, 1.0 - 0.9 * SETTLED_SHARE], FLOOR) is None
    assert settling([0.50, 0.45], FLOOR) is None          # 10 % but 0.05 % < 3 x 0.02 %
    assert settling([0.50, 0.43], FLOOR) is not None
    assert settling([1.0, 1.2], FLOOR) is not None        # a drift up counts as well


def _triangle(tmp_path: Path, settle: int | None, name: str) -> dict[str, Any]:
    bench = load_bench(ROOT / "benches/emulated-loaded.yaml")
    design = load_design(ROOT / "designs/joint-pi-dpf.yaml")
    params: dict[str, Any] = {"freq_hz": 250.0, "cycles": 3}
    if settle is not None:
        params["settle_cycles"] = settle
    rr = executive.run(bench, design, experiments.make("triangle", params), "pi+dpf",
                       out=tmp_path / f"{name}.mcap", seed=1)
    assert rr.stop_reason == "completed"
    m: dict[str, Any] = metrics_of(rr.path)
    return m


def test_one_settling_period_is_flagged_and_the_default_reads_the_steady_state(
        tmp_path: Path) -> None:
    short = _triangle(tmp_path, 1, "short")
    default = _triangle(tmp_path, None, "default")
    steady = _triangle(tmp_path, 30, "steady")
    assert default["params"]["settle_cycles"] == 10
    cyc = short["tracking"]["cycle_e_m_pct"]
    assert len(cyc) == 3 and cyc[0] > cyc[-1] * (1 + SETTLED_SHARE)
    assert "not_settled" in short["flags"] and not short["valid"]
    assert short["flag_details"]["not_settled"]["first_period_e_m_pct"] == cyc[0]
    assert any("steady state" in w for w in short["warnings"])
    for m in (default, steady):
        assert "not_settled" not in m["flags"], m["tracking"]["cycle_e_m_pct"]
    e_steady = steady["tracking"]["e_m_pct"]
    assert default["tracking"]["e_m_pct"] == pytest.approx(e_steady, rel=0.03)
    assert short["tracking"]["e_m_pct"] > 1.1 * e_steady    # what one period got wrong
