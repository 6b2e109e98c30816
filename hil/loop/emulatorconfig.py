"""The bench file's ``emulator:`` section, validated into an emulator configuration.

The result is a :class:`drivers.emulator.EmulatorConfig`.

The layout and the meaning of each key are in :mod:`drivers.emulator.config`.
Errors are :class:`~hil.errors.BenchError` naming the bench file and the
dotted key (``emulator.noise.rms_nm``). The plant file that ``emulator.plant``
names is loaded here, with the design package's plant loader.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from drivers.emulator.config import (
    DEFAULT_BOUC_WEN,
    DEFAULT_PI,
    EFFECTS,
    HYSTERESIS_MODELS,
    PAPER_RESOLUTION_NM,
    RUN_MODES,
    AmplifierConfig,
    ConverterConfig,
    EmulatorConfig,
    FaultConfig,
    HysteresisConfig,
    NoiseConfig,
)
from hil import yamlio
from hil.design.plant import Plant, load_plant
from hil.errors import BenchError, PlantError
from hil.loop.bench import Bench

_TOP = ("run", "plant", "seed", "ideal", *EFFECTS)


def _hysteresis(sec: yamlio.Section) -> HysteresisConfig:
    enabled = sec.boolean("enabled", True)
    model = sec.string("model", "bouc-wen", choices=HYSTERESIS_MODELS)
    substeps = sec.integer("substeps", 0, lo=0)
    unit = sec.boolean("unit_small_signal", True)
    default = DEFAULT_BOUC_WEN if model == "bouc-wen" else DEFAULT_PI
    par = sec.section("parameters", dict(default))
    params: dict[str, Any]
    if model == "bouc-wen":
        alpha = par.number("alpha", default["alpha"], nonneg=True, hi=0.95)
        beta = par.number("beta", default["beta"], positive=True)
        gamma = par.number("gamma", default["gamma"])
        if abs(gamma) > beta:
            raise par.fail("gamma", f"|gamma| <= beta = {beta} (bounded loops)", gamma)
        params = {"alpha": alpha, "beta": beta, "gamma": gamma}
    else:
        w0 = par.number("w0", default["w0"], nonneg=True)
        thr = par.numbers("thresholds", default["thresholds"])
        wts = par.numbers("weights", default["weights"])
        if len(thr) != len(wts):
            raise par.fail("weights", f"as many weights as thresholds ({len(thr)})", wts)
        for i, r in enumerate(thr):
            if r < 0.0:
                raise par.fail(f"thresholds[{i}]", "a threshold >= 0 V", r)
        params = {"w0": w0, "thresholds": thr, "weights": wts}
        slope = w0 + sum(w for r, w in zip(thr, wts, strict=True) if r == 0.0)
        if unit and slope <= 0.0:
            raise par.fail("w0", "w0 (+ zero-threshold weights) > 0 with unit_small_signal", w0)
    par.check_unknown()
    sec.check_unknown()
    return HysteresisConfig(enabled=enabled, model=model, parameters=params, substeps=substeps,
                            unit_small_signal=unit)


def _noise(sec: yamlio.Section, plant: Plant) -> NoiseConfig:
    enabled = sec.boolean("enabled", True)
    if sec.has("rms_v") and sec.has("rms_nm"):
        raise sec.fail("rms_nm", "either rms_v or rms_nm, not both", sec.data["rms_nm"])
    if sec.has("rms_v"):
        rms_v = sec.number("rms_v", nonneg=True)
    else:
        rms_nm = sec.number("rms_nm", PAPER_RESOLUTION_NM, nonneg=True)
        rms_v = rms_nm * 1e-3 * plant.sensor_v_per_um
    sec.check_unknown()
    return NoiseConfig(enabled=enabled, rms_v=rms_v)


def _converter(sec: yamlio.Section) -> ConverterConfig:
    d = ConverterConfig()
    bits = sec.integer("bits", d.bits, lo=2)
    if bits > 16:
        raise sec.fail("bits", "an integer in [2, 16] (the frame carries 16-bit codes)", bits)
    out = ConverterConfig(
        enabled=sec.boolean("enabled", True),
        bits=bits,
        min_v=sec.number("min_v", d.min_v),
        max_v=sec.number("max_v", d.max_v),
    )
    if not out.max_v > out.min_v:
        raise sec.fail("max_v", f"a value > min_v = {out.min_v}", out.max_v)
    sec.check_unknown()
    return out


def _amplifier(sec: yamlio.Section) -> AmplifierConfig:
    d = AmplifierConfig()
    out = AmplifierConfig(
        enabled=sec.boolean("enabled", True),
        min_v=sec.number("min_v", d.min_v),
        max_v=sec.number("max_v", d.max_v),
        slew_v_per_s=sec.number("slew_v_per_s", d.slew_v_per_s, positive=True),
    )
    if not out.max_v > out.min_v:
        raise sec.fail("max_v", f"a value > min_v = {out.min_v}", out.max_v)
    sec.check_unknown()
    return out


def _opt_cycle(sec: yamlio.Section, name: str) -> int | None:
    if sec.raw(name, None) is None:
        return None
    return sec.integer(name, lo=0)


def _faults(sec: yamlio.Section, seed: int) -> FaultConfig:
    rates = {
        name: sec.number(name, 0.0, lo=0.0, hi=1.0)
        for name in ("drop_rate", "duplicate_rate", "delay_rate", "reorder_rate",
                     "corrupt_rate")
    }
    out = FaultConfig(
        enabled=sec.boolean("enabled", False),
        delay_cycles=sec.integer("delay_cycles", 1, lo=1),
        heartbeat_stop_at_cycle=_opt_cycle(sec, "heartbeat_stop_at_cycle"),
        freeze_sensor_at_cycle=_opt_cycle(sec, "freeze_sensor_at_cycle"),
        seed=sec.integer("seed", seed, lo=0),
        **rates,
    )
    sec.check_unknown()
    return out


def emulator_config(data: dict[str, Any], source: str, base_dir: Path) -> EmulatorConfig:
    """Validate a bench file's ``emulator:`` mapping.

    Parameters
    ----------
    data : dict
        The raw ``emulator:`` mapping (``Bench.emulator``).
    source : str
        The bench file's name, for error messages.
    base_dir : Path
        Directory the ``plant`` path is relative to (the bench file's directory).

    Returns
    -------
    EmulatorConfig

    Raises
    ------
    BenchError
        On a missing, unknown or out-of-range key, naming ``source`` and the key
        (``emulator.<sub>.<key>``), or when the plant file does not load.
    """
    sec = yamlio.Section(data, source, "emulator", error=BenchError)
    sec.check_unknown(_TOP)
    run = sec.string("run", "inprocess", choices=RUN_MODES)
    plant_rel = sec.string("plant")
    plant_path = (Path(base_dir) / plant_rel).resolve()
    try:
        plant = load_plant(plant_path)
    except PlantError as exc:
        raise BenchError(f"{source}: key 'emulator.plant': cannot load plant file: {exc}") \
            from None
    seed = sec.integer("seed", 0, lo=0)
    ideal = sec.boolean("ideal", False)
    cfg = EmulatorConfig(
        plant=plant,
        plant_path=plant_path,
        run=run,
        seed=seed,
        ideal=ideal,
        hysteresis=_hysteresis(sec.section("hysteresis", {})),
        noise=_noise(sec.section("noise", {}), plant),
        dac=_converter(sec.section("dac", {})),
        adc=_converter(sec.section("adc", {})),
        amplifier=_amplifier(sec.section("amplifier", {})),
        faults=_faults(sec.section("faults", {}), seed),
        source=source,
    )
    return cfg.ideal_copy() if ideal else cfg


def emulator_config_from_bench(bench: Bench) -> EmulatorConfig:
    """The emulator config of a loaded :class:`hil.loop.bench.Bench` (which must have one)."""
    if bench.emulator is None:
        raise BenchError(f"{bench.source}: missing key 'emulator': this bench names no emulator")
    return emulator_config(bench.emulator, bench.source, Path(bench.source).parent)
