"""The DPF's fractional delay y(t - tau) as the bench implements it.

The delay tau is rarely a whole number of samples (the paper's 2.1721e-4 s is
4.344 samples at 20 kHz). The bench reads y(t - tau) by Lagrange
interpolation of order ``order`` between stored samples; the default order 1
is linear interpolation between y[k - N] and y[k - N - 1]. The controller
(:mod:`hil.loop.controllers`) and the design module's discrete prediction both use
:func:`delay_taps`, so the prediction is of the loop exactly as it runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hil.errors import DesignError

#: longest delay line, in samples: the discrete prediction's state grows with it (at 1000
#: samples `hil design check` takes about 15 s, at 500 about 2 s)
MAX_DELAY_SAMPLES = 512


@dataclass(frozen=True)
class DelayTaps:
    """FIR taps that read y(k - delay) from stored samples.

    ``value = sum(taps[i] * y[k - first - i])``; ``first`` >= 0.
    """

    first: int
    taps: NDArray[np.float64]

    @property
    def length(self) -> int:
        """Samples of history needed, y[k] back to y[k - first - len(taps) + 1]."""
        return self.first + int(self.taps.size)

    def as_fir(self) -> NDArray[np.float64]:
        """Coefficients on y[k], y[k-1], ..., as a dense FIR (for z-domain predictions)."""
        out = np.zeros(self.length)
        out[self.first:] = self.taps
        return out


def delay_taps(tau_s: float, ts_s: float, order: int = 1) -> DelayTaps:
    """Lagrange fractional-delay taps for a delay of ``tau_s`` at sample period ``ts_s``.

    Parameters
    ----------
    tau_s : float
        Delay, s, >= 0.
    ts_s : float
        Sample period, s, > 0.
    order : int
        Lagrange interpolation order (1 = linear, 3 = cubic).

    Returns
    -------
    DelayTaps
        Exact (a single unit tap) when ``tau_s`` is a whole number of samples.
    """
    if not (ts_s > 0 and math.isfinite(ts_s)):
        raise DesignError(f"sample period must be > 0, got {ts_s!r}")
    if not (tau_s >= 0 and math.isfinite(tau_s)):
        raise DesignError(f"delay tau_s must be >= 0, got {tau_s!r}")
    if order < 1:
        raise DesignError(f"interpolation order must be >= 1, got {order}")
    d = tau_s / ts_s
    if d > MAX_DELAY_SAMPLES:
        raise DesignError(f"dpf.tau_s = {tau_s:g} s is {d:.0f} samples of ts_s = {ts_s:g} s: "
                          f"expected a delay of at most {MAX_DELAY_SAMPLES} samples (a shorter "
                          "tau_s or a longer ts_s)")
    n_int = round(d)
    if abs(d - n_int) < 1e-9:
        return DelayTaps(first=int(n_int), taps=np.ones(1))
    # centre the interpolation stencil on the delay, keep it causal
    first = max(0, math.floor(d) - (order - 1) // 2)
    nodes = first + np.arange(order + 1, dtype=float)
    taps = np.ones(order + 1)
    for i in range(order + 1):
        for j in range(order + 1):
            if j != i:
                taps[i] *= (d - nodes[j]) / (nodes[i] - nodes[j])
    return DelayTaps(first=first, taps=taps)
