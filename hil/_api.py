"""Lazy public names for the stage packages (PEP 562).

Each of :mod:`hil.design`, :mod:`hil.loop`, :mod:`hil.log` and
:mod:`hil.review` lists its public names in ``__all__`` and imports the module
that defines one only when the name is first used, so that ``import
hil.loop.bench`` (or a CLI command that needs one module) does not pay for
scipy, matplotlib and the executive.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, exports: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package``.

    ``exports`` maps each public name to ``"module"`` or ``"module:attribute"``
    (module relative to ``package``; attribute defaults to the name).
    """
    def __getattr__(name: str) -> Any:
        target = exports.get(name)
        if target is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, _, attr = target.partition(":")
        value = getattr(importlib.import_module(f"{package}.{module}"), attr or name)
        setattr(importlib.import_module(package), name, value)   # next time: a plain lookup
        return value

    def __dir__() -> list[str]:
        return sorted(set(exports) | set(importlib.import_module(package).__dict__))

    return __getattr__, __dir__
