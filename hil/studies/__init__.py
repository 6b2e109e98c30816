"""Studies that compose several stages on the compute engine (the suite's level).

:mod:`hil.studies.emulated`: the robustness sweep's ``--emulate`` runs, each a plant
variant on the emulated bench (:mod:`hil.loop`) with its e_m from the log
(:mod:`hil.review`). It sits beside :mod:`hil.suite` in the layers because it needs
both the loop and the review, which never import each other.
"""

from __future__ import annotations

__all__: list[str] = []
