"""Controllers against independent references (scipy lfilter, exact interpolation)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from hil.design.designfile import Design
from hil.design.fracdelay import delay_taps
from hil.design.plant import load_plant
from hil.errors import ConfigError
from hil.loop.controllers import DPF, PIDPF, OpenLoop, make_controller

TS = 5e-5


def test_pi_matches_tustin_transfer_function() -> None:
    kp, ki = 0.3, 2800.0
    rng = np.random.default_rng(3)
    e = rng.normal(size=5000)
    h = ki * TS / 2
    ref = lfilter([kp + h, h - kp], [1.0, -1.0], e)     # C(z) = kp + ki Ts/2 (z+1)/(z-1)
    pi = PIDPF(kp, ki, TS, -1e9, 1e9)
    got = np.array([pi.step(float(x), 0.0)[0] for x in e])
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-9)


def test_dpf_on_a_ramp_is_exact() -> None:
    tau = 2.1721e-4
    d = DPF(0.3292, delay_taps(tau, TS, 1))
    k = np.arange(200)
    y = 0.01 * k
    u = np.array([d.step(float(v)) for v in y])
    # after the history fills, y(k - tau/Ts) of a ramp is exact: u = g * slope * tau/Ts
    np.testing.assert_allclose(u[10:], 0.3292 * 0.01 * tau / TS, rtol=1e-12)


@pytest.mark.parametrize("order", [1, 3])
def test_dpf_on_a_sine_matches_interpolation(order: int) -> None:
    tau, g = 2.1721e-4, 0.5
    t = np.arange(400) * TS
    y = np.sin(2 * np.pi * 300 * t)
    d = DPF(g, delay_taps(tau, TS, order))
    u = np.array([d.step(float(v)) for v in y])
    kk = np.arange(20, 400)
    if order == 1:   # linear interpolation of the stored samples, computed by numpy
        yd = np.interp(t[kk] - tau, t, y)
    else:            # cubic Lagrange is exact for a cubic: use one through 4 nodes
        yd = np.empty(kk.size)
        for n, k in enumerate(kk):
            idx = np.arange(k - 6, k - 2)
            c = np.polyfit(t[idx], y[idx], 3)
            yd[n] = np.polyval(c, t[k] - tau)
    np.testing.assert_allclose(u[kk], g * (y[kk] - yd), atol=1e-9)


def test_pi_plus_dpf_is_the_sum() -> None:
    taps = delay_taps(2.1721e-4, TS, 1)
    both = PIDPF(0.3, 2800.0, TS, -1e9, 1e9, dpf=DPF(0.33, taps))
    pi, d = PIDPF(0.3, 2800.0, TS, -1e9, 1e9), DPF(0.33, taps)
    rng = np.random.default_rng(1)
    for r, y in rng.normal(size=(500, 2)):
        a = both.step(float(r), float(y))
        b, c = pi.step(float(r), float(y))[0], d.step(float(y))
        assert a[0] == pytest.approx(b, abs=1e-12) and a[1] == pytest.approx(c, abs=1e-12)
        assert a[2] == pytest.approx(b + c, abs=1e-12)


def test_conditional_integration_holds_the_integrator() -> None:
    pi = PIDPF(0.3, 2800.0, TS, 0.0, 10.0)
    for _ in range(1000):                 # e = 100 V forever: command far above 10 V
        u_pi, _, u, held = pi.step(100.0, 0.0)
        assert held
    assert u_pi == pytest.approx(0.3 * 100.0)   # integral never grew
    # e reverses: integrating resumes at once (no wind-up to unwind)
    u_pi, _, u, held = pi.step(1.0, 0.0)
    assert not held and u == pytest.approx(0.3 + 2800 * TS / 2 * (1.0 + 100.0))


def test_open_loop_is_inverse_dc_gain() -> None:
    ol = OpenLoop(0.736)
    assert ol.step(0.736, 5.0)[2] == pytest.approx(1.0)


def test_make_controller_from_design() -> None:
    plant = load_plant("designs/stage-paper.yaml")
    d = Design(plant, {"dpf": {"tau_s": 2.1721e-4, "g": 0.3292}, "pi": {"kp": 0.3, "ki": 2800}})
    _, spec = make_controller("pi+dpf", d, TS, 0.0, 10.0)
    assert spec.dpf_first == 4 and spec.dpf_taps[1] == pytest.approx(0.3442, abs=1e-4)
    _, spec2 = make_controller("pi", d, TS, 0.0, 10.0)
    assert spec2.g == 0.0
    no_dpf = Design(plant, {"pi": {"kp": 0.3, "ki": 1500}})
    with pytest.raises(ConfigError, match="needs a DPF"):
        make_controller("pi+dpf", no_dpf, TS, 0.0, 10.0)
    with pytest.raises(ConfigError, match="expected one of"):
        make_controller("pid", d, TS, 0.0, 10.0)
    ol, _ = make_controller("open-loop", d, TS, 0.0, 10.0)
    assert ol.step(0.736, 0.0)[2] == pytest.approx(1.0, rel=1e-3)
