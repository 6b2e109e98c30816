"""``hil compare A B``: lives in :mod:`hil.cli.report` beside ``hil report``."""

from __future__ import annotations

from hil.cli.report import register_compare as register

__all__ = ["register"]
