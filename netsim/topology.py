"""The topology-provider interface (who can hear whom at global time t) and a static graph.

Any provider — static, Markov switching, mobility-driven — answers two questions:
``neighbors(u, t)``, the sorted tuple of nodes that hear u at time t, and
``edges(t)``, the undirected edge set at t as an (m, 2) int array with u < v, rows
sorted. Links are symmetric: v hears u iff u hears v.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from netsim.validate import ConfigError, check_int

__all__ = ["Topology", "StaticTopology", "canonical_edges"]


@runtime_checkable
class Topology(Protocol):
    """What the channel asks of a topology provider."""

    @property
    def n_nodes(self) -> int: ...

    def neighbors(self, u: int, t: float) -> tuple[int, ...]: ...

    def edges(self, t: float) -> np.ndarray: ...


def canonical_edges(edges: Iterable[Any], n_nodes: int, *, name: str = "edges") -> np.ndarray:
    """Validate an undirected edge list: ids in [0, n), no self-loops; (m, 2), u < v, sorted, unique."""
    rows = [tuple(e) for e in edges]
    if any(len(r) != 2 for r in rows):
        raise ConfigError(f"{name} must be pairs (u, v), got {rows!r}")
    for i, (u, v) in enumerate(rows):
        check_int(f"{name}[{i}][0]", u)
        check_int(f"{name}[{i}][1]", v)
        for node in (u, v):
            if not 0 <= node < n_nodes:
                raise ConfigError(f"{name}[{i}] names node {node}, outside 0..{n_nodes - 1}")
        if u == v:
            raise ConfigError(f"{name}[{i}] is a self-loop on node {u}")
    arr = np.array(sorted({(min(u, v), max(u, v)) for u, v in rows}), dtype=np.int64)
    return arr.reshape(-1, 2)


class StaticTopology:
    """A fixed undirected graph on nodes 0..n_nodes−1."""

    def __init__(self, n_nodes: int, edges: Iterable[Any]) -> None:
        self._n = check_int("n_nodes", n_nodes, minimum=1)
        self._edges = canonical_edges(edges, self._n)
        adjacency: list[list[int]] = [[] for _ in range(self._n)]
        for u, v in self._edges.tolist():
            adjacency[u].append(v)
            adjacency[v].append(u)
        self._neighbors = tuple(tuple(sorted(a)) for a in adjacency)

    @classmethod
    def from_graph(cls, graph: Any) -> StaticTopology:
        """From a networkx-style graph (``.nodes`` 0..n−1 and ``.edges()``)."""
        nodes = sorted(graph.nodes)
        if nodes != list(range(len(nodes))):
            raise ConfigError("graph nodes must be the integers 0..n-1")
        return cls(len(nodes), graph.edges())

    @property
    def n_nodes(self) -> int:
        return self._n

    def neighbors(self, u: int, t: float) -> tuple[int, ...]:
        return self._neighbors[u]

    def edges(self, t: float) -> np.ndarray:
        return self._edges

    def graph_id(self, t: float) -> int:
        """Always 0: one graph."""
        return 0

    def graph_sequence(self, until_s: float, step_s: float = 1.0) -> np.ndarray:
        """Graph ids at 0, step_s, … up to ``until_s``: all 0."""
        return np.zeros(int(until_s // step_s) + 1, dtype=np.int64)

    def degrees(self) -> np.ndarray:
        """Degree of every node."""
        return np.array([len(a) for a in self._neighbors])
