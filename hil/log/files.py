"""Finding run logs: a file, a directory's ``*.mcap`` or a glob."""

from __future__ import annotations

import glob
from pathlib import Path

from hil.errors import LogError


def expand(spec: str | Path) -> list[Path]:
    """A file, a directory's ``*.mcap`` or a glob -> sorted files (LogError if none)."""
    p = Path(spec)
    if p.is_dir():
        files = sorted(p.glob("*.mcap"))
    elif any(ch in str(spec) for ch in "*?["):
        files = sorted(Path(f) for f in glob.glob(str(spec)))
    else:
        if not p.exists():
            raise LogError(f"{p}: no such log file or directory")
        files = [p]
    if not files:
        raise LogError(f"{spec}: no .mcap files there")
    return files
