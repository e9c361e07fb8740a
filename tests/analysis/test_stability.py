"""analysis.stability: the deviations are allantools', and match closed forms (NIST SP 1065)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from analysis.stability import deviation, phase_series
from netsim.validate import ConfigError

TAU0 = 0.5  # s


def test_the_deviations_are_allantools() -> None:
    import allantools

    x = np.random.default_rng(2).normal(0.0, 1e-6, 4000).cumsum() * 1e-3
    for kind, name in (("adev", "oadev"), ("mdev", "mdev"), ("tdev", "tdev"), ("mtie", "mtie")):
        ours = deviation(x, TAU0, kind)
        taus, devs, _, ns = getattr(allantools, name)(x, rate=1 / TAU0, data_type="phase", taus="octave")
        np.testing.assert_array_equal(ours["tau_s"], taus)
        np.testing.assert_array_equal(ours["dev"], devs)
        np.testing.assert_array_equal(ours["n"], ns)


def test_adev_of_a_frequency_step_is_the_closed_form() -> None:
    """x = Δy·(t − t_s) after the step: of the N − 2m second differences x_{i+2m} − 2x_{i+m} + x_i,
    the 2m − 1 that straddle it are Δy·τ₀ times a triangle 1, 2, …, m, …, 1, whose squares sum to
    m(2m² + 1)/3; σ²(τ) = Σ / (2τ²(N − 2m)) (to float rounding)."""
    n, step_at, dy = 2001, 1000, 3e-8
    k = np.arange(n)
    x = dy * TAU0 * np.maximum(0, k - step_at)
    out = deviation(x, TAU0, "adev", taus_s=[TAU0 * m for m in (1, 2, 4, 8, 16, 64)])
    for tau, dev in zip(out["tau_s"], out["dev"]):
        m = int(round(tau / TAU0))
        total = (dy * TAU0) ** 2 * m * (2 * m * m + 1) / 3
        assert dev == pytest.approx(math.sqrt(total / (2 * tau**2 * (n - 2 * m))), rel=1e-9), m


def test_adev_of_white_pm_is_sqrt3_sigma_over_tau_within_its_interval() -> None:
    """White PM of SD σ_x: E σ̂²(τ) = 3σ_x²/τ² (a second difference has variance 6σ_x²). The closed
    form lies inside the 99.9 % interval (alpha = 2) at each of the 8 octaves (all 8 by chance with
    probability ≥ 0.992); the SD of the estimate there is ≈ 1/√edf, so the interval is no formality."""
    sigma = 2e-9
    x = np.random.default_rng(5).normal(0.0, sigma, 20_000)
    out = deviation(x, TAU0, "adev", alpha=2, ci=0.999).head(8)
    expected = math.sqrt(3) * sigma / out["tau_s"]
    assert ((out["lo"] < expected) & (expected < out["hi"])).all(), out.assign(expected=expected)
    assert (out["hi"] / out["lo"] < 1.5).all()  # 20 000 samples: intervals within ±20 %


def test_mtie_of_a_ramp_is_its_slope_times_tau() -> None:
    a = 5e-6  # 5 ppm: x = a·t
    x = a * TAU0 * np.arange(1000)
    out = deviation(x, TAU0, "mtie", taus_s=[TAU0 * m for m in (1, 3, 10, 100)])
    np.testing.assert_allclose(out["dev"], a * out["tau_s"], rtol=1e-9)
    assert out["lo"].isna().all() and out["hi"].isna().all()


def test_a_phase_series_comes_from_the_estimates_table_and_gaps_are_refused() -> None:
    t = np.arange(6) * 10.0
    est = pd.DataFrame({"run": 0, "node": 3, "quantity": "time", "t": t[::-1], "error": (t * 1e-6)[::-1]})
    x, tau0 = phase_series(est, 0, 3)
    assert tau0 == 10.0 and list(x) == list(t * 1e-6)  # in t order
    gap = est.assign(error=est["error"].where(est["t"] != 20.0))
    with pytest.raises(ConfigError, match="no time estimate at t = 20 s"):
        phase_series(gap, 0, 3)
    with pytest.raises(ConfigError, match="not evenly spaced"):
        phase_series(est[est["t"] != 30.0], 0, 3)
    with pytest.raises(ConfigError, match="kind must be one of"):
        deviation(x, tau0, "hdev")
    with pytest.raises(ConfigError, match="NaN or inf"):
        deviation([0.0, math.nan, 1.0, 2.0], tau0)
