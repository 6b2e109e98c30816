"""Noise, converters, amplifier, sensor freeze, status bits, reset and determinism."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drivers.emulator import EmulatorConfig, StageModel, StageStatus
from hil.loop.emulatorconfig import emulator_config

ROOT = Path(__file__).resolve().parents[1]
TS = 5.0e-5
LSB = 10.0 / 65535


def _cfg(**sections: Any) -> EmulatorConfig:
    data = {"plant": "designs/stage-paper.yaml", "seed": 7,
            "hysteresis": {"enabled": False}, "noise": {"enabled": False}, **sections}
    return emulator_config(data, "bench.yaml", ROOT)


def _hold(model: StageModel, code: int, n: int) -> np.ndarray:
    return np.array([model.sample_and_apply(code) for _ in range(n)])


def test_noise_rms_near_paper_resolution() -> None:
    cfg = _cfg(noise={"enabled": True, "rms_nm": 2.07}, adc={"enabled": False},
               dac={"enabled": False})
    assert cfg.noise.rms_v == pytest.approx(2.07e-3 * 0.148)
    model = StageModel(cfg, TS)
    _hold(model, 32768, 2000)                  # settle at mid travel
    y = np.array([model.sample_and_apply_volts(5.0) for _ in range(40000)])
    clean = model.output_v
    rms_nm = float(np.std(y - clean)) / 0.148 * 1e3
    assert rms_nm == pytest.approx(2.07, rel=0.02)
    # white: lag-1 autocorrelation ~ 0
    e = y - clean
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 0.02


def test_noise_in_codes_is_about_two_lsb() -> None:
    model = StageModel(_cfg(noise={"rms_v": 3.0e-4}), TS)
    _hold(model, 32768, 2000)
    codes = _hold(model, 32768, 20000)
    assert np.std(codes) * LSB == pytest.approx(np.hypot(3.0e-4, LSB / np.sqrt(12)), rel=0.05)


def test_seeding() -> None:
    def run(seed: int) -> np.ndarray:
        cfg = emulator_config({"plant": "designs/stage-paper.yaml", "seed": seed},
                              "bench.yaml", ROOT)
        model = StageModel(cfg, TS)
        return _hold(model, 40000, 3000)

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_reset_replays_identically() -> None:
    cfg = emulator_config({"plant": "designs/stage-paper.yaml", "seed": 4}, "bench.yaml", ROOT)
    model = StageModel(cfg, TS)
    codes = np.random.default_rng(0).integers(0, 65536, 3000)
    first = [model.sample_and_apply(int(c)) for c in codes]
    model.reset()
    assert model.cycle == 0 and model.output_v == 0.0
    assert [model.sample_and_apply(int(c)) for c in codes] == first


def test_dac_quantisation_and_clipping() -> None:
    model = StageModel(_cfg(), TS)
    model.sample_and_apply_volts(1.23456789)
    assert model.input_v == pytest.approx(round(1.23456789 / LSB) * LSB, abs=1e-15)
    model.sample_and_apply(70000)
    assert model.status & StageStatus.DAC_CLIPPED
    assert model.input_v == pytest.approx(10.0)
    model.sample_and_apply(-5)
    assert model.status & StageStatus.DAC_CLIPPED and model.input_v == 0.0
    _hold(model, 30000, 3000)     # settle (the plant's right-half-plane zeros undershoot)
    assert model.status == 0
    # a coarser DAC
    model8 = StageModel(_cfg(dac={"bits": 8, "min_v": 0.0, "max_v": 10.0}), TS)
    model8.sample_and_apply_volts(1.23456789)
    assert model8.input_v == pytest.approx(round(1.23456789 / (10 / 255)) * 10 / 255)


def test_adc_quantisation_and_clipping() -> None:
    # a -5 .. 5 V ADC sees the stage's 0 .. 7.36 V output clipped at the top
    model = StageModel(_cfg(adc={"min_v": -5.0, "max_v": 5.0}, amplifier={"enabled": False}), TS)
    _hold(model, 65535, 3000)
    assert model.output_v == pytest.approx(10.0 * model.cfg.plant.dc_gain(), rel=1e-6)
    assert model.sample_and_apply(65535) == 65535
    assert model.status & StageStatus.ADC_CLIPPED
    y = model.sample_and_apply_volts(10.0)
    assert y == pytest.approx(5.0)
    # in range: the code is the rounded level
    model = StageModel(_cfg(), TS)
    _hold(model, 20000, 4000)
    assert model.sample_and_apply(20000) == round(model.output_v / LSB)
    assert model.status == 0


def test_amplifier_limits() -> None:
    cfg = _cfg(amplifier={"min_v": 1.0, "max_v": 8.0})
    model = StageModel(cfg, TS)
    model.sample_and_apply_volts(0.0)
    assert model.input_v == 1.0 and model.status & StageStatus.AMP_SATURATED
    model.sample_and_apply_volts(10.0)          # no slew limit: at the limit at once
    assert model.input_v == 8.0 and model.status == StageStatus.AMP_SATURATED
    model.sample_and_apply_volts(5.0)
    assert model.input_v == pytest.approx(5.0, abs=2e-4) and model.status == 0
    off = StageModel(cfg.with_effects(amplifier=False), TS)
    off.sample_and_apply_volts(10.0)
    assert off.input_v == 10.0 and off.status == 0


def test_freeze_sensor_fault() -> None:
    cfg = _cfg(faults={"enabled": True, "freeze_sensor_at_cycle": 100})
    model = StageModel(cfg, TS)
    codes = [model.sample_and_apply(30000 + 10 * k) for k in range(300)]
    assert all(c == codes[100] for c in codes[100:])
    assert len(set(codes[:100])) > 50
    assert model.status & StageStatus.SENSOR_FROZEN
    # disabled: the knob does nothing
    cfg_off = _cfg(faults={"enabled": False, "freeze_sensor_at_cycle": 100})
    model = StageModel(cfg_off, TS)
    codes = [model.sample_and_apply(30000 + 10 * k) for k in range(300)]
    assert len(set(codes[100:])) > 100


def test_ideal_switches_every_nonlinearity_off() -> None:
    data = {"plant": "designs/stage-paper.yaml", "ideal": True,
            "hysteresis": {"enabled": True}, "noise": {"enabled": True, "rms_v": 0.1},
            "faults": {"enabled": True, "drop_rate": 0.5}}
    cfg = emulator_config(data, "bench.yaml", ROOT)
    assert cfg.ideal
    for eff in (cfg.hysteresis, cfg.noise, cfg.dac, cfg.adc, cfg.amplifier):
        assert not eff.enabled
    assert cfg.faults.enabled and cfg.faults.drop_rate == 0.5     # faults are not physics
    model = StageModel(cfg, TS)
    model.sample_and_apply_volts(12.3456789)
    assert model.input_v == 12.3456789


@pytest.mark.parametrize("effect", ["hysteresis", "noise", "dac", "adc", "amplifier"])
def test_each_effect_switchable_in_the_bench_section(effect: str) -> None:
    base: dict[str, Any] = {"plant": "designs/stage-paper.yaml", "seed": 1,
                            "amplifier": {"max_v": 8.0}}
    on = emulator_config(base, "bench.yaml", ROOT)
    sub = {**base.get(effect, {}), "enabled": False}
    off = emulator_config({**base, effect: sub}, "bench.yaml", ROOT)
    assert getattr(on, effect).enabled and not getattr(off, effect).enabled
    others = {"hysteresis", "noise", "dac", "adc", "amplifier"} - {effect}
    assert all(getattr(off, o).enabled for o in others)
    # the switch changes the response (a 12 V command exercises the DAC and amplifier)
    u = [12.0 if k % 400 < 200 else 3.3333 for k in range(1200)]
    m_on, m_off = StageModel(on, TS), StageModel(off, TS)
    y_on = [m_on.sample_and_apply_volts(x) for x in u]
    y_off = [m_off.sample_and_apply_volts(x) for x in u]
    assert y_on != y_off
