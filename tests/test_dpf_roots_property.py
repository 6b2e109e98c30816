"""Property test: the rightmost DPF root against an independent Chebyshev reference.

Random stages of order 1 to 8 in the project's plant format (rad/s coefficients, up to
~1e38 for order 8): resonances 200 Hz - 10 kHz with damping ratios 0.005 - 0.3, real
poles in the same band, real or complex zeros of either sign (relative degree >= 2 from
order 2 on, as a stage has), DC gain 0.3 - 1.5; ``g`` in [-1, 1.5] and ``tau`` log-uniform
in [1 us, 5 ms]. The reference is Chebyshev collocation of the generator
(:func:`hil.design.spectral.reference_roots`), with a degree ``N`` that resolves every
root that could lie right of ours (the bound of :func:`hil.design.roots.dpf_radius`,
recomputed here), capped for speed; its roots count only when their own residual
``|f(s)|`` (relative) shows them to be roots.
"""

from __future__ import annotations

import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil.design import spectral
from hil.design.dde import dpf_dde
from hil.design.plant import Plant
from hil.design.roots import dpf_root_set

TWO_PI = 2 * np.pi
#: cases per run (derandomized: the same 500 every run); HIL_PROP_N overrides for a study
EXAMPLES = int(os.environ.get("HIL_PROP_N", "500"))
#: largest collocation degree of the reference (size N + n with a rank-one delay term)
N_CAP = 120

band = st.floats(np.log(200.0), np.log(1e4)).map(lambda x: TWO_PI * float(np.exp(x)))
zeta = st.floats(np.log(0.005), np.log(0.3)).map(lambda x: float(np.exp(x)))
sign = st.sampled_from([-1.0, 1.0])
LO, HI = np.log(TWO_PI * 200.0), np.log(TWO_PI * 1e4)


def strata(i: int, k: int) -> st.SearchStrategy[float]:
    """A frequency (rad/s) in the i-th of k equal log-slices of 200 Hz - 10 kHz."""
    return st.floats(0.0, 0.9).map(lambda u: float(np.exp(LO + (HI - LO) * (i + u) / k)))


@st.composite
def stages(draw: st.DrawFn) -> Plant:
    order = draw(st.integers(1, 8))
    n_modes = draw(st.integers(0, order // 2))
    den = np.array([1.0])
    # stratified in log frequency (the i-th of k in the i-th k-th of the band): clustered
    # poles are ill-conditioned (a root of multiplicity j is known to eps^(1/j) by any
    # method) and identified stages have none
    for i in range(n_modes):
        w, z = draw(strata(i, n_modes)), draw(zeta)
        den = np.polymul(den, [1.0, 2 * z * w, w * w])
    n_real = order - 2 * n_modes
    for i in range(n_real):
        den = np.polymul(den, [1.0, draw(strata(i, n_real))])
    n_zeros = draw(st.integers(0, max(order - 2, 0)))
    num = np.array([1.0])
    while n_zeros > 0:
        w = draw(band)
        if n_zeros >= 2 and draw(st.booleans()):
            z = draw(zeta) * draw(sign)
            num = np.polymul(num, [1.0 / w**2, 2 * z / w, 1.0])
            n_zeros -= 2
        else:
            num = np.polymul(num, [draw(sign) / w, 1.0])
            n_zeros -= 1
    k = draw(st.floats(0.3, 1.5))
    return Plant.from_coeffs(num * k * den[-1] / num[-1], den, name="random-stage")


def radius(plant: Plant, g: float, tau: float, sigma: float) -> float:
    """|s| beyond which no root with Re s >= sigma exists (|g G| >= 1 / (1 + e^{-sigma tau}))."""
    c = 1.0 / (1.0 + np.exp(min(-sigma * tau, 700.0)))
    p = np.abs(np.roots(plant.den))
    r = float(p.max()) * 1.001 + 1.0
    for _ in range(400):
        if abs(g) * np.polyval(np.abs(plant.num), r) / np.prod(r - p) < c:
            return r
        r *= 1.1
    return float("inf")


def residual(plant: Plant, g: float, tau: float, s: np.ndarray) -> np.ndarray:
    """|den - g num (1 - e^{-s tau})| relative to the size of its terms."""
    d = np.polyval(plant.den, s)
    f = g * np.polyval(plant.num, s) * (1.0 - np.exp(-s * tau))
    size = np.polyval(np.abs(plant.den), np.abs(s)) + abs(g) * np.polyval(
        np.abs(plant.num), np.abs(s)) * (1.0 + np.abs(np.exp(-s * tau)))
    out: np.ndarray = np.abs(d - f) / size
    return out


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(plant=stages(), g=st.floats(-1.0, 1.5),
       log_tau=st.floats(np.log(1e-6), np.log(5e-3)))
def test_rightmost_root_never_left_of_the_reference(plant: Plant, g: float,
                                                     log_tau: float) -> None:
    tau = float(np.exp(log_tau))
    got = dpf_root_set(plant, g, tau, count=2)
    r0 = complex(got.roots[0])
    # ours: a true root (by the scalar equation), or flagged as GRKM's unrefined value
    if got.refined[0]:
        assert residual(plant, g, tau, np.array([r0]))[0] < 1e-11
    A, B = dpf_dde(plant, g)
    need = 2.2 * tau * radius(plant, g, tau, r0.real - 1.0 / tau) + 16
    N = int(min(N_CAP, max(24.0, need)))
    w0 = float(np.exp(np.mean(np.log(np.abs(np.roots(plant.den))))))
    ref = spectral.reference_roots(A, B, tau, count=4, N=N, scale=w0)
    ref_res = residual(plant, g, tau, ref)
    keep = ref_res < 1e-7                  # the reference's own roots, checked
    ref, ref_res = ref[keep], ref_res[keep]
    if ref.size:
        # a double root (two real roots meeting) is only known to ~ sqrt(residual)
        slack = abs(ref[0]) * (1e-7 + 10 * np.sqrt(ref_res[0])) + 1e-9 / tau
        assert r0.real >= ref[0].real - slack, (r0, ref[0], N, need)
    # the first root of count 2 is the count-1 answer (checked where a solve is cheap, to
    # keep the run short; tests/test_dpf_roots.py checks it over the grid)
    if got.m <= 64:
        one = dpf_root_set(plant, g, tau, count=1)
        np.testing.assert_allclose(one.roots[0], r0, rtol=1e-12, atol=0.0)
