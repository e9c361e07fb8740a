"""Appendix A's conditional-entropy shapes and the transition-count estimator."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.markov import conditional_entropies, markov_order, transition_matrix
from netsim import ConfigError

L = 200_000
# The plug-in entropy of L samples has SE ≈ √(τ Var[log₂ p(X)] / L): Var ≲ 0.3, τ (integrated
# autocorrelation) ≤ 6 for these chains, L = 2·10⁵ → SE ≲ 3e-3; ENTROPY_TOL is 3–4 SE.
# The Miller–Madow bias, (K − 1)/(2L ln 2) ≤ 3e-4 for K ≤ 81 tuples, is well inside.
ENTROPY_TOL = 1e-2


def chain(P: np.ndarray, n: int, seed: int) -> np.ndarray:
    g = np.random.default_rng(seed)
    cum = np.cumsum(P, axis=1)
    u = g.random(n)
    x = np.empty(n, dtype=np.int64)
    x[0] = 0
    for k in range(1, n):
        x[k] = np.searchsorted(cum[x[k - 1]], u[k], side="right")
    return x


def second_order(n: int, seed: int) -> np.ndarray:
    """Binary: x_k = x_{k−2} with probability 0.95, else flipped (x_{k−1} carries no information)."""
    g = np.random.default_rng(seed)
    x = np.zeros(n, dtype=np.int64)
    x[1] = 1
    flip = g.random(n) < 0.05
    for k in range(2, n):
        x[k] = x[k - 2] ^ flip[k]
    return x


def h2(p: float) -> float:
    return float(-(p * np.log2(p) + (1 - p) * np.log2(1 - p)))


def test_transition_counts_exact() -> None:
    est = transition_matrix(["a", "b", "b", "a", "b", "c"])
    np.testing.assert_array_equal(est.states, ["a", "b", "c"])
    np.testing.assert_array_equal(est.counts, [[0, 2, 0], [1, 1, 1], [0, 0, 0]])
    np.testing.assert_allclose(est.P[:2], [[0, 1, 0], [1 / 3, 1 / 3, 1 / 3]])
    assert np.isnan(est.P[2]).all()  # never left state c


def test_transition_matrix_converges() -> None:
    P = np.array([[0.3, 0.0, 0.7], [0.1, 0.5, 0.4], [0.0, 0.5, 0.5]])
    est = transition_matrix(chain(P, L, 1))
    n_i = est.counts.sum(axis=1, keepdims=True)
    se = np.sqrt(P * (1 - P) / n_i)  # binomial SE per entry
    assert (np.abs(est.P - P) <= 4 * se + 1e-12).all()


def test_entropy_closed_forms() -> None:
    H = conditional_entropies([0, 1] * 5000, max_order=3)
    # period 2: H_0 = H_1 = 1 bit, then the past determines everything (up to the
    # ±1 imbalance of the i-tuple counts: ~1/L² bits)
    np.testing.assert_allclose(H, [1.0, 1.0, 0.0, 0.0], atol=1e-6)
    assert conditional_entropies([5, 5, 5, 5], max_order=2, n_states=4)[0] == pytest.approx(2.0)


def test_iid_is_flat() -> None:
    x = np.random.default_rng(2).choice(3, size=L, p=[0.5, 0.3, 0.2])
    H = conditional_entropies(x, max_order=3)
    h1 = -(0.5 * np.log2(0.5) + 0.3 * np.log2(0.3) + 0.2 * np.log2(0.2))
    assert H[0] == pytest.approx(np.log2(3))
    np.testing.assert_allclose(H[1:], h1, atol=ENTROPY_TOL)  # i.i.d.: τ = 1, SE ≈ 1.6e-3
    assert markov_order(x).order == 0


def test_first_order_chain_drops_once() -> None:
    P = np.array([[0.9, 0.1], [0.2, 0.8]])
    x = chain(P, L, 3)
    H = conditional_entropies(x, max_order=3)
    pi = np.array([2 / 3, 1 / 3])
    rate = pi[0] * h2(0.1) + pi[1] * h2(0.2)  # the chain's entropy rate
    assert H[1] == pytest.approx(h2(1 / 3), abs=ENTROPY_TOL)
    np.testing.assert_allclose(H[2:], rate, atol=ENTROPY_TOL)
    assert H[1] - H[2] > 10 * ENTROPY_TOL  # the drop is real
    result = markov_order(x)
    assert result.order == 1 and result.reliable


def test_second_order_chain_drops_twice() -> None:
    x = second_order(L, 4)
    H = conditional_entropies(x, max_order=4)
    assert H[1] == pytest.approx(1.0, abs=ENTROPY_TOL)
    assert H[2] == pytest.approx(1.0, abs=ENTROPY_TOL)  # x_{k−1} says nothing
    np.testing.assert_allclose(H[3:], h2(0.05), atol=ENTROPY_TOL)
    assert markov_order(x).order == 2
    assert markov_order(x, max_order=1).order is None  # still dropping at the last order checked


def test_short_sample_is_flagged() -> None:
    x = np.random.default_rng(5).integers(0, 8, size=300)
    assert not markov_order(x).reliable


def test_bad_input() -> None:
    with pytest.raises(ConfigError, match="at least 4 observations"):
        conditional_entropies([1, 2], max_order=3)
    with pytest.raises(ConfigError, match="sequence must be 1-D"):
        transition_matrix(np.zeros((3, 3)))
