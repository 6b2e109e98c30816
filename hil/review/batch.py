"""``hil review``: the metrics of many runs on the compute engine, one row per run.

Each task reads a few MCAP files and applies :func:`hil.review.metrics.run_metrics`
(what ``hil metrics --json`` prints) to each. A row holds the run's metadata, every
metric flattened to ``section.key`` columns (``tracking.e_m_pct``), the run's
parameters as JSON (``params_json``), validity keys when the metrics give them
(``valid``, ``flags``) and ``error``: ``None``, or why the file gave no metrics (an
unreadable or truncated file, a run stopped before its window). A bad file is a row,
never a crash.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from hil.compute.engine import Batch, batches
from hil.compute.store import rows_to_columns
from hil.errors import LogError
from hil.review.metrics import metrics_of

#: files per task (~50-200 ms each)
FILES_PER_BATCH = 4


def find_logs(folders: Iterable[str | Path]) -> list[Path]:
    """Every ``*.mcap`` under the folders (recursively), sorted; LogError naming a missing one."""
    out: set[Path] = set()
    for d in folders:
        p = Path(d)
        if p.is_file():
            out.add(p)
        elif p.is_dir():
            out.update(f for f in p.rglob("*.mcap") if f.is_file())
        else:
            raise LogError(f"{p}: no such folder")
    return sorted(out)


def _flat(prefix: str, obj: Any, row: dict[str, Any]) -> None:
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), v, row)
    elif isinstance(obj, list | tuple):
        row[prefix] = json.dumps(obj, default=str)
    elif isinstance(obj, bool) or obj is None or isinstance(obj, str):
        row[prefix] = obj
    elif isinstance(obj, int | float):
        f = float(obj)
        row[prefix] = f if math.isfinite(f) else None
    else:
        row[prefix] = str(obj)


def metrics_row(path: Path) -> dict[str, Any]:
    """One run's row (see the module notes)."""
    row: dict[str, Any] = {"file": str(path)}
    try:
        m = metrics_of(path)
    except Exception as exc:  # any failure of one file is that file's row, never the batch's
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    m = dict(m)
    params = m.pop("params", {})
    row["params_json"] = json.dumps(params, sort_keys=True, default=str)
    for k in ("freq_hz",):
        if isinstance(params, Mapping) and isinstance(params.get(k), int | float):
            row[f"params.{k}"] = float(params[k])
    for k, v in m.items():
        if k == "file":
            continue
        _flat(k, v, row)
    row["error"] = None
    return row


def review_batch(common: None, items: Sequence[str]) -> dict[str, Any]:
    """Columns of the rows of the files ``items``."""
    return rows_to_columns([metrics_row(Path(f)) for f in items])


def tasks(files: Sequence[Path], per_batch: int = FILES_PER_BATCH) -> list[Batch]:
    """The files cut into batches."""
    return [Batch(i, [str(f) for f in files[s:e]], e - s)
            for i, s, e in batches(len(files), per_batch)]


def summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts by experiment, kind and controller, errors, and the range of the main metrics."""
    ok = [r for r in rows if r.get("error") is None]
    out: dict[str, Any] = {"runs": len(rows), "ok": len(ok), "errors": len(rows) - len(ok),
                           "by": {}}
    for key in ("experiment", "kind", "controller", "stop_reason"):
        counts: dict[str, int] = {}
        for r in ok:
            counts[str(r.get(key))] = counts.get(str(r.get(key)), 0) + 1
        out["by"][key] = counts
    if any("valid" in r for r in ok):
        out["valid"] = sum(bool(r.get("valid")) for r in ok)
    out["metrics"] = {}
    for key in ("tracking.e_m_pct", "tracking.e_rms_pct", "hysteresis.width_pct",
                "frequency_response.bandwidth_hz", "step.overshoot_pct"):
        vals = [float(r[key]) for r in ok if isinstance(r.get(key), int | float)]
        if vals:
            out["metrics"][key] = {"n": len(vals), "min": min(vals), "max": max(vals),
                                   "mean": sum(vals) / len(vals)}
    out["failed_files"] = [{"file": r.get("file"), "error": r.get("error")}
                           for r in rows if r.get("error") is not None]
    return out
