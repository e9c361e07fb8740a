"""The radio's scenario fields (netsim.lab.radiospec): one-line refusals, today's path untouched at the
defaults, the fast engine's notice, and FTSP and relative end to end on a dense CSMA network."""

from __future__ import annotations

import itertools
import warnings
from typing import Any

import numpy as np
import pytest

import netsim
from netsim.lab.engines.des import build_world
from netsim.lab.ignored import IgnoredTablesWarning, ignored_tables, warn_ignored
from netsim.lab.scenario import load_scenario
from netsim.medium import RadioPath
from netsim.trace import Trace
from netsim.validate import ConfigError

N = 12


def _dense(channel: dict[str, Any], protocol: dict[str, Any] | None = None, **extra: Any) -> dict[str, Any]:
    return {
        "run": {"runs": 1, "engine": "des", "seed": 2},
        "network": {"nodes": N, "skew_ppm": {"uniform": [-20.0, 20.0]}, "offset_s": {"uniform": [0.0, 0.01]}},
        "topology": {"kind": "static", "edges": [list(e) for e in itertools.combinations(range(N), 2)]},
        "estimator": {"iterations": 20, "iteration_s": 10.0},
        "sync": {"rounds": 4, "spacing_s": 0.5, "start_s": 0.5},
        "channel": channel,
        "protocol": protocol or {"name": "ftsp", "period_s": 2.0},
        **extra,
    }


@pytest.mark.parametrize(
    "channel, message",
    [
        ({"mac": "tdma"}, "channel.mac must be 'none' or 'csma'"),
        ({"timestamp": "sfd"}, "channel.timestamp must be 'app' or 'mac'"),
        ({"mac": "csma", "radio": {"min_be": 6}}, "channel.radio.min_be must be <= max_be"),
        ({"radio": {"max_be": 4}}, "channel.radio.max_be is a CSMA parameter"),
        (
            {"mac": "csma", "delay": {"kind": "constant", "delay_s": 2e-3}},
            "channel.delay: with channel.mac = 'csma'",
        ),
        ({"mac": "csma", "radio": {"capture_db": 6.0}}, "channel.radio.capture_db needs node positions"),
        ({"radio": {"send": {"kind": "uniform", "low_s": 1.0, "high_s": 0.5}}}, "channel.radio.send.high_s"),
        ({"radio": {"frame_bytes": 3}}, "channel.radio.frame_bytes must be >= 6"),
        ({"radio": {"bitrate": 1}}, "unknown key channel.radio.bitrate"),
        (
            {"asymmetry": {"links": [[0, 99, 1e-4]]}},
            r"channel.asymmetry.links\[0\] must name two different nodes",
        ),
        (
            {"asymmetry": {"extra_s": {"uniform": [2e-4, 1e-4]}}},
            "channel.asymmetry.extra_s.uniform must have hi >= lo",
        ),
        ({"asymmetry": {"extra_s": -1.0}}, "channel.asymmetry.extra_s must be"),
    ],
)
def test_bad_radio_fields_are_refused_in_one_line(channel: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError, match=message) as info:
        load_scenario(_dense(channel))
    assert "\n" not in str(info.value)


def test_the_defaults_take_todays_path_with_todays_tables() -> None:
    plain = _dense({})
    explicit = _dense({"timestamp": "app", "mac": "none"})
    assert load_scenario(explicit).radio() is None
    world = build_world(load_scenario(explicit), 0, 0, Trace())
    assert "send" not in vars(world.channel)  # the channel's own send: no radio path
    a, b = netsim.run(plain), netsim.run(explicit)
    for table in ("messages", "estimates"):
        assert getattr(a, table).equals(getattr(b, table)), table


def test_the_fast_engine_names_the_channel_table_it_ignores() -> None:
    spec = _dense({"mac": "csma", "timestamp": "mac"})
    spec["run"]["engine"] = "fast"
    spec["protocol"] = {"name": "relative"}
    scenario = load_scenario(spec)
    assert "channel" in ignored_tables(scenario, "fast")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warn_ignored([scenario], "fast")  # what Experiment / clocknet run say before running
    assert len(netsim.run(spec).messages) == 0  # runs: the fast engine has no packets
    assert any(issubclass(w.category, IgnoredTablesWarning) and "channel" in str(w.message) for w in caught)


@pytest.mark.parametrize("protocol", [{"name": "ftsp", "period_s": 2.0}, {"name": "relative"}])
def test_a_dense_csma_network_with_mac_stamps_runs_and_collides(protocol: dict[str, Any]) -> None:
    spec = _dense({"mac": "csma", "timestamp": "mac", "radio": {"frame_bytes": 60}}, protocol)
    world = build_world(load_scenario(spec), 0, 0, Trace())
    assert isinstance(world.channel.radio_path, RadioPath) and world.channel.radio_path.csma is not None
    res = netsim.run(spec)
    causes = res.messages["cause"].value_counts()
    assert causes.get("collision", 0) > 0 and causes.get("", 0) > 0
    assert set(causes.index) <= {"", "collision", "access", "half_duplex"}
    delivered = res.messages[~res.messages.lost]
    assert (delivered.t_recv > delivered.t_send).all()
    time_rows = res.estimates[(res.estimates.quantity == "time") & (res.estimates.k >= 15)]
    error = time_rows.error.abs().dropna()
    assert len(error) > 0 and np.isfinite(error).all()
    if protocol["name"] == "ftsp":  # mac stamps: µs-level agreement despite ms-scale access delays
        assert error.max() < 1e-4


@pytest.mark.parametrize("timestamp", ["app", "mac"])
def test_a_runs_error_budget_is_the_parts_its_timestamps_saw(timestamp: str) -> None:
    """The ``budget`` table: per run one row per part the stamps see (netsim.radio.SEEN), the
    shares of their summed variance adding to 1. Under ``mac`` the jitter part is j_rx − j_tx of
    two N(0, σ²) captures: variance 2σ², checked within 5 SE of a variance estimate over n
    deliveries (SE ≈ 2σ²·√(2/n)); under ``app`` the send part is U(0, 1 ms): variance 1/12 ms²
    (SE ≈ var·√(0.8/n), the uniform's kurtosis 1.8), and the access part the link's exponential
    delay draw, mean 1 ms + 10 µs (SE 10 µs/√n)."""
    from netsim.radio import SEEN

    sigma = 1e-6
    channel = {
        "timestamp": timestamp,
        "delay": {"kind": "exponential", "mean_s": 1.01e-3, "min_s": 1e-3},
        "radio": {"stamp_jitter_s": sigma},
    }
    spec = _dense(channel)
    spec["run"]["runs"] = 2
    budget = netsim.run(spec).budget
    assert sorted(budget["run"].unique()) == [0, 1]
    for _, rows in budget.groupby("run"):
        assert list(rows["part"].astype(str)) == list(SEEN[timestamp])
        assert rows["share"].sum() == pytest.approx(1.0, rel=1e-12)
        part = rows.set_index(rows["part"].astype(str))
        n = int(part["n"].iloc[0])
        assert n > 1000 and (part["n"] == n).all()
        if timestamp == "mac":
            var = part.loc["jitter", "var_s2"]
            assert abs(var - 2 * sigma**2) < 5 * 2 * sigma**2 * np.sqrt(2 / n)
            assert part.loc["propagation", "var_s2"] == 0.0  # no positions: propagation 0
        else:
            send = part.loc["send", "var_s2"]
            assert abs(send - 1e-6 / 12) < 5 * (1e-6 / 12) * np.sqrt(0.8 / n)
            assert abs(part.loc["access", "mean_s"] - 1.01e-3) < 5 * 1e-5 / np.sqrt(n)
            assert part.loc["send", "share"] > 0.4  # U(0, 1 ms) software times dominate the app stamp


def test_without_a_radio_there_is_no_budget() -> None:
    spec = _dense({})
    assert netsim.run(spec).budget.empty


def test_compare_mac_stamps_take_the_software_times_out_of_ftsps_error() -> None:
    """compare-mac (CSMA, path loss) with FTSP, 1 run of 400 s, every node's time error after 250 s:
    under ``mac`` stamps within 50 µs (the captures' 1.4 µs jitter and the regression's noise over
    ≤ 4 hops; seen: max 7.9 µs, RMSE 3.0 µs); under ``app`` stamps on the same radio the U(0, 1 ms)
    send and receive times (mean 1 ms, SD 0.41 ms, which compare-mac compensates 0 of) reach the
    error: the RMSE above 300 µs (seen 17 ms: each hop adds ≈ 1 ms of uncompensated mean delay, and
    the jitter beyond FTSP's 500 µs throw-out limit keeps clearing its tables)."""
    errors = {}
    for timestamp in ("mac", "app"):
        spec = load_scenario(
            "compare-mac",
            overrides={
                "run.runs": 1,
                "estimator.iterations": 40,
                "protocol.name": "ftsp",
                "channel.timestamp": timestamp,
            },
        )
        res = netsim.run(spec)
        t = res.estimates[(res.estimates.quantity == "time") & (res.estimates.t >= 250.0)]
        errors[timestamp] = t[~t.node.isin(spec.references)].error
    assert errors["mac"].notna().all() and errors["mac"].abs().max() < 50e-6
    assert np.sqrt((errors["app"] ** 2).mean()) > 300e-6


def test_the_reports_setup_line_names_the_radio() -> None:
    from analysis import provenance

    mac = provenance.setup_lines(load_scenario("compare-mac").to_dict(), "des", 8)
    assert any(
        line.startswith("Channel (as run): delay the MAC's access; loss path_loss (")
        and "; MAC csma, mac timestamps; radio (frame_bytes = 40, stamp_jitter_s = 1e-06)." in line
        for line in mac
    )
    grid = provenance.setup_lines(load_scenario("compare-grid").to_dict(), "des", 8)
    assert any(line.startswith("Channel (as run): delay exponential") and "MAC" not in line for line in grid)
