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


@settings(max_examples=8, deadline=None)
@given(p=st.integers(100, 200), j=st.integers(1, 2), extra=st.integers(0, 20))
def test_aligned_shift_known_answer(p: int, j: int, extra: int) -> None:
    """Branches w apart at mid-travel, meeting at the tips, lagging by ``lag``: a shift of
    d samples moves them 2 s d together (s = the triangle's slope per sample), so the best
    shift is lag - w / (4 s) and the aligned width is w / 2 (100 w / (2 pp) %)."""
    p *= 2
    s = 2 * 10.0 / p                 # slope per sample of a 10 p-p triangle
    w = 4 * s * j                    # so that w / (4 s) = j whole samples
    lag = min(j + extra, p // 4)
    x, y = _loop(p, 3, lag, w)
    hy, k = aligned_hysteresis(x, y, p)
    assert k == lag - j
    assert hy.H == pytest.approx(10.0, rel=1e-12)
    assert hy.width_pct == pytest.approx(100 * (w / 2) / 10.0, rel=1e-2)   # bins, corners
    # eq. (28)'s shift would stop at the lag itself: the full width w
    assert hysteresis_width(np.roll(x, lag), y).width_pct == pytest.approx(10 * w, rel=1e-2)


def test_width_against_the_command_is_the_loop_itself() -> None:
    # open loop: y = u - h with a rate-independent rectangle loop: x = u gives w / H
    x, y = _loop(200, 2, 0, 1.0)
    assert hysteresis_width(x, y).width_pct == pytest.approx(10.0, rel=2e-3)
    # a lag alone (no hysteresis) reads as width with x = u, none once aligned
    x, y = _loop(200, 2, 10, 0.0)
    assert hysteresis_width(x, y).width_pct > 15
    hy, k = aligned_hysteresis(x, y, 200)
    assert k == 10 and hy.width_pct == pytest.approx(0.0, abs=1e-9)
