"""The pairwise least-squares estimator, without SimPy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocols.pairwise import estimate_pairwise


def exchange(alpha_u, beta_u, alpha_v, beta_v, t_start, m, spacing, delay, jitter=0.0, gen=None):
    """Timestamps of m two-way rounds; one-way delays delay + N(0, jitter²) (global seconds)."""
    t_send = t_start + spacing * np.arange(m)
    noise = (gen.standard_normal((2, m)) * jitter) if jitter else np.zeros((2, m))
    t_arrive = t_send + delay + noise[0]
    t_back = t_arrive + 1e-4
    t_home = t_back + delay + noise[1]
    u = lambda t: alpha_u * t + beta_u
    v = lambda t: alpha_v * t + beta_v
    return u(t_send), v(t_arrive), v(t_back), u(t_home)


def test_constant_symmetric_delay_is_exact() -> None:
    au, bu, av, bv = 1 + 40e-6, 0.25, 1 - 25e-6, -1.5
    # timestamps near 10 s: float64 resolves them to ~2e-15 s, β̂ extrapolates to τ_v = 0
    fit = estimate_pairwise(*exchange(au, bu, av, bv, 10.0, 8, 0.05, 2e-3))
    assert fit.alpha == pytest.approx(au / av, abs=1e-12)
    assert fit.beta == pytest.approx(bu - bv * au / av, abs=1e-12)
    assert fit.residual_var < 1e-20


def test_single_round_is_the_classic_offset() -> None:
    t1, t2, t3, t4 = 10.0, 12.003, 12.004, 10.006
    fit = estimate_pairwise([t1], [t2], [t3], [t4])
    assert fit.alpha == 1.0
    assert fit.beta == pytest.approx(-((t2 - t1) - (t4 - t3)) / 2)
    assert fit.delay == pytest.approx(((t4 - t1) - (t3 - t2)) / 2)
    assert math.isnan(fit.beta_var)


@pytest.mark.parametrize("m", [1, 4, 16])
def test_offset_variance_is_sigma2_over_2m(m: int) -> None:
    """Skew 1, jitter σ on each one-way delay: Var = σ²/(2m) at the exchange centroid.

    5000 exchanges: the sample variance has relative SE √(2/5000) = 2 %, so 5 SE = 10 %.
    """
    sigma, n = 1e-4, 5000
    gen = np.random.default_rng(m)
    offsets, skews, predicted = [], [], []
    for _ in range(n):
        fit = estimate_pairwise(*exchange(1.0, 0.3, 1.0, 0.0, 50.0, m, 0.01, 1e-3, sigma, gen))
        offsets.append(fit.offset_mid_s)
        skews.append(fit.alpha)
        predicted.append(fit.offset_mid_var)
    offsets = np.array(offsets)
    assert offsets.var() == pytest.approx(sigma**2 / (2 * m), rel=5 * math.sqrt(2 / n))
    assert abs(offsets.mean() - 0.3) < 5 * sigma / math.sqrt(2 * m * n)
    if m > 1:  # skew unbiased, and the fit's own variance estimate is right on average
        skews = np.array(skews)
        assert abs(skews.mean() - 1.0) < 5 * skews.std() / math.sqrt(n)
        assert np.mean(predicted) == pytest.approx(sigma**2 / (2 * m), rel=0.1)


def test_offset_at_zero_needs_a_centred_exchange() -> None:
    """β̂_uv is the offset at τ_v = 0: for an exchange centred there its variance is σ²/(2m) too."""
    sigma, m, n = 1e-4, 8, 3000
    gen = np.random.default_rng(3)
    betas = [
        estimate_pairwise(*exchange(1.0, 0.0, 1.0, 0.0, -0.035 - 5e-5, m, 0.01, 1e-3, sigma, gen)).beta
        for _ in range(n)
    ]
    assert np.var(betas) == pytest.approx(sigma**2 / (2 * m), rel=5 * math.sqrt(2 / n))
