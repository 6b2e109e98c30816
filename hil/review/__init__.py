"""Review from the MCAP file alone: metrics, reports, comparisons and run figures.

Stage 4 of the data flow (``docs/architecture.md``). It reads logs through
:mod:`hil.log` and never imports the loop, the design module or the drivers:
every figure it prints comes from what the log holds.

Public names (``docs/api.md``)::

    from hil.review import run_metrics, report_paths, compare_paths
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hil._api import lazy_exports

if TYPE_CHECKING:
    from hil.review.compare import Comparison, compare_paths, render
    from hil.review.metrics import run_flags, run_info, run_metrics
    from hil.review.report import (
        ReportFiles,
        Reviewed,
        Skipped,
        report_paths,
        review,
        write_report,
    )

_EXPORTS = {
    "Comparison": "compare", "compare_paths": "compare", "render": "compare",
    "run_flags": "metrics", "run_info": "metrics", "run_metrics": "metrics",
    "ReportFiles": "report", "Reviewed": "report", "Skipped": "report", "report_paths": "report",
    "review": "report", "write_report": "report",
}

__all__ = [
    "Comparison",
    "ReportFiles",
    "Reviewed",
    "Skipped",
    "compare_paths",
    "render",
    "report_paths",
    "review",
    "run_flags",
    "run_info",
    "run_metrics",
    "write_report",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
