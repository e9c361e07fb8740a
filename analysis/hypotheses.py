"""The paper's hypotheses on the chain and the graphs (Lemma ``ss-var``, Theorem
``ms-convergence-timevarying``, Lemma ``rho_of_D``), checked for ``analysis.theory``.

The lemma needs a homogeneous ergodic chain (irreducible and aperiodic: with a periodic
chain π(k) oscillates and so may μ(k), Q(k)); the theorem and Lemma ``rho_of_D`` add
p_ii > 0, under which ρ(𝒟_b) < 1 iff the union graph is connected.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from mobility.markov import TheoremWarning, check_transition, components, is_irreducible
from netsim.topology import canonical_edges

__all__ = ["Conditions", "conditions", "check", "cut_off_nodes"]


def cut_off_nodes(n_nodes: int, graphs: Sequence[np.ndarray], references: Sequence[int]) -> list[int]:
    """Nodes with no path to any reference in the union graph (they cannot converge)."""
    union = np.concatenate([np.asarray(g).reshape(-1, 2) for g in graphs] + [np.empty((0, 2), int)])
    refs = set(references)
    return sorted(u for part in components(n_nodes, union) if not refs & set(part) for u in part)


@dataclass(frozen=True)
class Conditions:
    """The paper's hypotheses on the chain and the graphs, as checked.

    Lemma ``ss-var``: "an underlying homogeneous and ergodic Markov chain" (irreducible and
    aperiodic); Theorem ``ms-convergence-timevarying`` and Lemma ``rho_of_D`` add
    "p_ii > 0 for i = 1, …, N" and give ρ(𝒟_b) < 1 iff the union graph is connected.
    """

    period: int | None  # gcd of the chain's cycle lengths (1: aperiodic); None if reducible
    zero_diagonal: tuple[int, ...]  # states with p_ii = 0
    cut_off: tuple[int, ...]  # nodes with no union-graph path to a reference

    @property
    def irreducible(self) -> bool:
        return self.period is not None

    @property
    def ergodic(self) -> bool:
        """Irreducible and aperiodic: Lemma ss-var's hypothesis."""
        return self.period == 1

    @property
    def positive_diagonal(self) -> bool:
        return not self.zero_diagonal

    @property
    def union_connected(self) -> bool:
        return not self.cut_off

    @property
    def holds(self) -> bool:
        """All of the theorem's hypotheses."""
        return not self.failed

    @property
    def failed(self) -> tuple[str, ...]:
        """One phrase per failed hypothesis."""
        out = []
        if self.period is None:
            out.append("the chain is reducible, so not ergodic")
        elif self.period > 1:
            out.append(f"the chain is periodic (period {self.period}), so not ergodic")
        if self.zero_diagonal:
            out.append(f"p_ii = 0 for states {list(self.zero_diagonal)}")
        if self.cut_off:
            out.append(f"nodes {list(self.cut_off)} have no union-graph path to a reference")
        return tuple(out)


def _period(P: np.ndarray) -> int | None:
    """The chain's period, gcd over arcs i→j of d(i) + 1 − d(j) (d: BFS depth from state 0)."""
    if not is_irreducible(P):
        return None
    d = shortest_path(csr_matrix(P > 0), unweighted=True, indices=0).astype(np.int64)
    i, j = np.nonzero(P > 0)
    return int(np.gcd.reduce(d[i] + 1 - d[j]))


def check(P: np.ndarray, graphs: Sequence[np.ndarray], references: Sequence[int], n: int) -> Conditions:
    """Check the hypotheses; warn (``TheoremWarning``) when p_ii = 0 somewhere."""
    zero = tuple(np.flatnonzero(np.diag(P) == 0).tolist())
    if zero:  # the text of mobility.markov's warning, so the command line shows it once
        warnings.warn(
            f"transition: p_ii = 0 for states {list(zero)}; the paper's theorem assumes p_ii > 0",
            TheoremWarning,
            stacklevel=3,
        )
    return Conditions(_period(P), zero, tuple(cut_off_nodes(n, graphs, references)))


def conditions(graphs: Sequence[Any], transition: Any, references: Sequence[int], n_nodes: int) -> Conditions:
    """Check the theorem's hypotheses (Lemma ``rho_of_D``: then ρ(𝒟_b) < 1 iff the union is connected).

    Warns (``TheoremWarning``) naming the states with p_ii = 0.
    """
    P = check_transition(transition)
    edges = [canonical_edges(g, n_nodes, name=f"graphs[{i}]") for i, g in enumerate(graphs)]
    return check(P, edges, references, n_nodes)
