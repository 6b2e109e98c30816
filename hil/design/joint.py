"""``hil design joint``: tune g, tau, kp and ki together for the sampled loop.

Goal: the largest discrete-time -3 dB bandwidth (the *smallest* over the plants
given, e.g. the nominal and the loaded stage) with, on every plant at once and
for the loop exactly as the bench runs it (:mod:`hil.design.predict_dt`):
``GM >= gm_db``, ``PM >= pm_deg`` (margins of the discrete loop gain) and a
closed-loop peak ``<= peak_db`` -- both ``max |T|`` and the passband ripple
(:func:`hil.design.locus.batch_closed_loop`: no resonance sitting on a dip, which
would pass a -2.9 dB trough off as bandwidth). Every candidate that is accepted is confirmed
stable by the eigenvalues of the sampled closed loop *and* by the rightmost
root of the continuous PI+DPF DDE (:func:`hil.design.roots.rightmost_roots`).

Method: for a given ``(g, tau)`` the best ``(kp, ki)`` comes from the margin
regions of the discrete loci (:func:`hil.design.pi.best_point`, vectorised). The
outer ``(g, tau)`` search is a coarse grid (``log g`` by ``tau``), then
Nelder-Mead from the best grid points in the same coordinates, then a final
check of the winner on the full-resolution models.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize

from hil.design.locus import margin_region, ripple_db
from hil.design.pi import Choice, best_point
from hil.design.plant import Plant
from hil.design.predict_ct import predict_continuous
from hil.design.predict_dt import (
    BenchTiming,
    Zoh,
    discrete_model,
    loop_stable,
    predict_discrete,
    zoh,
)
from hil.errors import DesignError


@dataclass(frozen=True)
class JointSpec:
    """Constraints and search settings of the joint design.

    Attributes
    ----------
    gm_db : float
        Smallest gain margin of the discrete loop gain, dB, on every plant.
    pm_deg : float
        Smallest phase margin of the discrete loop gain, deg, on every plant.
    peak_db : float
        Largest closed-loop peak ``max |T|`` and passband ripple, dB, on every plant.
    g_range : tuple of float
        ``(lo, hi)`` of the DPF gain searched (V/V, ``0 < lo < hi``; log-spaced grid).
    tau_samples : tuple of float
        ``(lo, hi)`` of the DPF delay searched, in samples (multiples of ``Ts``).
    grid : tuple of int
        Coarse grid size: ``(points in g, points in tau)``.
    starts : int
        How many of the best grid points Nelder-Mead starts from.
    max_evals : int
        Function evaluations per Nelder-Mead run (``maxfev``).
    freq_points : int
        Frequency grid points of the discrete models during the search (the final
        check uses 4000).
    pi_grid : int
        Grid points per axis of the ``(kp, ki)`` search (:func:`hil.design.pi.best_point`).
    pi_rounds : int
        Grid passes of the ``(kp, ki)`` search (the first plus zooms).
    """

    gm_db: float = 6.0
    pm_deg: float = 60.0
    peak_db: float = 1.0
    g_range: tuple[float, float] = (0.01, 1.2)
    tau_samples: tuple[float, float] = (0.25, 12.0)
    grid: tuple[int, int] = (6, 7)
    starts: int = 2
    max_evals: int = 30
    freq_points: int = 800
    pi_grid: int = 21
    pi_rounds: int = 3


@dataclass
class JointResult:
    """The joint design and its evidence.

    Attributes
    ----------
    g, tau_s : float
        The DPF gain (V/V) and delay (s).
    kp, ki : float
        The PI gains (``ki`` in 1/s).
    bandwidth_hz : float
        Smallest discrete-time -3 dB bandwidth over the plants, Hz.
    per_plant : list of dict
        Per plant: ``plant`` (name), ``discrete`` and ``continuous`` (the predictions
        of :func:`~hil.design.predict_dt.predict_discrete` and
        :func:`~hil.design.predict_ct.predict_continuous`) and ``discrete_ripple_db``
        (passband ripple of the discrete ``|T|``, dB).
    active : list of str
        The constraints that are (nearly) active, e.g. ``"GM 6.02 dB on stage-paper"``.
    evaluations : int
        Distinct ``(g, tau)`` points whose PI was tuned during the search.
    seconds : float
        Wall-clock time of the design, s.
    baseline : dict
        The ``baseline`` design given to :func:`joint_design` with its ``discrete``
        predictions on the first plant and ``ratio`` (our bandwidth over its);
        empty when none was given.
    """

    g: float
    tau_s: float
    kp: float
    ki: float
    bandwidth_hz: float
    per_plant: list[dict[str, Any]]
    active: list[str]
    evaluations: int
    seconds: float
    baseline: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON and the design file."""
        return {"g": self.g, "tau_s": self.tau_s, "kp": self.kp, "ki": self.ki,
                "bandwidth_hz": self.bandwidth_hz, "per_plant": self.per_plant,
                "active_constraints": self.active, "evaluations": self.evaluations,
                "seconds": self.seconds, "baseline": self.baseline}


def is_stable(plants: list[Plant], g: float, tau_s: float, kp: float, ki: float,
              timing: BenchTiming, zohs: list[Zoh] | None = None) -> bool:
    """Sampled loop (eigenvalues) and continuous loop (rightmost root) stable on every plant."""
    zl: list[Zoh | None] = list(zohs) if zohs is not None else [None] * len(plants)
    return (all(loop_stable("discrete", p, g, tau_s, kp, ki, timing, zd)
                for p, zd in zip(plants, zl, strict=True))
            and all(loop_stable("continuous", p, g, tau_s, kp, ki, timing) for p in plants))


def tune_pi(plants: list[Plant], g: float, tau_s: float, timing: BenchTiming,
            spec: JointSpec, freq_points: int | None = None,
            zohs: list[Zoh] | None = None) -> Choice | None:
    """Best ``(kp, ki)`` for a fixed DPF on every plant at once, or None when infeasible."""
    nf = freq_points or spec.freq_points
    zl = zohs if zohs is not None else [zoh(p, timing.ts_s) for p in plants]
    try:
        loops = []
        for p, zd in zip(plants, zl, strict=True):
            m = discrete_model(p, g, tau_s, timing, n=nf, zd=zd)
            loops.append((m, margin_region(m, spec.gm_db, spec.pm_deg, n=300)))

        def stab(kp: float, ki: float) -> bool:
            return is_stable(plants, g, tau_s, kp, ki, timing, zl)

        return best_point(loops, spec.peak_db, stab, n=spec.pi_grid, rounds=spec.pi_rounds)
    except DesignError:
        return None


def _active(per_plant: list[dict[str, Any]], spec: JointSpec) -> list[str]:
    out = []
    for pp in per_plant:
        d = pp["discrete"]
        if d["gm_db"] - spec.gm_db < 0.15:
            out.append(f"GM {d['gm_db']:.2f} dB on {pp['plant']}")
        if d["pm_deg"] - spec.pm_deg < 1.0:
            out.append(f"PM {d['pm_deg']:.1f} deg on {pp['plant']}")
        if spec.peak_db - d["peak_db"] < 0.1:
            out.append(f"peak {d['peak_db']:.2f} dB on {pp['plant']}")
        if spec.peak_db - pp["discrete_ripple_db"] < 0.1:
            out.append(f"passband ripple {pp['discrete_ripple_db']:.2f} dB on {pp['plant']}")
    return out


def joint_design(plants: list[Plant], timing: BenchTiming, spec: JointSpec | None = None,
                 baseline: dict[str, float] | None = None) -> JointResult:
    """Search g, tau, kp, ki for the largest worst-case discrete bandwidth.

    Parameters
    ----------
    plants : list of Plant
        The plants the design must hold on (nominal first).
    timing : BenchTiming
        The bench's Ts, interpolation order and link delay.
    spec : JointSpec, optional
        Constraints and search settings.
    baseline : dict, optional
        ``{g, tau_s, kp, ki}`` of a reference design (the paper's), whose
        discrete bandwidth on ``plants[0]`` is reported beside ours.

    Returns
    -------
    JointResult

    Raises
    ------
    DesignError
        When no point of the search box meets the constraints.
    """
    sp = spec or JointSpec()
    t0 = time.perf_counter()
    ts = timing.ts_s
    evals = 0
    zohs = [zoh(p, ts) for p in plants]
    cache: dict[tuple[float, float], Choice | None] = {}

    def evaluate(g: float, tau_n: float) -> Choice | None:
        nonlocal evals
        key = (round(g, 6), round(tau_n, 5))
        if key not in cache:
            evals += 1
            cache[key] = tune_pi(plants, g, tau_n * ts, timing, sp, zohs=zohs)
        return cache[key]

    g_lo, g_hi = sp.g_range
    if not 0 < g_lo < g_hi:
        raise DesignError(f"joint design: g range must satisfy 0 < lo < hi, got {sp.g_range}")
    t_lo, t_hi = sp.tau_samples
    # g on a log scale: for small tau the DPF is a velocity feedback of gain g tau, and
    # the good designs lie along g tau ~ const, from g ~ 0.05 to g ~ 1
    pts = [(float(g), float(t)) for g in np.geomspace(g_lo, g_hi, sp.grid[0])
           for t in np.linspace(t_lo, t_hi, sp.grid[1])]
    scored = []
    for g, t in pts:
        c = evaluate(g, t)
        if c is not None:
            scored.append((c.bandwidth_hz, g, t))
    if not scored:
        raise DesignError("joint design: no (g, tau, kp, ki) in the search box meets the "
                          f"GM >= {sp.gm_db} dB, PM >= {sp.pm_deg} deg, peak <= {sp.peak_db} dB "
                          "constraints on every plant")
    scored.sort(reverse=True)
    span = np.array([np.log(g_hi / g_lo), t_hi - t_lo])
    base = np.array([np.log(g_lo), t_lo])

    def objective(v: np.ndarray) -> float:
        lg, t = base + np.clip(v, 0.0, 1.0) * span
        c = evaluate(float(np.exp(lg)), float(t))
        return 0.0 if c is None else -c.bandwidth_hz

    step = np.array([1.0 / (sp.grid[0] - 1), 1.0 / (sp.grid[1] - 1)])
    for _, g, t in scored[:sp.starts]:
        v0 = (np.array([np.log(g), t]) - base) / span
        simplex = np.array([v0, v0 + np.array([step[0] / 2, 0.0]),
                            v0 + np.array([0.0, step[1] / 2])])
        minimize(objective, v0, method="Nelder-Mead",
                 options={"initial_simplex": simplex, "maxfev": sp.max_evals,
                          "xatol": 1e-3, "fatol": 0.5})
    feasible = [(c.bandwidth_hz, k) for k, c in cache.items() if c is not None]
    feasible.sort(reverse=True)
    # final confirmation on the full-resolution models, best first
    for _, (g, t) in feasible[:5]:
        tau_s = t * ts
        c = tune_pi(plants, g, tau_s, timing, sp, freq_points=4000, zohs=zohs)
        if c is None:
            continue
        per: list[dict[str, Any]] = []
        for p, zd in zip(plants, zohs, strict=True):
            dm = discrete_model(p, g, tau_s, timing, zd=zd)
            per.append({"plant": p.name,
                        "discrete": predict_discrete(p, g, tau_s, c.kp, c.ki, timing),
                        "discrete_ripple_db": ripple_db(dm, c.kp, c.ki),
                        "continuous": predict_continuous(p, g, tau_s, c.kp, c.ki)})
        ok = all(pp["discrete"]["stable"] and pp["continuous"]["stable"] for pp in per)
        ok &= all(pp["discrete"]["gm_db"] >= sp.gm_db - 1e-6
                  and pp["discrete"]["pm_deg"] >= sp.pm_deg - 1e-6
                  and pp["discrete"]["peak_db"] <= sp.peak_db + 1e-6 for pp in per)
        if not ok:
            continue
        bw = min(pp["discrete"]["bandwidth_hz"] for pp in per)
        res = JointResult(g=g, tau_s=tau_s, kp=c.kp, ki=c.ki, bandwidth_hz=bw, per_plant=per,
                          active=_active(per, sp), evaluations=evals,
                          seconds=time.perf_counter() - t0)
        if baseline is not None:
            bd = predict_discrete(plants[0], baseline["g"], baseline["tau_s"],
                                  baseline["kp"], baseline["ki"], timing)
            res.baseline = {**baseline, "discrete": bd,
                            "ratio": bw / bd["bandwidth_hz"]}
        res.seconds = time.perf_counter() - t0
        return res
    raise DesignError("joint design: the best candidates failed the full-resolution check")
