"""The compute engine: many independent evaluations on a Dask cluster or in this process.

A shared leaf (``docs/architecture.md``, ``docs/scale.md``): it imports nothing of
:mod:`hil` but :mod:`hil.errors`, so that design jobs (stability maps, robustness
sweeps) and review jobs (metrics of many logs) run on the same engine.

* :mod:`hil.compute.engine`: :class:`EngineOptions` and :func:`open_engine`, a context
  manager giving an :class:`Engine` (serial, a local Dask cluster, or a running
  scheduler) whose :meth:`Engine.run` yields batch results as they finish;
* :mod:`hil.compute.progress`: the progress bar on stderr;
* :mod:`hil.compute.store`: results as Parquet with their inputs, version and seed in
  the file's metadata, resumable batch by batch.

Public names::

    from hil.compute import EngineOptions, open_engine, ResultStore, batches
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hil._api import lazy_exports

if TYPE_CHECKING:
    from hil.compute.engine import (
        Batch,
        Engine,
        EngineOptions,
        batches,
        open_engine,
        run_job,
    )
    from hil.compute.progress import Progress
    from hil.compute.store import (
        ResultStore,
        file_digest,
        job_meta,
        read_meta,
        read_table,
        rows_to_columns,
    )

_EXPORTS = {
    "Batch": "engine", "Engine": "engine", "EngineOptions": "engine", "batches": "engine",
    "open_engine": "engine", "run_job": "engine", "Progress": "progress",
    "ResultStore": "store", "read_meta": "store", "read_table": "store",
    "rows_to_columns": "store", "job_meta": "store", "file_digest": "store",
}

__all__ = [
    "Batch", "Engine", "EngineOptions", "Progress", "ResultStore", "batches", "file_digest",
    "job_meta", "open_engine", "read_meta", "read_table", "rows_to_columns", "run_job",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
