"""``hil design joint``: tune g, tau, kp and ki together for triangle tracking.

Objective: the paper's e_m (eqs. 26-28) of triangles at 100 and 250 Hz, as the bench
runs the loop (:mod:`hil.design.tracking` on the sampled-loop model of
:func:`hil.design.predict_dt.discrete_model`, the model of ``hil design check``), each
over the paper's gains' e_m on the same plant, worst case over the frequencies and the
plants given (the nominal and the loaded stage): a design at ratio 0.7 tracks both
triangles on both stages with at most 70 % of the paper's error. Constraints, on every
plant: GM >= ``gm_db``, PM >= ``pm_deg`` (discrete loop gain), closed-loop peak
``max |T| <= peak_db`` and a stable sampled loop (eigenvalues).

Why not the -3 dB bandwidth: maximising it parks ``|T|`` just above -3 dB over a wide
band, which moves the figure far out and tracks worse (design.md). The -3 dB bandwidth
and the +/-1 dB flat band are reported beside e_m, not optimised.

Method: the search is multimodal (a single local search stalls), so differential
evolution (:func:`scipy.optimize.differential_evolution`, seeded) on
``(g, tau / Ts, kp, log ki)`` with the constraints as penalties, then Nelder-Mead from
its best point; margins and peak come from the frequency grid during the search and are
confirmed on the winner by :func:`hil.design.predict_dt.predict_discrete` (margins
refined by Brent's method) and the rightmost root of the continuous loop. The same
search with ``g = 0`` gives the best PI alone under the same constraints.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution, minimize
from scipy.stats import qmc

from hil.design.plant import Plant
from hil.design.predict_ct import predict_continuous
from hil.design.predict_dt import (
    BenchTiming,
    Zoh,
    closed_loop,
    discrete_model,
    predict_discrete,
    zoh,
    zoh_response,
)
from hil.design.tracking import triangle, triangle_em
from hil.errors import DesignError

__all__ = ["JointResult", "JointSpec", "joint_design"]

#: the triangles the objective tracks, Hz
FREQS_HZ = (100.0, 250.0)


@dataclass(frozen=True)
class JointSpec:
    """Constraints and search settings of the joint design.

    Attributes
    ----------
    gm_db : float
        Smallest gain margin, dB, on every plant, of both the outer loop ``C P`` (the DPF
        loop closed) and the loop broken at the plant input ``(C - Fd) Gd``.
    pm_deg : float
        Smallest phase margin, deg, on every plant, of the same two loops.
    peak_db : float
        Largest closed-loop peak ``max |T|``, dB, on every plant.
    g_range : tuple of float
        ``(lo, hi)`` of the DPF gain searched (V/V).
    tau_samples : tuple of float
        ``(lo, hi)`` of the DPF delay searched, in samples.
    kp_range : tuple of float
        ``(lo, hi)`` of the proportional gain.
    ki_range : tuple of float
        ``(lo, hi)`` of the integral gain, 1/s (searched on a log scale).
    popsize : int
        Differential evolution's population per parameter.
    maxiter : int
        Differential evolution's generations.
    local_evals : int
        Nelder-Mead evaluations per local search (twice that for the final one).
    freq_points : int
        Log grid points up to Nyquist for margins and peak during the search.
    seed : int
        Seed of the evolution and of the Sobol sample (the design is reproducible).
    sample_per_dim : int
        Sobol points per searched parameter from which the local searches start.
    starts_per_dim : int
        Local searches per searched parameter, from the sample's best points that are
        more than ``separation`` (fraction of the box, every axis) apart, besides the one
        from the evolution's point. Differential evolution alone lands in a worse basin
        at 7 of 12 seeds on the paper's stages (ratio 0.60-0.66 against 0.571).
    separation : float
        Least distance between two starts, as a fraction of the box (max over axes).
    simplex : float
        Size of Nelder-Mead's first simplex, fraction of the box.
    penalty_weight : float
        Weight of the exact penalty: ratio units per (3 dB of GM, 20 deg of PM, 2 dB of
        peak) missed.
    """

    gm_db: float = 6.0
    pm_deg: float = 45.0
    peak_db: float = 2.0
    g_range: tuple[float, float] = (0.0, 1.0)
    tau_samples: tuple[float, float] = (0.5, 12.0)
    kp_range: tuple[float, float] = (0.02, 1.5)
    ki_range: tuple[float, float] = (200.0, 3.0e4)
    popsize: int = 8
    maxiter: int = 30
    local_evals: int = 120
    freq_points: int = 400
    seed: int = 10
    sample_per_dim: int = 256
    starts_per_dim: int = 3
    separation: float = 0.15
    simplex: float = 0.05
    penalty_weight: float = 3.0


@dataclass
class JointResult:
    """The joint design and its evidence.

    Attributes
    ----------
    g, tau_s, kp, ki : float
        The design (V/V, s, -, 1/s).
    ratio : float
        Worst e_m over the paper's gains' e_m, over the triangles and plants.
    per_plant : list of dict
        Per plant: ``plant``, ``e_m_pct`` (``{"100": .., "250": ..}``), ``paper_e_m_pct``,
        ``ratio`` (per frequency), ``discrete`` (:func:`~hil.design.predict_dt.predict_discrete`,
        with ``bandwidth_hz`` and ``flat_band_hz``), ``paper_discrete`` and
        ``continuous`` (:func:`~hil.design.predict_ct.predict_continuous`).
    pi_alone : dict
        The best PI alone (``g = 0``) under the same constraints: ``kp``, ``ki``,
        ``ratio`` and per plant ``e_m_pct``, ``bandwidth_hz``, ``flat_band_hz``.
    paper : dict
        The paper's gains.
    active : list of str
        Constraints that are (nearly) active on the design.
    evaluations : int
        Objective evaluations (both searches).
    seconds : float
        Wall-clock time, s.
    """

    g: float
    tau_s: float
    kp: float
    ki: float
    ratio: float
    per_plant: list[dict[str, Any]]
    pi_alone: dict[str, Any]
    paper: dict[str, float]
    active: list[str]
    evaluations: int
    seconds: float
    spec: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON and the design file."""
        return {"g": self.g, "tau_s": self.tau_s, "kp": self.kp, "ki": self.ki,
                "objective": "worst e_m(100, 250 Hz) / paper's, over the plants",
                "ratio": self.ratio, "per_plant": self.per_plant, "pi_alone": self.pi_alone,
                "paper": self.paper, "active_constraints": self.active,
                "constraints": self.spec, "evaluations": self.evaluations,
                "seconds": self.seconds}


class _Loop:
    """One plant's sampled loop on the search grid and the triangles' harmonics."""

    def __init__(self, plant: Plant, timing: BenchTiming, n: int) -> None:
        self.plant = plant
        self.timing = timing
        self.zd: Zoh = zoh(plant, timing.ts_s)
        ts = timing.ts_s
        self.grid = np.logspace(np.log10(2 * np.pi * 5.0), np.log10(np.pi / ts), n)
        self.tri: list[tuple[NDArray[np.float64], NDArray[np.complex128], slice]] = []
        ws: list[NDArray[np.float64]] = [self.grid]
        start = n
        for f in FREQS_HZ:
            p = round(1.0 / (f * ts))
            r = triangle(p)
            spec = np.fft.rfft(r)
            w = np.asarray(2 * np.pi * np.arange(1, spec.size) / (p * ts), dtype=float)
            self.tri.append((r, spec, slice(start, start + w.size)))
            ws.append(w)
            start += w.size
        self.w = np.concatenate(ws)
        self.n = n
        # Gd on the analysis grid (no DPF in it): the loop broken at the plant input is
        # L_in = (C - Fd) Gd = C Gd - 1 + Gd / P, from the outer plant P = Gd / (1 - Gd Fd)
        z = np.exp(1j * self.grid * ts)
        self.gd = np.asarray(zoh_response(self.zd, z) * z ** (-timing.delay_samples),
                             dtype=np.complex128)
        self._idx = {p: (np.arange(p)[None, :] - np.arange(p + 1)[:, None]) % p
                     for p in {r.size for r, _, _ in self.tri}}

    def outer(self, g: float, tau_s: float) -> tuple[NDArray[np.complex128],
                                                     NDArray[np.complex128]]:
        m = discrete_model(self.plant, g, tau_s, self.timing, n=8, zd=self.zd)
        return m.outer(self.w), m.integ(self.w)

    def figures(self, pw: NDArray[np.complex128], iw: NDArray[np.complex128], kp: float,
                ki: float) -> tuple[float, float, float, list[float]]:
        """(GM dB, PM deg, peak dB, e_m % per triangle) from the grid; the margins are the
        smaller of the outer loop's (``C P``) and the plant input's (``(C - Fd) Gd``)."""
        lg = (kp + ki * iw) * pw
        t = lg / (1.0 + lg)
        g = lg[:self.n]
        gm, pm = _grid_margins(g)
        c = kp + ki * iw[:self.n]
        gm_in, pm_in = _grid_margins(c * self.gd - 1.0 + self.gd / pw[:self.n])
        gm, pm = min(gm, gm_in), min(pm, pm_in)
        peak = float(20 * np.log10(np.max(np.abs(t[:self.n]))))
        ems = []
        for r, spec, sl in self.tri:
            tt = np.concatenate([[1.0 + 0j], t[sl]])
            y = np.fft.irfft(spec * tt, n=r.size)
            err = np.abs(y[None, :] - r[self._idx[r.size]]).max(axis=1)
            ems.append(float(100.0 * err.min() / (r.max() - r.min())))
        return gm, pm, peak, ems

    def stable(self, g: float, tau_s: float, kp: float, ki: float) -> bool:
        cl = closed_loop(self.plant, g, tau_s, kp, ki, self.timing, zd=self.zd)
        return bool(cl.spectral_radius() < 1.0)


def _grid_margins(lg: NDArray[np.complex128]) -> tuple[float, float]:
    """GM (dB) and PM (deg) of a loop gain on a grid, crossings interpolated."""
    mag = np.abs(lg)
    ph = np.unwrap(np.angle(lg))
    gm = np.inf
    k = np.flatnonzero(np.sign(lg.imag[:-1]) != np.sign(lg.imag[1:]))
    for i in k:
        if lg.real[i] < 0 or lg.real[i + 1] < 0:
            a = lg.imag[i] / (lg.imag[i] - lg.imag[i + 1])
            x = lg[i] + a * (lg[i + 1] - lg[i])
            if x.real < 0:
                gm = min(gm, -20 * np.log10(max(abs(x.real), 1e-300)))
    pm = np.inf
    k = np.flatnonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) < 0)
    for i in k:
        a = (1.0 - mag[i]) / (mag[i + 1] - mag[i])
        p = ph[i] + a * (ph[i + 1] - ph[i])
        pm = min(pm, float((np.degrees(p) % 360.0) - 180.0))
    return float(gm), float(pm)


def _penalty(gm: float, pm: float, peak: float, sp: JointSpec) -> float:
    return (max(0.0, sp.gm_db - gm) / 3.0 + max(0.0, sp.pm_deg - pm) / 20.0
            + max(0.0, peak - sp.peak_db) / 2.0)


def _simplex(x0: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
             frac: float) -> NDArray[np.float64]:
    """Nelder-Mead's first simplex about ``x0``: steps of ``frac`` of the box, inward."""
    n = x0.size
    sim = np.repeat(x0[None, :], n + 1, axis=0)
    for i in range(n):
        step = frac * (hi[i] - lo[i])
        sim[i + 1, i] += step if x0[i] + step <= hi[i] else -step
    return sim


Scored = Callable[[NDArray[np.float64]], tuple[float, bool]]


def _search(score: Scored, bounds: list[tuple[float, float]], sp: JointSpec,
            progress: TextIO | None, label: str) -> tuple[NDArray[np.float64], bool]:
    """The best point of ``score`` (value, feasible) in ``bounds`` and whether it is
    feasible: differential evolution, then Nelder-Mead from its point and from the best
    distinct points of a Sobol sample, then a restarted simplex about the winner. The
    value is the ratio plus an exact (L1) penalty, continuous across a constraint's edge
    so that a simplex can slide along it; the point returned is the best *feasible*
    point met anywhere in the search (None met: the best point, infeasible)."""
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    dim = len(bounds)
    found: dict[str, Any] = {"x": None, "f": np.inf}

    def f(v: NDArray[np.float64]) -> float:
        x = np.clip(np.asarray(v, dtype=float), lo, hi)
        val, ok = score(x)
        if ok and val < found["f"]:
            found["x"], found["f"] = x.copy(), val
        return val

    def say(msg: str) -> None:
        if progress is not None:
            print(f"hil design joint: {label}: {msg}", file=progress, flush=True)

    gen = [0]

    def cb(*_: Any, **__: Any) -> bool:
        gen[0] += 1
        if gen[0] % 10 == 0:
            say(f"evolution, generation {gen[0]}/{sp.maxiter}")
        return False

    def local(x0: NDArray[np.float64], evals: int, frac: float) -> tuple[NDArray[np.float64],
                                                                          float]:
        loc = minimize(f, x0, method="Nelder-Mead",
                       options={"maxfev": evals, "xatol": 1e-4, "fatol": 1e-5,
                                "initial_simplex": _simplex(x0, lo, hi, frac)})
        return np.clip(loc.x, lo, hi), float(loc.fun)

    de = differential_evolution(f, bounds, popsize=sp.popsize, maxiter=sp.maxiter,
                                seed=sp.seed, polish=False, tol=1e-4, init="sobol",
                                callback=cb, updating="deferred")
    best, best_f = np.asarray(de.x, dtype=float), float(de.fun)
    smp = qmc.Sobol(d=dim, scramble=True, seed=sp.seed).random(sp.sample_per_dim * dim)
    xs = lo + smp * (hi - lo)
    fs = np.array([f(x) for x in xs])
    starts: list[NDArray[np.float64]] = [best]
    for i in np.argsort(fs):
        if len(starts) > sp.starts_per_dim * dim:
            break
        if all(np.max(np.abs((xs[i] - x) / (hi - lo))) > sp.separation for x in starts):
            starts.append(xs[i])
    for k, x0 in enumerate(starts):
        x, fx = local(x0, sp.local_evals, sp.simplex)
        say(f"local search {k + 1}/{len(starts)}: objective {fx:.4f}")
        if fx < best_f:
            best, best_f = x, fx
    x, fx = local(best, 2 * sp.local_evals, sp.simplex / 5)
    say(f"final simplex: objective {fx:.4f}")
    if found["x"] is not None:
        return np.asarray(found["x"], dtype=float), True
    return (x if fx < best_f else best), False


def joint_design(plants: list[Plant], timing: BenchTiming, spec: JointSpec | None = None,
                 paper: dict[str, float] | None = None,
                 progress: TextIO | None = None) -> JointResult:
    """Search g, tau, kp, ki for the best worst-case triangle tracking.

    Parameters
    ----------
    plants : list of Plant
        The plants the design must hold on (nominal first).
    timing : BenchTiming
        The bench's timing (Ts, DPF interpolation order, delays), as ``hil design check``.
    spec : JointSpec, optional
        Constraints and search settings.
    paper : dict, optional
        ``{g, tau_s, kp, ki}`` of the reference design whose e_m the ratios divide by
        (default: the paper's PI+DPF gains).
    progress : file, optional
        Where to print progress lines (e.g. ``sys.stderr``); None: quiet.

    Returns
    -------
    JointResult

    Raises
    ------
    DesignError
        When no point of the search box meets the constraints on every plant, or a
        triangle's period is not a whole number of samples.
    """
    from hil import paper_values

    sp = spec or JointSpec()
    ref = paper or {k: float(paper_values.GAINS["pi+dpf"][k]) for k in ("g", "tau_s", "kp", "ki")}
    t0 = time.perf_counter()
    ts = timing.ts_s
    loops = [_Loop(p, timing, sp.freq_points) for p in plants]
    base_em = []
    for lp in loops:
        pw, iw = lp.outer(ref["g"], ref["tau_s"])
        base_em.append(lp.figures(pw, iw, ref["kp"], ref["ki"])[3])
    evals = [0]
    cache: dict[tuple[float, float], list[tuple[NDArray[np.complex128],
                                                 NDArray[np.complex128]]]] = {}

    def responses(g: float, tau_s: float) -> list[tuple[NDArray[np.complex128],
                                                        NDArray[np.complex128]]]:
        key = (g, tau_s)
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            cache[key] = [lp.outer(g, tau_s) for lp in loops]
        return cache[key]

    def objective(g: float, tau_s: float, kp: float, ki: float) -> tuple[float, bool]:
        """(worst ratio + exact penalty, feasible); an unstable sampled loop adds 20."""
        evals[0] += 1
        worst, pen = 0.0, 0.0
        for lp, (pw, iw), be in zip(loops, responses(g, tau_s), base_em, strict=True):
            gm, pm, peak, ems = lp.figures(pw, iw, kp, ki)
            pen += _penalty(gm, pm, peak, sp)
            worst = max(worst, *(e / b for e, b in zip(ems, be, strict=True)))
        if pen > 0:
            return worst + sp.penalty_weight * pen, False
        if not all(lp.stable(g, tau_s, kp, ki) for lp in loops):
            return 20.0 + worst, False
        return worst, True

    g_lo, g_hi = sp.g_range
    if not 0 <= g_lo < g_hi:
        raise DesignError(f"joint design: g range must satisfy 0 <= lo < hi, got {sp.g_range}")
    kb = (float(np.log(sp.ki_range[0])), float(np.log(sp.ki_range[1])))
    x, ok = _search(lambda v: objective(float(v[0]), float(v[1]) * ts, float(v[2]),
                                            float(np.exp(v[3]))),
                    [sp.g_range, sp.tau_samples, sp.kp_range, kb], sp, progress, "PI+DPF")
    g, tau_s, kp, ki = float(x[0]), float(x[1]) * ts, float(x[2]), float(np.exp(x[3]))
    if g == 0.0:        # on the box's edge: the DPF buys nothing here, the design is a PI
        tau_s = 0.0
    xp, pi_ok = _search(lambda v: objective(0.0, 0.0, float(v[0]), float(np.exp(v[1]))),
                        [sp.kp_range, kb], sp, progress, "PI alone")
    pkp, pki = float(xp[0]), float(np.exp(xp[1]))
    if not ok:
        raise DesignError("joint design: no (g, tau, kp, ki) in the search box meets the "
                          f"GM >= {sp.gm_db} dB, PM >= {sp.pm_deg} deg (outer loop and plant "
                          f"input), peak <= {sp.peak_db} dB "
                          "constraints with a stable sampled loop on every plant")
    per = _confirm(plants, timing, g, tau_s, kp, ki, ref)
    pi_per = _confirm(plants, timing, 0.0, 0.0, pkp, pki, ref)
    pi_ratio = max(max(pp["ratio"].values()) for pp in pi_per)
    pi_alone = {"kp": pkp, "ki": pki, "ratio": pi_ratio,
                "feasible": pi_ok,
                "per_plant": [{k: pp[k] for k in ("plant", "e_m_pct", "ratio")}
                              | {"bandwidth_hz": pp["discrete"]["bandwidth_hz"],
                                 "flat_band_hz": pp["discrete"]["flat_band_hz"],
                                 "gm_db": pp["discrete"]["gm_db"],
                                 "pm_deg": pp["discrete"]["pm_deg"],
                                 "peak_db": pp["discrete"]["peak_db"]} for pp in pi_per]}
    return JointResult(g=g, tau_s=tau_s, kp=kp, ki=ki,
                       ratio=max(max(pp["ratio"].values()) for pp in per),
                       per_plant=per, pi_alone=pi_alone, paper=dict(ref),
                       active=_active(per, sp), evaluations=evals[0],
                       seconds=time.perf_counter() - t0,
                       spec={"gm_db": sp.gm_db, "pm_deg": sp.pm_deg, "peak_db": sp.peak_db})


def _confirm(plants: list[Plant], timing: BenchTiming, g: float, tau_s: float, kp: float,
             ki: float, ref: dict[str, float]) -> list[dict[str, Any]]:
    """Full-resolution figures of a design on every plant, beside the reference's."""
    out = []
    for p in plants:
        m = discrete_model(p, g, tau_s, timing)
        mr = discrete_model(p, ref["g"], ref["tau_s"], timing)
        em = {f"{f:g}": triangle_em(m, kp, ki, f) for f in FREQS_HZ}
        er = {f"{f:g}": triangle_em(mr, ref["kp"], ref["ki"], f) for f in FREQS_HZ}
        d = predict_discrete(p, g, tau_s, kp, ki, timing)
        dr = predict_discrete(p, ref["g"], ref["tau_s"], ref["kp"], ref["ki"], timing)
        out.append({"plant": p.name, "e_m_pct": em, "paper_e_m_pct": er,
                    "ratio": {k: em[k] / er[k] for k in em},
                    "discrete": d, "paper_discrete": dr,
                    "continuous": predict_continuous(p, g, tau_s, kp, ki)})
    return out


def _active(per_plant: list[dict[str, Any]], spec: JointSpec) -> list[str]:
    out = []
    for pp in per_plant:
        d = pp["discrete"]
        for where, gk, pk in (("", "gm_db", "pm_deg"),
                              (" at the plant input", "gm_plant_input_db", "pm_plant_input_deg")):
            if d[gk] - spec.gm_db < 0.5:
                out.append(f"GM{where} {d[gk]:.2f} dB on {pp['plant']}")
            if d[pk] - spec.pm_deg < 1.0:
                out.append(f"PM{where} {d[pk]:.1f} deg on {pp['plant']}")
        if spec.peak_db - d["peak_db"] < 0.1:
            out.append(f"peak {d['peak_db']:.2f} dB on {pp['plant']}")
    return out


def default_progress() -> TextIO | None:
    """``sys.stderr`` when it is a terminal, else None."""
    return sys.stderr if sys.stderr.isatty() else None
