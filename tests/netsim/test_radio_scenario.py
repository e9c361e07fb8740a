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
