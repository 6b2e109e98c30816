"""Rightmost characteristic roots of ``x' = A x + B x(t - tau)``.

The roots are the zeros of the characteristic function

    f(s) = det(sI - A - B e^{-s tau}).

:func:`rightmost_roots` takes the Floquet multipliers ``mu`` from GRKM
(:mod:`hil.design.grkm`), turns each into a root ``ln(mu)/tau + 2 pi j k / tau`` on the
right branch ``k`` and refines it by Newton's method on ``f``: GRKM finds *which*
roots are rightmost, Newton makes them exact to machine precision.

The branch: ``ln`` only returns ``|Im| <= pi/tau``, so a root above ``pi/tau``
comes back folded. A true root ``lambda`` with ``e^{lambda tau} = mu`` is an
eigenvalue of ``A + B / mu``; the eigenvalue consistent with ``mu`` names the
branch. That branch and the principal one are tried first, then neighbours
``k +/- 1, 2``; a start is kept as a root only if Newton converges *and* stays
on its branch (``|tau (s - s_0)| < 0.5``), so every returned value is a true,
distinct root.

``B = 0`` (DPF with g = 0) or ``tau = 0`` has the delay-free roots ``eig(A + B)``;
for ``tau |eig(A + B)| < 1e-6`` the continuation of those roots is refined by Newton.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

from hil.design import grkm
from hil.design.dde import dpf_dde
from hil.design.plant import Plant

__all__ = [
    "char_derivative",
    "char_function",
    "default_m",
    "dpf_rightmost",
    "newton_refine",
    "rightmost_roots",
    "single_threaded_blas",
]

#: a start is a root of its own branch when Newton moves it by less than this (in s*tau)
BRANCH_TOL = 0.5
#: Newton stops when a step is below this times max(|s|, 1)
NEWTON_RTOL = 1e-14
#: finest grid the automatic choice of m goes to
MAX_M = 160
#: ... or when a step is below this times max(|s|, 1) and far below the one before it
#: (quadratic convergence: the error left is of the order of the step squared)
NEWTON_QUAD_RTOL = 1e-9
#: a Newton run counts as converged when its last step is below this times max(|s|, 1)
CONVERGED_RTOL = 1e-10


def single_threaded_blas() -> Any:
    """A context manager that holds BLAS/LAPACK to one thread.

    The root finder solves many small eigenproblems; on a busy machine a
    multi-threaded BLAS makes each of them wait for a descheduled helper thread
    (measured here: a placement's median 0.5 s instead of 0.03 s). Wrap loops of
    many evaluations in it (entering costs ~0.3 ms)::

        with single_threaded_blas():
            for g in gains:
                dpf_rightmost(plant, g, tau)

    Returns
    -------
    contextlib.AbstractContextManager
    """
    return threadpool_limits(limits=1, user_api="blas")


def char_function(A: ArrayLike, B: ArrayLike, tau_s: float, s: ArrayLike) -> NDArray[
    np.complex128
]:
    """``det(sI - A - B e^{-s tau})`` at points ``s``.

    Parameters
    ----------
    A, B : array_like, shape (n, n)
        ``x' = A x + B x(t - tau)``.
    tau_s : float
        Delay, s.
    s : array_like of complex
        Evaluation points, rad/s.

    Returns
    -------
    ndarray of complex, shape of ``s``
    """
    a, b = grkm.check_matrices(A, B)
    s_a = np.asarray(s, dtype=np.complex128)
    flat = s_a.reshape(-1)
    n = a.shape[0]
    M = (flat[:, None, None] * np.eye(n) - a
         - b * np.exp(-flat * tau_s)[:, None, None])
    out: NDArray[np.complex128] = np.linalg.det(M).reshape(s_a.shape)
    return out


def char_derivative(A: ArrayLike, B: ArrayLike, tau_s: float, s: ArrayLike) -> NDArray[
    np.complex128
]:
    """``d/ds det(sI - A - B e^{-s tau})`` at points ``s`` (Jacobi's formula).

    Parameters
    ----------
    A, B : array_like, shape (n, n)
        ``x' = A x + B x(t - tau)``.
    tau_s : float
        Delay, s.
    s : array_like of complex
        Evaluation points, rad/s.

    Returns
    -------
    ndarray of complex, shape of ``s``

    Notes
    -----
    ``f'(s) = tr(adj(M(s)) M'(s))`` with ``M' = I + tau B e^{-s tau}``; the adjugate
    is taken from the cofactors, so the formula holds at a root too.
    """
    a, b = grkm.check_matrices(A, B)
    s_a = np.asarray(s, dtype=np.complex128)
    flat = s_a.reshape(-1)
    n = a.shape[0]
    e = np.exp(-flat * tau_s)[:, None, None]
    M = flat[:, None, None] * np.eye(n) - a - b * e
    Md = np.eye(n) + tau_s * b * e
    # d det = sum_k det(M with row k replaced by row k of M')
    out = np.zeros(flat.shape, dtype=np.complex128)
    for k in range(n):
        Mk = M.copy()
        Mk[:, k, :] = Md[:, k, :]
        out += np.linalg.det(Mk)
    res: NDArray[np.complex128] = out.reshape(s_a.shape)
    return res


def _newton_steps(a: NDArray[np.float64], b: NDArray[np.float64], tau_s: float,
                  s: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Newton steps ``f/f' = 1 / tr(M^{-1} M')`` at the points ``s``."""
    n = a.shape[0]
    e = np.exp(-s * tau_s)[:, None, None]
    M = s[:, None, None] * np.eye(n) - a - b * e
    Md = np.eye(n) + tau_s * b * e
    steps = np.zeros(s.shape, dtype=np.complex128)
    try:
        X = np.linalg.solve(M, Md)
        tr = np.trace(X, axis1=1, axis2=2)
        with np.errstate(divide="ignore", invalid="ignore"):
            steps = 1.0 / tr
    except np.linalg.LinAlgError:  # an exactly singular M: that point is a root already
        for i in range(s.size):
            try:
                tr_i = np.trace(np.linalg.solve(M[i], Md[i]))
                steps[i] = 1.0 / tr_i if tr_i != 0 else np.nan
            except np.linalg.LinAlgError:
                steps[i] = 0.0
    return steps


def newton_refine(A: ArrayLike, B: ArrayLike, tau_s: float, s0: ArrayLike, *,
                  max_iter: int = 40, max_move: float | None = None,
                  balanced: bool = False) -> tuple[NDArray[np.complex128], NDArray[np.bool_]]:
    """Refine approximate roots ``s0`` by Newton's method on ``det(sI - A - B e^{-s tau})``.

    Parameters
    ----------
    A, B : array_like, shape (n, n)
        ``x' = A x + B x(t - tau)``.
    tau_s : float
        Delay, s (``>= 0``).
    s0 : array_like of complex
        Starting points, rad/s.
    max_iter : int
        Iteration limit.
    max_move : float or None
        Abandon (as not converged) a run that moves farther than this from its start.
    balanced : bool
        Whether ``A``, ``B`` are balanced already (:func:`hil.design.grkm.balance`).

    Returns
    -------
    roots : ndarray of complex
        The refined points.
    converged : ndarray of bool
        Whether each run converged (last step below ``CONVERGED_RTOL * max(|s|, 1)``).
    """
    a, b = grkm.check_matrices(A, B)
    if not balanced:
        a, b = grkm.balance(a, b)
    start = np.atleast_1d(np.asarray(s0, dtype=np.complex128))
    s = np.array(start, copy=True)
    active = np.isfinite(s)
    s[~active] = 0.0
    lost = ~active
    last = np.full(s.shape, np.inf)
    prev = np.full(s.shape, np.inf)
    for _ in range(max_iter):
        step = _newton_steps(a, b, tau_s, s)
        bad = ~np.isfinite(step)
        lost |= bad & active
        active &= ~bad
        step[~active] = 0.0
        s -= step
        size = np.abs(step)
        last = np.where(active, size, last)
        scale = np.maximum(np.abs(s), 1.0)
        if max_move is not None:
            far = active & (np.abs(s - start) > max_move)
            lost |= far
            active &= ~far
        quad = (size <= NEWTON_QUAD_RTOL * scale) & (size <= 1e-3 * prev)
        active &= (size > NEWTON_RTOL * scale) & ~quad
        prev = size
        if not active.any():
            break
    converged = ~lost & (last <= CONVERGED_RTOL * np.maximum(np.abs(s), 1.0))
    return s, converged


def _order(roots: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Sort by decreasing real part; a conjugate pair: positive imaginary part first."""
    out: NDArray[np.complex128] = roots[np.lexsort((-roots.imag, -roots.real))]
    return out


def _with_conjugates(roots: list[complex], scale: float) -> NDArray[np.complex128]:
    """Distinct roots, each non-real root with its conjugate (same real part)."""
    out: list[complex] = []
    for r in roots:
        size = max(abs(r), scale)
        if abs(r.imag) <= 1e-10 * size:
            cands = [complex(r.real, 0.0)]
        else:
            cands = [complex(r.real, abs(r.imag)), complex(r.real, -abs(r.imag))]
        for c in cands:
            if all(abs(c - o) > 1e-8 * size for o in out):
                out.append(c)
    return _order(np.asarray(out, dtype=np.complex128))


def _delay_free(a: NDArray[np.float64], b: NDArray[np.float64], count: int) -> NDArray[
    np.complex128
]:
    ev = np.asarray(np.linalg.eigvals(a + b), dtype=np.complex128)
    out: NDArray[np.complex128] = _with_conjugates(list(ev), 1.0)[:count]
    return out


def rightmost_roots(A: ArrayLike, B: ArrayLike, tau_s: float, count: int = 1,
                    m: int | None = None) -> NDArray[np.complex128]:
    """The ``count`` rightmost true characteristic roots of ``x' = A x + B x(t - tau)``.

    Parameters
    ----------
    A, B : array_like, shape (n, n)
        Real matrices of any dimension (no companion form assumed).
    tau_s : float
        Delay, s (``>= 0``).
    count : int
        How many roots to return; each member of a conjugate pair counts.
    m : int or None
        GRKM intervals (even); ``None`` = :data:`hil.design.grkm.DEFAULT_M`, raised for long
        delays by :func:`hil.design.grkm.auto_m` (``h |eig(A + B)| <= 0.5``).

    Returns
    -------
    ndarray of complex128, shape (count,)
        Sorted by decreasing real part (a pair: ``+Im`` first). Fewer than ``count``
        only if the system has fewer roots (delay-free case).

    Raises
    ------
    ValueError
        On non-square or non-finite matrices, a negative or non-finite delay, an odd m,
        or ``count < 1``.

    Examples
    --------
    >>> import numpy as np
    >>> r = rightmost_roots([[-1.0]], [[0.0]], 1e-3)     # no delay term: eig(A + B)
    >>> complex(r[0])
    (-1+0j)
    """
    a, b = grkm.check_matrices(A, B)
    if count < 1:
        raise ValueError(f"count: expected >= 1, got {count!r}")
    if not (np.isfinite(tau_s) and tau_s >= 0):
        raise ValueError(f"tau_s: expected a finite delay >= 0, got {tau_s!r}")
    if not np.any(b) or tau_s == 0.0:
        return _delay_free(a, b, count)
    ab, bb = grkm.balance(a, b)
    ev0 = np.linalg.eigvals(ab + bb)
    rho = float(np.max(np.abs(ev0))) if ev0.size else 0.0
    if tau_s * rho < 1e-6:
        s, conv = newton_refine(ab, bb, tau_s, ev0, balanced=True)
        return _with_conjugates([complex(x) for x in s[conv]], 1.0)[:count]
    if m is not None:
        return _grkm_roots(ab, bb, tau_s, int(m), count)[0]
    m_ = _auto_m(ab, bb, tau_s, rho)
    roots, ok = _grkm_roots(ab, bb, tau_s, m_, count)
    while not ok and 2 * m_ <= MAX_M:  # the dominant multiplier gave no root: finer grid
        m_ *= 2
        roots, ok = _grkm_roots(ab, bb, tau_s, m_, count)
    return roots


def _auto_m(ab: NDArray[np.float64], bb: NDArray[np.float64], tau_s: float,
            rho: float) -> int:
    # a bound on the modulus of roots with Re >= 0 (||A|| + ||B||, Frobenius)
    rho = max(rho, float(np.linalg.norm(ab) + np.linalg.norm(bb)))
    return grkm.auto_m(tau_s, rho)


def default_m(A: ArrayLike, B: ArrayLike, tau_s: float) -> int:
    """The number of GRKM intervals :func:`rightmost_roots` uses when ``m is None``.

    Parameters
    ----------
    A, B : array_like, shape (n, n)
        ``x' = A x + B x(t - tau)``.
    tau_s : float
        Delay, s (> 0).

    Returns
    -------
    int
        :data:`hil.design.grkm.DEFAULT_M`, raised for long delays so that
        ``h (||A|| + ||B||) <= 0.5`` (before any doubling when the dominant
        multiplier yields no root).
    """
    ab, bb = grkm.balance(*grkm.check_matrices(A, B))
    ev = np.linalg.eigvals(ab + bb)
    return _auto_m(ab, bb, float(tau_s), float(np.max(np.abs(ev))) if ev.size else 0.0)


def _grkm_roots(ab: NDArray[np.float64], bb: NDArray[np.float64], tau_s: float, m: int,
                count: int) -> tuple[NDArray[np.complex128], bool]:
    """Roots from GRKM multipliers on ``m`` intervals; ``ok`` = the dominant one gave a root."""
    mu_all = grkm.multipliers(ab, bb, tau_s, m, balanced=True)
    # real A, B: multipliers come in conjugate pairs; take the upper half-plane ones
    mu = mu_all[mu_all.imag >= -1e-12 * np.abs(mu_all)]
    margin = 0.05 / tau_s  # rad/s: GRKM's error is far below this
    found: list[complex] = []
    start = 0
    batch = count // 2 + 1
    ok = False
    while start < mu.size:
        chunk = mu[start:start + batch]
        got = _roots_of(ab, bb, tau_s, chunk)
        if start == 0:
            ok = bool(got)
        start += batch
        found.extend(got)
        roots = _with_conjugates(found, 1.0)
        # enough roots, and the next multiplier cannot give one further right
        if roots.size >= count:
            worst = roots[count - 1].real
            if start >= mu.size or np.log(np.abs(mu[start])) / tau_s < worst - margin:
                return roots[:count], ok
    return _with_conjugates(found, 1.0)[:count], ok


def _roots_of(a: NDArray[np.float64], b: NDArray[np.float64], tau_s: float,
              mu: NDArray[np.complex128]) -> list[complex]:
    """True roots behind multipliers ``mu`` (balanced ``a``, ``b``)."""
    log_mu = np.log(mu)
    # the branch named by the eigenvalue of A + B/mu consistent with mu
    nu = np.linalg.eigvals(a[None] + b[None] / mu[:, None, None])          # (K, n)
    d = nu * tau_s - log_mu[:, None]
    k_nu = np.round(d.imag / (2 * np.pi))
    mis = np.abs(d - 2j * np.pi * k_nu)
    k_best = k_nu[np.arange(mu.size), np.argmin(mis, axis=1)].astype(int)
    out: list[complex] = []
    pending = np.ones(mu.size, dtype=bool)
    tried: list[set[int]] = [set() for _ in range(mu.size)]
    for offsets in ((None, 0), (-1, 1), (-2, 2)):
        idx_l: list[int] = []
        k_l: list[int] = []
        for i in np.flatnonzero(pending):
            if offsets[0] is None:
                ks = {int(k_best[i]), 0}
            else:
                ks = {int(k_best[i]) + o for o in offsets}
            for k in ks - tried[i]:
                idx_l.append(int(i))
                k_l.append(k)
                tried[i].add(k)
        if not idx_l:
            break
        idx = np.asarray(idx_l)
        s0 = (log_mu[idx] + 2j * np.pi * np.asarray(k_l)) / tau_s
        s, ok = newton_refine(a, b, tau_s, s0, max_move=BRANCH_TOL / tau_s, balanced=True)
        keep = ok
        for i, r in zip(idx[keep], s[keep], strict=True):
            out.append(complex(r))
            pending[i] = False
        if not np.any(pending):
            break
    return out


def dpf_rightmost(plant: Plant, g: float, tau_s: float, count: int = 1,
                  m: int | None = None) -> NDArray[np.complex128]:
    """Rightmost roots of ``1 - g G(s) (1 - e^{-s tau}) = 0`` (the DPF loop, eq. 3).

    Parameters
    ----------
    plant : Plant
        The stage; strictly proper unless ``g == 0``.
    g : float
        DPF gain.
    tau_s : float
        DPF delay, s (``>= 0``).
    count : int
        Number of roots (each conjugate-pair member counts).
    m : int or None
        GRKM intervals; ``None`` = :data:`hil.design.grkm.DEFAULT_M`.

    Returns
    -------
    ndarray of complex128
        Sorted by decreasing real part. ``g == 0`` or ``tau == 0`` give the
        delay-free poles (the plant's own for ``g == 0``).
    """
    A, B = dpf_dde(plant, g)
    return rightmost_roots(A, B, tau_s, count=count, m=m)
