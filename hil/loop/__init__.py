"""The loop: a design and a bench file in, a run against a box out (recorded by hil.log).

Stage 2 of the data flow (``docs/architecture.md``): bench files (and their
``box:`` and ``emulator:`` sections), the bench opener that finds a box backend
by name and starts the emulator a bench names, the pure-step controllers, the
safety limits, the reference signals and named experiments, and the fixed-step
executive. It may import the design module, the log layer and the drivers,
never the review.

Public names (``docs/api.md``)::

    from hil.loop import load_bench, make_experiment, run
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hil._api import lazy_exports

if TYPE_CHECKING:
    from hil.loop.bench import Bench, Limits, load_bench
    from hil.loop.boxes import backends, open_box
    from hil.loop.controllers import CONTROLLERS, make_controller
    from hil.loop.executive import RunResult, check_link, run
    from hil.loop.experiments import EXPERIMENTS, Experiment
    from hil.loop.experiments import make as make_experiment

_EXPORTS = {
    "Bench": "bench", "Limits": "bench", "load_bench": "bench",
    "backends": "boxes", "open_box": "boxes",
    "CONTROLLERS": "controllers", "make_controller": "controllers",
    "RunResult": "executive", "check_link": "executive", "run": "executive",
    "EXPERIMENTS": "experiments", "Experiment": "experiments",
    "make_experiment": "experiments:make",
}

__all__ = [
    "CONTROLLERS",
    "EXPERIMENTS",
    "Bench",
    "Experiment",
    "Limits",
    "RunResult",
    "backends",
    "check_link",
    "load_bench",
    "make_controller",
    "make_experiment",
    "open_box",
    "run",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
