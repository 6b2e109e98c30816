"""What this machine's pacing can hold at a step Ts: a bare paced loop and the executive,
side by side, alternating in one run (``hil latency``), as LinuxCNC's latency test or
cyclictest measure a machine before it drives hardware.

Each round runs, for ``seconds / rounds``, first the *bare loop* (the executive's own
pacing: sleep until :data:`hil.loop.pacing.SLEEP_MARGIN_NS` before the deadline,
then spin; no box, no controller, no recorder; the same SCHED_FIFO priority, timer
slack, switch interval and paused GC), then the *executive* (a ``hold`` on the
bench's in-process emulator with PI+DPF and the recorder, real-time pacing, its
lateness read back from the run's ``/timing``). A step is an *overrun* when it starts
more than Ts after its deadline, as in the executive.

The verdict for a real stage: the executive's overruns at most ``max_overrun_pct``
(default 0.1 %) and its p99.9 lateness under Ts. The settings that help
(:func:`settings`): SCHED_FIFO priority, an isolated CPU, RT throttling off, the
``performance`` CPU governor; each reported with whether it is in force.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from hil.design.designfile import Design
from hil.errors import ConfigError
from hil.log.reader import read_run
from hil.log.recorder import Recorder
from hil.loop import experiments, pacing
from hil.loop.bench import Bench
from hil.loop.executive import run

#: default verdict threshold: overruns of the executive, % of steps
MAX_OVERRUN_PCT = 0.1
#: the issue's target: executive overruns at most this times the bare loop's
TARGET_RATIO = 1.5


@dataclass(frozen=True)
class Lateness:
    """Lateness statistics of one pacing (all rounds pooled)."""

    steps: int
    overruns: int
    overrun_pct: float
    p50_us: float
    p99_us: float
    p999_us: float
    max_us: float

    @classmethod
    def of(cls, late_ns: np.ndarray, ts_ns: int) -> Lateness:
        """From step lateness in ns (start minus deadline)."""
        late = np.asarray(late_ns, dtype=np.float64)
        if late.size == 0:
            raise ConfigError("latency: no steps measured (seconds too short for Ts)")
        over = int(np.count_nonzero(late > ts_ns))
        p50, p99, p999 = np.percentile(late, [50.0, 99.0, 99.9]) * 1e-3
        return cls(steps=int(late.size), overruns=over, overrun_pct=100.0 * over / late.size,
                   p50_us=float(p50), p99_us=float(p99), p999_us=float(p999),
                   max_us=float(late.max() * 1e-3))


class _Events:
    """Where :func:`hil.loop.pacing.realtime_sched` reports for the bare loop."""

    def __init__(self) -> None:
        self.messages: list[str] = []

    def event(self, level: int, message: str, k: int | None = None, name: str = "") -> None:
        self.messages.append(message)


def bare_loop(ts_ns: int, steps: int) -> np.ndarray:
    """Lateness (ns) of ``steps`` steps paced exactly as the executive paces, doing nothing."""
    late = np.empty(steps, dtype=np.int64)
    mono = time.monotonic_ns
    sleep = time.sleep
    sleep_min, margin = pacing.SLEEP_MIN_NS, pacing.SLEEP_MARGIN_NS
    with pacing.gc_paused():
        t0 = mono() + pacing.LEAD_NS
        for k in range(steps):
            deadline = t0 + k * ts_ns
            rem = deadline - mono()
            if rem > sleep_min:
                sleep((rem - margin) * 1e-9)
            while mono() < deadline:
                pass
            late[k] = mono() - deadline
    return late


def _read_int(path: str) -> int | None:
    try:
        return int(Path(path).read_text().strip())
    except (OSError, ValueError):
        return None


def _read_text(path: str) -> str | None:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return None


def settings(priority: int) -> list[dict[str, Any]]:
    """The settings that help a real-time loop here, each with whether it is in force."""
    out: list[dict[str, Any]] = []
    granted = False
    why = ""
    if priority > 0:
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            os.sched_setscheduler(0, old[0], old[1])
            granted = True
        except (OSError, AttributeError) as exc:
            why = str(exc)
    out.append({
        "name": "sched_fifo", "in_force": granted,
        "value": f"priority {priority}" + ("" if granted or not why else f" refused: {why}"),
        "helps": "run the loop thread at SCHED_FIFO: --priority P and bench key "
                 "realtime.priority: P (needs root or CAP_SYS_NICE / an rtprio limit)"})
    isolated = _read_text("/sys/devices/system/cpu/isolated") or ""
    try:
        mine = sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        mine = []
    out.append({
        "name": "isolated_cpu", "in_force": bool(isolated),
        "value": f"isolated: {isolated or 'none'}; this process on CPUs {mine}",
        "helps": "boot with isolcpus=N nohz_full=N rcu_nocbs=N and run hil on that CPU "
                 "(taskset -c N .venv/bin/hil run ...)"})
    rt = _read_int("/proc/sys/kernel/sched_rt_runtime_us")
    period = _read_int("/proc/sys/kernel/sched_rt_period_us")
    out.append({
        "name": "rt_throttling_off", "in_force": rt == -1 if rt is not None else None,
        "value": ("unknown" if rt is None else "off (-1)" if rt == -1 else
                  f"SCHED_FIFO limited to {rt} of every {period} us"),
        "helps": "echo -1 > /proc/sys/kernel/sched_rt_runtime_us (the loop sleeps each "
                 "step, so throttling only bites a loop that spins; see docs/executive.md)"})
    gov = _read_text("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor")
    out.append({
        "name": "performance_governor", "in_force": gov == "performance" if gov else None,
        "value": gov or "no cpufreq (a VM: the host decides)",
        "helps": "cpupower frequency-set -g performance"})
    return out


def _executive_round(bench: Bench, design: Design, seconds: float, folder: Path,
                     index: int) -> np.ndarray:
    exp = experiments.make("hold", {"duration_s": seconds, "ramp_s": 0.0, "settle_s": 0.0})
    # the far end is always the in-process emulator (checked above): the pre-flight gate,
    # which guards a real stage, is overridden so that any Ts can be timed (a design
    # predicted unstable at this Ts is recorded as a warning in the round's log)
    # and, as on a real box, no /stage: the emulator's truth grid is not what is timed
    real_like = dataclasses.replace(bench, record=dataclasses.replace(bench.record, stage=False))
    res = run(real_like, design, exp, "pi+dpf", out=folder / f"executive-{index}.mcap",
              force=True)
    if res.exit_code not in (0, 24):
        raise ConfigError(f"latency: the executive's round {index} stopped: "
                          f"{res.stop_reason}: {res.message} (exit {res.exit_code})")
    timing = read_run(res.path).timing
    if timing is None:
        raise ConfigError(f"latency: {res.path}: no /timing (is the bench real time?)")
    return np.asarray(timing["lateness_ns"])


def measure(bench: Bench, design: Design, ts_s: float, seconds: float, priority: int,
            rounds: int = 4, keep: Path | None = None,
            max_overrun_pct: float = MAX_OVERRUN_PCT) -> dict[str, Any]:
    """Bare loop and executive at ``ts_s``, alternating ``rounds`` times; a JSON-able dict.

    ``bench`` gives the box and emulator; its pacing, Ts and ``realtime.priority`` are
    replaced by real time, ``ts_s`` and ``priority`` (overruns warn, never stop).
    """
    emu = bench.emulator or {}
    if not bench.emulator or emu.get("run", "inprocess") != "inprocess":
        raise ConfigError(f"{bench.source}: key 'emulator.run': expected an in-process emulator "
                          "(hil latency measures the loop, not a real box's link)")
    if rounds < 1:
        raise ConfigError(f"latency: --rounds: expected an integer >= 1, got {rounds}")
    if not (ts_s > 0 and seconds > 0):
        raise ConfigError(f"latency: expected Ts > 0 and seconds > 0, got {ts_s}, {seconds}")
    ts_ns = round(ts_s * 1e9)
    rt = dataclasses.replace(bench.realtime, priority=priority, overrun_policy="warn")
    b = dataclasses.replace(bench, pacing="realtime", ts_s=ts_s, realtime=rt)
    per = seconds / rounds
    steps = max(int(per / ts_s), 1)
    bare: list[np.ndarray] = []
    exe: list[np.ndarray] = []
    events = _Events()
    with contextlib.ExitStack() as stack:
        folder = keep if keep is not None else Path(stack.enter_context(
            tempfile.TemporaryDirectory(prefix="hil-latency-")))
        folder.mkdir(parents=True, exist_ok=True)
        for i in range(rounds):
            with pacing.realtime_sched(priority, cast(Recorder, events)):
                bare.append(bare_loop(ts_ns, steps))
            exe.append(_executive_round(b, design, per, folder, i))
    lb = Lateness.of(np.concatenate(bare), ts_ns)
    le = Lateness.of(np.concatenate(exe), ts_ns)
    ratio = le.overrun_pct / lb.overrun_pct if lb.overrun_pct > 0 else None
    holds = le.overrun_pct <= max_overrun_pct and le.p999_us < ts_s * 1e6
    try:
        load = list(os.getloadavg())
    except OSError:  # pragma: no cover
        load = []
    return {
        "ts_us": ts_s * 1e6, "rate_hz": 1.0 / ts_s, "seconds": seconds, "rounds": rounds,
        "priority": priority, "bare": dataclasses.asdict(lb), "executive": dataclasses.asdict(le),
        "overrun_ratio": ratio, "target_ratio": TARGET_RATIO,
        "meets_target": (ratio <= TARGET_RATIO) if ratio is not None else le.overruns == 0,
        "max_overrun_pct": max_overrun_pct, "holds_ts": holds,
        "settings": settings(priority), "load_average": load,
        "notes": events.messages,
    }
