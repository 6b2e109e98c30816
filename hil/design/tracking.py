"""Triangle tracking of the sampled loop: the paper's e_m (eqs. 26-28) from the model.

A triangle of frequency ``f`` sampled at the bench's ``Ts`` with ``P = 1 / (f Ts)``
samples per period (an integer on the paper's bench: 200 at 100 Hz, 80 at 250 Hz) is
periodic, so the steady-state output of the linear sampled loop is exact in the DFT
basis of one period: ``Y[k] = T(e^{j 2 pi k / P}) R[k]`` with ``T`` the closed loop
r -> y of :func:`hil.design.predict_dt.discrete_model` (the model ``hil design check``
uses: ZOH plant, computation and link delay, the DPF's fractional-delay taps, Tustin
PI). ``e_m`` is then eq. (27) after the best shift ``k*`` in ``[0, P]`` (eq. 28):
``max |y - r(t - k* Ts)| / (max r - min r)``, every shift evaluated.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hil.design.locus import FreqModel
from hil.errors import DesignError

__all__ = ["triangle", "triangle_em", "triangle_response"]


def triangle(period_samples: int) -> NDArray[np.float64]:
    """One period of a unit triangle (0 -> 1 -> 0), sampled at ``k / P``.

    Parameters
    ----------
    period_samples : int
        ``P = T / Ts`` (>= 4).

    Returns
    -------
    ndarray, shape (P,)
    """
    p = int(period_samples)
    if p < 4:
        raise DesignError(f"triangle: a period of {p} samples is too short (expected >= 4)")
    x = np.arange(p) / p
    out: NDArray[np.float64] = 1.0 - np.abs(2.0 * x - 1.0)
    return out


def _period(f_hz: float, ts_s: float) -> int:
    p = 1.0 / (f_hz * ts_s)
    n = round(p)
    if n < 4 or abs(p - n) > 1e-6 * p:
        raise DesignError(f"triangle at {f_hz:g} Hz: expected a whole number of samples per "
                          f"period at Ts = {ts_s:g} s, got {p:.6g}")
    return n


def triangle_response(model: FreqModel, kp: float, ki: float, f_hz: float) -> tuple[
    NDArray[np.float64], NDArray[np.float64]
]:
    """Steady-state (r, y) over one period of the triangle at ``f_hz``.

    Parameters
    ----------
    model : FreqModel
        A discrete model (``model.ts_s`` set), e.g. from
        :func:`hil.design.predict_dt.discrete_model`.
    kp, ki : float
        PI gains (``ki`` in 1/s).
    f_hz : float
        Triangle frequency, Hz; ``1 / (f Ts)`` must be a whole number.

    Returns
    -------
    r, y : ndarray, shape (P,)
    """
    if model.ts_s is None:
        raise DesignError("triangle_response: expected a discrete model (ts_s set)")
    p = _period(f_hz, model.ts_s)
    r = triangle(p)
    spec = np.fft.rfft(r)
    k = np.arange(spec.size)
    w = 2 * np.pi * k[1:] / (p * model.ts_s)
    t = np.empty(spec.size, dtype=np.complex128)
    t[1:] = model.closed(kp, ki, w)
    # DC: T(1) = 1 with integral action, else the lowest grid frequency's value
    t[0] = 1.0 if ki != 0 else complex(model.closed(kp, ki, [float(model.w_grid[0])])[0])
    y = np.fft.irfft(spec * t, n=p)
    return r, np.asarray(y, dtype=np.float64)


def triangle_em(model: FreqModel, kp: float, ki: float, f_hz: float) -> float:
    """e_m (eq. 27, %) of the triangle at ``f_hz`` after the best shift (eq. 28).

    Parameters
    ----------
    model : FreqModel
        A discrete model (see :func:`triangle_response`).
    kp, ki : float
        PI gains (``ki`` in 1/s).
    f_hz : float
        Triangle frequency, Hz.

    Returns
    -------
    float
        ``100 min_k max_t |y(t) - r(t - k Ts)| / (max r - min r)``, k in ``[0, P]``.
    """
    r, y = triangle_response(model, kp, ki, f_hz)
    p = r.size
    idx = (np.arange(p)[None, :] - np.arange(p + 1)[:, None]) % p    # r(t - k Ts)
    err = np.abs(y[None, :] - r[idx]).max(axis=1)
    return float(100.0 * err.min() / (r.max() - r.min()))
