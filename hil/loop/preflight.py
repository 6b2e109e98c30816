"""The pre-flight gate: the design's loop predicted on this bench before the first step.

``hil run`` evaluates the loop the chosen controller closes (``pi+dpf``: the
design's PI and DPF; ``pi``: its PI alone) with the design module's discrete
prediction (:func:`hil.design.predict_dt.predict_discrete`) at this bench's
``Ts``, link delay and computation delay (:meth:`hil.loop.bench.Bench.timing`):
the numbers ``hil design check --bench`` prints in its ``discrete`` column. A
loop predicted unstable, or with a gain margin below ``limits.min_gm_db`` or a
phase margin below ``limits.min_pm_deg``, is refused (exit 4) unless ``--force``.
The open loop closes no loop and is not checked. A DPF delay longer than
:data:`MAX_DELAY_SAMPLES` samples is not predicted (its state space would take
minutes): refused as unchecked, unless forced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from hil.design.designfile import Design
from hil.design.predict_dt import predict_discrete
from hil.loop.bench import Bench

#: longest DPF delay, in samples, the gate predicts (256 samples: ~1 s; 500: ~10 s)
MAX_DELAY_SAMPLES = 256


@dataclass(frozen=True)
class Preflight:
    """The gate's verdict; ``prediction`` holds the discrete figures it judged."""

    ok: bool
    checked: bool
    text: str
    reasons: tuple[str, ...] = ()
    prediction: dict[str, Any] = field(default_factory=dict)

    def as_metadata(self) -> dict[str, Any]:
        """What ``hil.run`` records under ``preflight`` (JSON-able)."""
        return {"ok": self.ok, "checked": self.checked, "reasons": list(self.reasons),
                "text": self.text, "discrete": self.prediction}


def _num(v: Any) -> float | None:
    return None if v is None else float(v)


def preflight(bench: Bench, design: Design, controller: str) -> Preflight:
    """Predict the loop ``controller`` closes on ``bench`` and judge it against the limits."""
    if controller == "open-loop":
        return Preflight(True, False, "pre-flight: open loop, no feedback loop to check")
    g, tau = (design.g, design.tau_s) if controller == "pi+dpf" else (0.0, 0.0)
    timing = bench.timing()
    delay = tau / timing.ts_s
    if not delay <= MAX_DELAY_SAMPLES:
        why = (f"the DPF delay tau_s / Ts = {delay:.0f} samples is longer than the "
               f"{MAX_DELAY_SAMPLES} the gate predicts")
        return Preflight(False, False, f"pre-flight: {controller}: not checked: {why} -- "
                         "REFUSED", (why,))
    pred = predict_discrete(design.plant, g, tau, design.kp, design.ki, timing)
    lim = bench.limits
    gm, pm = _num(pred.get("gm_db")), _num(pred.get("pm_deg"))
    reasons: list[str] = []
    if not pred.get("stable"):
        reasons.append(f"the sampled loop is predicted UNSTABLE (spectral abscissa "
                       f"{float(pred['spectral_abscissa']):.4g} 1/s)")
    else:
        if gm is not None and not gm >= lim.min_gm_db:
            reasons.append(f"gain margin {gm:.2f} dB < limits.min_gm_db = {lim.min_gm_db:g} dB")
        if pm is not None and not pm >= lim.min_pm_deg:
            reasons.append(f"phase margin {pm:.2f} deg < limits.min_pm_deg = "
                           f"{lim.min_pm_deg:g} deg")

    def fmt(v: float | None, unit: str) -> str:
        return "none" if v is None or not math.isfinite(v) else f"{v:.2f} {unit}"

    where = (f"{controller} (kp {design.kp:g}, ki {design.ki:g}"
             + (f", g {g:g}, tau {tau:g} s" if controller == "pi+dpf" else "")
             + f") at Ts = {timing.ts_s * 1e6:g} us, link delay {timing.link_delay_samples}"
             f" sample(s), {getattr(timing, 'compute_delay_samples', 1)} sample(s) of "
             "computation delay")
    figures = (f"stable {bool(pred.get('stable'))}, GM {fmt(gm, 'dB')}, PM {fmt(pm, 'deg')}, "
               f"peak {fmt(_num(pred.get('peak_db')), 'dB')}")
    text = (f"pre-flight: {where}: {figures}"
            + (f" -- REFUSED: {'; '.join(reasons)}" if reasons else " -- ok"))
    clean = {k: (v if not isinstance(v, float) or math.isfinite(v) else repr(v))
             for k, v in pred.items()}
    return Preflight(not reasons, True, text, tuple(reasons), clean)
