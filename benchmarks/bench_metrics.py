"""Metrics speed: a 60 s run at 20 kHz (1.2 M steps, /loop + /timing), read and reviewed.

Target (issue 6): read + every metric of a 60 s log at 20 kHz in <= 2 s on this
machine. Printed side by side: our reader against the mcap library's own reader
(one message at a time) on the same file, and each metric's time.

    .venv/bin/python benchmarks/bench_metrics.py [--seconds 60]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader

from hil.log import schema as loopschema
from hil.log.reader import read_run
from hil.log.recorder import Recorder
from hil.review import metrics

TS_NS = 50_000


def write_log(path: Path, seconds: float, kind: str) -> int:
    """A synthetic run through the project's recorder: 1 Hz triangle or white noise."""
    n = round(seconds / (TS_NS * 1e-9))
    k = np.arange(n)
    rng = np.random.default_rng(1)
    if kind == "triangle":
        ph = (k % 20_000) / 20_000
        r = 20.0 - 5.0 + 10.0 * (1.0 - np.abs(2.0 * ph - 1.0))
        y = np.roll(r, 37) + 0.002 * rng.standard_normal(n)
        params = {"kind": "triangle", "freq_hz": 1.0, "t_start_s": 0.0, "duration_s": seconds}
    else:
        r = 20.0 + 0.2 * rng.standard_normal(n)
        y = np.convolve(r - 20.0, np.exp(-np.arange(40) / 6.0) / 6.2, "full")[:n] + 20.0
        params = {"kind": "noise", "band_hz": [1.0, 5000.0], "t_start_s": 0.0,
                  "duration_s": seconds}
    lat = rng.integers(0, 20_000, n)
    with Recorder(path, 1_765_000_000_000_000_000, TS_NS) as rec:
        rec.metadata("hil.run", {"run_id": path.stem, "experiment": kind, "controller": "pi+dpf",
                                 "params": json.dumps(params), "ts_s": "5e-05",
                                 "pacing": "realtime"})
        rl, yl = r.tolist(), y.tolist()
        for i in range(n):
            rv, yv = rl[i], yl[i]
            rec.loop(i, rv * 0.148, yv * 0.148, (rv - yv) * 0.148, 0.0, 0.0, 0.0, rv, yv, 0, 0)
            rec.timing(i, i * TS_NS + int(lat[i]), 3000, int(lat[i]), 0)
        rec.metadata("hil.result", {"stop_reason": "completed", "steps": str(n)})
    return n


def best_of(fn: Callable[[], Any], reps: int = 3) -> tuple[float, Any]:
    """Best wall time of ``reps`` calls and the last result."""
    best, out = float("inf"), None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def mcap_library_read(path: Path) -> np.ndarray:
    """The reference: the mcap package's reader, message by message."""
    with path.open("rb") as fh:
        data = b"".join(m.data for _, _, m in make_reader(fh).iter_messages(topics=["/loop"]))
    return loopschema.unpack_loop(data)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tri, noise = Path(d) / "tri.mcap", Path(d) / "noise.mcap"
        t0 = time.perf_counter()
        n = write_log(tri, args.seconds, "triangle")
        write_log(noise, args.seconds, "noise")
        print(f"wrote 2 logs of {n} steps ({args.seconds:g} s at 20 kHz, /loop + /timing) "
              f"in {time.perf_counter() - t0:.1f} s; {tri.stat().st_size / 1e6:.0f} MB each")
        t_read, run = best_of(lambda: read_run(tri))
        t_lib, ref = best_of(lambda: mcap_library_read(tri), reps=1)
        assert np.array_equal(run.col("y_um"), ref["y_um"])
        print(f"read /loop + /timing:   ours {t_read:6.3f} s   mcap reader (/loop only) "
              f"{t_lib:6.3f} s   ratio {t_lib / t_read:5.1f}x")
        rows = [
            ("tracking e_m, e_rms, k* (1 Hz, 60 periods)", lambda: metrics.tracking(run)),
            ("hysteresis h/H (x = r)", lambda: metrics.hysteresis(run)),
            ("hysteresis h/H (lag removed)", lambda: metrics.hysteresis(run, True)),
            ("timing statistics", lambda: metrics.timing_stats(run)),
        ]
        for name, fn in rows:
            t, _ = best_of(fn)
            print(f"  {name:44s} {t:6.3f} s")
        t_all, m = best_of(lambda: metrics.run_metrics(read_run(tri)))
        print(f"triangle log: read + every metric        {t_all:6.3f} s  (target <= 2 s: "
              f"{'met' if t_all <= 2.0 else 'NOT met'}); k* = {m['tracking']['k_star']}")
        t_all2, m2 = best_of(lambda: metrics.run_metrics(read_run(noise)))
        print(f"noise log:    read + H1 + bandwidth      {t_all2:6.3f} s  (target <= 2 s: "
              f"{'met' if t_all2 <= 2.0 else 'NOT met'}); bandwidth "
              f"{m2['frequency_response']['bandwidth_hz']:.0f} Hz")


if __name__ == "__main__":
    main()
