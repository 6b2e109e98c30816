"""The bench file's emulator: section: defaults, the shipped benches, and bad sections."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from hil.errors import BenchError, ConfigError
from hil.loop.bench import load_bench
from hil.loop.emulatorconfig import emulator_config, emulator_config_from_bench

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_benches_load() -> None:
    for name, plant in (("emulated", "stage-paper"), ("emulated-loaded", "stage-loaded")):
        bench = load_bench(ROOT / f"benches/{name}.yaml")
        cfg = emulator_config_from_bench(bench)
        assert cfg.plant.name == plant
        assert cfg.run == "inprocess" and cfg.seed == 1 and not cfg.ideal
        assert cfg.hysteresis.enabled and cfg.hysteresis.model == "bouc-wen"
        assert cfg.noise.rms_v == pytest.approx(2.07e-3 * 0.148)
        assert (cfg.dac.bits, cfg.dac.min_v, cfg.dac.max_v) == (16, 0.0, 10.0)
        assert (cfg.adc.bits, cfg.adc.min_v, cfg.adc.max_v) == (16, 0.0, 10.0)
        assert not cfg.faults.enabled and not cfg.faults.active
        assert cfg.faults.seed == 1


def test_minimal_section_defaults() -> None:
    cfg = emulator_config({"plant": "designs/stage-paper.yaml"}, "b.yaml", ROOT)
    assert cfg.hysteresis.parameters == {"alpha": 0.1, "beta": 0.1, "gamma": 0.1}
    assert cfg.noise.enabled and cfg.amplifier.enabled and cfg.faults.delay_cycles == 1


def test_faults_as_data() -> None:
    cfg = emulator_config({"plant": "designs/stage-paper.yaml", "seed": 5, "faults": {
        "enabled": True, "drop_rate": 0.01, "delay_rate": 0.02, "delay_cycles": 3,
        "heartbeat_stop_at_cycle": 1000, "corrupt_rate": 1.0}}, "b.yaml", ROOT)
    f = cfg.faults
    assert f.active and f.drop_rate == 0.01 and f.delay_cycles == 3 and f.seed == 5
    assert f.heartbeat_stop_at_cycle == 1000 and f.freeze_sensor_at_cycle is None


BAD: list[tuple[dict[str, Any], str]] = [
    ({}, r"b\.yaml: missing key 'emulator\.plant'"),
    ({"plant": "designs/nope.yaml"}, r"b\.yaml: key 'emulator\.plant': cannot load"),
    ({"run": "thread"}, r"key 'emulator\.run': expected one of 'inprocess', 'process'"),
    ({"sede": 1}, r"unknown key 'emulator\.sede'"),
    ({"seed": -1}, r"key 'emulator\.seed': expected an integer >= 0"),
    ({"ideal": "yes"}, r"key 'emulator\.ideal': expected true or false"),
    ({"hysteresis": {"model": "preisach"}}, r"key 'emulator\.hysteresis\.model'"),
    ({"hysteresis": {"parameters": {"alpha": 0.2, "beta": 0.1, "gamma": 0.5}}},
     r"key 'emulator\.hysteresis\.parameters\.gamma': expected \|gamma\| <= beta"),
    ({"hysteresis": {"parameters": {"alpha": "x"}}},
     r"key 'emulator\.hysteresis\.parameters\.alpha': expected a finite number"),
    ({"hysteresis": {"parameters": {"delta": 1.0}}},
     r"unknown key 'emulator\.hysteresis\.parameters\.delta'"),
    ({"hysteresis": {"model": "prandtl-ishlinskii",
                     "parameters": {"thresholds": [1.0, 2.0], "weights": [0.1]}}},
     r"key 'emulator\.hysteresis\.parameters\.weights': expected as many weights"),
    ({"hysteresis": {"substeps": -1}}, r"key 'emulator\.hysteresis\.substeps'"),
    ({"hysteresis": {"enabled": 1}}, r"key 'emulator\.hysteresis\.enabled': expected true"),
    ({"hysteresis": {"unit_small_signal": "yes"}},
     r"key 'emulator\.hysteresis\.unit_small_signal': expected true or false"),
    ({"hysteresis": {"parameters": {"alpha": 0.99}}},
     r"key 'emulator\.hysteresis\.parameters\.alpha': expected a finite number in \[0, 0\.95\], "
     r"got 0\.99"),
    ({"noise": {"rms_v": 1e-4, "rms_nm": 2.0}},
     r"key 'emulator\.noise\.rms_nm': expected one of rms_v"),
    ({"noise": {"level": "loud"}}, r"key 'emulator\.noise\.level': expected one of"),
    ({"noise": {"rms_nm": -2.0}}, r"key 'emulator\.noise\.rms_nm': expected a finite number >= 0"),
    ({"dac": {"bits": 24}}, r"key 'emulator\.dac\.bits': expected an integer in \[2, 16\]"),
    ({"adc": {"min_v": 5.0, "max_v": 1.0}},
     r"key 'emulator\.adc\.max_v': expected a value > min_v"),
    ({"adc": {"range": 10}}, r"unknown key 'emulator\.adc\.range'"),
    ({"amplifier": {"slew_v_per_s": 1e6}},
     r"key 'emulator\.amplifier\.slew_v_per_s': expected no such key any more"),
    ({"faults": {"drop_rate": 1.5}}, r"key 'emulator\.faults\.drop_rate': expected a finite"),
    ({"faults": {"delay_cycles": 0}}, r"key 'emulator\.faults\.delay_cycles'"),
    ({"faults": {"freeze_sensor_at_cycle": 1.5}}, r"'emulator\.faults\.freeze_sensor_at_cycle'"),
    ({"noise": [1, 2]}, r"key 'emulator\.noise': expected a mapping"),
]


@pytest.mark.parametrize(("patch", "match"), BAD)
def test_bad_sections_name_file_and_key(patch: dict[str, Any], match: str) -> None:
    data: dict[str, Any] = {"plant": "designs/stage-paper.yaml", **patch}
    if not patch:
        data = {}
    with pytest.raises(BenchError, match=match):
        emulator_config(data, "b.yaml", ROOT)


def test_bad_section_in_a_bench_file(tmp_path: Path) -> None:
    text = (ROOT / "benches/emulated.yaml").read_text().replace(
        "plant: ../designs/stage-paper.yaml", f"plant: {ROOT}/designs/stage-paper.yaml"
    ).replace("dac: {enabled: true, bits: 16", "dac: {enabled: true, bits: 17")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"bad\.yaml: key 'emulator\.dac\.bits': expected an "
                                          r"integer in \[2, 16\].*got 17"):
        load_bench(path)                  # every section is validated at load


def test_bench_without_emulator(tmp_path: Path) -> None:
    path = tmp_path / "real.yaml"
    path.write_text("ts_s: 5.0e-5\nbox: {can: {interface: virtual, channel: x}}\n"
                    "limits: {i_know: true}\n")
    with pytest.raises(BenchError, match=r"real\.yaml: missing key 'emulator'"):
        emulator_config_from_bench(load_bench(path))


def test_bench_model_defaults_are_the_emulators() -> None:
    # hil.loop.benchmodel writes the emulator's defaults out (loading a bench must not import
    # the emulator); they must stay the drivers' values
    from drivers.emulator.config import DEFAULT_BOUC_WEN, DEFAULT_PI
    from hil.loop.benchmodel import BoucWen, PrandtlIshlinskii

    assert BoucWen().model_dump() == DEFAULT_BOUC_WEN
    assert PrandtlIshlinskii().model_dump() == DEFAULT_PI
