"""Table II's definitions on signals with a known answer (hil.review.signals)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.review.signals import aligned_hysteresis, hysteresis_width


def _loop(p: int, periods: int, lag: int, w: float, pp: float = 10.0):
    """Triangle x of period p (even); y = x(t - lag) +- (w/2) q(x(t - lag)), + on the
    rising branch, with the bump q(x) = 4 x (pp - x) / pp^2: the branches meet at the
    tips (H = pp) and are w apart at mid-travel, so h/H = 100 w / pp exactly, and no shift
    of x but ``lag`` lines the tips up."""
    k = np.arange(periods * p)
    ph = (k % p) / p
    x = pp * np.where(ph < 0.5, 2 * ph, 2 - 2 * ph)
    xd = np.roll(x, lag)
    rising = np.roll(ph < 0.5, lag)
    q = 4 * xd * (pp - xd) / pp**2
    y = xd + np.where(rising, w / 2, -w / 2) * q
    return x, y


@settings(max_examples=20, deadline=None)
@given(p=st.integers(20, 120), lag=st.integers(0, 30), w=st.floats(0.05, 3.0))
def test_aligned_shift_recovers_lag_and_width(p: int, lag: int, w: float) -> None:
    p *= 2
    lag = lag % (p // 4)
    x, y = _loop(p, 3, lag, w)
    hy, k = aligned_hysteresis(x, y, p)
    assert k == lag
    assert hy.H == pytest.approx(10.0, rel=1e-12)
    assert hy.width_pct == pytest.approx(10 * w, rel=2e-3)
    # eq. (28)'s question differs: a shift of one sample off the tips reads another width
    if lag > 0:
        assert hysteresis_width(np.roll(x, lag - 1), y).width_pct != pytest.approx(
            hy.width_pct, rel=1e-3)


def test_width_against_the_command_is_the_loop_itself() -> None:
    # open loop: y = u - h with a rate-independent rectangle loop: x = u gives w / H
    x, y = _loop(200, 2, 0, 1.0)
    assert hysteresis_width(x, y).width_pct == pytest.approx(10.0, rel=2e-3)
    # a lag alone (no hysteresis) reads as width with x = u, none once aligned
    x, y = _loop(200, 2, 10, 0.0)
    assert hysteresis_width(x, y).width_pct > 15
    assert aligned_hysteresis(x, y, 200)[0].width_pct == pytest.approx(0.0, abs=1e-9)
