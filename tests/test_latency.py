"""``hil latency``: the bare paced loop and the executive measured side by side (Must 3 of
issue 15). Small and fast here; the 20 kHz figures are in docs/executive.md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from exec_support import ROOT

from hil.cli import main
from hil.errors import ConfigError
from hil.loop.latency import Lateness, bare_loop


def test_lateness_statistics_against_numpy() -> None:
    rng = np.random.default_rng(3)
    late = rng.exponential(20_000, 5000).astype(np.int64)   # ns
    s = Lateness.of(late, 50_000)
    assert s.steps == 5000
    assert s.overruns == int((late > 50_000).sum())
    assert s.overrun_pct == pytest.approx(100 * np.mean(late > 50_000))
    assert s.p99_us == pytest.approx(np.quantile(late, 0.99) / 1e3)
    assert s.p999_us == pytest.approx(np.quantile(late, 0.999) / 1e3)
    assert s.max_us == pytest.approx(late.max() / 1e3)
    with pytest.raises(ConfigError, match="no steps measured"):
        Lateness.of(np.array([], dtype=np.int64), 50_000)


def test_bare_loop_keeps_its_schedule() -> None:
    late = bare_loop(1_000_000, 30)                  # 1 ms steps: 30 ms
    assert late.shape == (30,)
    assert np.all(late >= 0)                         # never starts early
    assert np.median(late) < 1_000_000               # and mostly on time, even on a busy VM


def test_hil_latency_json_reports_both_loops(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    keep = tmp_path / "runs"
    rc = main(["latency", "--ts-us", "500", "--seconds", "0.1", "--rounds", "2", "--json",
               "--bench", str(ROOT / "benches" / "emulated.yaml"),
               "--design", str(ROOT / "designs" / "paper-pi-dpf.yaml"), "--keep", str(keep)])
    assert rc == 0
    r = json.loads(capsys.readouterr().out)
    assert r["schema_version"] >= 1
    assert r["ts_us"] == 500 and r["rounds"] == 2
    for name in ("bare", "executive"):
        d = r[name]
        assert d["steps"] == 2 * 100                  # 0.05 s per round at 2 kHz
        assert 0 <= d["overrun_pct"] <= 100
        assert d["p50_us"] <= d["p99_us"] <= d["p999_us"] <= d["max_us"]
    assert len(list(keep.glob("executive-*.mcap"))) == 2
    ratio = r["overrun_ratio"]
    if r["bare"]["overruns"]:
        assert ratio == pytest.approx(r["executive"]["overrun_pct"] / r["bare"]["overrun_pct"])
    else:
        assert ratio is None
    names = {s["name"]: s for s in r["settings"]}
    assert set(names) == {"sched_fifo", "isolated_cpu", "rt_throttling_off",
                          "performance_governor"}
    assert names["sched_fifo"]["in_force"] is False            # --priority 0
    rt = Path("/proc/sys/kernel/sched_rt_runtime_us")
    if rt.exists():
        assert names["rt_throttling_off"]["in_force"] == (rt.read_text().strip() == "-1")
    assert isinstance(r["holds_ts"], bool)
