"""Bench files: the loop rate, the safety limits, the box and (optionally) the emulator.

A bench file is YAML::

    name: emulated-paper
    ts_s: 5.0e-5                  # fixed step, s
    pacing: lockstep              # lockstep | realtime
    box:                          # read by hil/loop/boxconfig.py (keys: drivers/config.py)
      backend: can
      ...
    emulator:                     # present when the far end of the link is the emulator
      ...                         # read by hil/loop/emulatorconfig.py
    limits:
      dac_min_v: 0.0
      dac_max_v: 10.0
      safe_v: 0.0                 # where every stop ramps the output to
      slew_v_per_s: 2.0e+5
      ramp_v_per_s: 1000.0        # stop ramp rate
      sensor_min_v: -0.5
      sensor_max_v: 10.0
      max_missing_in_row: 5
    realtime:
      overrun_policy: warn        # warn | stop
      max_overruns_in_row: 10
      priority: 0                 # SCHED_FIFO priority of the loop thread (0: unchanged)
      chunk_steps: 100            # log chunk size in real time (messages per channel)
      writer_thread: false        # real time: chunks written by a writer thread, not inline
    dpf_interp_order: 1           # fractional delay: Lagrange order (1 = linear)

The sections ``box`` and ``emulator`` configure the drivers package; this
module keeps them as raw mappings with their source, and
:mod:`hil.loop.boxconfig` and :mod:`hil.loop.emulatorconfig` validate them into
the drivers' typed configuration when a box is opened.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hil import yamlio
from hil.errors import BenchError, ConfigError, DesignError

if TYPE_CHECKING:
    from hil.design.predict_dt import BenchTiming

_TOP = ("name", "description", "ts_s", "pacing", "box", "emulator", "limits", "realtime",
        "dpf_interp_order")


@dataclass(frozen=True)
class Limits:
    """Safety limits the executive enforces every step (volts, seconds)."""

    dac_min_v: float = 0.0
    dac_max_v: float = 10.0
    safe_v: float = 0.0
    slew_v_per_s: float = 2.0e5
    ramp_v_per_s: float = 1000.0
    sensor_min_v: float = -0.5
    sensor_max_v: float = 10.0
    max_missing_in_row: int = 5


@dataclass(frozen=True)
class Realtime:
    """Real-time pacing policy."""

    overrun_policy: str = "warn"
    max_overruns_in_row: int = 10
    priority: int = 0
    chunk_steps: int = 100
    writer_thread: bool = False


@dataclass(frozen=True)
class Bench:
    """A validated bench file."""

    name: str
    ts_s: float
    pacing: str
    limits: Limits
    realtime: Realtime
    box: dict[str, Any]
    emulator: dict[str, Any] | None
    dpf_interp_order: int = 1
    source: str = "<bench>"
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def rate_hz(self) -> float:
        """Loop rate 1 / Ts."""
        return 1.0 / self.ts_s

    def timing(self) -> BenchTiming:
        """What the design module's discrete prediction needs of this bench.

        ``ts_s``, ``dpf_interp_order`` and ``box.link.delay_samples``; a bad
        ``delay_samples`` is a :class:`~hil.errors.DesignError` naming the key.
        """
        from hil.design.predict_dt import BenchTiming

        link = (self.box or {}).get("link") or {}
        d = link.get("delay_samples", 0) if isinstance(link, dict) else 0
        if not isinstance(d, int) or isinstance(d, bool) or d < 0:
            raise DesignError(
                f"{self.source}: key 'box.link.delay_samples': expected an integer >= 0, "
                f"got {d!r}")
        return BenchTiming(ts_s=self.ts_s, interp_order=self.dpf_interp_order,
                           link_delay_samples=d)


def bench_from_mapping(data: Any, source: str) -> Bench:
    """Validate a loaded bench mapping."""
    sec = yamlio.Section(data, source, error=BenchError)
    sec.check_unknown(_TOP)
    lim = sec.section("limits", {})
    d = Limits()
    limits = Limits(
        dac_min_v=lim.number("dac_min_v", d.dac_min_v),
        dac_max_v=lim.number("dac_max_v", d.dac_max_v),
        safe_v=lim.number("safe_v", d.safe_v),
        slew_v_per_s=lim.number("slew_v_per_s", d.slew_v_per_s, positive=True),
        ramp_v_per_s=lim.number("ramp_v_per_s", d.ramp_v_per_s, positive=True),
        sensor_min_v=lim.number("sensor_min_v", d.sensor_min_v),
        sensor_max_v=lim.number("sensor_max_v", d.sensor_max_v),
        max_missing_in_row=lim.integer("max_missing_in_row", d.max_missing_in_row, lo=1),
    )
    lim.check_unknown()
    if not limits.dac_min_v < limits.dac_max_v:
        raise lim.fail("dac_max_v", f"a value > dac_min_v = {limits.dac_min_v}", limits.dac_max_v)
    if not limits.dac_min_v <= limits.safe_v <= limits.dac_max_v:
        raise lim.fail("safe_v", "a value within [dac_min_v, dac_max_v]", limits.safe_v)
    if not limits.sensor_min_v < limits.sensor_max_v:
        raise lim.fail("sensor_max_v", "a value > sensor_min_v", limits.sensor_max_v)
    rt = sec.section("realtime", {})
    realtime = Realtime(
        overrun_policy=rt.string("overrun_policy", "warn", choices=("warn", "stop")),
        max_overruns_in_row=rt.integer("max_overruns_in_row", 10, lo=1),
        priority=min(rt.integer("priority", 0, lo=0), 99),
        chunk_steps=rt.integer("chunk_steps", 100, lo=1),
        writer_thread=rt.boolean("writer_thread", False),
    )
    rt.check_unknown()
    box = sec.raw("box", expected="a mapping naming the box backend")
    if not isinstance(box, dict):
        raise sec.fail("box", "a mapping naming the box backend", box)
    emu = sec.raw("emulator", None)
    if emu is not None and not isinstance(emu, dict):
        raise sec.fail("emulator", "a mapping (or no key)", emu)
    return Bench(
        name=sec.string("name", Path(source).stem),
        ts_s=sec.number("ts_s", positive=True, hi=1.0),
        pacing=sec.string("pacing", "lockstep", choices=("lockstep", "realtime")),
        limits=limits,
        realtime=realtime,
        box=box,
        emulator=emu,
        dpf_interp_order=sec.integer("dpf_interp_order", 1, lo=1),
        source=source,
        raw=dict(data),
    )


def load_bench(path: str | Path) -> Bench:
    """Load and validate a bench file; errors name the file and key."""
    p = Path(path)
    try:
        data = yamlio.load_file(p)
    except BenchError:
        raise
    except ConfigError as exc:
        raise BenchError(str(exc)) from None
    return bench_from_mapping(data, str(p))
