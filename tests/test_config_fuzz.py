"""Seeded fuzzing of the bench, design and plant loaders (issue 12, Must 5).

A few hundred mutations of the shipped files (keys deleted, renamed or added, values
replaced by junk, non-finite or out-of-range numbers, bytes flipped, other encodings)
go through the loaders in-process; a handful go through ``hil``'s CLI. Every one either
loads, and then is valid by every rule checked here and by the published JSON Schema, or
is refused with one ConfigError line naming the file: never another exception, never a
traceback, and a mutation that is invalid by construction is always refused.
"""

from __future__ import annotations

import copy
import json
import math
import random
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from hil import yamlio
from hil.cli import main
from hil.cli.schema import model_of
from hil.design.designfile import load_design
from hil.design.plant import load_plant
from hil.errors import ConfigError
from hil.loop.bench import Bench, load_bench
from hil.loop.boxconfig import box_config
from hil.loop.emulatorconfig import emulator_config_from_bench
from hil.validation import json_schema

ROOT = Path(__file__).resolve().parents[1]
BENCHES = sorted((ROOT / "benches").glob("*.yaml"))
DESIGNS = [ROOT / "designs" / n for n in ("paper-pi-dpf.yaml", "paper-pi.yaml", "paper-dpf.yaml",
                                          "joint-pi-dpf.yaml")]
PLANTS = [ROOT / "designs" / n for n in ("stage-paper.yaml", "stage-loaded.yaml")]

#: values that replace a leaf: junk types, non-finite and out-of-range numbers, typos
JUNK: list[Any] = ["abc", "", "in-process", "1e7x", -1, 0, -1e-4, 1e-12, 1e-9, 10.0, 1e9, 1e308,
                   -1e308, math.nan, math.inf, -math.inf, True, False, None, [], {}, [1, 2],
                   {"a": 1}, 2**70, 0.5, 3]
#: mutations that make any file invalid (outside the free-form result sections)
ALWAYS_BAD = ("unknown_key", "nan", "inf", "string_for_number", "bool_for_number")
#: free-form mappings: results in design files (not read back as inputs), and a bench's
#: box.can.options (keyword arguments of the python-can interface, passed as they are)
FREE = ("predictions", "joint", "method", "region", "software", "options")


def _leaves(node: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [path] if path else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _leaves(v, (*path, i))
    return out


def _get(node: Any, path: tuple[Any, ...]) -> Any:
    for p in path:
        node = node[p]
    return node


def _mutate(data: dict[str, Any], rng: random.Random) -> tuple[dict[str, Any], str]:
    """A mutated deep copy of ``data`` and the name of the mutation (``free:...`` when it
    falls inside a free-form section)."""
    d, kind, path = _mutate_at(data, rng)
    return d, ("free:" + kind) if any(p in FREE for p in path[:-1]) else kind


def _mutate_at(data: dict[str, Any], rng: random.Random
               ) -> tuple[dict[str, Any], str, tuple[Any, ...]]:
    d = copy.deepcopy(data)
    paths = _leaves(d)
    inputs = [p for p in paths if not any(x in FREE for x in p[:-1])]
    path = rng.choice(inputs if inputs and rng.random() < 0.85 else paths)
    parent = _get(d, path[:-1])
    last = path[-1]
    value = parent[last]
    kind = rng.choice(("delete", "rename", "unknown_key", "junk", "junk", "junk", "nan", "inf",
                       "string_for_number", "bool_for_number", "scale", "list_trim"))
    if kind == "delete" and isinstance(parent, dict):
        del parent[last]
    elif kind == "rename" and isinstance(parent, dict) and isinstance(last, str) and len(last) > 2:
        i = rng.randrange(len(last) - 1)
        new = last[:i] + last[i + 1] + last[i] + last[i + 2:]
        if new == last or new in parent:
            kind = "noop"
        else:
            parent[new] = parent.pop(last)
    elif kind == "unknown_key":
        holder = parent if isinstance(parent, dict) else d
        holder["zz_" + rng.choice(("extra", "typo", "colour"))] = 1
    elif kind in ("nan", "inf", "string_for_number", "bool_for_number") and isinstance(
            value, float):
        parent[last] = {"nan": math.nan, "inf": rng.choice((math.inf, -math.inf)),
                        "string_for_number": "12.5 V", "bool_for_number": True}[kind]
    elif kind == "scale" and isinstance(value, float | int) and not isinstance(value, bool):
        parent[last] = value * rng.choice((-1.0, 0.0, 1e-9, 1e9, 1e300))
    elif kind == "list_trim" and isinstance(value, list) and value:
        parent[last] = value[: rng.randrange(len(value))]
    else:
        kind = "junk"
        parent[last] = copy.deepcopy(rng.choice(JUNK))
    if _same(d, data):              # (False == 0.0 in Python: compare as JSON text)
        kind = "noop"
    return d, kind, path


def _same(a: Any, b: Any) -> bool:
    return json.dumps(a, default=str, sort_keys=True) == json.dumps(b, default=str,
                                                                     sort_keys=True)


def _byte_mutation(raw: bytes, rng: random.Random) -> tuple[bytes, str]:
    kind = rng.choice(("utf16", "latin1", "binary", "flip", "truncate", "nul"))
    if kind == "utf16":
        return raw.decode("utf-8").encode("utf-16"), kind
    if kind == "latin1":
        i = rng.randrange(len(raw))
        return raw[:i] + b"\xe9" + raw[i:], kind
    if kind == "binary":
        return bytes(rng.randrange(256) for _ in range(200)), kind
    if kind == "flip":
        i = rng.randrange(len(raw))
        return raw[:i] + bytes([raw[i] ^ (1 << rng.randrange(8))]) + raw[i + 1:], kind
    if kind == "truncate":
        return raw[: rng.randrange(len(raw))], kind
    i = rng.randrange(len(raw))
    return raw[:i] + b"\x00" + raw[i:], kind


def _dump(tree: Any) -> str:
    """YAML text of ``tree`` (libyaml's emitter where there is one: the loops are long)."""
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    return str(yaml.dump(tree, Dumper=dumper, sort_keys=False))


def _jsonable(data: Any) -> Any:
    return json.loads(json.dumps(data, default=str))


SCHEMAS = {k: jsonschema.Draft202012Validator(json_schema(model_of(k), f"urn:test:{k}", k))
           for k in ("plant", "design", "bench")}


def _check_bench(b: Bench, data: Any) -> None:
    """A bench the loader accepted is valid by the rules that keep a stage safe."""
    assert 1e-6 <= b.ts_s <= 1.0
    lim = b.limits
    for v in (lim.dac_min_v, lim.dac_max_v, lim.safe_v, lim.slew_v_per_s, lim.ramp_v_per_s):
        assert math.isfinite(v)
    assert lim.dac_min_v <= lim.safe_v <= lim.dac_max_v
    assert lim.ramp_v_per_s * lim.max_ramp_s >= lim.dac_max_v - lim.dac_min_v
    if not lim.i_know:
        assert lim.max_missing_in_row <= 1000
        assert lim.slew_v_per_s >= (lim.dac_max_v - lim.dac_min_v) / 0.01
    if b.emulator is None:
        assert isinstance(data.get("limits"), dict)
    cfg = box_config(b)
    assert 1 <= cfg.node_id <= 127 and cfg.timeout_s > 0
    if b.emulator is not None:
        assert b.emulator.get("run", "inprocess") in ("inprocess", "process")
        ecfg = emulator_config_from_bench(b)
        nums = [ecfg.noise.rms_v, ecfg.truth_rate_hz, ecfg.dac.min_v, ecfg.dac.max_v,
                *[float(x) for x in ecfg.plant.num], *[float(x) for x in ecfg.plant.den]]
        assert all(math.isfinite(x) for x in nums)


def _one_case(kind_of_file: str, path: Path, data: Any, rng: random.Random,
              tmp: Path, n: int) -> tuple[str, str]:
    """Write one mutated file, load it; returns (mutation, 'ok' | 'refused')."""
    raw = path.read_bytes()
    out = tmp / f"case{n}-{path.name}"
    if rng.random() < 0.15:
        mutated, mutation = _byte_mutation(raw, rng)
        out.write_bytes(mutated)
        tree = None
    else:
        tree, mutation = _mutate(data, rng)
        text = _dump(tree)
        if kind_of_file == "bench" and isinstance(tree, dict) and isinstance(
                tree.get("emulator"), dict) and isinstance(tree["emulator"].get("plant"), str):
            tree["emulator"]["plant"] = str(ROOT / "designs" / Path(
                tree["emulator"]["plant"]).name)
            text = _dump(tree)
        out.write_text(text, encoding="utf-8")
    loader: Callable[[Path], Any] = {"bench": load_bench, "design": load_design,
                                     "plant": load_plant}[kind_of_file]
    try:
        result = loader(out)
    except ConfigError as exc:
        msg = str(exc)
        assert "\n" not in msg, msg
        assert str(out) in msg, msg
        return mutation, "refused"
    # accepted: it must be valid by construction and by the published schema
    assert mutation not in ALWAYS_BAD, (mutation, out.read_text())
    loaded = yamlio.load_file(out)
    if kind_of_file == "bench":
        _check_bench(result, loaded)
    elif kind_of_file == "plant":
        assert all(math.isfinite(x) for x in [*result.num, *result.den])
    else:
        assert all(math.isfinite(x) for x in (result.tau_s, result.g))
        assert result.tau_s == 0 or 1e-6 <= result.tau_s <= 0.02
    SCHEMAS[kind_of_file].validate(_jsonable(loaded))
    return mutation, "ok"


@pytest.mark.parametrize(("kind_of_file", "files", "cases"), [
    ("bench", BENCHES, 240), ("design", DESIGNS, 120), ("plant", PLANTS, 120)])
def test_fuzzed_files_load_or_are_refused_on_one_line(kind_of_file: str, files: list[Path],
                                                      cases: int, tmp_path: Path) -> None:
    rng = random.Random(f"hil-fuzz-{kind_of_file}")
    base = {p: yamlio.load_file(p) for p in files}
    counts: dict[str, int] = {}
    t0 = time.monotonic()
    for n in range(cases):
        path = rng.choice(files)
        _, outcome = _one_case(kind_of_file, path, base[path], rng, tmp_path, n)
        counts[outcome] = counts.get(outcome, 0) + 1
    # the mutations reach both sides: most are refused, some stay valid
    assert counts.get("refused", 0) >= cases // 2, counts
    assert counts.get("ok", 0) >= 5, counts
    assert time.monotonic() - t0 < 60


def test_shipped_files_are_schema_valid() -> None:
    for v in SCHEMAS.values():
        jsonschema.Draft202012Validator.check_schema(v.schema)
    for kind, files in (("bench", BENCHES), ("design", DESIGNS), ("plant", PLANTS)):
        for p in files:
            SCHEMAS[kind].validate(_jsonable(yamlio.load_file(p)))


def test_a_handful_through_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = random.Random("hil-fuzz-cli")
    design = yamlio.load_file(DESIGNS[0])
    bench = yamlio.load_file(BENCHES[0])
    bench["emulator"]["plant"] = str(ROOT / "designs" / "stage-paper.yaml")
    refused = 0
    for n in range(12):
        if n % 2:
            tree, mutation = _mutate(design, rng)
            f = tmp_path / f"d{n}.yaml"
            f.write_text(_dump(tree), encoding="utf-8")
            argv = ["design", "check", "--design", str(f), "--bench", str(BENCHES[0])]
        else:
            tree, mutation = _mutate(bench, rng)
            f = tmp_path / f"b{n}.yaml"
            f.write_text(_dump(tree), encoding="utf-8")
            argv = ["link", "--bench", str(f)]
        t0 = time.monotonic()
        rc = main(argv)
        err = capsys.readouterr().err
        assert time.monotonic() - t0 < 10.0, argv
        assert "Traceback" not in err
        if rc == 2:
            refused += 1
            assert err.count("\n") == 1 and err.startswith("hil: error: ") and str(f) in err
        else:
            # 4: design check on a loop predicted unstable (the paper's gains at 400 us)
            assert rc in (0, 1, 4) and mutation not in ALWAYS_BAD, (rc, err, mutation)
    assert refused >= 4
