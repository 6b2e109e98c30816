"""Run logs: the MCAP record layout, the recorder and the reader.

Stage 3 of the data flow (``docs/architecture.md``): what a run leaves behind.
The loop writes through :class:`Recorder`; the review reads through
:func:`read_run`. It imports only the shared leaves at ``hil/``: nothing of the
loop, the design module, the review or the drivers, so a log can be read
without the code that wrote it.

Public names (``docs/api.md``)::

    from hil.log import read_run
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hil._api import lazy_exports

if TYPE_CHECKING:
    from hil.log.files import expand
    from hil.log.reader import Event, KIssue, Run, read_run
    from hil.log.recorder import Recorder, read_messages
    from hil.log.schema import LoopFlags

_EXPORTS = {
    "expand": "files",
    "Event": "reader", "KIssue": "reader", "Run": "reader", "read_run": "reader",
    "Recorder": "recorder", "read_messages": "recorder",
    "LoopFlags": "schema",
}

__all__ = ["Event", "KIssue", "LoopFlags", "Recorder", "Run", "expand", "read_messages",
           "read_run"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
