"""The reader and metrics on logs the executive really wrote: a SIGKILLed run, a
real-time run's timing, and the agreement of the emulated loop with the design
module's discrete prediction as seen from the log alone."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from hil.design.designfile import load_design
from hil.log.reader import read_run
from hil.loop import experiments
from hil.loop.bench import load_bench
from hil.loop.executive import run as execute
from hil.review.metrics import run_metrics

ROOT = Path(__file__).resolve().parents[1]
HIL = [str(Path(sys.executable).with_name("hil"))]


def test_sigkilled_run_is_read_up_to_its_last_chunk(tmp_path: Path) -> None:
    out = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [*HIL, "run", "--bench", str(ROOT / "benches/emulated.yaml"),
         "--design", str(ROOT / "designs/paper-pi-dpf.yaml"), "--experiment", "hold",
         "--duration-s", "60", "--out", str(out)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not out.exists() or out.stat().st_size < 300_000):
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    run = read_run(out)
    assert run.truncated and run.result is None and run.stop_reason == "truncated"
    assert run.steps > 1000
    np.testing.assert_array_equal(run.col("k"), np.arange(run.steps))
    assert run.experiment == "hold" and run.controller == "pi+dpf"
    assert run.events and "hold with pi+dpf" in run.events[0].message


def test_realtime_run_timing_from_the_log(tmp_path: Path) -> None:
    data = yaml.safe_load((ROOT / "benches/emulated.yaml").read_text())
    data["pacing"] = "realtime"
    data["emulator"]["plant"] = str(ROOT / "designs/stage-paper.yaml")
    bench_file = tmp_path / "rt.yaml"
    bench_file.write_text(yaml.safe_dump(data))
    bench = load_bench(bench_file)
    res = execute(bench, load_design(ROOT / "designs/paper-pi-dpf.yaml"),
                  experiments.make("hold", {"duration_s": 0.3}), "pi+dpf",
                  logs_dir=tmp_path)
    run = read_run(res.path)
    m = run_metrics(run)
    t = m["timing"]
    assert run.timing is not None
    assert t["steps"] == run.timing.shape[0]  # the stop ramp's steps carry no /timing
    assert run.steps - int(run.result["ramp_steps"]) == t["steps"]  # type: ignore[index]
    assert t["overruns"] == int(run.result["overruns"]) == res.overruns  # type: ignore[index]
    assert t["overrun_share_pct"] == pytest.approx(100 * res.overruns / t["steps"])
    lat = run.timing["lateness_ns"] * 1e-3
    assert t["lateness_us"]["max"] == pytest.approx(lat.max())
    assert t["lateness_us"]["p50"] <= t["lateness_us"]["p99"] <= t["lateness_us"]["p99_9"]


def test_emulated_loop_matches_the_discrete_prediction(tmp_path: Path) -> None:
    """From the log alone, the bandwidth of PI+DPF and of PI is the design module's
    discrete prediction (the emulator's small-signal gain is the identified G)."""
    bench = load_bench(ROOT / "benches/emulated.yaml")
    for name in ("paper-pi-dpf.yaml", "paper-pi.yaml"):
        design = load_design(ROOT / "designs" / name)
        ctl = "pi+dpf" if design.g else "pi"
        res = execute(bench, design, experiments.make("bandwidth", {"duration_s": 2.0}), ctl,
                      logs_dir=tmp_path)
        fr = run_metrics(read_run(res.path))["frequency_response"]
        pred = design.sections["predictions"]["discrete"]["bandwidth_hz"]
        assert fr["bandwidth_hz"] == pytest.approx(pred, rel=0.02), name
