"""Statistics on hand-built estimates tables with known answers, in memory and from Parquet."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import stats
from netsim import ConfigError


def table(errors: np.ndarray, quantity: str = "log_skew", T: float = 1.0) -> pd.DataFrame:
    """errors[run, node, k] → an estimates table (truth 0, so estimate = error)."""
    R, n, K = errors.shape
    run, node, k = np.meshgrid(np.arange(R), np.arange(n), np.arange(K), indexing="ij")
    e = errors.ravel()
    return pd.DataFrame(
        {
            "run": run.ravel(),
            "node": node.ravel(),
            "quantity": pd.Categorical([quantity] * e.size),
            "k": k.ravel(),
            "t": k.ravel() * T,
            "estimate": e,
            "truth": 0.0,
            "error": e,
        }
    )


def test_moments_and_quantiles_exact() -> None:
    # node 0, k = 0: errors 1, 2, 3, 4, 10 across five runs
    errors = np.array([1.0, 2, 3, 4, 10]).reshape(5, 1, 1)
    s = stats.error_stats(table(errors), quantiles=(0.0, 0.5, 1.0))
    row = s.iloc[0]
    x = errors.ravel()
    assert row["n"] == 5 and row["mean"] == 4.0
    assert row["var"] == pytest.approx(x.var(ddof=1))  # 12.5
    assert row["mse"] == pytest.approx(np.mean(x**2)) and row["rmse"] == pytest.approx(np.sqrt(26.0))
    assert row["mean_se"] == pytest.approx(np.sqrt(12.5 / 5))
    assert (row["q0"], row["q50"], row["q100"]) == (1.0, 3.0, 10.0)
    m4 = np.mean((x - 4) ** 4)
    assert row["var_se"] == pytest.approx(np.sqrt((m4 - 12.5**2 * 2 / 4) / 5))
    assert row["mse_se"] == pytest.approx(np.std(x**2, ddof=1) / np.sqrt(5))


def test_standard_errors_are_calibrated() -> None:
    """N(0, 4) errors over 4000 runs: mean ≈ 0 ± 4·(2/√4000); var ≈ 4 ± 4·var_se, var_se ≈ 4·√(2/n)."""
    g = np.random.default_rng(0)
    s = stats.error_stats(table(2.0 * g.standard_normal((4000, 3, 5))))
    assert len(s) == 15 and (s["n"] == 4000).all()
    assert (s["mean"].abs() <= 4 * s["mean_se"]).all()
    assert (np.abs(s["var"] - 4) <= 4 * s["var_se"]).all()
    # var_se rests on the sample m₄, whose relative SE for normal data is √(96/n)/3 ≈ 5 %,
    # i.e. ≈ 4 % on √(m₄ − s⁴): rtol 0.15 is about 4 SE
    np.testing.assert_allclose(s["var_se"], 4 * np.sqrt(2 / 4000), rtol=0.15)
    # the sample median of N(0, σ²) has SE σ√(π/(2n)); 4 SE
    np.testing.assert_allclose(s["q50"], 0, atol=4 * 2 * np.sqrt(np.pi / 2 / 4000))


def test_time_bins() -> None:
    errors = np.arange(12.0).reshape(2, 1, 6)  # k = 0..5 at t = 0.5 k
    s = stats.error_stats(table(errors, T=0.5), bin_s=1.0)
    assert s["t_bin"].tolist() == [0.0, 1.0, 2.0]
    assert s["n"].tolist() == [4, 4, 4]  # two runs × two iterations per bin
    assert s["mean"].tolist() == [np.mean([0, 1, 6, 7]), np.mean([2, 3, 8, 9]), np.mean([4, 5, 10, 11])]


def test_parquet_out_of_core_equals_in_memory(tmp_path) -> None:
    g = np.random.default_rng(1)
    df = pd.concat([table(g.standard_normal((50, 6, 4))), table(g.standard_normal((50, 6, 4)), "offset")])
    (tmp_path / "estimates").mkdir()
    for i, start in enumerate(range(0, len(df), 1000)):
        df.iloc[start : start + 1000].to_parquet(tmp_path / "estimates" / f"b{i}.parquet")
    memory = stats.error_stats(df)
    disk = stats.error_stats(tmp_path, max_rows=500)  # 300 rows per node: one or two nodes per slice
    pd.testing.assert_frame_equal(
        memory.astype({"quantity": str}), disk.astype({"quantity": str}), check_dtype=False
    )
    skew_mem = stats.global_skew(df, "offset")
    skew_disk = stats.global_skew(tmp_path, "offset", max_rows=100)
    pd.testing.assert_frame_equal(skew_mem, skew_disk)


def test_global_and_local_skew() -> None:
    errors = np.array([[[0.0, 0.0], [1.0, 3.0], [-2.0, 4.0]]])  # one run, 3 nodes, k = 0, 1
    df = table(errors, "time")
    g = stats.global_skew(df)
    assert g["global_skew"].tolist() == [3.0, 4.0]
    path = stats.local_skew(df, [(0, 1), (1, 2)])  # the 0–1–2 path: |1−0|, |−2−1| | |3−0|, |4−3|
    assert path["local_skew"].tolist() == [3.0, 3.0]
    edges = pd.DataFrame({"run": [0, 0], "k": [0, 1], "u": [0, 0], "v": [2, 1]})
    assert stats.local_skew(df, edges)["local_skew"].tolist() == [2.0, 3.0]


def test_graph_edges_from_markov_ids() -> None:
    topo = pd.DataFrame({"run": [0, 0, 1], "t": [0.0, 2.0, 0.0], "graph_id": [1, 0, 1], "n_edges": [2, 1, 2]})
    e = stats.graph_edges(topo, [[(0, 1)], [(1, 2), (2, 3)]], iteration_s=2.0)
    got = sorted(map(tuple, e.to_numpy().tolist()))
    assert got == [(0, 0, 1, 2), (0, 0, 2, 3), (0, 1, 0, 1), (1, 0, 1, 2), (1, 0, 2, 3)]


def test_time_error_from_clock_estimates() -> None:
    """α = 1 + 1e-4, β = 0.5 s; estimates off by δ log-skew and δβ: t̂ − t = ((α − α̂)t + β − β̂)/α̂."""
    alpha, beta, t = 1 + 1e-4, 0.5, 100.0
    rows = []
    for q, est, truth in [("log_skew", np.log(alpha) + 1e-6, np.log(alpha)), ("offset", beta + 2e-6, beta)]:
        rows.append({"run": 0, "node": 1, "quantity": q, "k": 1, "t": t, "estimate": est, "truth": truth})
    df = pd.DataFrame(rows).assign(error=lambda d: d["estimate"] - d["truth"])
    out = stats.time_error(df)
    a_hat = np.exp(np.log(alpha) + 1e-6)
    expected = ((alpha - a_hat) * t - 2e-6) / a_hat
    assert out["error"].iloc[0] == pytest.approx(expected, rel=1e-6)
    assert out["error_us"].iloc[0] == pytest.approx(expected * 1e6, rel=1e-6)
    # skew-compensated: τ = α(t + y), t̂ = τ/α̂ − ŷ
    df2 = df.assign(truth=[np.log(alpha), beta / alpha], estimate=[np.log(alpha), beta / alpha + 3e-6])
    out2 = stats.time_error(df2.assign(error=df2["estimate"] - df2["truth"]), "skew_compensated")
    assert out2["error"].iloc[0] == pytest.approx(-3e-6, rel=1e-6)


def test_time_to_accuracy() -> None:
    # node 0 across 2 runs: k = 0..4 → rmse 4, 2, 0.5, 2, 0.5 (below 1 at k = 2, but not for good)
    e0 = np.array([[4.0, 2, 0.5, 2, 0.5], [-4.0, -2, -0.5, -2, -0.5]])
    e1 = np.array([[1.0, 0.1, 0.1, 0.1, 5.0], [1.0, 0.1, 0.1, 0.1, 5.0]])  # node 1 ends out of range
    df = table(np.stack([e0, e1], axis=1))
    out = stats.time_to_accuracy(df, 1.0).set_index("node")
    assert out.loc[0, "k"] == 4 and out.loc[0, "reached"]
    assert not out.loc[1, "reached"] and np.isnan(out.loc[1, "k"])
    runs = stats.time_to_accuracy(df, 1.0, per_run=True)
    assert runs[runs["node"] == 0]["k"].tolist() == [4.0, 4.0]
    assert stats.time_to_accuracy(df, 3.0, statistic="abs_mean").set_index("node").loc[0, "k"] == 0


def test_bad_input(tmp_path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        stats.error_stats(tmp_path / "missing")
    with pytest.raises(ConfigError, match=r"missing columns \['error'\]"):
        stats.error_stats(pd.DataFrame({"node": [0], "quantity": ["x"], "k": [0], "t": [0.0]}))
    with pytest.raises(ConfigError, match="threshold must be > 0"):
        stats.time_to_accuracy(table(np.zeros((1, 1, 1))), 0.0)
