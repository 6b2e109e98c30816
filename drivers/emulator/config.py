"""The bench file's ``emulator:`` section, validated into an :class:`EmulatorConfig`.

Layout (every effect has ``enabled``; ``ideal: true`` switches off every
nonlinearity and the noise at once, whatever the sub-sections say)::

    emulator:
      run: inprocess              # inprocess | process
      plant: ../designs/stage-paper.yaml   # relative to the bench file
      seed: 1
      ideal: false
      hysteresis: {enabled: true, model: bouc-wen, substeps: 0, unit_small_signal: true,
                   parameters: {alpha: 0.1, beta: 0.1, gamma: 0.1}}
      noise: {enabled: true, rms_nm: 2.07}          # or rms_v
      dac: {enabled: true, bits: 16, min_v: 0.0, max_v: 10.0}
      adc: {enabled: true, bits: 16, min_v: 0.0, max_v: 10.0}
      amplifier: {enabled: true, min_v: 0.0, max_v: 10.0, slew_v_per_s: 1.0e+6}
      faults: {enabled: false, drop_rate: 0.0, ...}

Errors are :class:`hil.errors.BenchError` naming the bench file and the
dotted key (``emulator.noise.rms_nm``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hil import yamlio
from hil.errors import BenchError, PlantError
from hil.plant import Plant, load_plant

RUN_MODES = ("inprocess", "process")
HYSTERESIS_MODELS = ("bouc-wen", "prandtl-ishlinskii")

#: paper: strain-gauge sensor resolution, nm (taken as the rms sensor noise)
PAPER_RESOLUTION_NM = 2.07

#: default Bouc-Wen parameters, calibrated for h/H ~ 21.8 % at 100 Hz open loop
DEFAULT_BOUC_WEN = {"alpha": 0.1, "beta": 0.1, "gamma": 0.1}
#: default Prandtl-Ishlinskii operators (thresholds V, weights), same calibration target
DEFAULT_PI = {
    "w0": 0.9,
    "thresholds": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0],
    "weights": [0.023, 0.02, 0.017, 0.014, 0.0115, 0.0086, 0.0057, 0.0029],
}


@dataclass(frozen=True)
class HysteresisConfig:
    """Input hysteresis: Bouc-Wen (alpha, beta 1/V, gamma 1/V) or Prandtl-Ishlinskii."""

    enabled: bool = True
    model: str = "bouc-wen"
    parameters: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_BOUC_WEN))
    substeps: int = 0
    #: scale the plant input so that the slope right after a reversal is 1 (small signals
    #: see the identified G); false: v = u - h as it comes
    unit_small_signal: bool = True

    @property
    def gain(self) -> float:
        """The plant-input scale (1 / small-signal slope after a reversal, or 1)."""
        if not self.unit_small_signal:
            return 1.0
        p = self.parameters
        if self.model == "bouc-wen":
            return 1.0 / (1.0 - float(p["alpha"]))
        slope = float(p["w0"]) + sum(
            float(w) for r, w in zip(p["thresholds"], p["weights"], strict=True) if r == 0.0)
        return 1.0 / slope


@dataclass(frozen=True)
class NoiseConfig:
    """White Gaussian sensor noise added before the ADC, rms in sensor volts."""

    enabled: bool = True
    rms_v: float = 0.0


@dataclass(frozen=True)
class ConverterConfig:
    """A DAC or ADC: code 0 is ``min_v``, code 2**bits - 1 is ``max_v``."""

    enabled: bool = True
    bits: int = 16
    min_v: float = 0.0
    max_v: float = 10.0

    @property
    def full_code(self) -> int:
        """Largest code, 2**bits - 1."""
        return (1 << self.bits) - 1

    @property
    def lsb_v(self) -> float:
        """Volts per code."""
        return (self.max_v - self.min_v) / self.full_code


@dataclass(frozen=True)
class AmplifierConfig:
    """The high-voltage amplifier, referred to its input (DAC volts): limits and slew."""

    enabled: bool = True
    min_v: float = 0.0
    max_v: float = 10.0
    slew_v_per_s: float = 1.0e6


@dataclass(frozen=True)
class FaultConfig:
    """Fault knobs; frame faults are applied by the CAN node, the sensor freeze by the stage.

    Rates are probabilities per frame in [0, 1]; ``*_at_cycle`` is the SYNC
    count (from 0) at which the fault starts, None for never.
    """

    enabled: bool = False
    drop_rate: float = 0.0
    duplicate_rate: float = 0.0
    delay_rate: float = 0.0
    delay_cycles: int = 1
    reorder_rate: float = 0.0
    corrupt_rate: float = 0.0
    heartbeat_stop_at_cycle: int | None = None
    freeze_sensor_at_cycle: int | None = None
    seed: int = 0

    @property
    def frame_faults(self) -> bool:
        """Whether the node can drop, corrupt, delay, reorder or duplicate a SAMPLE frame."""
        return self.enabled and any(
            r > 0.0 for r in (self.drop_rate, self.duplicate_rate, self.delay_rate,
                              self.reorder_rate, self.corrupt_rate))

    @property
    def active(self) -> bool:
        """Whether any fault can happen."""
        return self.frame_faults or (self.enabled and (
            self.heartbeat_stop_at_cycle is not None or self.freeze_sensor_at_cycle is not None))


@dataclass(frozen=True)
class EmulatorConfig:
    """A validated ``emulator:`` section."""

    plant: Plant
    plant_path: Path
    run: str = "inprocess"
    seed: int = 0
    ideal: bool = False
    hysteresis: HysteresisConfig = field(default_factory=HysteresisConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    dac: ConverterConfig = field(default_factory=ConverterConfig)
    adc: ConverterConfig = field(default_factory=ConverterConfig)
    amplifier: AmplifierConfig = field(default_factory=AmplifierConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)
    source: str = "<emulator>"

    def with_effects(self, **enabled: bool) -> EmulatorConfig:
        """A copy with effects switched on or off by name (hysteresis, noise, dac, adc,
        amplifier, faults), for tests and experiments."""
        out = self
        for name, on in enabled.items():
            if name not in _EFFECTS:
                raise BenchError(f"{self.source}: unknown emulator effect {name!r}: "
                                 f"expected one of {', '.join(_EFFECTS)}")
            out = replace(out, **{name: replace(getattr(out, name), enabled=bool(on))})
        return out

    def ideal_copy(self) -> EmulatorConfig:
        """A copy with every nonlinearity and the noise off (faults kept)."""
        return replace(self.with_effects(hysteresis=False, noise=False, dac=False, adc=False,
                                         amplifier=False), ideal=True)


_EFFECTS = ("hysteresis", "noise", "dac", "adc", "amplifier", "faults")
_TOP = ("run", "plant", "seed", "ideal", *_EFFECTS)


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


def emulator_config_from_bench(bench: Any) -> EmulatorConfig:
    """The emulator config of a loaded :class:`hil.bench.Bench` (which must have one)."""
    if bench.emulator is None:
        raise BenchError(f"{bench.source}: missing key 'emulator': this bench names no emulator")
    return emulator_config(bench.emulator, bench.source, Path(bench.source).parent)
