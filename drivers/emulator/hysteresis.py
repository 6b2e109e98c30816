"""Rate-independent hysteresis at the stage's input, stepped once per DAC update.

The paper treats the piezo's hysteresis as an input disturbance ``d``: the
linear plant G(s) sees ``v = u + d``. Here ``d = -h`` with ``h`` the state of
a Bouc-Wen model (first-order, exponent 1)::

    dh = alpha du - beta |du| h - gamma du |h|

or the output of a Prandtl-Ishlinskii sum of play operators. Both are
rate-independent, and the DAC holds ``u`` constant between SYNCs, so ``h``
only moves at the SYNC instants, by the jump of ``u``: the plant input stays
piecewise constant and the ZOH discretisation of the plant remains exact.

Along one jump of ``u`` (direction ``s = sign(du)``, ``t = |u - u0|``) and
while ``h`` keeps its sign ``sigma`` the Bouc-Wen law is linear in ``h``::

    dh/dt = s alpha - (beta + gamma s sigma) h

so :class:`BoucWen` integrates each jump in closed form (one ``exp``, and a
``log`` where ``h`` crosses zero). ``substeps >= 1`` integrates the jump by
that many classical Runge-Kutta steps instead (a check on the closed form).

``gain`` scales the plant input. With ``beta = gamma`` the Bouc-Wen slope
``dh/du`` right after any reversal is ``alpha``, so ``gain = 1 / (1 - alpha)``
makes small signals about any operating point see exactly the identified G(s)
(the paper identified G with a 100 mV excitation, the small-signal stage);
for Prandtl-Ishlinskii the slope after a reversal is ``w0`` plus the weights
of zero-threshold plays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class BoucWenParams:
    """Bouc-Wen parameters (exponent 1).

    alpha is dimensionless; beta and gamma are in 1/V. Bounded loops need
    ``beta > 0`` and ``|gamma| <= beta``; ``h`` then saturates at
    ``alpha / (beta + gamma)`` volts.
    """

    alpha: float
    beta: float
    gamma: float


class BoucWen:
    """Bouc-Wen hysteresis state ``h`` (volts), advanced per input jump."""

    def __init__(self, params: BoucWenParams, substeps: int = 0, gain: float = 1.0) -> None:
        self.params = params
        self.substeps = substeps
        self.gain = gain
        self.h = 0.0
        self._u = 0.0

    def reset(self) -> None:
        """Back to the virgin state: ``h = 0`` at input 0 V."""
        self.h = 0.0
        self._u = 0.0

    def apply(self, u: float) -> float:
        """Move the input to ``u`` (volts); return the plant input ``v = gain (u - h)``."""
        du = u - self._u
        if du != 0.0:
            self._u = u
            if self.substeps > 0:
                self.h = self._rk4(self.h, du)
            else:
                self.h = self._exact(self.h, du)
        return self.gain * (u - self.h)

    # ------------------------------------------------------------ closed form
    def _exact(self, h: float, du: float) -> float:
        p = self.params
        s = 1.0 if du > 0.0 else -1.0
        t = du * s
        sa = s * p.alpha
        if h * s < 0.0:
            # moving h towards zero: k = beta - gamma >= 0
            k = p.beta - p.gamma
            if k > 1e-15:
                hinf = sa / k
                # time to reach zero: h(t0) = 0
                t0 = math.log(1.0 - h / hinf) / k
                if t0 >= t:
                    return hinf + (h - hinf) * math.exp(-k * t)
            else:
                t0 = -h / sa if sa != 0.0 else math.inf
                if t0 >= t:
                    return h + sa * t
            t -= t0
            h = 0.0
        # h on the side of s (or zero): k = beta + gamma > 0
        k = p.beta + p.gamma
        hinf = sa / k
        return hinf + (h - hinf) * math.exp(-k * t)

    # ------------------------------------------------------------ reference
    def _rate(self, h: float, s: float) -> float:
        p = self.params
        return s * p.alpha - p.beta * h - p.gamma * s * abs(h)

    def _rk4(self, h: float, du: float) -> float:
        s = 1.0 if du > 0.0 else -1.0
        dt = abs(du) / self.substeps
        for _ in range(self.substeps):
            k1 = self._rate(h, s)
            k2 = self._rate(h + 0.5 * dt * k1, s)
            k3 = self._rate(h + 0.5 * dt * k2, s)
            k4 = self._rate(h + dt * k3, s)
            h += dt * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        return h


class PrandtlIshlinskii:
    """Prandtl-Ishlinskii hysteresis: the plant input is
    ``v = gain (w0 u + sum_i w_i F_{r_i}[u])`` (play operators, thresholds ``r_i >= 0`` V);
    ``h = u - v / gain``.
    """

    def __init__(self, w0: float, thresholds: list[float], weights: list[float],
                 gain: float = 1.0) -> None:
        self.gain = gain
        self.w0 = w0
        self.thresholds = list(thresholds)
        self.weights = list(weights)
        self._plays = [0.0] * len(self.thresholds)
        self._u = 0.0
        self.h = 0.0

    def reset(self) -> None:
        """Every play operator back to zero, input at zero."""
        self._plays = [0.0] * len(self.thresholds)
        self._u = 0.0
        self.h = 0.0

    def apply(self, u: float) -> float:
        """Move the input to ``u`` (volts); return the plant input ``v``."""
        if u == self._u:
            return self.gain * (u - self.h)
        self._u = u
        out = self.w0 * u
        plays = self._plays
        for i, r in enumerate(self.thresholds):
            z = plays[i]
            if u - r > z:
                z = u - r
            elif u + r < z:
                z = u + r
            plays[i] = z
            out += self.weights[i] * z
        self.h = u - out
        return self.gain * out
