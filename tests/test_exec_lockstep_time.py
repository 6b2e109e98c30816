"""Lockstep judges time in steps: heartbeat loss at the same step every run, late samples
counted as late."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from exec_support import bench, paper_design

from hil.log.reader import read_run
from hil.log.schema import LoopFlags
from hil.loop.executive import health_every, run
from hil.loop.experiments import make

HB = {"heartbeat_timeout_s": 0.05, "heartbeat_period_s": 0.01}   # 1000 and 200 steps


@pytest.mark.parametrize(("stop_at", "step"), [
    # no heartbeat after NMT start (step clock 0): lost once 1000 steps have passed; seen
    # at the first check after that (every 500 steps, phase 250)
    (0, 1249),
    # heartbeats at SYNC 200 and 400 (seen at steps 401), none from 600: lost after 1401
    (600, 1749),
])
def test_heartbeat_loss_is_judged_in_steps(tmp_path: Path, stop_at: int, step: int) -> None:
    assert health_every(0.05, 5e-5) == 500
    b = bench(tmp_path, emulator={"faults": {"enabled": True, "heartbeat_stop_at_cycle": stop_at}},
              box=HB)
    seen = []
    for i in range(2):
        res = run(b, paper_design(), make("step", {"duration_s": 0.1}), "pi+dpf",
                  out=tmp_path / f"hb{i}.mcap")
        assert (res.stop_reason, res.exit_code) == ("heartbeat_lost", 21)
        seen.append(res.message)
    assert seen[0] == seen[1] and f"at step {step}" in seen[0]


def test_a_short_run_does_not_complete_without_its_heartbeat(tmp_path: Path) -> None:
    b = bench(tmp_path, emulator={"faults": {"enabled": True, "heartbeat_stop_at_cycle": 0}},
              box=HB)
    res = run(b, paper_design(), make("step", {}), "pi+dpf", out=tmp_path / "s.mcap")
    assert (res.stop_reason, res.exit_code) == ("heartbeat_lost", 21)   # 1300 steps > 1000
    ok = run(bench(tmp_path, "ok", box=HB), paper_design(), make("step", {}), "pi+dpf",
             out=tmp_path / "ok.mcap")
    assert ok.exit_code == 0


def test_delayed_samples_are_late_not_missing(tmp_path: Path) -> None:
    b = bench(tmp_path, emulator={"faults": {"enabled": True, "delay_rate": 0.03,
                                             "delay_cycles": 2, "seed": 5}})
    counts = []
    for i in range(2):
        res = run(b, paper_design(), make("hold", {}), "pi+dpf", out=tmp_path / f"d{i}.mcap")
        assert res.exit_code == 0
        counts.append((res.late_samples, res.missing_samples))
        log = read_run(res.path)
        flags = log.col("flags")[: res.steps - res.ramp_steps]
        held = int(np.count_nonzero(flags & LoopFlags.SAMPLE_MISSING))
        assert held == res.late_samples + res.missing_samples
        assert log.result is not None and log.result["late_samples"] == str(res.late_samples)
    assert counts[0] == counts[1]
    late, missing = counts[0]
    assert missing == 0 and 2800 * 0.03 * 0.6 < late < 2800 * 0.03 * 1.4


def test_dropped_samples_stay_missing(tmp_path: Path) -> None:
    b = bench(tmp_path, emulator={"faults": {"enabled": True, "drop_rate": 0.03, "seed": 5}})
    res = run(b, paper_design(), make("hold", {}), "pi+dpf", out=tmp_path / "drop.mcap")
    assert res.exit_code == 0 and res.late_samples == 0 and res.missing_samples > 40
