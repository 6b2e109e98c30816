"""``hil run``: one experiment on a bench, recorded to ``logs/<run_id>.mcap``.

Exit codes: 0 completed; 2 bad input; 3 link budget refused or box unreachable;
4 pre-flight gate refused the design (nothing ran); 130 SIGINT; 143 SIGTERM;
129 SIGHUP; 20 missing samples; 21 heartbeat lost; 22 sensor out of range;
23 sensor frozen; 24 real-time overruns; 25 box error; 26 control fault; 27
internal fault; 28 recording failed (see :class:`hil.loop.safety.StopReason`).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path
from typing import Any

from hil.cli.output import print_json
from hil.design.designfile import load_design
from hil.errors import ConfigError
from hil.loop import experiments
from hil.loop.bench import load_bench
from hil.loop.controllers import CONTROLLERS
from hil.loop.executive import run

#: CLI option -> experiment parameter
_PARAMS = ("freq_hz", "pp_um", "step_um", "duration_s", "offset_um", "amp_um", "rms_um",
           "cycles", "settle_cycles", "f0_hz", "f1_hz", "ramp_s", "settle_s")


def register(sub: Any) -> None:
    """Add ``hil run``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "run", help="run one experiment on a bench and record it to MCAP",
        description="Run an experiment at the bench's fixed step; every run is recorded "
                    "to logs/<run_id>.mcap. Exit code 0 when it completes; see docs/executive.md "
                    "for the stop codes.")
    p.add_argument("--bench", required=True, type=Path, help="bench file (YAML)")
    p.add_argument("--design", required=True, type=Path, help="design file (YAML)")
    p.add_argument("--experiment", required=True, choices=tuple(experiments.EXPERIMENTS))
    p.add_argument("--controller", default="pi+dpf", choices=CONTROLLERS)
    for name in _PARAMS:
        typ: type = int if name in ("cycles", "settle_cycles") else float
        p.add_argument("--" + name.replace("_", "-"), dest=name, type=typ, default=None,
                       metavar=name.rsplit("_", 1)[-1].upper() if "_" in name else "N")
    p.add_argument("--band-hz", default=None, metavar="LO,HI",
                   help="noise band of the bandwidth experiment, Hz")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the reference noise and of the emulator")
    p.add_argument("--out", type=Path, default=None, help="log file (default logs/<run_id>.mcap)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--force", action="store_true",
                   help="run even when the link budget says Ts does not fit, or the "
                        "pre-flight gate refuses the design (recorded as a warning)")
    p.set_defaults(func=main)


def _params(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {k: getattr(args, k) for k in _PARAMS if getattr(args, k) is not None}
    kind = experiments.EXPERIMENTS[args.experiment][0]
    if args.band_hz is not None:
        try:
            lo, hi = (float(x) for x in args.band_hz.split(","))
        except ValueError:
            raise ConfigError(f"--band-hz: expected LO,HI in Hz, got {args.band_hz!r}") from None
        out["band_hz"] = [lo, hi]
    if args.seed is not None and kind == "noise":
        out["seed"] = args.seed
    return out


class _Progress:
    def __init__(self, total_s: float) -> None:
        self.total_s = total_s
        self.t0 = time.monotonic()
        self.last = 0.0

    def __call__(self, frac: float) -> None:
        now = time.monotonic()
        if frac < 1.0 and now - self.last < 1.0:
            return
        self.last = now
        with contextlib.suppress(OSError):     # a terminal that is gone (SIGHUP)
            print(f"\rhil run: {100 * frac:5.1f} % of {self.total_s:.2f} s "
                  f"({now - self.t0:.1f} s wall)", end="" if frac < 1.0 else "\n",
                  file=sys.stderr, flush=True)


def main(args: argparse.Namespace) -> int:
    """Run and print the summary; returns the run's exit code."""
    bench = load_bench(args.bench)
    design = load_design(args.design)
    exp = experiments.make(args.experiment, _params(args))
    prog = _Progress(exp.total_s) if exp.total_s >= 2.0 and not args.json else None
    res = run(bench, design, exp, args.controller, out=args.out, seed=args.seed,
              progress=prog, force=args.force)
    with contextlib.suppress(OSError):     # the run is over; a terminal may be gone (SIGHUP)
        _report(args, res)
    return res.exit_code


def _report(args: argparse.Namespace, res: Any) -> None:
    if args.json:
        print_json(res.as_json())
    else:
        print(f"hil run: {res.run_id}: {res.stop_reason} -- {res.message}")
        print(f"  log        {res.path}")
        print(f"  steps      {res.steps} ({res.ramp_steps} ramping to the safe value), "
              f"{res.sim_s:.3f} s simulated in {res.wall_s:.2f} s wall")
        print(f"  samples    {res.missing_samples} missing, {res.late_samples} late; "
              f"overruns {res.overruns}")
        if res.steps_unrecorded:
            print(f"  unrecorded {res.steps_unrecorded} steps (the log could not be written)")
        print(f"  exit code  {res.exit_code}")
    if res.exit_code != 0:
        print(f"hil run: stopped: {res.stop_reason}: {res.message} (exit {res.exit_code})",
              file=sys.stderr, flush=True)
