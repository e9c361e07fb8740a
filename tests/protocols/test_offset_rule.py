"""The instant a window's offset is read (issue 24): ``protocols.pairwise.offset_instant``'s rules.

A pair's skew-compensated offset read at τ and used at L carries the fit's error at τ,
e(τ̄) + ε·(τ − τ̄), and the estimates' relative skew error Δδ times (L − τ): variance
Var β̂(τ̄) + V·(τ − τ̄)² + D·(L − τ)² for V = Var ε, D = E Δδ², independent. The synthetic
windows below are least-squares fits of Gaussian delay jitter (the fit's own V applies
exactly); Δδ is drawn independently of the fit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import netsim
from protocols.pairwise import PairwiseEstimate, estimate_pairwise, offset_instant

A, B, SIGMA = 1 + 30e-6, 2e-3, 5e-6  # τ_u = A·τ_v + B; one-way delay jitter SD (s)
SESSIONS, ROUNDS, PERIOD = 16, 4, 10.0
REPS = 1000


def _window(gen: np.random.Generator) -> tuple[PairwiseEstimate, float]:
    """A least-squares fit of SESSIONS sessions of ROUNDS rounds, and the newest session's centre."""
    t2 = (PERIOD * np.arange(SESSIONS)[:, None] + 0.5 * np.arange(ROUNDS)).ravel() + 100.0
    t3 = t2 + 1e-4
    t1 = A * t2 + B - 1e-3 - gen.normal(0.0, SIGMA, t2.size)
    t4 = A * t3 + B + 1e-3 + gen.normal(0.0, SIGMA, t2.size)
    newest = float((t2[-ROUNDS:].mean() + t3[-ROUNDS:].mean()) / 2)
    return estimate_pairwise(t1, t2, t3, t4), newest


def _errors(rule, seed: int = 7, d_sd: float = 0.0, lead_s: float = 15.0):
    """Per repetition: the error at use L = newest + lead of the offset read at ``rule(fit, newest, L, d)``.

    With exact skews (d_sd = 0) the estimates' relative skew is the true one; otherwise it
    is off by Δδ ~ N(0, d_sd²). d = Δδ − ε is the disagreement the node sees.
    """
    gen = np.random.default_rng(seed)
    out = np.empty(REPS)
    for i in range(REPS):
        fit, newest = _window(gen)
        use = newest + lead_s
        delta = gen.normal(0.0, d_sd) if d_sd > 0 else 0.0
        eps = fit.alpha - A
        tau = rule(fit, newest, use, delta - eps)
        fit_error = (fit.alpha - A) * tau + (fit.beta - B)
        out[i] = fit_error + delta * (use - tau)
    return out


def _var_formula(fit: PairwiseEstimate, tau: float, use: float, d_var: float) -> float:
    return fit.offset_mid_var + fit.log_alpha_var * (tau - fit.tau_v_mid_s) ** 2 + d_var * (use - tau) ** 2


def test_with_exact_skews_min_variance_reads_the_centroid() -> None:
    """D = 0 (pooled excess ≤ 0): the centroid, whatever this pair's disagreement; likewise NaN V."""
    fit, newest = _window(np.random.default_rng(1))
    for d in (0.0, 1e-9, 1e-6):
        for excess in (0.0, -1e-18):
            tau = offset_instant(fit, newest, d, at="min_variance", excess=excess, use_s=newest + 15.0)
            assert tau == fit.tau_v_mid_s
    assert offset_instant(fit, newest, 1e-6, at="centroid") == fit.tau_v_mid_s
    nan_fit = PairwiseEstimate(1.0, 0.0, 1e-3, math.nan, math.nan, math.nan, 100.0, 0.0, math.nan, 1)
    assert offset_instant(nan_fit, 300.0, 50e-6, at="min_variance", excess=1e-12) == 100.0


def test_min_variance_instant_minimises_the_stated_variance() -> None:
    """With D known, τ is the minimiser of Var β̂(τ̄) + V(τ − τ̄)² + D(L − τ)² (dense-grid check),
    and the Monte Carlo MSE there is below the centroid's and L's (paired, > 5 SE) and matches the
    formula within 4 SE of the sample MSE."""
    fit, newest = _window(np.random.default_rng(2))
    V = fit.log_alpha_var
    use = newest + 15.0
    for ratio in (0.1, 1.0, 10.0):
        tau = offset_instant(fit, newest, 0.0, at="min_variance", excess=ratio * V, use_s=use)
        grid = np.linspace(fit.tau_v_mid_s - 50.0, use + 50.0, 20001)
        best = grid[np.argmin(_var_formula(fit, grid, use, ratio * V))]
        assert abs(tau - best) <= grid[1] - grid[0]
        assert fit.tau_v_mid_s < tau < use
    # Monte Carlo with D = V of a typical window: the true V of this design, from the fits
    d_var = V
    at = lambda f, n, u, d: offset_instant(f, n, d, at="min_variance", excess=d_var, use_s=u)  # noqa: E731
    e_mv = _errors(at, d_sd=math.sqrt(d_var))
    e_c = _errors(lambda f, n, u, d: f.tau_v_mid_s, d_sd=math.sqrt(d_var))
    e_l = _errors(lambda f, n, u, d: u, d_sd=math.sqrt(d_var))
    se = lambda x: x.std(ddof=1) / math.sqrt(x.size)  # noqa: E731
    for other in (e_c, e_l):
        diff = other**2 - e_mv**2  # same seeds: same windows and Δδ
        assert diff.mean() > 5 * se(diff)
    tau = offset_instant(fit, newest, 0.0, at="min_variance", excess=d_var, use_s=use)
    expected = _var_formula(fit, tau, use, d_var)  # this window's V, σ² estimates stand for the design's
    assert abs((e_mv**2).mean() - expected) < 4 * se(e_mv**2) + 0.1 * expected  # 10 %: s² vs σ², 61 dof


def test_tau_star_leaves_the_centroid_when_epsilon_is_large_and_pooling_mostly_does_not() -> None:
    """Exact skews (D = 0): τ* mixes by this pair's d = −ε and so moves towards L exactly when
    |ε| > √V: its MSE is ≥ 1.5× the centroid's (seen 2.0×; the mechanism behind compare-grid's
    1.6× in RMSE). ``min_variance`` with the excess pooled over other windows (an EWMA of d² − V,
    gain 1/16, as a node pools its pairs) is below τ* (paired, > 5 SE) and within 1.5× the
    centroid's (seen 1.22×: the pool's own noise, SD ≈ √(2/31)·V, leaves D̂ > 0 half the time)."""
    star = lambda f, n, u, d: offset_instant(f, n, d)  # noqa: E731
    pool: dict[str, float | None] = {"x": None}

    def pooled(f: PairwiseEstimate, n: float, u: float, d: float) -> float:
        sample = d * d - f.log_alpha_var
        pool["x"] = sample if pool["x"] is None else pool["x"] + (sample - pool["x"]) / 16
        return offset_instant(f, n, d, at="min_variance", excess=pool["x"], use_s=u)

    e_star, e_pool = _errors(star), _errors(pooled)
    mse_c = (_errors(lambda f, n, u, d: f.tau_v_mid_s) ** 2).mean()
    assert (e_star**2).mean() > 1.5 * mse_c
    diff = e_star**2 - e_pool**2
    assert diff.mean() > 5 * diff.std(ddof=1) / math.sqrt(REPS)
    assert (e_pool**2).mean() < 1.5 * mse_c


@pytest.mark.parametrize("at", ["tau_star", "centroid", "min_variance"])
def test_the_rules_are_between_centroid_and_use(at: str) -> None:
    fit, newest = _window(np.random.default_rng(3))
    use = newest + 15.0
    for d in (0.0, 1e-8, 1e-6):
        tau = offset_instant(fit, newest, d, at=at, excess=d * d, use_s=use)
        assert fit.tau_v_mid_s <= tau <= use


# compare-grid cut to a 3 × 3 grid with the reference in the centre (12 edges, 4 cycles)
GRID_3X3 = {
    "network.nodes": 9,
    "topology.edges": [
        [0, 1],
        [0, 3],
        [0, 5],
        [0, 7],
        [2, 1],
        [2, 5],
        [6, 3],
        [6, 7],
        [8, 5],
        [8, 7],
        [1, 4],
        [4, 3],
    ],
    "topology.positions_m": [
        [10, 10],
        [10, 0],
        [20, 0],
        [0, 10],
        [0, 0],
        [20, 10],
        [0, 20],
        [10, 20],
        [20, 20],
    ],
    "estimator.iterations": 60,
    "sync.window": 16,
}
RWP_SMALL = {"network.nodes": 10, "topology.area_m": [250.0, 250.0], "estimator.iterations": 24}


def _rmse(name: str, overrides: dict, at: str, runs: int, warm_s: float) -> np.ndarray:
    """Per-run time RMSE (µs) over non-reference nodes and samples t ≥ warm_s, seed 0."""
    s = netsim.load_scenario(name, overrides={**overrides, "sync.offset_at": at})
    e = netsim.run(s, runs=runs, seed=0, engine="des").estimates
    e = e[~e.node.isin(s.references) & (e.quantity == "time") & (e.t >= warm_s)]
    return (e.groupby("run").error.apply(lambda v: np.sqrt((v**2).mean())) * 1e6).to_numpy()


def _no_worse(mine: np.ndarray, other: np.ndarray) -> tuple[float, float]:
    d = mine - other  # paired: the rule does not enter the random streams
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(d.size))


def test_compare_grid_reads_at_the_centroid_and_that_is_no_worse_than_tau_star() -> None:
    """3 × 3 compare-grid, 60 updates of 10 s, window 16 (160 s: full from 170 s), steady t ≥ 300 s,
    3 paired runs. Bound: RMSE_centroid − RMSE_tau_star per run has mean ≤ 2 SE (one-sided). Safe:
    at full scale (25 nodes, 8 runs of 3600 s) the difference is −7.3 ± 2.6 µs; at this scale,
    these 3 runs: −11.6 ± 5.8 µs (17.5 against 29.1 µs); 6 runs: −8.0 ± 3.5 µs."""
    assert netsim.load_scenario("compare-grid").section("sync")["offset_at"] == "centroid"
    mean, se = _no_worse(
        _rmse("compare-grid", GRID_3X3, "centroid", 3, 300.0),
        _rmse("compare-grid", GRID_3X3, "tau_star", 3, 300.0),
    )
    assert mean <= 2 * se, (mean, se)


def test_des_rwp50_reads_min_variance_no_worse_than_tau_star_or_the_centroid() -> None:
    """des-rwp50 cut to 10 nodes in 250 m × 250 m, 24 updates, steady t ≥ 100 s, 3 paired runs:
    RMSE_min_variance − RMSE_other per run has mean ≤ 2 SE (one-sided) against tau_star and the
    centroid. Safe: at full scale (50 nodes, 4 runs of 600 s) min_variance − tau_star is −13 ± 3 µs
    and tau_star − centroid −114 ± 13 µs; these 3 runs: min_variance − tau_star +2.7 ± 15.6 µs (a
    guard against a regression of the issue-11 size, +116 µs, at full scale; small gaps are not
    resolved here)."""
    assert netsim.load_scenario("des-rwp50").section("sync")["offset_at"] == "min_variance"
    mine = _rmse("des-rwp50", RWP_SMALL, "min_variance", 3, 100.0)
    for other in ("tau_star", "centroid"):
        mean, se = _no_worse(mine, _rmse("des-rwp50", RWP_SMALL, other, 3, 100.0))
        assert mean <= 2 * se, (other, mean, se)


def test_an_unknown_rule_is_refused() -> None:
    from netsim.validate import ConfigError

    with pytest.raises(ConfigError, match="sync.offset_at must be one of"):
        netsim.load_scenario("des-rwp50", overrides={"sync.offset_at": "newest"})
    fit, newest = _window(np.random.default_rng(4))
    with pytest.raises(ConfigError, match="offset_at must be one of"):
        offset_instant(fit, newest, 1e-6, at="newest")
