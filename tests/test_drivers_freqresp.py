"""The emulator's frequency response, DAC command -> ADC sample, measured through the bus.

Every nonlinearity and the noise off (``emulator.ideal: true``); the
converters stay 16-bit integer codes. The reference is computed
independently: scipy's ``cont2discrete`` (ZOH) of the plant file's G(s) at the
bench's Ts, times the protocol's promised delay z^-1 (one sample of
computation delay: u_k, computed after y_k, is applied at SYNC k+1), times
z^-delay_samples.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sig
from drivers_support import PLANT, bench_file

from hil.design.plant import load_plant
from hil.loop.bench import load_bench
from hil.loop.boxes import open_box


def _reference(f_hz: np.ndarray, ts_s: float, delay: int) -> np.ndarray:
    plant = load_plant(PLANT)
    num = np.trim_zeros(np.asarray(plant.num, dtype=float), "f")
    numd, dend, _ = sig.cont2discrete((num, plant.den), ts_s, method="zoh")
    z = np.exp(1j * 2 * np.pi * f_hz * ts_s)
    gz = np.polyval(np.ravel(numd), z) / np.polyval(dend, z)
    return gz * z ** -(1 + delay)


def _measure(bench_path: Path, periods: int = 2) -> tuple[np.ndarray, np.ndarray, float]:
    bench = load_bench(bench_path)
    ts = bench.ts_s
    n = 4000                                       # one multisine period: 5 Hz resolution
    bins = np.unique(np.round(np.geomspace(20.0, 4000.0, 14) * n * ts).astype(int))
    f = bins / (n * ts)
    rng = np.random.default_rng(3)
    phase = rng.uniform(0, 2 * np.pi, bins.size)
    k = np.arange(n)
    amp = 0.25                                     # V per tone, DAC volts
    u_period = 4.0 + amp * np.sin(2 * np.pi * np.outer(k, bins) / n + phase).sum(axis=1)
    u = np.tile(u_period, periods + 1)
    y = np.empty(u.size)
    applied = np.empty(u.size)
    with open_box(bench) as box:
        info = box.info
        prev = info.dac_code(4.0)
        for i in range(u.size):
            s = box.cycle(i, info.dac_volts(prev), bench.box["timeout_s"])
            assert s is not None
            y[i] = s.volts                              # y_i, sampled at SYNC i
            prev = info.dac_code(float(u[i]))           # u_i, computed after y_i
            applied[i] = info.dac_volts(prev)           # what the DAC will put out
    last = slice(periods * n, (periods + 1) * n)       # after the transient: periodic
    uf = np.fft.rfft(applied[last])[bins]
    yf = np.fft.rfft(y[last])[bins]
    return f, yf / uf, ts


@pytest.mark.parametrize("delay_samples", [0, 2])
def test_emulator_frequency_response_matches_zoh_times_protocol_delay(
    tmp_path: Path, delay_samples: int
) -> None:
    path = bench_file(tmp_path, emulator={"ideal": True},
                      box={"link": {"delay_samples": delay_samples},
                           "can": {"channel": f"freq-{tmp_path.name}"}})
    f, h, ts = _measure(path)
    ref = _reference(f, ts, delay_samples)
    assert f.max() == pytest.approx(4000.0, rel=0.01)
    gain_db = 20 * np.log10(np.abs(h) / np.abs(ref))
    phase_deg = np.degrees(np.angle(h / ref))
    assert np.max(np.abs(gain_db)) < 0.1, gain_db
    assert np.max(np.abs(phase_deg)) < 1.0, phase_deg
    # and the band really spans the stage's dynamics: gain falls 20 dB, phase turns
    assert np.abs(ref[-1]) < 0.1 * np.abs(ref[0])
    assert np.abs(np.unwrap(np.angle(ref))[-1]) > np.pi


def test_one_sample_more_delay_is_seen(tmp_path: Path) -> None:
    """The test can tell z^-1 from z^-2: the protocol's delay is not a free parameter."""
    path = bench_file(tmp_path, emulator={"ideal": True},
                      box={"can": {"channel": f"freq1-{tmp_path.name}"}})
    f, h, ts = _measure(path)
    wrong = _reference(f, ts, 1)
    assert np.max(np.abs(np.degrees(np.angle(h / wrong)))) > 30.0
