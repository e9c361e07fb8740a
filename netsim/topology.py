"""The topology-provider interface (who can hear whom at global time t) and a static graph.

Any provider — static, Markov switching, mobility-driven — answers two questions:
``neighbors(u, t)``, the sorted tuple of nodes that hear u at time t, and
``edges(t)``, the undirected edge set at t as an (m, 2) int array with u < v, rows
sorted. Links are symmetric: v hears u iff u hears v.

The engines ask more of the providers a scenario builds (``ReplicatedTopology``): they
hold ``replicas`` independent copies of the network (one per Monte Carlo run of a fast
batch) and answer for all at once — ``edges_flat(t)``, every replica's edges with node
ids r·n + u, and ``graph_ids(t)``, every replica's graph id — and ``graph_id(t)`` for
the replica the single-network queries answer for.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from netsim.validate import ConfigError, check_int

__all__ = ["Topology", "ReplicatedTopology", "StaticTopology", "canonical_edges", "node_ids", "id_tuple"]

_IDS: list[int] = []  # the node ids 0, 1, 2, … as one set of int objects, grown on demand


def node_ids(n: int) -> list[int]:
    """The ids 0 … n−1 as shared int objects (``World`` numbers its nodes with them).

    CPython caches only the ints up to 256; past that every ``tolist()`` makes new ones.
    Neighbour tuples built from these (``id_tuple``) hold the nodes' own ids: a membership
    test or dict lookup matches by identity, and 1000 ids fill 32 KB, not one scattered
    object per tuple entry."""
    if len(_IDS) < n:
        _IDS.extend(range(len(_IDS), n))
    return _IDS


def id_tuple(ids: list[int]) -> tuple[int, ...]:
    """``tuple(ids)`` with the shared id objects of ``node_ids``."""
    return tuple(map(_IDS.__getitem__, ids))


@runtime_checkable
class Topology(Protocol):
    """What the channel asks of a topology provider."""

    @property
    def n_nodes(self) -> int: ...

    def neighbors(self, u: int, t: float) -> tuple[int, ...]: ...

    def edges(self, t: float) -> np.ndarray: ...


@runtime_checkable
class ReplicatedTopology(Topology, Protocol):
    """What the engines ask: ``replicas`` copies of the network, queried all at once."""

    @property
    def replicas(self) -> int: ...

    def edges_flat(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Every replica's undirected edges at ``t`` as flat ids r·n + u: (lo, hi), lo < hi.

        The order is the provider's (the fast engine's sums follow it, so it is fixed per
        provider): by replica for static and range topologies, by graph for Markov ones."""
        ...

    def graph_id(self, t: float) -> int:
        """The id of the graph at ``t`` (the single-network replica): equal ids, equal graphs."""
        ...

    def graph_ids(self, t: float) -> np.ndarray:
        """``graph_id`` of every replica at ``t``: shape (replicas,), int64."""
        ...


def canonical_edges(edges: Iterable[Any], n_nodes: int, *, name: str = "edges") -> np.ndarray:
    """Validate an undirected edge list: ids in [0, n), no self-loops; (m, 2), u < v, sorted, unique."""
    fast = int_pairs(edges, n_nodes)
    if fast is not None and not (fast[:, 0] == fast[:, 1]).any():  # well formed: canonical at numpy speed
        lo, hi = fast.min(axis=1), fast.max(axis=1)
        key = np.unique(lo * n_nodes + hi)  # lexicographic (u, v) order as one int64 sort
        return np.column_stack([key // n_nodes, key % n_nodes]).reshape(-1, 2)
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


def int_pairs(edges: Any, n_nodes: int) -> np.ndarray | None:
    """``edges`` as an (m, 2) int64 array if it plainly is one, every id in 0..n_nodes−1; else None.

    The numpy fast path of edge validation; None sends the caller to its element-wise checks
    (which name the offending element)."""
    if not isinstance(edges, list | tuple | np.ndarray):
        return None
    try:
        arr = np.asarray(edges)
    except (ValueError, TypeError, OverflowError):
        return None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.dtype.kind not in "iu":
        return None
    if len(arr) and (arr.min() < 0 or arr.max() >= n_nodes):
        return None
    return arr.astype(np.int64, copy=False)


class StaticTopology:
    """A fixed undirected graph on nodes 0..n_nodes−1 (``replicas`` identical copies for the engines)."""

    def __init__(self, n_nodes: int, edges: Iterable[Any], *, replicas: int = 1) -> None:
        self._n = check_int("n_nodes", n_nodes, minimum=1)
        self._replicas = check_int("replicas", replicas, minimum=1)
        self._edges = canonical_edges(edges, self._n)
        self._flat: tuple[np.ndarray, np.ndarray] | None = None
        src = np.concatenate([self._edges[:, 0], self._edges[:, 1]])
        dst = np.concatenate([self._edges[:, 1], self._edges[:, 0]])
        order = np.lexsort((dst, src))  # by node, then neighbour: sorted neighbour lists
        ends = np.cumsum(np.bincount(src, minlength=self._n)).tolist()
        flat = dst[order].tolist()
        node_ids(self._n)
        self._neighbors = tuple(id_tuple(flat[a:b]) for a, b in zip([0, *ends[:-1]], ends))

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

    @property
    def replicas(self) -> int:
        return self._replicas

    def edges_flat(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Every replica's edges as flat ids r·n + u (the same arrays at every t)."""
        if self._flat is None:
            shift = (np.arange(self._replicas) * self._n)[:, None]
            e = self._edges
            self._flat = (e[:, 0][None, :] + shift).ravel(), (e[:, 1][None, :] + shift).ravel()
        return self._flat

    def graph_id(self, t: float) -> int:
        """Always 0: one graph."""
        return 0

    def graph_ids(self, t: float) -> np.ndarray:
        """0 for every replica."""
        return np.zeros(self._replicas, dtype=np.int64)

    def graph_sequence(self, until_s: float, step_s: float = 1.0) -> np.ndarray:
        """Graph ids at 0, step_s, … up to ``until_s``: all 0."""
        return np.zeros(int(until_s // step_s) + 1, dtype=np.int64)

    def degrees(self) -> np.ndarray:
        """Degree of every node."""
        return np.array([len(a) for a in self._neighbors])
