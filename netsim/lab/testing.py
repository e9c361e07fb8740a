"""Small, seeded scenarios for scenario tests, and the pytest plugin that hands them out.

Installed with clocknet as the pytest plugin ``clocknet`` (entry point ``pytest11``), so
any test can ask for the ``clocknet_scenario`` fixture: a function
``clocknet_scenario(source="paper-4node", *, seed=0, overrides=None, nodes=12,
iterations=30, runs=None)`` returning a loaded ``Scenario`` cut down to run in about a
second — a mobile network in a rectangle cut to at most ``nodes`` nodes at its density (the
area shrinks with the node count; static, Markov and trace graphs keep theirs), at most
``iterations`` iterations, few runs (fast: min(runs, 50); des: 1), ``run.seed = seed``;
faults keep their place in the run (their times and a slew's span scale with its length, a
region with the area; a fault keeps the nodes that remain and is dropped if none does); a
cut that would drop every reference keeps the lowest one as node 0 (the two trade ids) —
with ``overrides`` (dotted fields) applied last. ``small_scenario`` is the same function
for use outside pytest.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import pytest

from netsim.validate import MAX_SKEW_PPM

__all__ = ["small_scenario", "clocknet_scenario"]


def _kept(ids: Any, n: int) -> list[int]:
    """The node ids among ``ids`` that a network of ``n`` nodes keeps."""
    return [u for u in ids if u < n]


def _cut(value: Any, n: int) -> Any:
    """A per-node list cut to the first ``n`` nodes (numbers and distributions stay as they are)."""
    return list(value[:n]) if isinstance(value, list | tuple) else value


def small_scenario(
    source: Any = "paper-4node",
    *,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    nodes: int = 12,
    iterations: int = 30,
    runs: int | None = None,
) -> Any:
    """A built-in name, .toml path, dict or Scenario, cut down to a quick seeded test (see the module)."""
    from netsim.lab import topologies
    from netsim.lab.scenario import load_scenario, set_field

    base = load_scenario(source if not isinstance(source, Path) else str(source))
    spec = base.to_dict()
    n = base.n_nodes
    before_s = _duration_s(spec)
    scale, kept = 1.0, n  # the area's linear scale, the nodes kept
    if n > nodes:
        smaller = topologies.shrink(spec["topology"], n, nodes)
        if smaller is not None:
            net = spec["network"]
            if net["references"] and min(net["references"]) >= nodes:  # keep a reference: as node 0
                _swap(spec, min(net["references"]), 0)
            net["nodes"] = nodes
            net["references"] = _kept(net["references"], nodes)
            net["skew_ppm"], net["offset_s"] = _cut(net["skew_ppm"], nodes), _cut(net["offset_s"], nodes)
            scale, kept = float(smaller["area_m"][0]) / float(spec["topology"]["area_m"][0]), nodes
            spec["topology"] = smaller
            spec["report"]["nodes"] = _kept(spec["report"]["nodes"], nodes)
            if "nodes" in spec["record"]:  # the recorded nodes that remain (all, if none does)
                spec["record"]["nodes"] = _kept(spec["record"]["nodes"], nodes)
                if not spec["record"]["nodes"]:
                    del spec["record"]["nodes"]
    spec["estimator"]["iterations"] = min(int(spec["estimator"]["iterations"]), iterations)
    if "duration_s" in spec["run"]:
        spec["run"]["duration_s"] = min(
            spec["run"]["duration_s"], iterations * spec["estimator"]["iteration_s"]
        )
    if spec.get("faults"):
        spec["faults"] = _faults(spec["faults"], kept, _duration_s(spec) / before_s, scale)
    default_runs = min(int(spec["run"]["runs"]), 50) if spec["run"]["engine"] == "fast" else 1
    spec["run"]["runs"] = default_runs if runs is None else runs
    spec["run"]["seed"] = seed
    for key, value in (overrides or {}).items():
        spec = set_field(spec, key, value)
    return load_scenario(spec, seed=seed)


def _swap(spec: dict[str, Any], a: int, b: int) -> None:
    """Nodes ``a`` and ``b`` trade ids, in place: their per-node values, reference roles, faults,
    report and record lists (a reference the cut would drop stays one, as the lower id)."""

    def swap(u: int) -> int:
        return b if u == a else a if u == b else u

    net = spec["network"]
    net["references"] = sorted(swap(u) for u in net["references"])
    for key in ("skew_ppm", "offset_s"):
        if isinstance(net[key], list | tuple):
            values = list(net[key])
            values[a], values[b] = values[b], values[a]
            net[key] = values
    for table in (spec["report"], spec["record"], *spec.get("faults", ())):
        if "nodes" in table:
            table["nodes"] = [swap(u) for u in table["nodes"]]


def _duration_s(spec: Mapping[str, Any]) -> float:
    est = spec["estimator"]
    return float(spec["run"].get("duration_s", int(est["iterations"]) * float(est["iteration_s"])))


def _faults(faults: list[Any], n: int, time_scale: float, length_scale: float) -> list[Any]:
    """The fault entries for the cut-down run: at the same fraction of the run (at_s, duration_s
    and a slew's span × ``time_scale``: its rate ÷ ``time_scale``, or, past ±MAX_SKEW_PPM, that
    rate and a smaller offset), a region scaled with the area, only the ``n`` nodes that remain;
    an entry left with no node is dropped."""
    out = []
    for fault in faults:
        fault = dict(fault)
        fault["at_s"] = float(fault["at_s"]) * time_scale
        if fault.get("duration_s") is not None:
            fault["duration_s"] = float(fault["duration_s"]) * time_scale
        if fault.get("slew_ppm") is not None:  # the slew's span shrinks with the run: a faster slew
            rate = float(fault["slew_ppm"]) / time_scale
            if rate > MAX_SKEW_PPM:  # past the skew rule: the largest rate, and a smaller offset
                fault["offset_s"] = float(fault["offset_s"]) * MAX_SKEW_PPM / rate
                rate = MAX_SKEW_PPM
            fault["slew_ppm"] = rate
        if "region_m" in fault:
            fault["region_m"] = [float(x) * length_scale for x in fault["region_m"]]
        if "nodes" in fault:
            fault["nodes"] = _kept(fault["nodes"], n)
            if not fault["nodes"]:
                continue
        out.append(fault)
    return out


@pytest.fixture
def clocknet_scenario() -> Callable[..., Any]:
    """``small_scenario``: a seeded scenario small enough for a unit test (see ``netsim.lab.testing``)."""
    return small_scenario
