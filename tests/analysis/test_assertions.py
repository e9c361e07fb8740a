"""analysis.assertions: each helper passes when it should and fails with one exact, readable line."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

import netsim
from analysis import theory
from analysis.assertions import assert_converges_to_theory, assert_recovers_within, assert_time_error_within
from netsim.validate import ConfigError

COLUMNS = ["run", "node", "quantity", "k", "t", "estimate", "truth", "error"]


def time_rows(errors_us: dict[tuple[int, int], list[float]], t0: float = 0.0) -> pd.DataFrame:
    """Hand-made ``time`` rows: samples at t = t0, t0 + 1, … with the given errors (µs)."""
    rows = []
    for (run, node), errs in errors_us.items():
        for k, e in enumerate(errs):
            t = t0 + k
            rows.append((run, node, "time", k, t, t + e * 1e-6, t, e * 1e-6))
    return pd.DataFrame(rows, columns=COLUMNS)


ERRORS = {
    (0, 0): [0.0, 0.0, 0.0, 0.0, 0.0],
    (0, 1): [900.0, 40.0, -30.0, 20.0, 10.0],
    (0, 2): [500.0, 60.0, -75.5, 45.0, 30.0],
    (1, 1): [800.0, 20.0, 10.0, -219.455, 49.0],
    (1, 2): [700.0, 10.0, 10.0, 10.0, 10.0],
}


def test_time_error_within_passes_and_fails_exactly() -> None:
    est = time_rows(ERRORS)
    assert_time_error_within(est, 220.0, after_s=1.0)  # the 900 µs start is before after_s
    assert_time_error_within(est, 80.0, after_s=1.0, nodes=[2])
    with pytest.raises(AssertionError) as info:
        assert_time_error_within(est, 50.0, after_s=1.0)
    assert str(info.value) == (
        "time error beyond ±50 µs after t = 1 s: worst node 1 in run 1 at t = 3 s (k = 3): -219.5 µs; "
        "3 of 20 samples out (2 nodes, 2 runs)"
    )


def test_time_error_within_counts_a_missing_estimate_as_worst() -> None:
    errs = {(0, 1): [1.0, 2.0, math.nan], (0, 2): [1.0, 300.0, 1.0]}
    with pytest.raises(AssertionError) as info:
        assert_time_error_within(time_rows(errs), 10.0)
    assert str(info.value) == (
        "time error beyond ±10 µs after t = 0 s: worst node 1 in run 0 at t = 2 s (k = 2): "
        "no estimate (NaN); 2 of 6 samples out (2 nodes, 1 run)"
    )


def test_time_error_within_on_des_results_from_the_fixture(clocknet_scenario) -> None:
    scenario = clocknet_scenario("des-rwp50", nodes=8, iterations=12)
    assert scenario.n_nodes == 8 and scenario.section("run")["runs"] == 1
    results = netsim.run(scenario)
    t = results.estimates.query("quantity == 'time' and t >= 60")
    worst_us = 1e6 * t.error.abs().max()
    assert_time_error_within(results, worst_us * 1.001, after_s=60.0)
    with pytest.raises(AssertionError, match=r"^time error beyond ±1e-06 µs after t = 60 s: worst node \d+"):
        assert_time_error_within(results, 1e-6, after_s=60.0)


def test_time_error_within_refuses_a_window_without_samples() -> None:
    with pytest.raises(AssertionError, match=r"^no time-error samples at t >= 99 s to check$"):
        assert_time_error_within(time_rows(ERRORS), 1.0, after_s=99.0)


PAPER = {"estimator.iterations": 60, "estimator.initial_log_skew": 0.01, "estimator.initial_offset": 0.1}


def test_converges_to_theory_passes_on_the_paper_example(clocknet_scenario) -> None:
    # 400 runs, 2 quantities × 3 nodes × (mean, variance) = 12 comparisons at 4 SE: P(false alarm) ≈ 8e-4
    scenario = clocknet_scenario("paper-4node", iterations=60, runs=400, seed=3, overrides=PAPER)
    results = netsim.run(scenario)
    assert_converges_to_theory(results)
    assert_converges_to_theory(results, ks=[40, 50, 60], sigmas=5)


def test_converges_to_theory_catches_a_wrong_noise_level(clocknet_scenario) -> None:
    """Runs with noise variance 4e-4 judged against the theory of 1e-4: the variance is 4× off."""
    claimed = clocknet_scenario("paper-4node", iterations=60, runs=400, seed=3, overrides=PAPER)
    noisy = netsim.run(netsim.load_scenario(claimed, overrides={"measurement.noise_var": 4e-4}))
    with pytest.raises(AssertionError) as info:
        assert_converges_to_theory(dataclasses.replace(noisy, scenario=claimed))
    text = str(info.value)
    assert text.startswith("Monte Carlo disagrees with the theory beyond 4 standard errors: worst node ")
    assert " error variance at k = 60 (t = 60 s) over 400 runs: " in text and "\n" not in text


def test_converges_to_theory_exact_message() -> None:
    """A 2-node static line: node 1's errors at the last k are hand-made with the theory's variance."""
    spec = {"network": {"nodes": 2}, "topology": {"kind": "static", "edges": [[0, 1]]}}
    spec["estimator"] = {"iterations": 5, "initial_log_skew": 0.0}
    scenario = netsim.load_scenario({**spec, "network": {"nodes": 2, "skew_ppm": [0.0, 100.0]}})
    system = theory.from_scenario(scenario)
    e0, p0 = theory.initial_conditions(scenario)
    curve = system.transient(5, initial_mean=e0, initial_distribution=p0)
    th_mean, th_var = float(curve.mean.loc[5, 1]), float(curve.variance.loc[5, 1])
    d = math.sqrt(3 * th_var / 4)  # four runs ±d: sample variance 4d²/3 = th_var exactly
    rows = []
    for run, sign in enumerate([-1, 1, -1, 1]):
        for k in range(6):
            e = 1.0 + sign * d if k == 5 else float(curve.mean.loc[k, 1])
            rows += [
                (run, 0, "log_skew", k, float(k), 0.0, 0.0, 0.0),
                (run, 1, "log_skew", k, float(k), e, 0.0, e),
            ]
    results = SimpleNamespace(scenario=scenario, engine="fast", estimates=pd.DataFrame(rows, columns=COLUMNS))
    se = math.sqrt(th_var / 4)
    z = abs(1.0 - th_mean) / se
    with pytest.raises(AssertionError) as info:
        assert_converges_to_theory(results, quantities=["log_skew"])
    assert str(info.value) == (
        "Monte Carlo disagrees with the theory beyond 4 standard errors: worst node 1, log_skew error mean "
        f"at k = 5 (t = 5 s) over 4 runs: 1 ± {se:.2g} vs theory {th_mean:.4g} ({z:.1f} SE); "
        "1 of 2 comparisons out"
    )
    with pytest.raises(
        ConfigError, match="the theory models the fast engine's iterations; these come from the des"
    ):
        assert_converges_to_theory(
            SimpleNamespace(scenario=scenario, engine="des", estimates=results.estimates)
        )


FAULTS = pd.DataFrame(
    [
        (0, 0, 2.0, 4.0, "crash", 1, "{}"),
        (1, 0, 3.0, 3.0, "clock_step", 2, "{}"),
    ],
    columns=["run", "fault", "t_start", "t_end", "kind", "node", "params"],
)


def test_recovers_within_passes_and_fails_exactly() -> None:
    errs = {
        (0, 1): [0, 0, 900, 900, 900, 50, 5, 5, 5, 5],  # back within 100 µs at t = 5: 1 s after the crash
        (0, 2): [0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
        (1, 1): [0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
        (1, 2): [0, 0, 0, 500, 400, 300, 200, 150, 90, 20],  # step at 3: back at t = 8, 5 s after
    }
    est = time_rows(errs)
    assert_recovers_within(est, FAULTS, within_s=5.0, threshold_us=100.0)
    with pytest.raises(AssertionError) as info:
        assert_recovers_within(est, FAULTS, within_s=2.0, threshold_us=100.0)
    assert str(info.value) == (
        "no recovery to ±100 µs within 2 s: worst node 2 in run 1 after fault 0 (clock_step, from t = 3 s) "
        "is back only at t = 8 s, 5 s after; 1 of 4 (run, fault, node) cases too slow"
    )
    with pytest.raises(AssertionError) as info:
        assert_recovers_within(est, FAULTS, within_s=5.0, threshold_us=10.0)
    assert str(info.value) == (
        "no recovery to ±10 µs within 5 s: worst node 2 in run 1 after fault 0 (clock_step, from t = 3 s) "
        "is still out at its last sample, t = 9 s: +20 µs; 1 of 4 (run, fault, node) cases too slow"
    )


def test_recovers_within_takes_the_faults_from_the_results_and_refuses_none() -> None:
    est = time_rows({(0, 1): [0.0] * 10})
    assert_recovers_within(SimpleNamespace(estimates=est, faults=FAULTS), within_s=0.0, threshold_us=1.0)
    with pytest.raises(ConfigError, match=r"^faults: pass the faults table \(these results carry none\)$"):
        assert_recovers_within(SimpleNamespace(estimates=est), within_s=1.0, threshold_us=1.0)


def test_fixture_gives_small_seeded_scenarios(clocknet_scenario) -> None:
    small = clocknet_scenario("paper-rwp100")
    assert small.n_nodes == 12 and small.section("estimator")["iterations"] == 30
    assert small.section("run")["runs"] == 50 and small.section("run")["seed"] == 0
    area = np.array(small.section("topology")["area_m"])
    np.testing.assert_allclose(area * area / 12, 1000.0 * 1000.0 / 100)  # same density as the built-in
    again = netsim.run(clocknet_scenario("paper-rwp100", seed=4)).estimates
    pd.testing.assert_frame_equal(again, netsim.run(clocknet_scenario("paper-rwp100", seed=4)).estimates)
    assert not again.equals(netsim.run(small).estimates)
    kept = clocknet_scenario("paper-4node", overrides={"measurement.noise_var": 4e-4})
    assert kept.n_nodes == 4 and kept.section("measurement")["noise_var"] == 4e-4


def test_fixture_keeps_the_faults_in_place(clocknet_scenario) -> None:
    """faults-rwp (900 s, 30 nodes, faults at 300–700 s) cut to 150 s and 12 nodes: each fault at
    the same fraction of the run, the blackout's corner scaled with the area, the clock step of
    node 12 (gone) dropped — and it runs."""
    small = clocknet_scenario("faults-rwp")
    assert small.section("run")["duration_s"] == 150.0
    faults = small.to_dict()["faults"]
    region = faults[1].pop("region_m")
    assert faults == [
        {"kind": "crash", "nodes": [0], "at_s": 50.0, "duration_s": 20.0},
        {"kind": "blackout", "at_s": 80.0, "duration_s": 10.0},
        {"kind": "frequency_step", "nodes": [7], "ppm": 5.0, "at_s": 100.0},
    ]
    assert region == pytest.approx(
        [0.0, 0.0, 200.0 * math.sqrt(12 / 30), 200.0 * math.sqrt(12 / 30)], rel=1e-12
    )
    res = netsim.run(small)
    assert res.faults.kind.tolist() == ["crash", "blackout", "frequency_step"]


def test_fixture_shrinks_a_slew_with_the_run(clocknet_scenario) -> None:
    """Two 10 ms slews at 100 ppm (100 s each) at 100 s and 300 s of a 600 s run: cut to 300 s
    they start at 50 s and 150 s and absorb at 200 ppm in 50 s — still apart, as in the file."""
    spec = netsim.load_scenario("des-rwp50").to_dict()
    step = {"kind": "clock_step", "nodes": [3], "offset_s": 0.01, "slew_ppm": 100.0}
    spec["faults"] = [{**step, "at_s": 100.0}, {**step, "at_s": 300.0}]
    small = clocknet_scenario(spec)
    assert small.duration_s == 300.0
    assert small.to_dict()["faults"] == [
        {**step, "slew_ppm": 200.0, "at_s": 50.0},
        {**step, "slew_ppm": 200.0, "at_s": 150.0},
    ]


def test_fixture_keeps_the_faults_of_a_graph_it_does_not_cut(clocknet_scenario) -> None:
    """A static 20-node chain keeps its 20 nodes, so its faults keep theirs (15, 17), at the same
    fraction of the run."""
    spec = {
        "network": {"nodes": 20, "references": [0]},
        "topology": {"kind": "static", "edges": [[u, u + 1] for u in range(19)]},
        "estimator": {"iterations": 100},
        "faults": [
            {"kind": "crash", "nodes": [15], "at_s": 50.0, "duration_s": 10.0},
            {"kind": "clock_step", "nodes": [3, 17], "offset_s": 0.01, "at_s": 70.0},
        ],
    }
    small = clocknet_scenario(spec)
    assert small.n_nodes == 20
    assert small.to_dict()["faults"] == [
        {"kind": "crash", "nodes": [15], "at_s": 15.0, "duration_s": 3.0},
        {"kind": "clock_step", "nodes": [3, 17], "offset_s": 0.01, "at_s": 21.0},
    ]


def test_fixture_caps_a_slew_at_the_skew_rule_with_a_smaller_offset(clocknet_scenario) -> None:
    """5 s slews at 50 000 ppm (100 s each) in an 1800 s run cut to 300 s: the rate would be
    300 000 ppm, past ±MAX_SKEW_PPM = 100 000; at that rate the offset shrinks to 5/3 s, so the
    span is still 100 s / 6 and the two slews stay apart."""
    spec = netsim.load_scenario("des-rwp50", overrides={"estimator.iterations": 180}).to_dict()
    step = {"kind": "clock_step", "nodes": [1], "offset_s": 5.0, "slew_ppm": 50_000.0}
    spec["faults"] = [{**step, "at_s": 100.0}, {**step, "at_s": 250.0}]
    faults = clocknet_scenario(spec).to_dict()["faults"]
    assert [f["slew_ppm"] for f in faults] == [100_000.0, 100_000.0]
    assert [f["offset_s"] for f in faults] == pytest.approx([5.0 / 3, 5.0 / 3], rel=1e-12)
    assert [f["at_s"] for f in faults] == pytest.approx([100.0 / 6, 250.0 / 6], rel=1e-12)


def test_fixture_keeps_a_reference_it_would_cut_as_node_0(clocknet_scenario) -> None:
    """des-rwp50 with node 30 the reference, cut to 12 nodes: 30 and 0 trade ids, so node 0 is the
    reference with node 30's skew, crash and recorded rows; old node 0's clock step and row (now
    node 30's) go with the cut; the other ids stay."""
    spec = netsim.load_scenario("des-rwp50").to_dict()
    spec["network"]["references"] = [30]
    spec["network"]["skew_ppm"] = [float(u) for u in range(50)]
    spec["faults"] = [
        {"kind": "crash", "nodes": [30], "at_s": 300.0, "duration_s": 60.0},
        {"kind": "clock_step", "nodes": [0], "offset_s": 0.01, "at_s": 300.0},
        {"kind": "frequency_step", "nodes": [5, 30], "ppm": 2.0, "at_s": 300.0},
    ]
    spec["record"]["nodes"] = [0, 5, 30]
    small = clocknet_scenario(spec).to_dict()
    assert small["network"]["references"] == [0]
    assert small["network"]["skew_ppm"] == [30.0, *map(float, range(1, 12))]
    assert [(f["kind"], f["nodes"]) for f in small["faults"]] == [("crash", [0]), ("frequency_step", [5, 0])]
    assert sorted(small["record"]["nodes"]) == [0, 5]
    ref = netsim.run(clocknet_scenario(spec)).estimates
    assert ref.node.unique().tolist() == [0, 5]
