"""Malformed scenarios: each gets one error naming the field path and the rule; the CLI exits 2."""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from netsim import ConfigError
from netsim.lab.scenario import DEFAULTS, load_scenario, set_field
from netsim.lab.topologies import DEFAULTS as TOPOLOGY_DEFAULTS

BASE: dict[str, Any] = {
    "network": {"nodes": 4, "references": [0]},
    "topology": {
        "kind": "markov",
        "graphs": [[[0, 1]], [[1, 2]], [[2, 3], [0, 3]]],
        "transition": [[0.3, 0.0, 0.7], [0.1, 0.5, 0.4], [0.0, 0.5, 0.5]],
    },
}


def with_(path: str, value: Any) -> dict[str, Any]:
    return set_field(BASE, path, value)


CASES = [
    (with_("network.nodes", "four"), "network.nodes must be an integer, got 'four'"),
    (with_("network.nodes", 0), "network.nodes must be >= 1, got 0"),
    (with_("network.nodse", 4), "unknown key network.nodse; did you mean 'nodes'?"),
    (
        with_("network.references", []),
        "network.references: the problem is indeterminate without a reference node",
    ),
    (with_("network.references", [7]), "network.references[0] = 7 is not a node id (0..3)"),
    (with_("network.skew_ppm", [1.0, 2.0]), "network.skew_ppm must have one value per node (4), got 2"),
    (
        with_("network.skew_ppm", {"uniform": [5, 1]}),
        "network.skew_ppm.uniform must have lo <= hi, got [5.0, 1.0]",
    ),
    (
        with_("network.offset_s", {"lognormal": [0, 1]}),
        "network.offset_s must be a number, a list per node, {uniform = [lo, hi]} or {normal = [mean, std]}",
    ),
    (with_("network.offset_s", {"normal": [0, -1]}), "network.offset_s.normal must have std >= 0, got -1.0"),
    (
        with_("network.skew_ppm", {"normal": [0, 10, 3]}),
        "network.skew_ppm.normal must be a pair of numbers",
    ),
    (with_("network.skew_ppm", -2e6), "network.skew_ppm must lie within ±100000 ppm, got -2e+06 ppm"),
    (
        with_("topology.transition", [[0.3, 0.0, 0.7], [0.1, 0.5, 0.5], [0.0, 0.5, 0.5]]),
        "topology.transition[1] sums to 1.1, must sum to 1",
    ),
    (
        with_("topology.transition", [[0.5, 0.5], [0.5, 0.5]]),
        "topology.graphs must have one graph per state of transition: 3 for 2 states",
    ),
    (
        with_("topology.transition", [[1.3, -0.3, 0.0], [0.1, 0.5, 0.4], [0.0, 0.5, 0.5]]),
        "topology.transition[0] has a negative entry: [1.3, -0.3, 0.0]",
    ),
    (
        with_("topology.graphs", [[[0, 1]], [[1, 9]], [[2, 3]]]),
        "topology.graphs[1][0] names node 9, but network.nodes = 4 (ids 0..3)",
    ),
    (
        with_("topology.graphs", [[[0, 0]], [[1, 2]], [[2, 3]]]),
        "topology.graphs[0][0] is a self-loop on node 0",
    ),
    (with_("topology.graphs", 5), "topology.graphs must be a non-empty list of edge lists"),
    (
        with_("topology.kind", "grid"),
        "topology.kind must be one of ['gauss_markov', 'markov', 'random_walk', 'rwp', 'sphere_walk', "
        "'static', 'trace'], got 'grid'",
    ),
    (
        with_("topology.initial", [0.5, 0.5]),
        "topology.initial must be a probability vector of length 3, got (0.5, 0.5)",
    ),
    (with_("topology.dwell_s", -1), "topology.dwell_s must be > 0 and finite, got -1.0"),
    (
        {"network": {"nodes": 4}, "topology": {"kind": "markov", "graphs": [[[0, 1]]]}},
        "topology.transition is required for kind = 'markov'",
    ),
    (
        {"network": {"nodes": 4}, "topology": {"kind": "rwp", "range_m": 0}},
        "topology.range_m must be > 0 and finite, got 0.0",
    ),
    (
        {"network": {"nodes": 4}, "topology": {"kind": "rwp", "speed_mps": [50, 10]}},
        "topology.speed_mps must have min <= max, got [50.0, 10.0]",
    ),
    (
        {"network": {"nodes": 4}, "topology": {"kind": "rwp", "failure_p": 1.5}},
        "topology.failure_p must be a probability in [0, 1], got 1.5",
    ),
    (
        {"network": {"nodes": 4}, "topology": {"kind": "rwp", "range": 100}},
        "unknown key topology.range; did you mean 'range_m'?",
    ),
    (with_("measurement.noise_var", -1e-4), "measurement.noise_var must be >= 0 and finite, got -0.0001"),
    (with_("estimator.iterations", 2.5), "estimator.iterations must be an integer, got 2.5"),
    (with_("estimator.iteration_s", "1s"), "estimator.iteration_s must be a number, got '1s'"),
    (
        with_("estimator.weights", "equal"),
        "estimator.weights must be 'unit', 'inverse_variance' or a callable, got 'equal'",
    ),
    (
        with_("estimator.offset_model", "ntp"),
        "estimator.offset_model must be 'paper' or 'skew_compensated', got 'ntp'",
    ),
    (with_("sync.min_rounds", 9), "sync.min_rounds must be <= sync.rounds, got 9 > 4"),
    (
        with_("sync.spacing_s", 0.5),
        "sync: start_s + rounds·spacing_s = 2.05 s must be < estimator.iteration_s = 1 s",
    ),
    (
        with_("channel.delay", {"kind": "pareto"}),
        "channel.delay.kind must be one of ['constant', 'exponential', 'gamma', 'truncnormal', 'uniform'], "
        "got 'pareto'",
    ),
    (
        with_("channel.delay", {"kind": "exponential", "mean_s": -1}),
        "channel.delay.mean_s must be > 0 and finite, got -1.0",
    ),
    (
        with_("channel.loss", {"kind": "bernoulli", "p": 2}),
        "channel.loss.p must be a probability in [0, 1], got 2.0",
    ),
    (with_("channel.loss", {"kind": "bernoulli", "q": 0.1}), "unknown key channel.loss.q; known: ['p']"),
    (with_("clocks.drift", {"step_std_ppm": 1.0}), "clocks.drift.change_interval_s is required"),
    (with_("clocks.resolution_s", -1), "clocks.resolution_s must be >= 0 and finite, got -1.0"),
    (with_("record.messages", "yes"), "record.messages must be true or false, got 'yes'"),
    (with_("report.nodes", [12]), "report.nodes[0] = 12 is not a node id (0..3)"),
    (with_("run.engine", "ns3"), "run.engine must be 'des' or 'fast', got 'ns3'"),
    (with_("run.runs", 0), "run.runs must be >= 1, got 0"),
    ({"description": 5, "network": {"nodes": 4}}, "description must be a string"),
    ({"netwrok": {"nodes": 4}}, "unknown key netwrok; did you mean 'network'?"),
    ({"network": 4}, "network must be a table, got int"),
    (
        with_("channel.jitter", 1),
        "unknown key channel.jitter; known: ['asymmetry', 'delay', 'loss', 'mac', 'radio', 'timestamp']",
    ),
    (
        with_("estimator.iteration_ms", 1000),
        "unknown key estimator.iteration_ms; did you mean 'iteration_s'?",
    ),
    (
        {**BASE, "sweep": {"network": [1, 2]}},
        "sweep keys must be dotted field paths like \"channel.loss.p\", got 'network'",
    ),
    ({**BASE, "sweep": {"channel.loss.p": 0.1}}, "sweep.channel.loss.p must be a non-empty list of values"),
]


@pytest.mark.parametrize(("spec", "message"), CASES, ids=[m[:40] for _, m in CASES])
def test_malformed_scenario_names_field_and_rule(spec: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(spec)
    assert str(info.value) == message


def test_the_table_is_large_enough() -> None:
    assert len(CASES) >= 25


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "paper-4nod"], "unknown scenario 'paper-4nod'; did you mean 'paper-4node'?"),
        (
            ["run", "paper-4node", "--set", "network.nodse=3"],
            "unknown key network.nodse; did you mean 'nodes'?",
        ),
        (
            ["run", "paper-4node", "--set", "topology.transition=[[1.0]]"],
            "topology.graphs must have one graph",
        ),
        (["run", "paper-4node", "--sweep", "channel.loss.p=0.1"], "--sweep channel.loss.p needs a list"),
        (["run", "missing.toml"], "scenario file missing.toml does not exist"),
        (["theory", "paper-rwp100"], "theory needs a known graph set"),
        (["report", "nowhere"], "nowhere has no manifest.json"),
        (["run", "paper-4node", "--runs", "x"], "argument --runs: invalid int value"),
    ],
)
def test_cli_bad_input_exits_2_without_traceback(argv: list[str], message: str, tmp_path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "netsim.lab.cli", *argv], capture_output=True, text=True, cwd=tmp_path
    )
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_bad_toml_file(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[network\nnodes = 3\n")
    with pytest.raises(ConfigError, match=r"bad.toml: not valid TOML"):
        load_scenario(path)


# -- fuzz: random nested dicts raise only ConfigError ----------------------------------
KEYS = sorted(
    {*DEFAULTS, "description", "kind", *(k for s in DEFAULTS.values() for k in s)}
    | {k for t in TOPOLOGY_DEFAULTS.values() for k in t}
    | {"nodes", "graphs", "transition", "uniform", "p", "mean_s", "delay_s", "bernoulli", "markov", "rwp"}
)
leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-5, 10),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(KEYS),
    st.text(max_size=5),
)
values = st.recursive(
    leaf,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=4), inner, max_size=4),
    ),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(KEYS), values, max_size=5))
def test_random_dicts_raise_only_config_error(spec: dict[str, Any]) -> None:
    try:
        load_scenario(spec)
    except ConfigError:
        pass


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(DEFAULTS) + ["topology"]), st.sampled_from(KEYS), values)
def test_random_field_in_a_valid_scenario_raises_only_config_error(
    section: str, key: str, value: Any
) -> None:
    try:
        load_scenario(with_(f"{section}.{key}", value))
    except ConfigError:
        pass
