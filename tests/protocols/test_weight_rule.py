"""The one weight rule (protocols.relative.WeightRule): vectorised = per pair, to the bit, in every caller."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import theory
from protocols.relative import VECTOR_WEIGHTS, WEIGHTS, WeightRule
from protocols.sync import RelativeSync

GRAPHS = [
    np.array([[0, 1], [1, 2], [2, 3], [0, 3]]),  # the 4-cycle
    np.array([[0, 1], [0, 2], [0, 3], [0, 4], [1, 2]]),  # a star with a chord
    np.array([[1, 2]]),  # nodes 0, 3, 4 isolated
]
N = 5
# variances where the built-in rules branch: ordinary, tiny, subnormal, 0, negative, NaN, inf
SPECIAL = [0.25, 1e-4, 3e-7, 5e-324, 0.0, -1.0, np.nan, np.inf]


def asymmetric(u: int, v: int, var: float) -> float:
    """A callable rule with w_vu ≠ w_uv that depends on the variance."""
    return (1.0 + ((3 * u + v) % 5) / 4) / (abs(var) + 1e-3 if np.isfinite(var) else 1.0)


RULES = [*sorted(VECTOR_WEIGHTS), asymmetric]


def bits(x: np.ndarray) -> list[int]:
    return np.ascontiguousarray(x, dtype=np.float64).view(np.int64).tolist()


def directed(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(dst, src) of every measurement: u = dst hears v = src over each undirected edge."""
    return np.concatenate([g[:, 0], g[:, 1]]), np.concatenate([g[:, 1], g[:, 0]])


@pytest.mark.parametrize("rule", RULES, ids=lambda r: r if isinstance(r, str) else r.__name__)
@pytest.mark.parametrize("g", range(len(GRAPHS)))
def test_vectorised_rule_equals_the_per_pair_rule_to_the_bit(rule, g: int) -> None:
    dst, src = directed(GRAPHS[g])
    gen = np.random.default_rng(g)
    variances = [gen.choice(SPECIAL, size=len(dst)), np.full(len(dst), 1e-4)]  # per edge; one for all
    for var in variances:
        vector = WeightRule(rule).pairs(dst, src, var)
        scalar = WeightRule(rule)
        per_pair = [scalar(u, v, c) for u, v, c in zip(dst.tolist(), src.tolist(), var.tolist(), strict=True)]
        assert bits(vector) == bits(np.array(per_pair))
        if isinstance(rule, str):  # the named per-pair views are the same rule
            assert bits(np.array([WEIGHTS[rule](u, v, c) for u, v, c in zip(dst, src, var)])) == bits(vector)
        # w_uu: the mean of each node's neighbour weights (1 without neighbours), vectorised = per node
        w_self = WeightRule.self_weights(dst, vector, N)
        for u in range(N):
            mine = vector[dst == u]
            expected = WeightRule.self_weight(mine.tolist()) if len(mine) else 1.0
            assert bits(w_self[u : u + 1]) == bits(np.array([expected]))
            if len(mine):  # and it is the plain mean, summed in order as the des update always did
                assert w_self[u] == sum(mine.tolist()) / len(mine)


@pytest.mark.parametrize("rule", RULES, ids=lambda r: r if isinstance(r, str) else r.__name__)
def test_the_theory_uses_the_engines_rule(rule) -> None:
    """analysis.theory's W[i, u, v] = w_vu and W[i, u, u] = w_uu are WeightRule's values, bit for bit."""
    gen = np.random.default_rng(3)
    var = gen.uniform(1e-5, 1e-3, (N, N))
    var = (var + var.T) / 2
    W = theory._weights(rule, N, GRAPHS, var)
    one = WeightRule(rule)
    for i, g in enumerate(GRAPHS):
        dst, src = directed(g)
        w = one.pairs(dst, src, var[dst, src])
        assert bits(W[i][dst, src]) == bits(w)
        assert bits(np.diagonal(W[i])) == bits(WeightRule.self_weights(dst, w, N))


def test_the_theory_calls_a_callable_rule_only_for_the_pairs_that_appear() -> None:
    """No n × n evaluation: a user rule is asked for the union graph's directed edges only."""
    asked: list[tuple[int, int]] = []

    def rule(u: int, v: int, var: float) -> float:
        asked.append((u, v))
        return 1.0 + u + 0.1 * v

    W = theory._weights(rule, N, GRAPHS, np.full((N, N), 1e-4))
    union = {(int(a), int(b)) for g in GRAPHS for a, b in g} | {
        (int(b), int(a)) for g in GRAPHS for a, b in g
    }
    assert sorted(set(asked)) == sorted(union) and len(asked) == len(union) < N * (N - 1)
    for u, v in union:
        assert W[:, u, v].tolist() == [1.0 + u + 0.1 * v] * len(GRAPHS)


def test_the_des_protocol_and_the_fast_engine_hold_the_same_rule() -> None:
    from netsim.lab.engines import fast

    assert fast.WeightRule is WeightRule
    app = RelativeSync(
        iteration_s=1.0, rounds=2, min_rounds=1, spacing_s=0.01, start_s=0.05, weights="inverse_variance",
        offset_model="paper",
    )  # fmt: skip
    assert isinstance(app.weights, WeightRule) and app.weights(0, 1, 0.25) == 4.0


def test_a_non_positive_callable_weight_names_the_pair() -> None:
    with pytest.raises(
        ValueError, match=r"estimator.weights must be > 0 for every pair, got w\(2, 1\) = -1.0"
    ):
        WeightRule(lambda u, v, var: -1.0 if (u, v) == (2, 1) else 1.0).pairs(
            np.array([1, 2]), np.array([2, 1]), 0.1
        )
    with pytest.raises(ValueError, match=r"estimator.weights must be one of \['inverse_variance', 'unit'\]"):
        WeightRule("equal")
