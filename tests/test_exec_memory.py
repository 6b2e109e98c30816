"""Constant memory (the reference in blocks) and what a SIGKILL loses (one log chunk)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from exec_support import ROOT, bench, paper_design

from hil.log.recorder import read_messages
from hil.log.schema import unpack_loop
from hil.loop.executive import LOCKSTEP_CHUNK_STEPS, run
from hil.loop.experiments import NOISE_PERIOD_MAX, Experiment, make


@pytest.mark.parametrize("name", ["triangle", "step", "bandwidth", "sine", "chirp", "hold"])
def test_reference_blocks_do_not_depend_on_the_block(name: str) -> None:
    e = make(name, {"duration_s": 0.3} if name != "triangle" else {"freq_hz": 50.0})
    whole = e.reference(5e-5, 0.4)
    assert whole.size == e.steps(5e-5)
    for block in (1, 997, 10_000):
        got = np.concatenate(list(e.reference_blocks(5e-5, 0.4, block=block)))
        np.testing.assert_array_equal(got, whole)


def test_long_noise_repeats_with_its_period() -> None:
    e = make("bandwidth", {"duration_s": 1.5})
    ts = 2e-6                                  # 750k samples of noise > 2^18
    i0 = round(e.t_start_s / ts)
    blocks = e.reference_blocks(ts, 0.0, block=100_000)
    r = np.concatenate(list(blocks))
    w = r[i0:]
    np.testing.assert_array_equal(w[NOISE_PERIOD_MAX:2 * NOISE_PERIOD_MAX], w[:NOISE_PERIOD_MAX])
    assert np.std(w[:NOISE_PERIOD_MAX]) == pytest.approx(0.2, rel=1e-9)


def test_the_run_never_builds_the_whole_reference(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    def whole(*a: object, **kw: object) -> None:
        raise AssertionError("the whole reference was built")

    monkeypatch.setattr(Experiment, "reference", whole)
    res = run(bench(tmp_path), paper_design(), make("sine", {"duration_s": 0.6}), "pi+dpf",
              out=tmp_path / "s.mcap")
    assert res.exit_code == 0 and res.steps > 12_800


def test_sigkill_loses_at_most_one_chunk(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    for i, at in enumerate(int(x) for x in rng.integers(2_500, 9_000, size=1)):
        out = tmp_path / f"kill{i}.mcap"
        p = subprocess.run([sys.executable, str(ROOT / "tests" / "exec_kill.py"), str(out),
                            str(at), "1"], capture_output=True, text=True, timeout=120,
                           check=False)
        assert p.returncode == -9, p.stderr
        msgs = [m.data for t, m in read_messages(out, "/loop")]
        ks = unpack_loop(b"".join(msgs))["k"]
        np.testing.assert_array_equal(ks, np.arange(ks.size))
        lost = at - 1 - ks.size           # steps 0 .. at-2 had run
        assert 0 <= lost <= LOCKSTEP_CHUNK_STEPS
