"""The free-running clock: its time error is the clock's own law, (α_u − 1)t + β_u."""

from __future__ import annotations

import numpy as np
import pytest

import netsim
from netsim import rng
from netsim.clock import Clock, Drift
from protocols.free import Free

SKEWS = [0.0, 40.0, -25.0, 60.0]
OFFSETS = [0.0, 0.2, -0.1, 5e-3]


def spec(**extra: dict) -> dict:
    base = {
        "network": {"nodes": 4, "references": [0], "skew_ppm": SKEWS, "offset_s": OFFSETS},
        "topology": {"kind": "static", "edges": [[0, 1], [1, 2], [2, 3]]},
        "protocol": {"name": "free"},
        "run": {"duration_s": 120.0},
        "record": {"sample_s": 0.5},
    }
    for key, value in extra.items():
        base[key] = {**base.get(key, {}), **value}
    return base


def test_static_clocks_time_error_is_skew_times_t_plus_offset() -> None:
    res = netsim.run(spec(), runs=2, seed=3)
    assert res.engine == "des"  # a non-relative protocol defaults to the packet-level engine
    t_rows = res.estimates[res.estimates.quantity == "time"]
    assert set(res.estimates.quantity) == {"time"}
    assert len(t_rows) == 2 * 4 * 241  # samples 0, 0.5, …, 120 s on every node of both runs
    expected = np.array(SKEWS)[t_rows.node] * 1e-6 * t_rows.t + np.array(OFFSETS)[t_rows.node]
    np.testing.assert_allclose(t_rows.error, expected, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(t_rows.truth, t_rows.t)
    np.testing.assert_array_equal(t_rows.t, t_rows.k * 0.5)
    assert len(res.messages) == 0  # free sends nothing


def test_the_observer_reads_without_jitter_or_ticks() -> None:
    """Read jitter and tick resolution change what a node reads, not the observer's exact L = τ(t)."""
    plain = netsim.run(spec(), seed=3).estimates
    noisy = netsim.run(spec(clocks={"read_jitter_s": 1e-6, "resolution_s": 1e-4}), seed=3).estimates
    np.testing.assert_array_equal(plain.error.to_numpy(), noisy.error.to_numpy())


def test_with_drift_the_error_follows_the_clocks_law() -> None:
    """τ(t) − t from the clock's own piecewise-linear law: per change interval the slope is α_i − 1,
    α_i a bounded random walk; the engine's clock is the one on stream ("des", run) → ("clock", u)."""
    drift = {"step_std_ppm": 3.0, "change_interval_s": 4.0, "bounds_ppm": [-100.0, 100.0]}
    seed, runs = 11, 2
    res = netsim.run(spec(clocks={"drift": drift}), runs=runs, seed=seed)
    e = res.estimates
    law = Drift(3.0, 4.0, (-100.0, 100.0))
    for run in range(runs):
        for u in range(4):
            rows = e[(e.run == run) & (e.node == u)].sort_values("k")
            stream = rng.child(rng.seed_sequence(seed, "des", run), "clock", u)
            clock = Clock(SKEWS[u], OFFSETS[u], drift=None if u == 0 else law, seed=stream)
            t = rows.t.to_numpy()
            expected = np.array([clock.local(x) for x in t]) - t
            np.testing.assert_allclose(rows.error.to_numpy(), expected, rtol=0, atol=1e-9)
            # piecewise linear: within change interval i the error grows at α_i − 1
            slopes = np.diff(rows.error.to_numpy()) / np.diff(t)
            segment = np.floor(t[:-1] / 4.0)
            inside = segment == np.floor((t[1:] - 1e-9) / 4.0)
            alphas = np.array([clock.skew_at(x) for x in t[:-1]])
            np.testing.assert_allclose(slopes[inside], alphas[inside] - 1, rtol=0, atol=1e-9)
            if u > 0:
                assert len(np.unique(np.round(alphas, 12))) > 5  # it does drift
            assert ((alphas - 1) * 1e6 >= -100 - 1e-9).all() and ((alphas - 1) * 1e6 <= 100 + 1e-9).all()


def test_free_is_an_application_with_the_identity_logical_clock() -> None:
    from netsim import NodeInfo

    app = Free(NodeInfo(node=3, reference=False, seed=np.random.SeedSequence(0)))
    assert app.logical_time(12.5) == 12.5
    assert app.kinds == ()


@pytest.mark.parametrize(
    "field, value, text",
    [
        ("run", {"duration_s": 0}, "run.duration_s must be > 0"),
        ("run", {"duration_s": "long"}, "run.duration_s must be a number"),
        ("record", {"sample_s": -1.0}, "record.sample_s must be > 0"),
        ("protocol", {"bogus": 1}, "unknown key protocol.bogus"),
    ],
)
def test_bad_durations_and_parameters_name_the_field(field: str, value: dict, text: str) -> None:
    with pytest.raises(netsim.ConfigError, match=text) as info:
        netsim.run(spec(**{field: value}))
    assert "\n" not in str(info.value)
