"""Choosing the outer-loop PI: the best point of a margin region, and the PI design.

:func:`design_pi` is what ``hil design pi`` does: draw the region with
``GM >= gm_db`` and ``PM >= pm_deg`` for the continuous loop (the paper's) or
the sampled loop (the bench's), then either test a given ``(kp, ki)`` against
it or choose the point with the largest bandwidth whose closed-loop peak and
passband ripple stay under ``peak_db_max`` (:func:`best_in_region`), confirmed
stable by the rightmost root (continuous) or the eigenvalues (sampled).
:func:`best_point` does the same over several loops at once (the joint design).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.design.locus import (
    FreqModel,
    Margins,
    Region,
    bandwidth,
    batch_closed_loop,
    continuous_model,
    inside,
    margin_region,
    peak_db,
    ripple_db,
)
from hil.design.plant import Plant
from hil.design.predict_dt import BenchTiming, discrete_model, loop_stable
from hil.errors import DesignError

#: the loops a PI can be designed on
MODELS = ("continuous", "discrete")


@dataclass(frozen=True)
class Choice:
    """The chosen PI point and its figures."""

    kp: float
    ki: float
    bandwidth_hz: float
    peak_db: float
    margins: Margins
    evaluated: int


def best_in_region(model: FreqModel, region: Region, peak_db_max: float = 1.0,
                   stability: Callable[[float, float], bool] | None = None,
                   n: int = 41, rounds: int = 4) -> Choice:
    """The point inside ``region`` with the largest bandwidth whose peak stays under a limit.

    A grid over the region's bounding box is scored in one vectorised pass
    (bandwidth, peak); the best candidates are verified one by one (direct
    margins, optional stability) until one passes; the search then zooms
    around it ``rounds`` times. See :func:`best_point` for several loops at once.

    Parameters
    ----------
    model : FreqModel
        The outer loop (continuous or discrete) the region was drawn for.
    region : Region
        From :func:`~hil.design.locus.margin_region` on ``model``.
    peak_db_max : float
        Largest closed-loop peak ``max |T|`` and passband ripple, dB.
    stability : callable, optional
        ``stability(kp, ki) -> bool``, confirms a candidate (rightmost root or
        eigenvalues); default none.
    n : int
        Grid points per axis (``n`` by ``n`` over the bounding box, then around the best).
    rounds : int
        Grid passes: the first over the region's bounding box, each later one zoomed
        around the best point so far.

    Returns
    -------
    Choice
        ``kp``, ``ki`` (1/s), ``bandwidth_hz`` (-3 dB bandwidth of ``T``, Hz),
        ``peak_db`` (``max |T|``, dB), ``margins`` (computed on the loop gain itself)
        and ``evaluated`` (grid points scored).

    Raises
    ------
    DesignError
        When no point of the region meets the peak limit (or the region is empty).
    """
    return best_point([(model, region)], peak_db_max, stability, n, rounds)


def best_point(loops: list[tuple[FreqModel, Region]], peak_db_max: float = 1.0,
               stability: Callable[[float, float], bool] | None = None,
               n: int = 41, rounds: int = 4) -> Choice:
    """The PI point that maximises the *smallest* bandwidth over several loops.

    Every loop must hold its region's margins (checked directly) and keep both
    its peak and its passband ripple (:func:`batch_closed_loop`) under
    ``peak_db_max``; ``stability(kp, ki)`` confirms the survivor.
    The returned margins and peak are the worst over the loops.

    Raises
    ------
    DesignError
        When no point meets every condition.
    """
    boxes = np.array([r.bbox() for _, r in loops])
    kp_lo, kp_hi = float(boxes[:, 0].max()), float(boxes[:, 1].min())
    ki_hi = float(boxes[:, 3].min())
    if not (kp_hi > kp_lo and ki_hi > 0):
        raise DesignError("the margin region is empty: relax --gm-db / --pm-deg")
    best: Choice | None = None
    lo = np.array([kp_lo, 0.0])
    hi = np.array([kp_hi, ki_hi])
    evaluated = 0
    for rnd in range(rounds):
        kk, ii = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
        kp_c, ki_c = kk.ravel(), ii.ravel()
        keep = np.ones(kp_c.size, dtype=bool)
        for _, reg in loops:
            keep &= reg.contains(kp_c, ki_c)
        kp_c, ki_c = kp_c[keep], ki_c[keep]
        if kp_c.size:
            bw = np.full(kp_c.size, np.inf)
            pk = np.full(kp_c.size, -np.inf)
            for mod, _ in loops:
                stride = max(1, mod.w_grid.size // 1500)
                b1, p1, r1 = batch_closed_loop(mod, kp_c, ki_c, stride)
                bw, pk = np.minimum(bw, b1), np.maximum(pk, np.maximum(p1, r1))
            evaluated += kp_c.size
            for j in np.argsort(-bw)[:200]:
                if pk[j] > peak_db_max:
                    continue
                if best is not None and bw[j] <= best.bandwidth_hz * 2 * np.pi:
                    break
                cand = _verify(loops, float(kp_c[j]), float(ki_c[j]), peak_db_max, stability,
                               evaluated)
                if cand is not None:
                    best = cand
                    break
        if best is None:
            if rnd == 0:
                raise DesignError(
                    f"no point of the region keeps the resonant peak under {peak_db_max} dB "
                    "with the margins met")
            break
        span = (hi - lo) / (n - 1) * 3
        centre = np.array([best.kp, best.ki])
        lo = np.maximum(centre - span, [kp_lo, 0.0])
        hi = np.minimum(centre + span, [kp_hi, ki_hi])
    assert best is not None
    return Choice(best.kp, best.ki, best.bandwidth_hz, best.peak_db, best.margins, evaluated)


def _verify(loops: list[tuple[FreqModel, Region]], kp: float, ki: float, peak_db_max: float,
            stability: Callable[[float, float], bool] | None, evaluated: int) -> Choice | None:
    """Direct check of one candidate on every loop; its worst figures, or None."""
    bws, pks, ms = [], [], []
    for mod, reg in loops:
        res = inside(kp, ki, reg, mod)
        if not res.ok:
            return None
        pk = peak_db(mod, kp, ki)
        if pk > peak_db_max or ripple_db(mod, kp, ki) > peak_db_max:
            return None
        bws.append(bandwidth(mod, kp, ki))
        pks.append(pk)
        ms.append(res.margins)
    if stability is not None and not stability(kp, ki):
        return None
    gm = min(ms, key=lambda m: m.gm_db)
    pm = min(ms, key=lambda m: m.pm_deg)
    margins = Margins(gm.gm_db, gm.w_pc, pm.pm_deg, pm.w_gc,
                      gm.phase_crossings, pm.gain_crossings)
    return Choice(kp, ki, min(bws) / (2 * np.pi), max(pks), margins, evaluated)


# ---------------------------------------------------------------- the PI design
def loop_model(kind: str, plant: Plant, g: float, tau_s: float,
               timing: BenchTiming) -> FreqModel:
    """The outer loop's frequency model: ``"continuous"`` (the paper's) or ``"discrete"``.

    Parameters
    ----------
    kind : {"continuous", "discrete"}
        Which loop: the continuous model of the paper, or the sampled loop exactly as
        the bench runs it (ZOH, computation and link delay, fractional DPF delay).
    plant : Plant
    g, tau_s : float
        The DPF gain and delay (g = 0: PI alone).
    timing : BenchTiming
        The bench's sample period and delays (used by ``"discrete"`` only).

    Returns
    -------
    FreqModel
    """
    if kind == "discrete":
        return discrete_model(plant, g, tau_s, timing)
    if kind == "continuous":
        return continuous_model(plant, g, tau_s)
    raise DesignError(f"model: expected one of {', '.join(MODELS)}, got {kind!r}")


@dataclass(frozen=True)
class PiDesign:
    """A PI point with the region it was chosen or checked in.

    Attributes
    ----------
    kp, ki : float
        The gains (ki in 1/s).
    chosen_by : str
        ``"auto"`` (best point of the region) or ``"given"`` (a point that was checked).
    model : str
        The loop the region was drawn for.
    gm_db_min, pm_deg_min, peak_db_max : float
        What was asked.
    margins : Margins
        The point's margins on that loop, computed on the loop gain itself.
    region : Region
        The margin region (Fig. 8).
    """

    kp: float
    ki: float
    chosen_by: str
    model: str
    gm_db_min: float
    pm_deg_min: float
    peak_db_max: float
    margins: Margins
    region: Region

    def to_section(self) -> dict[str, Any]:
        """The design file's ``pi:`` section."""
        r = self.region
        return {
            "kp": self.kp, "ki": self.ki, "gm_db_min": self.gm_db_min,
            "pm_deg_min": self.pm_deg_min, "chosen_by": self.chosen_by, "model": self.model,
            "peak_db_max": self.peak_db_max, "gm_db": self.margins.gm_db,
            "pm_deg": self.margins.pm_deg,
            "region": {"w_c_hz": r.stability.w_c / (2 * np.pi),
                       "gm_w_c_hz": r.gain.w_c / (2 * np.pi),
                       "pm_w_c_hz": r.phase.w_c / (2 * np.pi)},
        }


def design_pi(plant: Plant, g: float, tau_s: float, timing: BenchTiming, *,
              gm_db: float = 6.0, pm_deg: float = 60.0, peak_db_max: float = 1.0,
              model: str = "continuous", kp: float | None = None, ki: float | None = None,
              source: str = "design") -> PiDesign:
    """Choose (or check) the outer PI from the stability boundary locus with margins.

    Parameters
    ----------
    plant : Plant
    g, tau_s : float
        The inner DPF loop (g = 0 for PI alone).
    timing : BenchTiming
        The bench's timing (``Bench.timing()``); the sampled loop's stability check and
        the ``"discrete"`` model use it.
    gm_db, pm_deg : float
        Gain margin (dB) and phase margin (deg) asked.
    peak_db_max : float
        Largest closed-loop resonant peak and passband ripple for the auto choice, dB.
    model : {"continuous", "discrete"}
        Which loop draws the region and makes the choice.
    kp, ki : float, optional
        A given point to check instead of choosing one (both or neither).
    source : str
        What to name in errors (the design file).

    Returns
    -------
    PiDesign

    Raises
    ------
    DesignError
        When the given point is outside the region or misses a margin, or when no point
        of the region meets the peak limit.
    """
    if (kp is None) != (ki is None):
        raise DesignError(f"{source}: kp and ki: expected both (a point to check) or neither")
    lm = loop_model(model, plant, g, tau_s, timing)
    region = margin_region(lm, gm_db, pm_deg)

    def stable(kp_: float, ki_: float) -> bool:
        return loop_stable(model, plant, g, tau_s, kp_, ki_, timing)

    if kp is not None and ki is not None:
        res = inside(kp, ki, region, lm, stable)
        if not res.ok:
            raise DesignError(
                f"{source}: (kp, ki) = ({kp:g}, {ki:g}) is not inside the "
                f"{model} region GM >= {gm_db} dB, PM >= {pm_deg} deg: "
                f"locus test {'in' if res.in_region else 'out'}, GM {res.margins.gm_db:.2f} dB, "
                f"PM {res.margins.pm_deg:.2f} deg, stable {res.stable}")
        return PiDesign(float(kp), float(ki), "given", model, gm_db, pm_deg, peak_db_max,
                        res.margins, region)
    c = best_in_region(lm, region, peak_db_max, stable)
    return PiDesign(c.kp, c.ki, "auto", model, gm_db, pm_deg, peak_db_max, c.margins, region)
