"""``hil review DIR... [--out FILE.parquet] [--json]``: the metrics of every run under folders.

``hil metrics`` over every ``*.mcap`` below the folders, on the compute engine
(:mod:`hil.compute`, ``docs/scale.md``), into one table: one row per run with its
metadata, validity keys when the metrics give them, every metric, and ``error`` for a
file that gave none (a row, never a crash).
"""

from __future__ import annotations

import argparse
from typing import Any

from hil.cli.engine_args import add_engine_args, run_stored
from hil.cli.output import print_json
from hil.errors import LogError


def run(args: argparse.Namespace) -> int:
    """Review every run under the folders; print the summary."""
    from hil.review import batch

    files = batch.find_logs(args.folders)
    if not files:
        raise LogError(f"{', '.join(args.folders)}: no .mcap files there")
    per = args.batch or batch.FILES_PER_BATCH
    inputs = {"folders": [str(f) for f in args.folders], "files": [str(f) for f in files],
              "per_batch": per}
    table, info = run_stored(args, "review", inputs, None, batch.review_batch, None,
                             batch.tasks(files, per), "review")
    rows = table.to_pylist()
    summ = batch.summary(rows)
    if args.json:
        print_json({"summary": summ, **info})
        return 0
    print(f"review of {summ['runs']} runs under {', '.join(args.folders)}: {summ['ok']} with "
          f"metrics, {summ['errors']} unreadable or without metrics")
    for key, counts in summ["by"].items():
        print(f"  by {key}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    for key, s in summ["metrics"].items():
        print(f"  {key}: n {s['n']}, min {s['min']:.4g}, mean {s['mean']:.4g}, "
              f"max {s['max']:.4g}")
    for f in summ["failed_files"]:
        print(f"  failed: {f['file']}: {f['error']}")
    print(f"  {info['engine']}: {info['batches']} batches ({info['batches_skipped']} "
          f"already written), {info['seconds']:.2f} s" + (f"; table: {args.out}"
                                                           if args.out else ""))
    return 0


def register(sub: Any) -> None:
    """Add ``hil review``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "review", help="metrics of every run (MCAP) under folders, in parallel, one table")
    p.add_argument("folders", nargs="+", metavar="DIR", help="folders searched recursively")
    p.add_argument("--out", default=None, metavar="FILE.parquet",
                   help="results table (a rerun with the same --out resumes)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_engine_args(p)
    p.set_defaults(func=run)
