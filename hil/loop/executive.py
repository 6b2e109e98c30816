"""The executive: the loop at a fixed step Ts against any box, safe by default, recorded.

``run(bench, design, experiment, controller)`` does, in order: resolve the
controller from the design; check the link budget (refuse a Ts the link cannot
carry unless ``force``); open the box (``hil.loop.boxes.open_box``) and the recorder;
run every step; ramp the output to the bench's safe value on every stop;
finish the log; return a :class:`RunResult`.

One step k (the loop timing convention of the contracts)::

    sample = box.cycle(k, u_{k-1})   # SYNC k applies u_{k-1}, samples y_k
                                     # (loop.compute_delay_samples 0: the emulated board
                                     # held u_{k-1} from SYNC k-1, no computation delay)
    u_k = limits(controller(r_k, y_k))
    record /loop (k, r_k, y_k, e_k, u_pi, u_dpf, u_k, ...), /timing (real time)

Pacing (``bench.pacing``): ``lockstep`` waits for each sample and nothing else,
so a run depends on its inputs only (byte-identical ``/loop`` payloads);
``realtime`` paces step k to ``t0 + k*Ts`` on ``time.monotonic_ns`` (sleep
until ``SPIN_NS`` before, then spin), logs each step's start, compute time and
lateness on ``/timing``, counts overruns (a step starting more than Ts late)
and applies ``bench.realtime`` (warn, or stop after N in a row). The garbage
collector is frozen and disabled inside the loop.

Exit codes (:class:`hil.loop.safety.StopReason`): 0 completed, 130 SIGINT,
143 SIGTERM, 20 missing samples, 21 heartbeat lost, 22 sensor out of range,
23 sensor frozen, 24 real-time overruns, 25 box error, 26 non-finite command;
before the first step: 2 bad input, 3 link budget refused or box unreachable.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import json
import math
import socket
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers.errors import BoxError, LinkError
from drivers.linkbudget import budget
from hil import __version__, yamlio
from hil.design.designfile import Design
from hil.errors import BenchError
from hil.log.recorder import ERROR, INFO, WARNING, Recorder
from hil.log.schema import LoopFlags
from hil.loop import pacing
from hil.loop.bench import Bench
from hil.loop.boxconfig import box_config
from hil.loop.boxes import open_box, truth_source
from hil.loop.controllers import Controller, make_controller
from hil.loop.experiments import Experiment
from hil.loop.safety import MESSAGES, Limiter, SampleGuard, StopReason, stop_ramp

#: heartbeat checked every this many steps (100 ms at 20 kHz; off the chunk boundary)
HEALTH_EVERY = 2000
#: progress reported every this many steps
PROGRESS_EVERY = 10_000

_F_MISSING = int(LoopFlags.SAMPLE_MISSING)
_F_LATE = int(LoopFlags.SAMPLE_LATE)
_F_HELD = int(LoopFlags.INTEGRATOR_HELD)
_F_OVERRUN = int(LoopFlags.OVERRUN)
_F_RAMP = int(LoopFlags.RAMPING_TO_SAFE)
_F_RANGE = int(LoopFlags.SENSOR_RANGE)


@dataclass(frozen=True)
class RunResult:
    """What a run ended with (``exit_code`` is the process exit code of ``hil run``)."""

    path: Path
    stop_reason: str
    exit_code: int
    steps: int                  #: loop steps recorded, the stop ramp included
    message: str = ""
    run_id: str = ""
    overruns: int = 0
    missing_samples: int = 0
    late_samples: int = 0
    ramp_steps: int = 0
    wall_s: float = 0.0
    sim_s: float = 0.0
    recorder_backlog_max: int = 0

    def as_json(self) -> dict[str, Any]:
        """The summary ``hil run --json`` prints."""
        d = dataclasses.asdict(self)
        d["path"] = str(self.path)
        return d


# ---------------------------------------------------------------- helpers
def check_link(bench: Bench, force: bool = False) -> str:
    """The link budget before the first step: raise :class:`LinkError` unless it fits.

    Returns a one-line summary. With ``force`` a Ts that does not fit is only reported.
    """
    b = budget(box_config(bench), bench.ts_s)
    if b.link is None:
        return "link budget: ideal link (no wire time)"
    text = (f"link budget: cycle {b.cycle_s * 1e6:.1f} us on the wire, bus load "
            f"{100 * b.bus_load:.0f} % at Ts = {bench.ts_s * 1e6:g} us, max rate "
            f"{b.max_rate_hz:.0f} Hz")
    if not b.fits:
        if not force:
            raise LinkError(f"{bench.source}: {text}: Ts does not fit the link "
                            f"(max bus load {100 * b.max_bus_load:.0f} %); "
                            "choose a longer ts_s or pass --force")
        return text + " -- does NOT fit, going on (--force)"
    return text


def main_param(experiment: Experiment) -> str:
    """The experiment's main parameter for a log name: ``100hz``, ``1.5um``, ``1-5000hz``."""
    p = experiment.params
    kind = experiment.kind
    if kind in ("triangle", "sine"):
        return f"{p['freq_hz']:g}hz"
    if kind == "step":
        return f"{p['step_um']:g}um"
    if kind == "noise":
        lo, hi = p["band_hz"]
        return f"{lo:g}-{hi:g}hz"
    if kind == "chirp":
        return f"{p['f0_hz']:g}-{p['f1_hz']:g}hz"
    return f"{p['duration_s']:g}s"


def plant_tag(bench: Bench) -> str:
    """The stage a run drives, for a log name: the emulator's plant file (``stage-loaded.yaml``
    -> ``loaded``), else the bench's name (a real box)."""
    plant = (bench.emulator or {}).get("plant")
    name = Path(plant).stem if isinstance(plant, str) and plant else bench.name
    return name.removeprefix("stage-") or "stage"


def run_id_for(experiment: str, controller: str, logs: Path, now: _dt.datetime,
               param: str = "", plant: str = "") -> str:
    """``<UTC yyyymmddTHHMMSS>-<experiment>[-<param>]-<controller>[-<plant>]`` (+ ``-N`` if
    taken), e.g. ``20261215T101500-triangle-100hz-pi+dpf-loaded``."""
    parts = [now.strftime("%Y%m%dT%H%M%S"), experiment, param, controller, plant]
    base = "-".join(s for s in parts if s)
    rid, n = base, 1
    while (logs / f"{rid}.mcap").exists():
        n += 1
        rid = f"{base}-{n}"
    return rid


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def _file_text(source: str, fallback: Any) -> bytes:
    p = Path(source)
    if p.is_file():
        return p.read_bytes()
    return yamlio.dump(fallback).encode()


# ---------------------------------------------------------------- the run
def run(
    bench: Bench, design: Design, experiment: Experiment, controller: str,
    out: Path | None = None, seed: int | None = None,
    progress: Callable[[float], None] | None = None, force: bool = False,
    logs_dir: Path = Path("logs"), box: Any = None,
) -> RunResult:
    """Run ``experiment`` with ``controller`` on the box of ``bench``; see the module docstring.

    Parameters
    ----------
    bench, design, experiment, controller
        What to run; ``controller`` is ``pi+dpf``, ``pi`` or ``open-loop``.
    out : Path, optional
        Log file; default ``logs_dir/<run_id>.mcap``.
    seed : int, optional
        Overrides the emulator's seed (bench ``emulator.seed``); recorded.
    progress : callable, optional
        Called with the fraction done (0..1) every few thousand steps.
    force : bool
        Go on when the link budget says Ts does not fit.
    box : Box, optional
        An unopened box to use instead of ``hil.loop.boxes.open_box(bench)``.
    """
    ts = bench.ts_s
    lim = bench.limits
    ctrl, spec = make_controller(controller, design, ts, lim.dac_min_v, lim.dac_max_v,
                                 bench.dpf_interp_order)
    link_text = check_link(bench, force)
    if seed is not None and bench.emulator is not None:
        bench = dataclasses.replace(bench, emulator={**bench.emulator, "seed": int(seed)})
    used_seed = seed if seed is not None else (bench.emulator or {}).get("seed", "")
    sens = design.plant.sensor_v_per_um
    start_um = lim.safe_v * float(design.plant.dc_gain()) / sens
    r_um = experiment.reference(ts, start_um)
    now = _dt.datetime.now(_dt.UTC)
    logs_dir = Path(logs_dir)
    if out is None:
        rid = run_id_for(experiment.name, controller, logs_dir, now, main_param(experiment),
                         plant_tag(bench))
        path = logs_dir / f"{rid}.mcap"
    else:
        path = Path(out)
        rid = path.stem
    ts_ns = round(ts * 1e9)
    start_unix_ns = time.time_ns()
    meta = {
        "run_id": rid, "experiment": experiment.name, "controller": controller,
        "params": json.dumps(experiment.params), "ts_s": repr(ts), "pacing": bench.pacing,
        "seed": str(used_seed), "design": json.dumps(design.to_dict(), default=str),
        "bench": json.dumps(bench.raw, default=str), "software_version": __version__,
        "git_commit": _git_commit(), "host": socket.gethostname(),
        "start_utc": now.strftime("%Y-%m-%dT%H:%M:%S.%fZ"),
        "controller_spec": json.dumps(dataclasses.asdict(spec)),
        "link": link_text,
        "compute_delay_samples": str(bench.compute_delay_samples),
    }
    the_box = box if box is not None else open_box(bench)
    if bench.record.can_frames and not hasattr(the_box, "frame_sink"):
        raise BenchError(f"{bench.source}: key 'record.can_frames': expected a CAN box, got "
                         f"{type(the_box).__name__}")
    rt = bench.realtime
    if bench.pacing == "realtime":
        # in real time the chunks are small and written inline, in the step's slack: a
        # writer thread takes the GIL back and forth with the loop (see docs/executive.md)
        prio = rt.priority
        rec_ctx = Recorder(path, start_unix_ns, ts_ns, chunk_steps=rt.chunk_steps,
                           threaded=rt.writer_thread,
                           writer_priority=max(prio - 1, 1) if prio else 0,
                           can_frames=bench.record.can_frames)
    else:
        rec_ctx = Recorder(path, start_unix_ns, ts_ns, can_frames=bench.record.can_frames)
    with pacing.Signals() as sigs, rec_ctx as rec:
        rec.metadata("hil.run", meta)
        if bench.record.can_frames:   # bench key record.can_frames: the box's frames on /can
            the_box.frame_sink = rec.can_frame  # type: ignore[union-attr]
        rec.attachment("design.yaml", "application/yaml",
                       _file_text(design.source, design.to_dict()))
        rec.attachment("bench.yaml", "application/yaml", _file_text(bench.source, bench.raw))
        rec.event(INFO, f"run {rid}: {experiment.name} with {controller}, "
                        f"{r_um.size} steps at Ts = {ts * 1e6:g} us, pacing {bench.pacing}; "
                        f"{link_text}")
        t_wall = time.perf_counter()
        try:
            rt_ctx: contextlib.AbstractContextManager[None] = (
                pacing.realtime_sched(bench.realtime.priority, rec) if bench.pacing == "realtime"
                else contextlib.nullcontext())
            with the_box as bx, rt_ctx:
                res = _loop(bx, bench, ctrl, r_um, sens, rec, sigs, progress)
        except BoxError as exc:       # opening the box failed: nothing ran
            res = _LoopOut(StopReason.BOX_UNREACHABLE, str(exc), 0, 0, 0, 0, 0)
        wall = time.perf_counter() - t_wall
        reason = res.reason
        msg = MESSAGES[reason] + (f": {res.detail}" if res.detail else "")
        rec.event(INFO if reason is StopReason.COMPLETED else ERROR,
                  f"stop: {reason.text}: {msg}; {res.steps} steps "
                  f"({res.ramp} ramping to {lim.safe_v:g} V), exit code {reason.exit_code}",
                  k=max(res.steps - 1, 0))
        rec.metadata("hil.result", {
            "stop_reason": reason.text, "exit_code": str(reason.exit_code),
            "steps": str(res.steps), "overruns": str(res.overruns),
            "missing_samples": str(res.missing), "late_samples": str(res.late),
            "ramp_steps": str(res.ramp), "message": msg,
            **{key: str(v) for key, v in res.box_counters.items()},
        })
    return RunResult(path=path, stop_reason=reason.text, exit_code=reason.exit_code,
                     steps=res.steps, message=msg, run_id=rid, overruns=res.overruns,
                     missing_samples=res.missing, late_samples=res.late, ramp_steps=res.ramp,
                     wall_s=wall, sim_s=res.steps * ts, recorder_backlog_max=rec.backlog_max)


@dataclass
class _LoopOut:
    reason: StopReason
    detail: str
    steps: int
    ramp: int
    overruns: int
    missing: int
    late: int
    box_counters: dict[str, Any] = dataclasses.field(default_factory=dict)


def _loop(box: Any, bench: Bench, ctrl: Controller, r_um_arr: Any,
          sens: float, rec: Recorder, sigs: pacing.Signals,
          progress: Callable[[float], None] | None) -> _LoopOut:
    ts = bench.ts_s
    lim = bench.limits
    ts_ns = round(ts * 1e9)
    realtime = bench.pacing == "realtime"
    timeout = box_config(bench).timeout_s     # validated by hil.loop.boxconfig, default there
    r_um_list = r_um_arr.tolist()
    r_v_list = (r_um_arr * sens).tolist()
    inv_sens = 1.0 / sens
    n = len(r_um_list)
    limiter = Limiter(lim, ts, lim.safe_v)
    guard = SampleGuard(lim)
    rt = bench.realtime
    stop_on_overrun = rt.overrun_policy == "stop"
    max_over = rt.max_overruns_in_row
    cycle = box.cycle
    step = ctrl.step
    rloop = rec.loop
    rtiming = rec.timing
    got_signal = sigs.got
    mono = time.monotonic_ns
    sleep = time.sleep
    sleep_min, sleep_margin = pacing.SLEEP_MIN_NS, pacing.SLEEP_MARGIN_NS
    truth = truth_source(box)       # the emulated stage between samples (/stage), if in-process
    truth_m = round(ts / truth.truth_step_s) if truth is not None else 1
    u = lim.safe_v
    y = 0.0
    status = 0
    reason = StopReason.COMPLETED
    detail = ""
    overruns = over_row = 0
    warned_over = False
    primed = False                # the controller is reset to the first good sample
    k = 0
    with pacing.gc_paused():
        t0 = mono() + pacing.LEAD_NS
        while k < n:
            if realtime:
                deadline = t0 + k * ts_ns
                rem = deadline - mono()
                if rem > sleep_min:
                    sleep((rem - sleep_margin) * 1e-9)
                while mono() < deadline:
                    pass
                t_start = mono()
                late_ns = t_start - deadline
            flags = 0
            r_v = r_v_list[k]
            try:
                s = cycle(k, u, timeout)
            except BoxError as exc:
                reason, detail = StopReason.BOX_ERROR, str(exc)
                break
            stop: StopReason | None = None
            if s is None or s.seq != (k & 0xFFFF):
                late = s is not None
                flags = _F_LATE if late else _F_MISSING
                if guard.missing_in_row == 0:
                    rec.event(WARNING, f"step {k}: sample {'late' if late else 'missing'};"
                                       " holding the last output", k=k)
                stop = guard.missing(late)
                u_pi = u_dpf = 0.0
                # hold the last output: u unchanged, controller not stepped
            else:
                y = s.volts
                status = s.status
                stop = guard.sample(y, s.code, status, u)
                if stop is StopReason.SENSOR_RANGE:
                    flags |= _F_RANGE
                if not primed:
                    ctrl.reset(y)
                    primed = True
                u_pi, u_dpf, u_c, held = step(r_v, y)
                if held:
                    flags |= _F_HELD
                if u_c != u_c or u_c in (math.inf, -math.inf):
                    stop = StopReason.CONTROL_FAULT
                else:
                    u, f2 = limiter(u_c)
                    flags |= f2
            if realtime:
                compute = mono() - t_start
                if late_ns > ts_ns:
                    overruns += 1
                    over_row += 1
                    flags |= _F_OVERRUN
                    if not warned_over:
                        rec.event(WARNING, f"step {k}: overrun, started {late_ns / 1e3:.0f} us"
                                           " late", k=k)
                        warned_over = True
                    if stop_on_overrun and over_row >= max_over and stop is None:
                        stop = StopReason.OVERRUNS
                else:
                    over_row = 0
                rtiming(k, t_start - t0, compute, late_ns, overruns)
            rloop(k, r_v, y, r_v - y, u_pi, u_dpf, u, r_um_list[k], y * inv_sens, flags,
                  status)
            k += 1
            if stop is not None:
                reason = stop
                detail = f"at step {k - 1}"
                break
            if got_signal:
                reason = got_signal[0]
                detail = f"at step {k - 1}"
                break
            if k % HEALTH_EVERY == HEALTH_EVERY // 2:
                if truth is not None:
                    rec.stage_block(*truth.drain_truth(), truth_m, sens)
                if not box.health().alive:
                    reason, detail = StopReason.HEARTBEAT_LOST, f"at step {k - 1}"
                    break
                # on the same phase as the health check (k % PROGRESS_EVERY == 0 never is)
                if progress is not None and k % PROGRESS_EVERY == HEALTH_EVERY // 2:
                    progress(k / n)
        # ---- every stop ramps the output to the safe value (sampled, recorded, paced)
        ramp = stop_ramp(u, lim.safe_v, lim.ramp_v_per_s, ts)
        n_ramp = 0
        rtimeout = min(timeout, 0.002)
        for u_r in ramp:
            if realtime:
                deadline = t0 + k * ts_ns
                while mono() < deadline:
                    pass
            try:
                s = cycle(k, u_r, rtimeout)
            except BoxError:
                s = None
            if s is not None and s.seq == (k & 0xFFFF):
                y, status = s.volts, s.status
            r_v = r_v_list[min(k, n - 1)]
            rloop(k, r_v, y, r_v - y, 0.0, 0.0, u_r, r_um_list[min(k, n - 1)], y * inv_sens,
                  _F_RAMP, status)
            u = u_r
            k += 1
            n_ramp += 1
        if truth is not None:
            rec.stage_block(*truth.drain_truth(), truth_m, sens)
    if progress is not None:
        progress(1.0)
    try:
        h = box.health()
        counters = {"box_sent": h.sent, "box_received": h.received, "box_late": h.late,
                    "box_lost": h.lost, "box_bad": h.bad}
    except Exception as exc:  # the box may be gone; the run's result still gets written
        counters = {"box_health_error": str(exc)}
    return _LoopOut(reason, detail, k, n_ramp, overruns, guard.missing_total,
                    guard.late_total, counters)
