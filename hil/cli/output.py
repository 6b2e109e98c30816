"""What the ``hil`` subcommands print with ``--json``: one strict JSON document on stdout.

Not a subcommand (it is not in :data:`hil.cli.SUBCOMMANDS`); the subcommand modules
share it so that every ``--json`` output is plain data, with numpy scalars as Python
numbers and non-finite floats as ``null`` (``NaN`` is not JSON).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def clean(obj: Any) -> Any:
    """Plain data for JSON/YAML: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [clean(v) for v in obj]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def print_json(data: Any, indent: int | None = None) -> None:
    """Print ``data`` as one JSON document (after :func:`clean`)."""
    print(json.dumps(clean(data), indent=indent))
