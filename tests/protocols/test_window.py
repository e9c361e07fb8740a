"""The pair's history window and the delay-aware fit (protocols.pairwise, protocols.sync)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import netsim
from netsim.validate import ConfigError
from protocols.pairwise import PairHistory, estimate_pairwise, estimate_rounds
from tests.golden import close
from tests.scenarios import PAPER_4NODE

AU, BU, AV, BV = 1 + 40e-6, 0.25, 1 - 25e-6, -1.5  # τ_u = a·τ_v + b with a = AU/AV
A_TRUE = AU / AV
B_TRUE = BU - BV * A_TRUE
THETA, DMIN = 1e-3, 1e-3  # one-way delays DMIN + Exp(THETA), i.i.d. both ways


def sessions(gen, n_sessions: int, period_s: float, rounds: int = 4, spacing_s: float = 0.02):
    """Rounds of ``n_sessions`` sessions ``period_s`` apart (global times from 10 s), as T1..T4."""
    t_send = 10.0 + (period_s * np.arange(n_sessions)[:, None] + spacing_s * np.arange(rounds)).ravel()
    t_arrive = t_send + DMIN + gen.exponential(THETA, t_send.size)
    t_back = t_arrive + 1e-4
    t_home = t_back + DMIN + gen.exponential(THETA, t_send.size)
    return AU * t_send + BU, AV * t_arrive + BV, AV * t_back + BV, AU * t_home + BU


def design_var(t1, t2, t3, t4) -> float:
    """Var α̂ per unit noise variance: [(XᵀX)⁻¹]₀₀ of the fit's design (each equation's noise i.i.d.)."""
    tau_v = np.concatenate([t2, t3])
    X = np.column_stack([tau_v - tau_v.mean(), np.ones(tau_v.size), np.repeat([-1.0, 1.0], len(t1))])
    return float(np.linalg.inv(X.T @ X)[0, 0])


def var_and_rse(x: np.ndarray) -> tuple[float, float]:
    """Sample variance and its relative SE from the sample's own fourth moment."""
    d = x - x.mean()
    s2 = float((d**2).mean())
    return s2, math.sqrt(((d**4).mean() - s2**2) / len(x)) / s2


def test_skew_variance_falls_as_one_over_span_squared_and_stays_unbiased() -> None:
    """R = 2000 replicas per design, exponential delays (θ = 1 ms), fit = "ls".

    Designs: one session (4 rounds 20 ms apart, span 0.06 s: today's estimator), and
    windows of 16 such sessions 1 s and 4 s apart (spans 15.06 s, 60.06 s; 64 rounds
    each). Var α̂ = θ²·[(XᵀX)⁻¹]₀₀ for i.i.d. one-way delays, i.e. ∝ 1/Σ(τ − τ̄)² ∝
    1/span² for a fixed layout. Each sample variance has a relative SE s_i from its own
    fourth moment (≈ √(2/R) = 3 % for near-normal α̂, more for the 8-equation session);
    a ratio of two independent ones has relative SE √(s_1² + s_2²), and the measured
    ratios must match the design's within 4 such SE. Unbiased: |mean α̂ − a| < 4 SE.
    """
    gen = np.random.default_rng(11)
    R = 2000
    designs = {"single": (1, 1.0), "window 1 s": (16, 1.0), "window 4 s": (16, 4.0)}
    var, rse, pred = {}, {}, {}
    for name, (n, period) in designs.items():
        alphas = np.empty(R)
        for i in range(R):
            alphas[i] = estimate_pairwise(*sessions(gen, n, period)).alpha
        var[name], rse[name] = var_and_rse(alphas)
        pred[name] = THETA**2 * design_var(*sessions(gen, n, period)) * AU**2
        se_mean = math.sqrt(var[name] / R)
        assert abs(alphas.mean() - A_TRUE) < 4 * se_mean, name
        assert var[name] == pytest.approx(pred[name], rel=4 * rse[name]), name
    for a, b in [("single", "window 1 s"), ("window 1 s", "window 4 s")]:
        ratio, expected = var[a] / var[b], pred[a] / pred[b]
        tol = 4 * math.hypot(rse[a], rse[b])
        assert abs(math.log(ratio / expected)) < tol, (a, b, ratio, expected)
    # same rounds, 4× the span: 16× less variance (the layout's 1/span² law, up to the 60 ms sessions)
    assert pred["window 1 s"] / pred["window 4 s"] == pytest.approx((60.06 / 15.06) ** 2, rel=0.01)
    assert var["single"] / var["window 4 s"] > 1e5  # seen ≈ 3·10⁵


def test_min_delay_beats_least_squares_on_exponential_delays_and_is_unbiased() -> None:
    """R = 2000 windows of 64 rounds (16 sessions 1 s apart), exponential delays θ = 1 ms both ways.

    The offset τ_u − τ_v at the window's centroid: ``ls`` has variance θ²/128 (SD 88 µs;
    seen 89 µs); ``min_delay`` (the 16 rounds of least RTT) is ≈ 3.7× smaller in variance
    (seen SD ≈ 46 µs). Each variance's relative SE is ~3 %, so
    "at least 2× smaller" is > 10 SE from the theory. Minimum delays symmetric: both
    offsets unbiased within 4 SE; so is the skew.
    """
    gen = np.random.default_rng(12)
    R = 2000
    err = {"ls": np.empty(R), "min_delay": np.empty(R)}
    skew_err = np.empty(R)
    for i in range(R):
        rounds = sessions(gen, 16, 1.0)
        for fit in err:
            f = estimate_rounds(*rounds, fit=fit)
            truth = (A_TRUE - 1) * f.tau_v_mid_s + B_TRUE
            err[fit][i] = f.offset_mid_s - truth
            if fit == "min_delay":
                skew_err[i] = f.alpha - A_TRUE
                assert f.rounds == 16
    v_ls, v_md = err["ls"].var(), err["min_delay"].var()
    assert v_ls == pytest.approx(THETA**2 / 128, rel=4 * math.sqrt(2 / R))
    assert v_ls / v_md > 2.0, (v_ls, v_md)
    for fit, e in err.items():
        assert abs(e.mean()) < 4 * e.std() / math.sqrt(R), fit
    assert abs(skew_err.mean()) < 4 * skew_err.std() / math.sqrt(R)


def test_history_prunes_by_sessions_and_local_age_and_survives_gaps() -> None:
    h = PairHistory(window=3)
    for s in range(5):  # sessions at 0, 10, … 40 s: the last three stay
        h.add_session(np.array([[10.0 * s + r, 0.0, 0.0, 10.0 * s + r + 0.1] for r in range(2)]))
    assert (h.sessions, len(h)) == (3, 6)
    np.testing.assert_array_equal(h.arrays()[0], [20, 21, 30, 31, 40, 41])
    h.add_session(np.empty((0, 4)))  # a session without a complete round is not stored
    assert h.sessions == 3
    h.add_session(np.array([[1000.0, 0.0, 0.0, 1000.1]]))  # after a long gap out of range: kept together
    np.testing.assert_array_equal(h.arrays()[0], [30, 31, 40, 41, 1000])
    aged = PairHistory(window=10, window_s=15.0)
    for s in range(4):
        aged.add_session(np.array([[10.0 * s + r, 0.0, 0.0, 10.0 * s + r + 0.1] for r in range(2)]))
    np.testing.assert_array_equal(aged.arrays()[0], [20, 21, 30, 31])  # T1 ≥ 31.1 − 15
    with pytest.raises(ConfigError, match="window must be >= 1"):
        PairHistory(window=0)


@pytest.mark.parametrize(
    "patch, text",
    [
        ({"window": 0}, "sync.window must be >= 1"),
        ({"window": 2.5}, "sync.window"),
        ({"window_s": -1.0}, "sync.window_s must be > 0"),
        ({"fit": "median"}, "sync.fit must be 'ls' or 'min_delay'"),
        ({"skew_sessions": 1}, "sync.skew_sessions must be >= 2"),
        ({"skew_sessions": 65}, "sync.skew_sessions must be <= sync.window"),
    ],
)
def test_bad_sync_keys_name_the_field(patch: dict, text: str) -> None:
    with pytest.raises(ConfigError, match=text):
        netsim.load_scenario({**README_DES, "sync": {**README_DES["sync"], **patch}})


@pytest.mark.parametrize("skew_sessions", [2, 4])
def test_a_pairs_slope_counts_from_its_skew_sessions_th_session(skew_sessions: int) -> None:
    """Every pair's log-skew measurements are NaN (offset only) while its history holds fewer than
    ``skew_sessions`` sessions — the first sessions of each pair — and finite from then on (a static
    lossless line: every session completes, one per update)."""
    spec = {
        **README_DES,
        "channel": {**README_DES["channel"], "loss": {"kind": "none"}},
        "sync": {**README_DES["sync"], "skew_sessions": skew_sessions},
        "estimator": {"iterations": 8, "offset_model": "skew_compensated"},
        "record": {"measurements": True},
    }
    m = netsim.run(spec, runs=1, seed=0, engine="des").measurements
    skew = m[m.quantity == "log_skew"].sort_values("t")
    for (u, v), pair in skew.groupby(["u", "v"]):
        finite = pair["zeta"].notna().to_numpy()
        assert (~finite[: skew_sessions - 1]).all() and finite[skew_sessions - 1 :].all(), (u, v, finite)
    offsets = m[m.quantity == "offset"]
    assert offsets["zeta"].notna().all()  # the offset is measured from the first session on


# README.md, "the same network on the packet level"
README_DES = {
    **PAPER_4NODE,
    "network": {
        "nodes": 4,
        "references": [0],
        "skew_ppm": {"uniform": [-50, 50]},
        "offset_s": {"uniform": [0, 0.01]},
        "draw": "once",  # the golden values below were made with one set of crystals for every run
    },
    "channel": {
        "delay": {"kind": "exponential", "mean_s": 2e-3, "min_s": 1e-3},
        "loss": {"kind": "bernoulli", "p": 0.05},
    },
    "sync": {"rounds": 4, "spacing_s": 0.02},
    "estimator": {"iterations": 200, "offset_model": "skew_compensated"},
}
# the example as it was before the window (50 iterations): the single-session golden values below
EXAMPLE_50 = {**README_DES, "estimator": {"iterations": 50, "offset_model": "skew_compensated"}}


def last_time_errors(spec: dict) -> np.ndarray:
    e = netsim.run(spec, runs=2, seed=0, engine="des").estimates
    t = e[e.quantity == "time"]
    return t[t.k == t.k.max()].sort_values(["run", "node"])["error"].to_numpy()


def test_readme_des_example_reaches_microsecond_level_time_errors() -> None:
    """Seed 0, 2 runs, 200 iterations of 1 s (as in the README), default sync (window 64 sessions, min_delay).

    Bound, from the delay model (one-way 1 ms + Exp(θ = 1 ms)), window and fit: the chain
    spends 7/15 of the time in each of G2 = {12} and G3 = {23, 03}, so a pair's 64
    sessions (those with a complete round) spread over S ≈ 64 · 15/7 ≈ 137 s and hold
    N ≈ 64 · 4 · 0.95² ≈ 231 complete rounds. min_delay's offset SD at the window centroid
    ≈ θ/√(8N) ≈ 23 µs; its skew SD ≈ θ·√(12/(8N))/S ≈ 0.59 ppm, which costs S/2 · 0.59 ppm
    ≈ 40 µs at the window's end; per hop √(23² + 40²) ≈ 46 µs, over node 1's three hops
    (1–2–3–0) in quadrature ≈ 80 µs: 3 SD ≈ 240 µs. The estimator's transient from ±50 ppm
    and 0–10 ms is ≤ 0.5 ms at k = 50 on this chain and decays geometrically (×20 per 50
    iterations): negligible at k = 200. So |error| < 250 µs on every node; seen ≤ 104 µs
    (13–104 µs; before issue 11, ≤ 101 µs), against 0.65–11 ms for the free-running clocks.
    Today's estimator (window = 1, fit = ls) stays far off (seen ≥ 0.1 s).
    """
    errors = last_time_errors(README_DES)
    assert np.abs(errors).max() < 250e-6, errors
    off = last_time_errors({**README_DES, "sync": {**README_DES["sync"], "window": 1, "fit": "ls"}})
    assert np.abs(off).max() > 100 * np.abs(errors).max()


def test_window_switched_off_is_the_estimator_before_the_window() -> None:
    """sync.window = 1, fit = "ls": the values the code printed before the history window existed
    (bit for bit on the machine that made them; within tests.golden.REL on any CPU)."""
    spec = {**EXAMPLE_50, "sync": {**EXAMPLE_50["sync"], "window": 1, "fit": "ls"}}
    res = netsim.run(spec, runs=2, seed=0, engine="des")
    t = res.estimates[res.estimates.quantity == "time"]
    last = t[t.k == t.k.max()].sort_values(["run", "node"])["error"].to_numpy()
    # time rows: the observer samples at common instants k·T (the seam), not at each node's update,
    # so they differ from the pre-seam values by (α/α̂ − 1)·Δt ≤ 1e-4 s here; the rest is exact
    assert np.allclose(
        last,
        [
            0.0,
            1.505512023844318,
            2.5140590877990334,
            -1.1466638331270929,
            0.0,
            -0.061454763580421456,
            -0.4174035693884761,
            -0.5855542382780285,
        ],
        rtol=0,
        atol=1e-4,
    )
    m = res.measurements
    assert len(m) == 294
    assert close(math.fsum(m.zeta.abs()), 48.2829035914705)
    skew = res.estimates[res.estimates.quantity == "log_skew"]
    assert close(math.fsum(skew.error.abs()), 2.6853461385486734)


def test_offset_instant_mixes_centroid_and_newest_session_by_the_observed_disagreement() -> None:
    """τ* = (V·τ̄ + D·τ_n)/(V + D), D = max(d² − V, 0): closed form at d² ≤ V, d² = 2V and d² ≫ V."""
    from protocols.pairwise import PairwiseEstimate, offset_instant

    var = (0.5e-6) ** 2
    fit = PairwiseEstimate(1.0, 0.0, 1e-3, 1.0, var, 1.0, 100.0, 0.0, 1.0, 10)
    assert offset_instant(fit, 300.0, 0.4e-6) == 100.0  # agreement within the noise: the centroid
    assert offset_instant(fit, 300.0, math.sqrt(2 * var)) == pytest.approx(200.0)  # D = V: halfway
    assert offset_instant(fit, 300.0, 50e-6) == pytest.approx(300.0 - 200.0 * var / 50e-6**2)  # ≈ newest
    nan_fit = PairwiseEstimate(1.0, 0.0, 1e-3, math.nan, math.nan, math.nan, 100.0, 0.0, math.nan, 1)
    assert offset_instant(nan_fit, 300.0, 50e-6) == 100.0
