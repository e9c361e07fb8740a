"""Scenarios for ``netsim.run``: a validated, immutable description of one experiment.

A scenario is built from a nested dict (the TOML layout below); every error names
the field path and the rule. Sections and keys (units in the names):

* ``network``: nodes, references (ids; ≥ 1), skew_ppm and offset_s (a list per node,
  or ``{uniform = [lo, hi]}``; references get 0 unless listed explicitly).
* ``topology``: kind = static (edges) | markov (graphs, transition, dwell_s, initial) |
  rwp (area_m, speed_mps, pause_s, range_m, failure_p, snapshot_s).
* ``measurement`` (fast engine): noise_mean, noise_var.
* ``estimator``: iterations, iteration_s, weights (unit | inverse_variance),
  offset_model (paper | skew_compensated), k0, initial_log_skew, initial_offset.
* ``sync`` (des engine): rounds, min_rounds, spacing_s, start_s (after each boundary).
* ``channel`` (des): delay = {kind = constant|uniform|exponential|gamma|truncnormal, …},
  loss = {kind = none|bernoulli|gilbert_elliott, …}.
* ``clocks`` (des): resolution_s, read_jitter_s.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from netsim import rng
from netsim.delay import (
    ConstantDelay,
    DelayModel,
    ExponentialDelay,
    GammaDelay,
    TruncatedNormalDelay,
    UniformDelay,
)
from netsim.loss import BernoulliLoss, GilbertElliottLoss, LossModel, NoLoss
from netsim.validate import ConfigError, check_finite, check_int, check_nonnegative, check_positive

__all__ = ["Scenario", "as_scenario"]

DEFAULTS: dict[str, dict[str, Any]] = {
    "network": {"references": [0], "skew_ppm": 0.0, "offset_s": 0.0},
    "topology": {"kind": "static", "edges": []},
    "measurement": {"noise_mean": 0.0, "noise_var": 1e-4},
    "estimator": {
        "iterations": 200,
        "iteration_s": 1.0,
        "weights": "unit",
        "offset_model": "paper",
        "k0": 0,
        "initial_log_skew": 0.0,
        "initial_offset": 0.0,
    },
    "sync": {"rounds": 4, "min_rounds": 2, "spacing_s": 0.01, "start_s": 0.05},
    "channel": {"delay": {"kind": "constant", "delay_s": 1e-3}, "loss": {"kind": "none"}},
    "clocks": {"resolution_s": 0.0, "read_jitter_s": 0.0},
}
_TOPOLOGY_KEYS = {
    "static": {"kind", "edges"},
    "markov": {"kind", "graphs", "transition", "dwell_s", "initial"},
    "rwp": {"kind", "area_m", "speed_mps", "pause_s", "range_m", "failure_p", "snapshot_s"},
}


def _merge(spec: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    out = copy.deepcopy(DEFAULTS)
    for section, body in spec.items():
        if section not in DEFAULTS:
            raise ConfigError(f"unknown section {section!r}; known: {sorted(DEFAULTS)}")
        if not isinstance(body, Mapping):
            raise ConfigError(f"{section} must be a table")
        if section == "topology" and "kind" in body and body["kind"] != "static":
            out[section] = {}
        for key, value in body.items():
            out[section][key] = value
    if "nodes" not in out["network"]:
        raise ConfigError("network.nodes is required")
    kind = out["topology"].get("kind")
    if kind not in _TOPOLOGY_KEYS:
        raise ConfigError(f"topology.kind must be one of {sorted(_TOPOLOGY_KEYS)}, got {kind!r}")
    for section in DEFAULTS:
        allowed = (
            _TOPOLOGY_KEYS[kind]
            if section == "topology"
            else set(DEFAULTS[section]) | ({"nodes"} if section == "network" else set())
        )
        for key in out[section]:
            if key not in allowed:
                raise ConfigError(f"unknown key {section}.{key}; known: {sorted(allowed)}")
    return out


def _per_node(field: str, value: Any, n: int, references: list[int], gen: np.random.Generator) -> np.ndarray:
    if isinstance(value, Mapping):
        if set(value) != {"uniform"} or len(value["uniform"]) != 2:
            raise ConfigError(f"{field} must be a number, a list per node or {{uniform = [lo, hi]}}")
        lo, hi = (check_finite(f"{field}.uniform", x) for x in value["uniform"])
        if lo > hi:
            raise ConfigError(f"{field}.uniform must have lo <= hi, got {[lo, hi]}")
        out = gen.uniform(lo, hi, n)
        out[references] = 0.0
        return out
    if isinstance(value, list | tuple):
        if len(value) != n:
            raise ConfigError(f"{field} must have one value per node ({n}), got {len(value)}")
        return np.array([check_finite(f"{field}[{i}]", x) for i, x in enumerate(value)])
    return np.full(n, check_finite(field, value))


def _delay(spec: Mapping[str, Any]) -> DelayModel:
    kinds = {
        "constant": ConstantDelay,
        "uniform": UniformDelay,
        "exponential": ExponentialDelay,
        "gamma": GammaDelay,
        "truncnormal": TruncatedNormalDelay,
    }
    return _model("channel.delay", spec, kinds)


def _loss(spec: Mapping[str, Any]) -> LossModel:
    kinds = {"none": NoLoss, "bernoulli": BernoulliLoss, "gilbert_elliott": GilbertElliottLoss}
    return _model("channel.loss", spec, kinds)


def _model(field: str, spec: Any, kinds: Mapping[str, type]) -> Any:
    if not isinstance(spec, Mapping) or spec.get("kind") not in kinds:
        raise ConfigError(f"{field}.kind must be one of {sorted(kinds)}")
    params = {k: v for k, v in spec.items() if k != "kind"}
    try:
        return kinds[spec["kind"]](**params)
    except TypeError as exc:
        raise ConfigError(f"{field}: {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"{field}.{exc}") from None


def _freeze(value: Any) -> Any:
    """Read-only copy: mappings become MappingProxyType, lists become tuples."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


@dataclass(frozen=True)
class Scenario:
    """A validated experiment description; build with ``Scenario.from_dict`` or ``as_scenario``."""

    spec: Mapping[str, Mapping[str, Any]]
    n_nodes: int
    references: tuple[int, ...]
    skew_ppm: tuple[float, ...]
    offset_s: tuple[float, ...]

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], seed: int = 0) -> Scenario:
        merged = _merge(spec)
        net, est = merged["network"], merged["estimator"]
        n = check_int("network.nodes", net["nodes"], minimum=1)
        refs = net["references"]
        if not isinstance(refs, list | tuple) or len(refs) == 0:
            raise ConfigError("network.references: the problem is indeterminate without a reference node")
        for i, r in enumerate(refs):
            check_int(f"network.references[{i}]", r, minimum=0)
            if r >= n:
                raise ConfigError(f"network.references[{i}] = {r} is not a node id (0..{n - 1})")
        check_int("estimator.iterations", est["iterations"], minimum=1)
        check_positive("estimator.iteration_s", est["iteration_s"])
        check_int("estimator.k0", est["k0"], minimum=0)
        if est["weights"] not in ("unit", "inverse_variance") and not callable(est["weights"]):
            raise ConfigError(
                f"estimator.weights must be 'unit', 'inverse_variance' or a callable, got {est['weights']!r}"
            )
        if est["offset_model"] not in ("paper", "skew_compensated"):
            raise ConfigError(
                f"estimator.offset_model must be 'paper' or 'skew_compensated', got {est['offset_model']!r}"
            )
        check_finite("measurement.noise_mean", merged["measurement"]["noise_mean"])
        check_nonnegative("measurement.noise_var", merged["measurement"]["noise_var"])
        sync = merged["sync"]
        rounds = check_int("sync.rounds", sync["rounds"], minimum=1)
        check_int("sync.min_rounds", sync["min_rounds"], minimum=1)
        if sync["min_rounds"] > rounds:
            raise ConfigError(f"sync.min_rounds must be <= sync.rounds, got {sync['min_rounds']} > {rounds}")
        spacing = check_positive("sync.spacing_s", sync["spacing_s"])
        start = check_nonnegative("sync.start_s", sync["start_s"])
        if start + rounds * spacing >= est["iteration_s"]:
            raise ConfigError("sync: start_s + rounds·spacing_s must fit inside estimator.iteration_s")
        _delay(merged["channel"]["delay"])
        _loss(merged["channel"]["loss"])
        gen = rng.generator(seed, "scenario", "clocks")
        refs_list = [int(r) for r in refs]
        skews = _per_node("network.skew_ppm", net["skew_ppm"], n, refs_list, gen)
        offsets = _per_node("network.offset_s", net["offset_s"], n, refs_list, gen)
        scenario = cls(_freeze(merged), n, tuple(refs_list), tuple(skews.tolist()), tuple(offsets.tolist()))
        scenario.topology(replicas=1, seed=seed)  # validate the topology now
        return scenario

    def section(self, name: str) -> Mapping[str, Any]:
        return self.spec[name]

    @property
    def log_skew(self) -> np.ndarray:
        """x^s_u = log α_u."""
        return np.log1p(np.array(self.skew_ppm) * 1e-6)

    def offset_truth(self) -> np.ndarray:
        """x^o_u: β_u (paper model) or y_u = β_u/α_u (skew-compensated)."""
        beta = np.array(self.offset_s)
        if self.spec["estimator"]["offset_model"] == "skew_compensated":
            return beta / (1 + np.array(self.skew_ppm) * 1e-6)
        return beta

    def delay_model(self) -> DelayModel:
        return _delay(self.spec["channel"]["delay"])

    def loss_model(self) -> LossModel:
        return _loss(self.spec["channel"]["loss"])

    def topology(self, *, replicas: int = 1, replica: int = 0, seed: int | np.random.SeedSequence = 0) -> Any:
        """The topology provider this scenario describes."""
        from mobility import MarkovTopology, RandomWaypoint, RangeTopology
        from netsim.topology import StaticTopology

        top = dict(self.spec["topology"])
        kind = top.pop("kind")
        base = seed if isinstance(seed, np.random.SeedSequence) else rng.seed_sequence(seed)
        try:
            if kind == "static":
                return StaticTopology(self.n_nodes, top.get("edges", []))
            if kind == "markov":
                for key in ("graphs", "transition"):
                    if key not in top:
                        raise ConfigError(f"{key} is required for kind = 'markov'")
                return MarkovTopology(
                    self.n_nodes,
                    top["graphs"],
                    top["transition"],
                    dwell_s=top.get("dwell_s", self.spec["estimator"]["iteration_s"]),
                    initial=top.get("initial"),
                    replicas=replicas,
                    replica=replica,
                    seed=seed,
                )
            model = RandomWaypoint(
                self.n_nodes,
                area_m=top.get("area_m", (1000.0, 1000.0)),
                speed_mps=top.get("speed_mps", (10.0, 50.0)),
                pause_s=top.get("pause_s", 0.1),
                replicas=replicas,
                seed=rng.child(base, "positions"),
            )
            return RangeTopology(
                model,
                top.get("range_m", 100.0),
                failure_p=top.get("failure_p", 0.0),
                snapshot_s=top.get("snapshot_s", self.spec["estimator"]["iteration_s"]),
                replica=replica,
                seed=seed,
            )
        except ConfigError as exc:
            raise ConfigError(f"topology.{exc}") from None


def as_scenario(scenario: Scenario | Mapping[str, Any], seed: int = 0) -> Scenario:
    """A ``Scenario`` from a scenario or a nested dict."""
    return scenario if isinstance(scenario, Scenario) else Scenario.from_dict(scenario, seed)
