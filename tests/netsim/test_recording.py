"""Bounded recording: record.every_k, record.nodes and record.estimates = "moments".

Tolerance of the moments comparisons: both sides are floating-point computations of the
same sums, each with rounding ≈ eps·(mean² + var) for second-order statistics (the mean
itself is rounded to eps·|mean|), so a statistic is compared to 1e-12 relative to
max(|value|, its scale): √mse for first-order ones (mean, mean_se, rmse), mse for the
second-order ones (var, mse, var_se, mse_se). A wrong merge formula (a missing δ term,
n instead of n − 1) is off by ≥ 1/n ≈ 3 % here.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import netsim
from analysis import moments, stats
from netsim import ConfigError
from netsim.lab import cost
from netsim.lab.engines import run
from netsim.lab.experiment import Experiment, read_table
from netsim.lab.scenario import load_scenario

FIRST = ("mean", "mean_se", "rmse")
SECOND = ("var", "mse", "var_se", "mse_se")
DES = {
    "network": {"nodes": 5, "references": [0], "skew_ppm": {"uniform": [-50, 50]}},
    "topology": {"kind": "static", "edges": [[0, 1], [1, 2], [2, 3], [3, 4], [0, 4]]},
    "estimator": {"iterations": 9},
    "run": {"engine": "des"},
    "channel": {"delay": {"kind": "exponential", "mean_s": 1e-3}, "loss": {"kind": "bernoulli", "p": 0.2}},
}


def crashed_line(duration_s: float, iterations: int) -> dict:
    """A 4-node line (reference 0) whose node 2 crashes at 3 s for ``duration_s``."""
    return {
        "network": {"nodes": 4, "references": [0]},
        "topology": {"kind": "static", "edges": [[0, 1], [1, 2], [2, 3]]},
        "estimator": {"iterations": iterations},
        "faults": [{"kind": "crash", "nodes": [2], "at_s": 3.0, "duration_s": duration_s}],
    }


def same_stats(full: pd.DataFrame, summed: pd.DataFrame) -> None:
    """error_stats from rows (``full``) and from moments (``summed``) agree (see the module doc)."""
    keys = ["quantity", "node", "k"]
    a = full.sort_values(keys, ignore_index=True)
    b = summed.sort_values(keys, ignore_index=True)
    assert len(a) == len(b) > 0
    assert (a["quantity"].astype(str) == b["quantity"].astype(str)).all()
    assert (a[["node", "k", "n"]].to_numpy() == b[["node", "k", "n"]].to_numpy()).all()
    scale2 = a["mse"].to_numpy()
    for cols, scale in ((FIRST, np.sqrt(scale2)), (SECOND, scale2), (("t",), np.abs(a["t"].to_numpy()))):
        for c in cols:
            x, y = a[c].to_numpy(float), b[c].to_numpy(float)
            both_nan = np.isnan(x) & np.isnan(y)
            ok = both_nan | (np.abs(x - y) <= 1e-12 * np.maximum(np.abs(x), scale))
            assert ok.all(), (c, a[~ok].head(), b[~ok].head())
    for q in ("q5", "q50", "q95"):  # quantiles need rows
        assert b[q].isna().all()


def test_fast_moments_equal_full_rows_across_batches() -> None:
    sc = load_scenario("paper-4node")
    summed_sc = load_scenario("paper-4node", overrides={"record.estimates": "moments"})
    full = run(sc, runs=30, seed=3, batch_runs=7)  # 5 batches, the last of 2 runs
    summed = run(summed_sc, runs=30, seed=3, batch_runs=7)
    assert summed.estimates.empty
    # leaves of 7 runs; the tree's whole nodes: [0, 28) and [28, 35), one row per cell each
    assert summed.moments.groupby(["run", "span"]).size().to_dict() == {
        (0, 28): 2 * 4 * 201,
        (28, 7): 2 * 4 * 201,
    }
    same_stats(stats.error_stats(full.estimates), stats.error_stats(summed.moments))


def test_moments_of_an_experiment_across_tasks_and_the_process_executor(tmp_path) -> None:
    spec = load_scenario("paper-4node", overrides={"estimator.iterations": 40, "record.estimates": "moments"})
    out = Experiment(spec, runs=42, seed=5, batch_runs=6, task_runs=12).run(
        tmp_path / "m", executor="process", workers=2, quiet=True
    )
    parts = read_table(out, "moments")
    assert parts["run"].nunique() == 4  # one part per task (12, 12, 12, 6 runs)
    assert sorted(parts.groupby("run")["n"].first()) == [6, 12, 12, 12]
    rows = load_scenario("paper-4node", overrides={"estimator.iterations": 40})
    full = run(rows, runs=42, seed=Experiment(rows, runs=42, seed=5).point_seed(0), batch_runs=6)
    same_stats(stats.error_stats(full.estimates), stats.error_stats(out / "point-000"))
    same_stats(stats.error_stats(full.estimates), stats.error_stats(parts))
    with pytest.raises(ConfigError, match="bin_s needs estimates rows"):
        stats.error_stats(parts, bin_s=2.0)


def test_des_moments_equal_full_rows_time_and_protocol_quantities() -> None:
    full = run(DES, runs=6, seed=2)
    summed = run({**DES, "record": {"estimates": "moments"}}, runs=6, seed=2)
    assert summed.estimates.empty and set(summed.moments["quantity"].astype(str)) == {
        "time",
        "log_skew",
        "offset",
    }
    same_stats(stats.error_stats(full.estimates), stats.error_stats(summed.moments))
    pd.testing.assert_frame_equal(full.messages, summed.messages)  # nothing else changes


def test_merge_is_exact_for_any_split() -> None:
    """Parts of 1, 2, … rows merge to the two-pass moments of all rows (1e-12 of the scale)."""
    rng = np.random.default_rng(0)
    e = 5.0 + rng.standard_normal(101) * 1e-3  # |mean| ≫ sd: raw power sums would cancel
    rows = pd.DataFrame(
        {"run": np.arange(101), "node": 0, "quantity": "x", "k": 0, "t": 1.0, "estimate": e, "truth": 0.0}
    ).assign(error=e)
    whole = moments.from_rows(rows)
    cuts = [0, 1, 3, 40, 41, 101]
    parts = pd.concat([moments.from_rows(rows.iloc[a:b]) for a, b in zip(cuts, cuts[1:])])
    merged = moments.merge(parts)
    d = e - e.mean()
    expect = {
        "error_sum": e.sum(),
        "error_m2": (d**2).sum(),
        "error_m3": (d**3).sum(),
        "error_m4": (d**4).sum(),
    }
    for c, v in expect.items():
        assert merged[c].iloc[0] == pytest.approx(
            v, rel=1e-9, abs=1e-12 * abs(e.mean()) ** int(c[-1] if c[-1].isdigit() else 1)
        )
        assert whole[c].iloc[0] == pytest.approx(merged[c].iloc[0], rel=1e-9, abs=1e-15)


def test_every_k_and_nodes_fast_keep_exactly_the_rows_asked() -> None:
    sc = load_scenario("paper-4node", overrides={"estimator.iterations": 23})
    full = run(sc, runs=5, seed=1, batch_runs=2).estimates
    cut = run(
        load_scenario(sc.spec, overrides={"record.every_k": 5, "record.nodes": [3, 1]}),
        runs=5,
        seed=1,
        batch_runs=2,
    ).estimates
    assert sorted(set(cut["k"])) == [0, 5, 10, 15, 20, 23]  # multiples of 5, plus the last
    assert set(cut["node"]) == {1, 3}
    expect = full[full["k"].isin([0, 5, 10, 15, 20, 23]) & full["node"].isin([1, 3])]
    pd.testing.assert_frame_equal(
        cut.reset_index(drop=True), expect.reset_index(drop=True), check_categorical=False
    )


def test_every_k_and_nodes_des_keep_exactly_the_rows_asked() -> None:
    full = run(DES, runs=3, seed=4)
    cut = run({**DES, "record": {"every_k": 4, "nodes": [0, 2, 4]}}, runs=3, seed=4)
    f = full.estimates
    last = f.groupby(["run", "node", "quantity"], observed=True)["k"].transform("max")
    keep = f["node"].isin([0, 2, 4]) & ((f["k"] % 4 == 0) | (f["k"] == last))
    keys = ["run", "node", "quantity", "k"]
    expect = f[keep].sort_values(keys, ignore_index=True)
    got = cut.estimates.sort_values(keys, ignore_index=True)
    assert (
        (got["k"] % 4 == 0)
        | (got["k"] == got.groupby(["run", "node", "quantity"], observed=True)["k"].transform("max"))
    ).all()
    pd.testing.assert_frame_equal(got, expect, check_categorical=False)
    for name in ("messages", "measurements", "topology"):  # the other tables are untouched
        pd.testing.assert_frame_equal(getattr(cut, name), getattr(full, name))


def test_cost_counts_the_rows_kept_and_moments_do_not_grow_with_runs() -> None:
    sc = load_scenario("paper-4node", overrides={"record.every_k": 10, "record.nodes": [1, 2]})
    res = run(sc, runs=8, seed=0, batch_runs=4)
    assert cost.estimate(sc, 8, "fast", 4).rows["estimates"] == len(res.estimates) == 8 * 2 * 2 * 21
    summed = load_scenario(
        "paper-rwp100", overrides={"record.estimates": "moments", "record.topology": False}
    )
    small, big = cost.estimate(summed, 100, "fast"), cost.estimate(summed, 10**6, "fast")
    assert small.rows["moments"] == big.rows["moments"] == 2 * 100 * 201
    assert big.peak_bytes == small.peak_bytes < 50e6  # a million runs in megabytes
    assert big.scaled(100).peak_bytes == small.peak_bytes
    got = run(load_scenario("paper-4node", overrides={"record.estimates": "moments"}), runs=3)
    assert cost.estimate(got.scenario, 3, "fast").rows["moments"] == len(got.moments)


@pytest.mark.parametrize(
    "record, rule",
    [
        ({"estimates": "sums"}, "record.estimates must be true, false or 'moments'"),
        ({"every_k": 0}, "record.every_k"),
        ({"nodes": [0, 7]}, r"record.nodes\[1\] = 7 is not a node id"),
        ({"nodes": []}, "record.nodes must be a non-empty list"),
        ({"nodes": [1, 1]}, "record.nodes must not repeat"),
    ],
)
def test_bad_record_fields_are_one_line_errors(record, rule) -> None:
    with pytest.raises(ConfigError, match=rule):
        netsim.load_scenario({**DES, "record": record})


def test_the_report_works_on_moments(tmp_path) -> None:
    from analysis.report import write_report

    spec = load_scenario("paper-4node", overrides={"estimator.iterations": 30, "record.estimates": "moments"})
    out = Experiment(spec, runs=20, seed=1, batch_runs=10).run(tmp_path / "r", quiet=True)
    write_report(out)
    md = (out / "report" / "report.md").read_text()
    assert "Errors at the last iteration (k = 30)" in md and "Fig. 3" in md
    assert "Error moments against k (Fig. 3), against theory" in md  # a Markov scenario has theory
    assert "Fig. 5" not in md  # per-run figures need rows


def test_a_report_without_theory_says_why_and_does_not_claim_it(tmp_path) -> None:
    from analysis.report import write_report

    overrides = {"network.nodes": 8, "estimator.iterations": 5, "record.estimates": "moments"}
    spec = load_scenario("paper-rwp100", overrides=overrides)
    out = Experiment(spec, runs=4, seed=1, batch_runs=4).run(tmp_path / "r", quiet=True)
    write_report(out)
    md = (out / "report" / "report.md").read_text()
    assert "Error moments against k (Fig. 3)\n" in md and "against theory" not in md
    assert "No theory curves: the MJLS theory needs a finite set of graphs" in md


def test_fast_moments_skip_a_crashed_node_like_full_rows() -> None:
    """A crash's NaN estimates are not samples: the sums count what full rows count (n = non-NaN)."""
    spec = crashed_line(duration_s=4.0, iterations=12)
    full = run(load_scenario(spec), runs=9, seed=1, batch_runs=4)
    summed = run(load_scenario({**spec, "record": {"estimates": "moments"}}), runs=9, seed=1, batch_runs=4)
    assert full.estimates["error"].isna().any()  # the node is down for some k
    rows = stats.error_stats(full.estimates)
    same_stats(rows[rows["n"] > 0], stats.error_stats(summed.moments))


def test_the_report_draws_recorded_nodes_only(tmp_path) -> None:
    """paper-4node reports nodes [1, 3]; with record.nodes = [2, 3] it draws node 3 (no rows for node 1)."""
    from analysis.report import write_report

    spec = load_scenario("paper-4node", overrides={"record.nodes": [2, 3], "estimator.iterations": 10})
    out = Experiment(spec, runs=3).run(tmp_path / "r", quiet=True)
    write_report(out)
    figures = sorted(p.name for p in (out / "report").glob("fig3-*.png"))
    assert figures and all("node3" in name for name in figures), figures


def test_a_moments_report_with_faults_says_recovery_needs_rows(tmp_path) -> None:
    from analysis.report import write_report

    spec = {**crashed_line(duration_s=2.0, iterations=10), "record": {"estimates": "moments"}}
    out = Experiment(spec, runs=3).run(tmp_path / "m", quiet=True)
    text = write_report(out).path.read_text()
    assert "1 faults scheduled; their recovery times need full rows" in text


def _merged(out) -> pd.DataFrame:
    return moments.merge(read_table(out, "moments"))


@pytest.mark.parametrize(
    "spec, runs, batch_runs, layouts",
    [
        ({**DES, "record": {"estimates": "moments"}}, 13, 1, (1, 3, 4, 13)),
        (
            {"_builtin": "paper-4node", "estimator.iterations": 20, "record.estimates": "moments"},
            11,
            2,
            (2, 4, 6, 12),
        ),
    ],
    ids=["des", "fast"],
)
def test_merged_moments_are_the_same_doubles_for_any_task_size(
    tmp_path, spec, runs, batch_runs, layouts
) -> None:
    """The tree of aligned spans fixes the merge order by run, not by task: bit-for-bit equal sums,
    though the stored parts differ (a sequential merge of the tasks' sums differs in the last bits)."""
    if "_builtin" in spec:
        spec = load_scenario(spec.pop("_builtin"), overrides=spec)
    merged, stored = [], []
    for task_runs in layouts:
        exp = Experiment(spec, runs=runs, seed=7, batch_runs=batch_runs, task_runs=task_runs)
        out = exp.run(tmp_path / f"t{task_runs}", quiet=True)
        merged.append(_merged(out))
        stored.append(len(read_table(out, "moments")))
    alone = run(exp.points[0], runs=runs, seed=exp.point_seed(0), batch_runs=batch_runs).moments
    merged.append(moments.merge(alone))
    assert len(set(stored)) > 1  # the layouts did store different parts
    for m in merged[1:]:
        pd.testing.assert_frame_equal(m, merged[0], check_exact=True)


def test_merge_refuses_overlapping_parts_and_reads_parts_without_spans() -> None:
    rows = pd.DataFrame(
        {
            "run": [0, 1, 2],
            "node": 0,
            "quantity": "x",
            "k": 0,
            "t": 1.0,
            "estimate": [1.0, 2.0, 4.0],
            "truth": 0.0,
        }
    ).assign(error=lambda d: d["estimate"])
    a, b = moments.from_rows(rows.iloc[:2]), moments.from_rows(rows.iloc[1:])
    with pytest.raises(ConfigError, match=r"runs \[0, 2\) and \[1, 3\) overlap"):
        moments.merge(pd.concat([a, b]))
    twice = moments.from_rows(rows)
    with pytest.raises(ConfigError, match="two parts of one cell"):
        moments.merge(pd.concat([twice, twice]))
    legacy = pd.concat([moments.from_rows(rows.iloc[i : i + 1]) for i in range(3)]).drop(columns="span")
    got = moments.merge(legacy)
    assert got["n"].iloc[0] == 3 and got["error_sum"].iloc[0] == 7.0
    assert got["error_m2"].iloc[0] == pytest.approx(((rows["error"] - 7 / 3) ** 2).sum(), rel=1e-15)
