"""The executive reports progress during a run, not only at its end."""

from __future__ import annotations

from pathlib import Path

import pytest
from exec_support import bench, paper_design

from hil.loop.executive import HEALTH_EVERY, PROGRESS_EVERY, run
from hil.loop.experiments import make


def test_progress_is_reported_every_progress_every_steps(tmp_path: Path) -> None:
    b = bench(tmp_path)
    exp = make("hold", {"duration_s": 1.2})           # 24 000 steps + pre-roll at 20 kHz
    seen: list[float] = []
    res = run(b, paper_design(), exp, "pi", out=tmp_path / "p.mcap", progress=seen.append)
    assert res.exit_code == 0
    n = exp.steps(b.ts_s)
    phase = HEALTH_EVERY // 2
    expected = [k / n for k in range(phase, n + 1, PROGRESS_EVERY) if k % HEALTH_EVERY == phase]
    assert len(expected) >= 2
    assert seen[:-1] == pytest.approx(expected)
    assert seen[-1] == 1.0
