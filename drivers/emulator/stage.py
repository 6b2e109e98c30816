"""The emulated stage's physics, clocked by SYNC: DAC, amplifier, hysteresis, plant, noise, ADC.

One call of :meth:`StageModel.sample_and_apply` is one SYNC::

    y_k  = C x_k (+ D v_{k-1})          sampled NOW, + noise, -> ADC code
    u_k  = DAC(code) -> amplifier (limits, slew) -> v_k = c (u_k - h(u_k))  (hysteresis)
    x_{k+1} = Phi x_k + Gamma v_k       v_k held for one Ts (ZOH)

``Phi = e^{A Ts}`` and ``Gamma = int_0^Ts e^{A t} dt B`` come once from
:func:`scipy.linalg.expm` of the augmented matrix of a balanced realisation:
the plant is integrated exactly, and the hysteresis is rate-independent, so it
moves only at the SYNC instants and needs no sub-steps in time. The update is
straight-line float arithmetic generated from the coefficients once (no numpy
per step); the noise comes from a seeded numpy generator in blocks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import IntFlag

import numpy as np
import scipy.linalg as la
import scipy.signal as sig

from drivers.emulator.config import EmulatorConfig, PlantModel
from drivers.emulator.hysteresis import BoucWen, BoucWenParams, PrandtlIshlinskii
from drivers.errors import DriverConfigError

#: normals drawn at a time: 256 take ~6 us (16384 took ~0.35-0.7 ms, a stall of 7-14 steps
#: at 20 kHz in real time); numpy's Generator gives the same stream whatever the block size
_NOISE_BLOCK = 1 << 8


class StageStatus(IntFlag):
    """Status bits of the last SYNC (the sample returned and the command applied)."""

    OK = 0
    DAC_CLIPPED = 1        #: the command code was outside the DAC's codes
    ADC_CLIPPED = 2        #: the sensor voltage was outside the ADC's range
    AMP_SATURATED = 4      #: the amplifier clipped the command to its limits
    AMP_SLEW_LIMITED = 8   #: the amplifier's slew rate limited the step
    SENSOR_FROZEN = 16     #: fault knob: the sensor repeats a frozen sample


def zoh_matrices(
    plant: PlantModel, ts_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Exact ZOH discretisation ``(Phi, Gamma, C, D)`` of a balanced realisation of G.

    Parameters
    ----------
    plant : PlantModel
        The continuous plant.
    ts_s : float
        Sample period, s.

    Returns
    -------
    Phi : ndarray, shape (n, n)
    Gamma : ndarray, shape (n,)
    C : ndarray, shape (n,)
    D : float
    """
    a, b, c, d = sig.tf2ss(np.trim_zeros(plant.num, "f"), plant.den)
    ab, t = la.matrix_balance(a, permute=False)   # t is diagonal (powers of 2)
    scale = np.diag(t)
    bb = b / scale[:, None]
    cb = c * scale[None, :]
    n = ab.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = ab * ts_s
    m[:n, n:] = bb * ts_s
    e = la.expm(m)
    return e[:n, :n].copy(), e[:n, n].copy(), cb[0].copy(), float(d[0, 0])


def _advance_function(
    phi: np.ndarray, gamma: np.ndarray, c: np.ndarray, d: float
) -> Callable[[list[float], float], float]:
    """Straight-line code for ``x <- Phi x + Gamma v``; returns ``C x_new + D v``.

    The coefficients are written as exact float literals (``repr`` round-trips).
    """
    n = phi.shape[0]
    xs = [f"x{i}" for i in range(n)]
    lines = ["def advance(x, v):"]
    lines.append(f"    {', '.join(xs)}, = x")
    for i in range(n):
        terms = [f"{float(phi[i, j])!r} * x{j}" for j in range(n)]
        terms.append(f"{float(gamma[i])!r} * v")
        lines.append(f"    n{i} = " + " + ".join(terms))
    for i in range(n):
        lines.append(f"    x[{i}] = n{i}")
    out = [f"{float(c[j])!r} * n{j}" for j in range(n)]
    if d != 0.0:
        out.append(f"{d!r} * v")
    lines.append("    return " + " + ".join(out))
    namespace: dict[str, object] = {}
    exec(compile("\n".join(lines), "<stage-advance>", "exec"), namespace)  # generated code
    fn = namespace["advance"]
    assert callable(fn)
    return fn


class StageModel:
    """The emulated stage, stepped once per SYNC.

    Parameters
    ----------
    cfg : EmulatorConfig
        Plant and effects (see :mod:`drivers.emulator.config`).
    ts_s : float
        Sample period (the bench's Ts), s: the DAC holds each command this long.

    Notes
    -----
    Deterministic: the same config, seed and command sequence give the same
    samples. :meth:`reset` returns to the initial state (zero state, DAC at
    0 V, virgin hysteresis, noise generator re-seeded, cycle count 0).
    """

    def __init__(self, cfg: EmulatorConfig, ts_s: float) -> None:
        if not (ts_s > 0.0 and math.isfinite(ts_s)):
            raise DriverConfigError(
                f"{cfg.source}: ts_s: expected a finite period > 0, got {ts_s!r}")
        self.cfg = cfg
        self.ts_s = float(ts_s)
        phi, gamma, c, d = zoh_matrices(cfg.plant, self.ts_s)
        self.phi, self.gamma, self.c, self.d = phi, gamma, c, d
        self._advance = _advance_function(phi, gamma, c, d)
        self._n = phi.shape[0]
        # converters
        dac, adc = cfg.dac, cfg.adc
        self._dac_full = dac.full_code
        self._dac_min = dac.min_v
        self._dac_lsb = dac.lsb_v
        self._dac_on = dac.enabled
        self._adc_full = adc.full_code
        self._adc_min = adc.min_v
        self._adc_per_v = 1.0 / adc.lsb_v
        self._adc_lsb = adc.lsb_v
        self._adc_max = adc.max_v
        self._adc_on = adc.enabled
        # amplifier
        amp = cfg.amplifier
        self._amp_on = amp.enabled
        self._amp_min = amp.min_v
        self._amp_max = amp.max_v
        self._slew_step = amp.slew_v_per_s * self.ts_s
        # hysteresis
        hc = cfg.hysteresis
        self._hyst: BoucWen | PrandtlIshlinskii | None = None
        if hc.enabled:
            p = hc.parameters
            if hc.model == "bouc-wen":
                self._hyst = BoucWen(
                    BoucWenParams(float(p["alpha"]), float(p["beta"]), float(p["gamma"])),
                    substeps=hc.substeps, gain=hc.gain,
                )
            else:
                self._hyst = PrandtlIshlinskii(
                    float(p["w0"]), list(p["thresholds"]), list(p["weights"]), gain=hc.gain)
        # noise
        self._noise_rms = cfg.noise.rms_v if cfg.noise.enabled else 0.0
        # faults handled here: sensor freeze
        f = cfg.faults
        self._freeze_at = (f.freeze_sensor_at_cycle
                           if f.enabled and f.freeze_sensor_at_cycle is not None else -1)
        self.reset()

    # ------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to the initial state: x = 0, DAC and amplifier at 0 V, virgin hysteresis."""
        self._x = [0.0] * self._n
        self._y = 0.0               # noise-free sensor volts at the current state
        self._u = 0.0               # amplifier output (input-referred volts) being held
        self._v = 0.0               # plant input being held
        self._status = 0
        self._cycle = 0
        self._frozen_code = 0
        self._frozen_v = 0.0
        if self._hyst is not None:
            self._hyst.reset()
        self._rng = np.random.Generator(np.random.PCG64(self.cfg.seed))
        self._noise: list[float] = []
        self._noise_i = 0

    @property
    def status(self) -> int:
        """:class:`StageStatus` bits of the last SYNC."""
        return self._status

    @property
    def cycle(self) -> int:
        """Number of SYNCs since construction or :meth:`reset`."""
        return self._cycle

    @property
    def output_v(self) -> float:
        """Noise-free sensor volts of the current state (what the next SYNC samples)."""
        return self._y

    @property
    def position_um(self) -> float:
        """Noise-free stage position, um."""
        return self._y / self.cfg.plant.sensor_v_per_um

    @property
    def input_v(self) -> float:
        """Amplifier output (input-referred volts) held now."""
        return self._u

    @property
    def plant_input_v(self) -> float:
        """What the linear plant sees now: ``c (u - h)`` (amplifier output, hysteresis)."""
        return self._v

    def dac_volts(self, code: int) -> float:
        """DAC code -> volts (no clipping)."""
        return self._dac_min + code * self._dac_lsb

    def adc_code(self, volts: float) -> int:
        """Sensor volts -> ADC code, rounded and clipped."""
        q = (volts - self._adc_min) * self._adc_per_v
        if q <= 0.0:
            return 0
        if q >= self._adc_full:
            return self._adc_full
        return int(q + 0.5)

    # ------------------------------------------------------------ hot path
    def _noise_sample(self) -> float:
        i = self._noise_i
        buf = self._noise
        if i >= len(buf):
            buf = self._noise = self._rng.standard_normal(_NOISE_BLOCK).tolist()
            i = 0
        self._noise_i = i + 1
        return buf[i]

    def _apply(self, u: float, st: int) -> int:
        """Hold command ``u`` (DAC volts) for one Ts: amplifier, hysteresis, plant."""
        if self._amp_on:
            if u > self._amp_max:
                u = self._amp_max
                st |= StageStatus.AMP_SATURATED
            elif u < self._amp_min:
                u = self._amp_min
                st |= StageStatus.AMP_SATURATED
            du = u - self._u
            lim = self._slew_step
            if du > lim:
                u = self._u + lim
                st |= StageStatus.AMP_SLEW_LIMITED
            elif du < -lim:
                u = self._u - lim
                st |= StageStatus.AMP_SLEW_LIMITED
        self._u = u
        v = u if self._hyst is None else self._hyst.apply(u)
        self._v = v
        self._y = self._advance(self._x, v)
        return st

    def sample_and_apply(self, dac_code: int) -> int:
        """One SYNC: return the ADC code of the state now, then hold ``dac_code`` for Ts.

        A code outside ``[0, 2**bits - 1]`` is clipped (``DAC_CLIPPED``) when the
        DAC effect is on; with it off the code maps linearly to volts unclipped.
        """
        st = 0
        # sample now
        y = self._y
        if self._noise_rms != 0.0:
            y += self._noise_rms * self._noise_sample()
        q = (y - self._adc_min) * self._adc_per_v
        if q <= 0.0:
            code = 0
            if q < -0.5:
                st |= StageStatus.ADC_CLIPPED
        elif q >= self._adc_full:
            code = self._adc_full
            if q > self._adc_full + 0.5:
                st |= StageStatus.ADC_CLIPPED
        else:
            code = int(q + 0.5)
        if self._cycle >= self._freeze_at >= 0:
            if self._cycle == self._freeze_at:
                self._frozen_code = code
            code = self._frozen_code
            st |= StageStatus.SENSOR_FROZEN
        # apply the command
        if self._dac_on:
            if dac_code < 0:
                dac_code = 0
                st |= StageStatus.DAC_CLIPPED
            elif dac_code > self._dac_full:
                dac_code = self._dac_full
                st |= StageStatus.DAC_CLIPPED
        self._status = self._apply(self._dac_min + dac_code * self._dac_lsb, st)
        self._cycle += 1
        return code

    def sample_and_apply_volts(self, dac_v: float) -> float:
        """One SYNC in volts: return the sensor volts now, then hold ``dac_v`` for Ts.

        With the DAC effect on, ``dac_v`` is rounded to the DAC's code grid and
        clipped to its range; with the ADC effect on, the returned volts are the
        ADC code's volts (quantised, clipped). With both off (and the other
        effects off) this is the exact ZOH-discretised linear plant.
        """
        st = 0
        y = self._y
        if self._noise_rms != 0.0:
            y += self._noise_rms * self._noise_sample()
        if self._adc_on:
            q = (y - self._adc_min) * self._adc_per_v
            if q < -0.5 or q > self._adc_full + 0.5:
                st |= StageStatus.ADC_CLIPPED
            y = self._adc_min + self.adc_code(y) * self._adc_lsb
        if self._cycle >= self._freeze_at >= 0:
            if self._cycle == self._freeze_at:
                self._frozen_v = y
            y = self._frozen_v
            st |= StageStatus.SENSOR_FROZEN
        u = dac_v
        if self._dac_on:
            q = (u - self._dac_min) / self._dac_lsb
            if q < -0.5 or q > self._dac_full + 0.5:
                st |= StageStatus.DAC_CLIPPED
            code = min(max(math.floor(q + 0.5), 0), self._dac_full)
            u = self._dac_min + code * self._dac_lsb
        self._status = self._apply(u, st)
        self._cycle += 1
        return y
