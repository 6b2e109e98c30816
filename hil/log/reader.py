"""Read one run's MCAP file, alone, into a :class:`Run`.

Nothing but the file is read: the signals (``/loop``), the timing of real-time
runs (``/timing``), the events (``/events``), the metadata ``hil.run`` and
``hil.result`` and the attachments. The layout is the one of
``notes/contracts.md`` (the recorder writes it).

Speed: a 60 s run at 20 kHz holds 1.2 million ``/loop`` messages. The reader
walks the top-level records in Python (a few hundred chunks), and inside a
chunk it finds the repeating pattern of messages (``/loop`` alone, or
``/loop`` + ``/timing`` per step) once, checks it at every repetition with
numpy and gathers the payloads with one fancy index. The columns come from
one ``numpy.frombuffer`` over the concatenated payloads; the dtype is built
from the ``ros2msg`` schema text stored in the file (CDR alignment), so the
file describes itself.

A file cut short (a SIGKILLed run) is read up to its last complete chunk;
:attr:`Run.truncated` tells (the data section ends before its DataEnd record), and
``hil.result`` is then usually missing.
"""

from __future__ import annotations

import functools
import importlib
import io
import json
import math
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Metadata, Schema

from hil.errors import LogError
from hil.log import schema as loopschema

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x03, 0x04, 0x05, 0x06
OP_ATTACHMENT, OP_METADATA, OP_DATA_END, OP_FOOTER = 0x09, 0x0C, 0x0F, 0x02
_MSG_HEAD = 2 + 4 + 8 + 8  # channel_id, sequence, log_time, publish_time
_REC_HEAD = 1 + 8  # opcode, length
TIMING_TOPIC = loopschema.TIMING_TOPIC
Buf = bytes | memoryview
EVENTS_TOPIC = "/events"

_PRIMS: dict[str, str] = {
    "bool": "u1", "byte": "u1", "char": "u1", "uint8": "u1", "int8": "i1",
    "uint16": "<u2", "int16": "<i2", "uint32": "<u4", "int32": "<i4",
    "uint64": "<u8", "int64": "<i8", "float32": "<f4", "float64": "<f8",
}


@dataclass(frozen=True)
class Event:
    """One ``/events`` entry (``foxglove.Log``)."""

    t_ns: int
    level: int
    message: str
    name: str


@dataclass
class Run:
    """One run as read from its MCAP file."""

    path: Path
    loop: np.ndarray                       #: structured array, one row per step
    run_meta: dict[str, str]               #: metadata ``hil.run`` (strings)
    result: dict[str, str] | None          #: metadata ``hil.result``; None if cut short
    events: list[Event] = field(default_factory=list)
    timing: np.ndarray | None = None       #: structured ``/timing`` rows (real time only)
    stage: np.ndarray | None = None        #: structured ``/stage`` rows (emulated, in-process)
    attachments: dict[str, bytes] = field(default_factory=dict)
    truncated: bool = False                #: the data section ends before DataEnd
    notes: list[str] = field(default_factory=list)

    def col(self, name: str) -> np.ndarray:
        """One ``/loop`` column as a float or int array; LogError if it is absent."""
        names = self.loop.dtype.names or ()
        if name not in names:
            raise LogError(f"{self.path}: /loop has no field {name!r} (fields: {list(names)})")
        return np.asarray(self.loop[name])

    @property
    def steps(self) -> int:
        """Number of ``/loop`` rows read."""
        return int(self.loop.shape[0])

    @property
    def ts_s(self) -> float:
        """Sample period, s (metadata ``hil.run.ts_s``; LogError unless finite and > 0)."""
        ts = _meta_float(self, "ts_s")
        if not (math.isfinite(ts) and ts > 0):
            raise LogError(f"{self.path}: metadata hil.run.ts_s: expected a sample period > 0 s, "
                           f"got {ts!r}")
        return ts

    @property
    def run_id(self) -> str:
        """The run's id (``hil.run.run_id``, else the file stem)."""
        return self.run_meta.get("run_id", self.path.stem)

    @property
    def experiment(self) -> str:
        """Experiment name."""
        return self.run_meta.get("experiment", "")

    @property
    def controller(self) -> str:
        """Controller: ``pi+dpf``, ``pi`` or ``open-loop``."""
        return self.run_meta.get("controller", "")

    @property
    def params(self) -> dict[str, Any]:
        """Experiment parameters (``hil.run.params`` JSON)."""
        return _meta_json(self, "params")

    @property
    def design(self) -> dict[str, Any]:
        """The design dict the run used (``hil.run.design`` JSON; {} when absent)."""
        return _meta_json(self, "design", required=False)

    @property
    def bench(self) -> dict[str, Any]:
        """The bench file dict (``hil.run.bench`` JSON; {} when absent)."""
        return _meta_json(self, "bench", required=False)

    @property
    def kind(self) -> str:
        """Reference kind: triangle, step, noise, sine, chirp or hold."""
        k = self.params.get("kind")
        if not isinstance(k, str):
            raise LogError(f"{self.path}: metadata hil.run.params has no string 'kind'")
        return k

    @functools.cached_property
    def t_s(self) -> np.ndarray:
        """Step times k*Ts from the payload's ``t_ns``, s (computed once)."""
        return self.col("t_ns").astype(np.float64) * 1e-9

    @property
    def stop_reason(self) -> str:
        """``hil.result.stop_reason``, or ``truncated`` when the file was cut short."""
        if self.result is None:
            return "truncated" if self.truncated else "unknown"
        return self.result.get("stop_reason", "unknown")


def _meta_float(run: Run, key: str) -> float:
    raw = run.run_meta.get(key)
    if raw is None:
        raise LogError(f"{run.path}: metadata hil.run has no key {key!r}")
    try:
        return float(raw)
    except ValueError:
        raise LogError(f"{run.path}: metadata hil.run.{key}: expected a number, got {raw!r}") \
            from None


def _meta_json(run: Run, key: str, required: bool = True) -> dict[str, Any]:
    raw = run.run_meta.get(key)
    if raw is None:
        if required:
            raise LogError(f"{run.path}: metadata hil.run has no key {key!r}")
        return {}
    try:
        val = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise LogError(f"{run.path}: metadata hil.run.{key}: expected JSON ({exc})") from None
    if not isinstance(val, dict):
        raise LogError(f"{run.path}: metadata hil.run.{key}: expected a JSON object")
    return val


def ros2msg_dtype(text: str) -> np.dtype | None:
    """The numpy dtype of a CDR payload of a ``ros2msg`` schema of primitive fields.

    The dtype includes the 4-byte encapsulation header as field ``_hdr``; fields are
    aligned as CDR aligns them (to their size, relative to the end of the header).
    Returns None when the schema holds anything but primitive scalars.
    """
    names: list[str] = ["_hdr"]
    formats: list[Any] = ["V4"]
    offsets: list[int] = [0]
    off = 0
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith("=" * 8):
            break  # a dependent message definition follows
        parts = line.split()
        if len(parts) < 2 or "=" in line:
            continue  # constants carry no payload
        typ, name = parts[0], parts[1]
        if typ not in _PRIMS:
            return None
        dt = np.dtype(_PRIMS[typ])
        off = (off + dt.itemsize - 1) // dt.itemsize * dt.itemsize
        names.append(name)
        formats.append(dt)
        offsets.append(4 + off)
        off += dt.itemsize
    if len(names) == 1:
        return None
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": 4 + off})


class _Parts:
    """Message payloads of one channel, in file order, gathered chunk by chunk."""

    def __init__(self) -> None:
        self.items: list[np.ndarray] = []      # (n, size) uint8 blocks, in order

    def add_block(self, rows: np.ndarray) -> None:
        self.items.append(rows)

    def add_single(self, data: bytes) -> None:
        self.items.append(np.frombuffer(data, dtype=np.uint8).reshape(1, len(data)))

    def payloads(self) -> list[bytes]:
        """Every payload as bytes (for the few variable-size messages)."""
        return [bytes(row) for b in self.items for row in b]

    def fixed_rows(self, size: int) -> np.ndarray | None:
        """All payloads as one (n, size) uint8 array when every one has ``size`` bytes."""
        if any(b.shape[1] != size for b in self.items):
            return None
        if not self.items:
            return np.zeros((0, size), dtype=np.uint8)
        return np.concatenate(self.items)


class _Reader:
    """Walks one MCAP file's data section."""

    def __init__(self, path: Path, data: bytes) -> None:
        self.path = path
        self.data = data
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.parts: dict[int, _Parts] = {}
        self.order: dict[int, list[tuple[int, int]]] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.truncated = False
        self.notes: list[str] = []

    def fail(self, what: str) -> LogError:
        return LogError(f"{self.path}: {what}")

    def walk(self) -> None:
        d = self.data
        if len(d) < len(MAGIC) or d[: len(MAGIC)] != MAGIC:
            raise self.fail("not an MCAP file (bad magic at the start)")
        pos = len(MAGIC)
        n = len(d)
        while True:
            if pos + _REC_HEAD > n:
                self.truncated = True
                return
            op, ln = struct.unpack_from("<BQ", d, pos)
            body = pos + _REC_HEAD
            if body + ln > n:
                self.truncated = True
                self.notes.append(f"file ends inside a record (opcode 0x{op:02x}) at byte {pos}")
                return
            if op in (OP_DATA_END, OP_FOOTER):
                return
            if op == OP_CHUNK:
                if not self._chunk(body):
                    self.truncated = True
                    return
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                self._record(op, d, body, ln)
            elif op == OP_METADATA:
                m = Metadata.read(ReadDataStream(io.BytesIO(d[body: body + ln])))
                self.metadata[m.name] = dict(m.metadata)
            elif op == OP_ATTACHMENT:
                a = Attachment.read(ReadDataStream(io.BytesIO(d[body: body + ln])))
                self.attachments[a.name] = bytes(a.data)
            pos = body + ln

    def _chunk(self, body: int) -> bool:
        d = self.data
        usize, crc = struct.unpack_from("<QI", d, body + 16)
        (clen,) = struct.unpack_from("<I", d, body + 28)
        comp = d[body + 32: body + 32 + clen].decode("utf-8", "replace")
        (dlen,) = struct.unpack_from("<Q", d, body + 32 + clen)
        start = body + 40 + clen
        raw = memoryview(d)[start: start + dlen]  # no copy
        try:
            if comp == "":
                content: Buf = raw
            elif comp == "lz4":
                content = importlib.import_module("lz4.frame").decompress(raw)
            elif comp == "zstd":
                try:
                    zstandard = importlib.import_module("zstandard")
                except ImportError:
                    raise self.fail("chunk compressed with zstd but the zstandard package "
                                    "is not installed (pip install zstandard)") from None
                content = zstandard.ZstdDecompressor().decompress(raw, max_output_size=usize)
            else:
                raise self.fail(f"chunk compression {comp!r}: expected '', 'lz4' or 'zstd'")
        except LogError:
            raise
        except Exception as exc:  # a damaged chunk ends what can be read
            self.notes.append(f"chunk at byte {body - _REC_HEAD} unreadable ({exc}); "
                              "read up to the previous chunk")
            return False
        if len(content) != usize or (crc and zlib.crc32(content) != crc):
            self.notes.append(f"chunk at byte {body - _REC_HEAD} fails its size/CRC check; "
                              "read up to the previous chunk")
            return False
        self._chunk_records(content)
        return True

    def _record(self, op: int, buf: Buf, body: int, ln: int) -> None:
        if op == OP_SCHEMA:
            s = Schema.read(ReadDataStream(io.BytesIO(buf[body: body + ln])))
            self.schemas[s.id] = s
        elif op == OP_CHANNEL:
            c = Channel.read(ReadDataStream(io.BytesIO(buf[body: body + ln])))
            self.channels[c.id] = c
            self.parts.setdefault(c.id, _Parts())
        elif op == OP_MESSAGE:
            (ch,) = struct.unpack_from("<H", buf, body)
            self.parts.setdefault(ch, _Parts()).add_single(bytes(buf[body + _MSG_HEAD: body + ln]))

    def _chunk_records(self, buf: Buf) -> None:
        """Records inside one decompressed chunk, repeating message patterns vectorised."""
        n = len(buf)
        pos = 0
        while pos + _REC_HEAD <= n:
            op, ln = struct.unpack_from("<BQ", buf, pos)
            if pos + _REC_HEAD + ln > n:
                raise self.fail(f"chunk record at {pos} runs past the end of its chunk")
            if op != OP_MESSAGE:
                self._record(op, buf, pos + _REC_HEAD, ln)
                pos += _REC_HEAD + ln
                continue
            used = self._pattern(buf, pos)
            if used:
                pos += used
                continue
            self._record(op, buf, pos + _REC_HEAD, ln)
            pos += _REC_HEAD + ln

    def _pattern(self, buf: Buf, pos: int) -> int:
        """Bytes consumed by a run of a repeating message pattern at ``pos`` (0: none)."""
        n = len(buf)
        _, ln0 = struct.unpack_from("<BQ", buf, pos)
        (ch0,) = struct.unpack_from("<H", buf, pos + _REC_HEAD)
        template = [(0, ln0, ch0)]
        q = pos + _REC_HEAD + ln0
        for _ in range(8):
            if q + _REC_HEAD + 2 > n:
                return 0
            op, ln = struct.unpack_from("<BQ", buf, q)
            if op != OP_MESSAGE:
                return 0
            (ch,) = struct.unpack_from("<H", buf, q + _REC_HEAD)
            if ln == ln0 and ch == ch0:
                break
            template.append((q - pos, ln, ch))
            q += _REC_HEAD + ln
        else:
            return 0
        stride = q - pos
        reps = (n - pos) // stride
        if reps < 2:
            return 0
        def field(off: int, dtype: str, count: int) -> np.ndarray:
            """One field of every repetition: a strided view of the chunk, no copy."""
            return np.ndarray((count,), dtype=dtype, buffer=buf, offset=pos + off,
                              strides=(stride,))

        ok = np.ones(reps, dtype=bool)
        for off, ln, ch in template:
            ok &= field(off, "u1", reps) == OP_MESSAGE
            ok &= field(off + 1, "<u8", reps) == ln
            ok &= field(off + _REC_HEAD, "<u2", reps) == ch
        bad = np.flatnonzero(~ok)
        run = int(bad[0]) if bad.size else reps
        if run < 2:
            return 0
        for off, ln, ch in template:
            size = ln - _MSG_HEAD
            rows = np.ndarray((run, size), dtype=np.uint8, buffer=buf,
                              offset=pos + off + _REC_HEAD + _MSG_HEAD, strides=(stride, 1))
            self.parts.setdefault(ch, _Parts()).add_block(rows)
        return run * stride

    def channel_by_topic(self, topic: str) -> int | None:
        for cid, c in self.channels.items():
            if c.topic == topic:
                return cid
        return None

    def fixed_topic(self, topic: str, required: bool) -> np.ndarray | None:
        cid = self.channel_by_topic(topic)
        if cid is None:
            if required:
                raise self.fail(f"no {topic} channel (expected per-step messages on {topic})")
            return None
        ch = self.channels[cid]
        schema = self.schemas.get(ch.schema_id)
        if schema is None:
            raise self.fail(f"channel {topic} has no schema (id {ch.schema_id})")
        text = schema.data.decode("utf-8", "replace")
        if topic == loopschema.LOOP_TOPIC and text == loopschema.LOOP_SCHEMA_TEXT:
            dtype: np.dtype | None = loopschema.LOOP_DTYPE
        else:
            dtype = ros2msg_dtype(text)
        if dtype is None:
            raise self.fail(f"schema {schema.name!r} of {topic}: expected a ros2msg schema "
                            "of primitive fields")
        raw = self.parts[cid].fixed_rows(dtype.itemsize)
        if raw is None:
            raise self.fail(f"{topic}: a payload is not {dtype.itemsize} bytes as its schema "
                            f"{schema.name!r} says")
        if raw.shape[0] == 0 and required:
            raise self.fail(f"{topic} holds no messages")
        return np.frombuffer(raw, dtype=dtype)  # the concatenated payloads, no copy

    def events(self) -> list[Event]:
        cid = self.channel_by_topic(EVENTS_TOPIC)
        if cid is None:
            return []
        payloads = self.parts[cid].payloads()
        out: list[Event] = []
        for raw in payloads:
            try:
                obj = json.loads(raw)
                ts = obj.get("timestamp", {})
                t_ns = int(ts.get("sec", 0)) * 1_000_000_000 + int(ts.get("nsec", 0))
                out.append(Event(t_ns, int(obj.get("level", 0)), str(obj.get("message", "")),
                                 str(obj.get("name", ""))))
            except (ValueError, AttributeError, TypeError):
                self.notes.append("an /events message is not foxglove.Log JSON; skipped")
        out.sort(key=lambda e: e.t_ns)
        return out


def read_run(path: str | Path) -> Run:
    """Read one run's MCAP file into a :class:`Run` (LogError naming the file otherwise)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise LogError(f"{p}: no such log file") from None
    except OSError as exc:
        raise LogError(f"{p}: cannot read ({exc.strerror})") from None
    rd = _Reader(p, data)
    try:
        rd.walk()
    except LogError:
        raise
    except (struct.error, UnicodeDecodeError, ValueError, OverflowError, McapError) as exc:
        raise rd.fail(f"malformed MCAP record ({type(exc).__name__}: {exc})") from None
    if "hil.run" not in rd.metadata:
        raise rd.fail("no metadata record 'hil.run' (run id, experiment, params, ts_s)")
    loop = rd.fixed_topic(loopschema.LOOP_TOPIC, required=True)
    assert loop is not None
    timing = rd.fixed_topic(TIMING_TOPIC, required=False)
    if timing is not None and timing.shape[0] == 0:
        timing = None
    stage = rd.fixed_topic(loopschema.STAGE_TOPIC, required=False)
    if stage is not None and stage.shape[0] == 0:
        stage = None
    return Run(path=p, loop=loop, run_meta=rd.metadata["hil.run"],
               result=rd.metadata.get("hil.result"), events=rd.events(), timing=timing,
               stage=stage,
               attachments=rd.attachments, truncated=rd.truncated, notes=rd.notes)
