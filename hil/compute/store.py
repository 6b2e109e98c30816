"""Results as Parquet, resumable batch by batch.

A job writes each finished batch at once, as one small Parquet file in
``<out>.parts/`` (written to a temporary name, then renamed: a batch is either
there whole or not at all). When every batch is there, the parts become one
``<out>`` file, rows in batch order (column ``batch``), and the parts folder goes.

Every file carries, in its Parquet key-value metadata under ``hil``, a JSON object:
the job's name, its ``inputs`` (what decides the numbers, files by their SHA-256),
the ``software`` (name, version), the ``seed`` and the batch count. A rerun with
the same ``--out`` and the same inputs skips the batches already written (in the
parts folder or in the finished file); with other inputs it refuses, naming the
first key that differs, rather than mixing two jobs in one table.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hil import __version__
from hil.errors import ComputeError

#: the key of the JSON metadata in each Parquet file
META_KEY = b"hil"


def _canon(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, default=str)


def read_meta(path: str | Path) -> dict[str, Any]:
    """The ``hil`` metadata of a results file (ComputeError if it has none or is unreadable)."""
    try:
        md = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowInvalid) as exc:
        raise ComputeError(f"{path}: not a readable Parquet file: {exc}") from None
    if META_KEY not in md:
        raise ComputeError(f"{path}: a Parquet file without 'hil' metadata (not a hil result)")
    out: dict[str, Any] = json.loads(md[META_KEY])
    return out


def read_table(path: str | Path) -> pa.Table:
    """A finished results file as a ``pyarrow.Table`` (its metadata in ``schema.metadata``)."""
    read_meta(path)
    return pq.read_table(path)


def job_meta(job: str, inputs: Mapping[str, Any], n_batches: int,
             seed: int | None = None) -> dict[str, Any]:
    """The metadata of a job's results file: ``job``, ``inputs``, ``software``, ``seed``,
    ``batches``."""
    return {"job": job, "inputs": dict(inputs),
            "software": {"name": "piezo-hil", "version": __version__},
            "seed": seed, "batches": int(n_batches)}


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes (how an input file is named in the metadata)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def rows_to_columns(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    """Rows (mappings) as columns over every key of any row, first-seen order, None where absent."""
    keys: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r))
    return {k: [r.get(k) for r in rows] for k in keys}


def _short(v: Any, limit: int = 120) -> str:
    text = repr(v)
    return text if len(text) <= limit else text[:limit - 5] + " ...]"


def _diff(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> str | None:
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, Mapping) and isinstance(vb, Mapping):
            d = _diff(va, vb, f"{prefix}{k}.")
            if d:
                return d
        elif _canon(va) != _canon(vb):
            return f"{prefix}{k}: {_short(va)} there, {_short(vb)} now"
    return None


class ResultStore:
    """The results file of one job (a context manager; see the module notes).

    Parameters
    ----------
    path : str or Path or None
        The ``.parquet`` file to write (``None``: keep the table in memory only).
    meta : dict
        ``job``, ``inputs``, ``software``, ``seed``, ``batches`` (JSON-able).
    """

    def __init__(self, path: str | Path | None, meta: Mapping[str, Any]) -> None:
        self.path = None if path is None else Path(path)
        self.parts = (Path(".") if self.path is None
                      else self.path.with_name(self.path.name + ".parts"))
        self.meta = dict(meta)
        self._done: dict[int, Path | None] = {}
        self._memory: dict[int, pa.Table] = {}
        self._final: pa.Table | None = None

    # ------------------------------------------------------------ resume
    def _check(self, where: Path, other: Mapping[str, Any]) -> None:
        mine = {k: self.meta.get(k) for k in ("job", "inputs", "software", "seed", "batches")}
        theirs = {k: other.get(k) for k in mine}
        d = _diff(theirs, mine)
        if d is not None:
            raise ComputeError(f"{where}: written by another job ({d}); choose another "
                               f"--out or delete it")

    def __enter__(self) -> ResultStore:
        if self.path is None:
            return self
        if self.path.exists():
            self._check(self.path, read_meta(self.path))
            self._final = pq.read_table(self.path)
            for b in self._final.column("batch").to_pylist():
                self._done[int(b)] = None
        if self.parts.is_dir():
            for f in sorted(self.parts.glob("batch-*.parquet")):
                try:
                    other = read_meta(f)
                except ComputeError:
                    f.unlink()          # a part cut short: that batch runs again
                    continue
                self._check(f, other)
                self._done[int(f.stem.split("-")[1])] = f
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        return None

    def done(self) -> set[int]:
        """Indices of the batches already written."""
        return set(self._done)

    # ------------------------------------------------------------ write
    def _schema_meta(self, table: pa.Table, extra: Mapping[str, Any] | None = None) -> pa.Table:
        md = dict(table.schema.metadata or {})
        md[META_KEY] = _canon({**self.meta, **(extra or {})}).encode()
        return table.replace_schema_metadata(md)

    def write(self, index: int, columns: Mapping[str, Any]) -> None:
        """Write batch ``index`` (column name -> values, equal lengths) as one part."""
        table = pa.table(dict(columns))
        table = table.append_column("batch", pa.array([index] * table.num_rows, pa.int64()))
        if self.path is None:
            self._memory[index] = table
            self._done[index] = None
            return
        final = self.parts / f"batch-{index:06d}.parquet"
        tmp = final.with_suffix(".tmp")
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
            pq.write_table(self._schema_meta(table, {"batch": index}), tmp)
            os.replace(tmp, final)
        except OSError as exc:
            raise ComputeError(f"{final}: cannot write the batch: {exc}") from None
        self._done[index] = final

    def complete(self) -> bool:
        """Whether every batch of the job is written."""
        return len(self._done) >= int(self.meta.get("batches", 0))

    def finish(self) -> pa.Table:
        """Join every batch into ``path`` (batch order) and remove the parts; the table.

        Raises
        ------
        ComputeError
            When batches are missing (the job did not finish: the parts stay for a rerun).
        """
        if not self.complete():
            raise ComputeError(f"{self.path}: {int(self.meta['batches']) - len(self._done)} "
                               f"batches missing; rerun with the same --out to finish")
        tables = [] if self._final is None else [self._final]
        tables += [pq.read_table(p) for p in sorted({p for p in self._done.values() if p})]
        tables += [self._memory[i] for i in sorted(self._memory)]
        if not tables:
            raise ComputeError(f"{self.path}: the job has no batches")
        table = pa.concat_tables([t.replace_schema_metadata(None) for t in tables],
                                 promote_options="permissive")
        order = pc.sort_indices(table, sort_keys=[("batch", "ascending")])
        table = self._schema_meta(table.take(order))
        if self.path is None:
            return table
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, self.path)
        except OSError as exc:
            raise ComputeError(f"{self.path}: cannot write the results: {exc} (the batches "
                               f"stay in {self.parts})") from None
        if self.parts.is_dir():
            shutil.rmtree(self.parts)
        self._final = table
        return table
