"""The stage between samples: the truth grid against a closed form and an independent
integration, whatever the loop's Ts; /stage in a run's log."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from exec_support import bench, paper_design
from scipy import signal

from drivers.emulator.stage import StageModel, truth_substeps
from hil.errors import BenchError
from hil.log.reader import read_run
from hil.loop.emulatorconfig import emulator_config_from_bench
from hil.loop.executive import run
from hil.loop.experiments import make

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class FirstOrder:
    """G(s) = a / (s + a): unit DC gain, time constant 1/a."""

    a: float
    sensor_v_per_um: float = 0.148

    @property
    def num(self) -> np.ndarray:
        return np.array([0.0, self.a])

    @property
    def den(self) -> np.ndarray:
        return np.array([1.0, self.a])

    def dc_gain(self) -> float:
        return 1.0


def _ideal_cfg(tmp_path: Path, plant: object = None, rate: float = 20_000.0):  # type: ignore[no-untyped-def]
    cfg = emulator_config_from_bench(bench(tmp_path)).ideal_copy()
    cfg = replace(cfg, truth_rate_hz=rate)
    return cfg if plant is None else replace(cfg, plant=plant)


def test_substeps_never_coarser_than_ts() -> None:
    assert truth_substeps(5e-5, 20_000.0) == 1
    assert truth_substeps(4e-4, 20_000.0) == 8
    assert truth_substeps(3e-4, 25_000.0) == 8          # 7.5 -> 8: h = 37.5 us <= 40 us
    assert truth_substeps(5e-5, 1_000.0) == 1           # a coarse rate is the loop's grid


@pytest.mark.parametrize("cdelay", [1, 0])
def test_known_answer_first_order_step(tmp_path: Path, cdelay: int) -> None:
    a = 2 * np.pi * 500.0
    ts = 4e-4
    st = StageModel(_ideal_cfg(tmp_path, FirstOrder(a)), ts, compute_delay_samples=cdelay,
                    record_truth=True)
    for _ in range(5):
        st.sample_and_apply_volts(1.0)     # 1 V from the first held interval on
    i0, y = st.drain_truth()
    assert i0 == 0 and st.grid.m == 8
    t = np.arange(y.size) * ts / 8
    # with one sample of computation delay the 1 V is held from SYNC 0, without it from
    # the SYNC before (t = -Ts), which the truth starts after
    start = 0.0 if cdelay else -ts
    np.testing.assert_allclose(y, 1.0 - np.exp(-a * (t - start)), rtol=0, atol=1e-13)


@pytest.mark.parametrize("ts", [5e-5, 4e-4, 3e-4])
def test_truth_grid_matches_lsim_of_the_paper_plant(tmp_path: Path, ts: float) -> None:
    cfg = _ideal_cfg(tmp_path)
    st = StageModel(cfg, ts, record_truth=True)
    rng = np.random.default_rng(2)
    u = rng.uniform(0.0, 5.0, 40)
    ys = np.array([st.sample_and_apply_volts(float(v)) for v in u])
    i0, y = st.drain_truth()
    m = st.grid.m
    assert i0 == 0 and y.size == 40 * m
    # independent: scipy's lsim on a grid 16x finer, the input held over each Ts
    fine = 16 * m
    t = np.arange(40 * fine + 1) * ts / fine
    uu = np.repeat(u, fine)
    uu = np.append(uu, uu[-1])
    _, yl, _ = signal.lsim((cfg.plant.num[1:], cfg.plant.den), uu, t, interp=False)
    ref = yl[:-1:16]
    np.testing.assert_allclose(y, ref, atol=1e-9 * np.abs(ref).max())
    # the truth at each SYNC is the noise-free sample the loop got
    np.testing.assert_allclose(y[::m], ys, atol=1e-12)


def test_truth_rate_key(tmp_path: Path) -> None:
    b = bench(tmp_path, emulator={"truth_rate_hz": 80_000.0})
    assert emulator_config_from_bench(b).truth_rate_hz == 80_000.0
    with pytest.raises(BenchError, match=r"key 'emulator\.truth_rate_hz': expected a finite "
                                         r"number > 0"):
        emulator_config_from_bench(bench(tmp_path, "bad", emulator={"truth_rate_hz": -1}))


def test_stage_channel_whatever_the_ts(tmp_path: Path) -> None:
    """A run at Ts = 200 us logs /stage every 50 us: the truth between the loop's samples."""
    b = bench(tmp_path, ts_s=2e-4, emulator={"ideal": True})
    d = paper_design(kp=0.05, ki=300.0, dpf=False)
    res = run(b, d, make("triangle", {"freq_hz": 20.0, "cycles": 1}), "pi",
              out=tmp_path / "slow.mcap")
    assert res.exit_code == 0
    r = read_run(res.path)
    assert r.stage is not None
    st = r.stage
    np.testing.assert_array_equal(st["i"], np.arange(st.shape[0]))
    assert st["t_ns"][1] == 50_000 and st.shape[0] >= 4 * (r.steps - 1)
    # on the loop's instants the truth is the sample (ideal stage: no noise; the frame
    # carries a 16-bit code, so within half an LSB)
    n = min(r.steps, (st.shape[0] + 3) // 4)
    lsb = 10.0 / 65535
    err = np.abs(st["y"][: 4 * n: 4] - r.col("y")[:n])
    assert err.max() <= 0.5 * lsb + 1e-12
    np.testing.assert_allclose(st["y_um"], st["y"] / 0.148)


def test_noise_level_the_paper_rows_imply(tmp_path: Path) -> None:
    """``noise.level: paper-table-i`` is 5.95 nm rms (docs/emulator.md), measured on the
    samples against the noise-free truth."""
    b = bench(tmp_path, emulator={"noise": {"level": "paper-table-i", "rms_nm": None},
                                  "hysteresis": {"enabled": False}})
    cfg = emulator_config_from_bench(b)
    assert cfg.noise.rms_v == pytest.approx(5.95e-3 * 0.148, rel=1e-12)
    st = StageModel(cfg, 5e-5, record_truth=True)
    ys = np.array([st.sample_and_apply_volts(3.0) for _ in range(20000)])
    _, truth = st.drain_truth()
    n = min(ys.size, truth.size) - 1000
    err_nm = (ys[1000:1000 + n] - truth[1000:1000 + n]) / 0.148 * 1e3
    assert float(np.std(err_nm)) == pytest.approx(5.95, rel=0.03)
