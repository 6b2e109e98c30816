"""Box backends by name, imported lazily.

A backend is a factory ``(bench: hil.bench.Bench) -> drivers.base.Box`` named
by ``box.backend`` in the bench file. The built-in ones are listed here; other
packages add theirs through the entry-point group ``hil.boxes``::

    [project.entry-points."hil.boxes"]
    mybox = "mypackage.mybox:from_bench"
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points

from drivers.base import Box
from hil.bench import Bench
from hil.errors import BenchError

#: entry-point group of box backends
GROUP = "hil.boxes"

#: built-in backends: name -> "module:attribute"
BUILTIN: dict[str, str] = {"can": "drivers.canbox:from_bench"}

Factory = Callable[[Bench], Box]


def backends() -> dict[str, str]:
    """Every known backend name -> its "module:attribute" (entry points may add or override)."""
    found = dict(BUILTIN)
    for ep in entry_points(group=GROUP):
        found[ep.name] = ep.value
    return found


def _load(target: str, name: str) -> Factory:
    module, _, attr = target.partition(":")
    try:
        obj = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise BenchError(f"box backend {name!r} ({target}) cannot be loaded: {exc}") from None
    if not callable(obj):
        raise BenchError(f"box backend {name!r} ({target}) is not callable")
    return obj


def factory(name: str, source: str = "<bench>") -> Factory:
    """The factory of backend ``name``; an unknown name says which ones exist."""
    known = backends()
    if name not in known:
        exp = ", ".join(repr(k) for k in sorted(known))
        raise BenchError(f"{source}: key 'box.backend': expected one of {exp}, got {name!r}")
    return _load(known[name], name)


def open_box(bench: Bench) -> Box:
    """The (unopened) box the bench names; use it as a context manager."""
    name = bench.box.get("backend", "can")
    if not isinstance(name, str):
        raise BenchError(f"{bench.source}: key 'box.backend': expected a string, got {name!r}")
    return factory(name, bench.source)(bench)
