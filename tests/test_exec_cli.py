"""``hil run`` from the command line: JSON summary, default log name, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from exec_support import ROOT, paper_design

from hil.cli import main as hil_main
from hil.errors import ConfigError
from hil.loop.experiments import make

HIL = str(Path(sys.executable).parent / "hil")


def test_json_summary_and_default_log_name(tmp_path: Path) -> None:
    paper_design(tmp_path)
    cmd = [HIL, "run", "--bench", str(ROOT / "benches/emulated.yaml"), "--design",
           str(tmp_path / "pi-dpf.yaml"), "--experiment", "step", "--step-um", "1.0", "--json"]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    for key in ("path", "stop_reason", "exit_code", "steps", "run_id", "overruns",
                "missing_samples", "late_samples", "wall_s", "sim_s"):
        assert key in d
    assert d["stop_reason"] == "completed" and d["exit_code"] == 0
    p = tmp_path / d["path"]
    assert p.parent.name == "logs" and p.name.endswith("-step-1um-pi+dpf-paper.mcap") and p.exists()
    assert len(d["run_id"].split("-")[0]) == 15             # yyyymmddTHHMMSS
    again = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, check=False)
    assert json.loads(again.stdout)["path"] != d["path"]    # never overwrites


def test_bad_input_exits_2_without_traceback(tmp_path: Path) -> None:
    paper_design(tmp_path)
    cmd = [HIL, "run", "--bench", str(ROOT / "benches/emulated.yaml"), "--design",
           str(tmp_path / "pi-dpf.yaml"), "--experiment", "step", "--freq-hz", "10"]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, check=False)
    assert out.returncode == 2
    assert "experiment step: unknown key(s) freq_hz" in out.stderr
    assert "Traceback" not in out.stderr
    paper_design(tmp_path, ki=1500.0, dpf=False)           # pi.yaml: no DPF
    assert hil_main(["run", "--bench", str(ROOT / "benches/emulated.yaml"), "--design",
                     str(tmp_path / "pi.yaml"), "--experiment", "hold"]) == 2


def test_experiment_parameters_are_checked() -> None:
    with pytest.raises(ConfigError, match="expected one of"):
        make("staircase", {})
    with pytest.raises(ConfigError, match="'freq_hz': expected a number > 0"):
        make("triangle", {"freq_hz": 0})
    with pytest.raises(ConfigError, match="band_hz"):
        make("bandwidth", {"band_hz": [100.0, 50_000.0]}).reference(5e-5)
    e = make("triangle", {"freq_hz": 50.0, "duration_s": 0.1})
    assert e.params["cycles"] == 5 and e.duration_s == pytest.approx(0.1)
    r = e.reference(5e-5)
    i0 = round(e.t_start_s / 5e-5)
    assert r[i0:].max() == pytest.approx(25.0) and r[i0:].min() == pytest.approx(15.0)
    assert r[0] == 0.0
