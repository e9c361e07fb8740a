"""Is the graph switching Markovian? (appendix A): P̂ from a sequence and conditional entropies.

Ĥ_0 = log N, Ĥ_1 = H(single), Ĥ_i = H(i-tuple) − H((i−1)-tuple) from overlapping
i-tuples, 0·log 0 = 0. An i.i.d. sequence gives a flat curve from Ĥ_1, a first-order
chain one drop (Ĥ_1 → Ĥ_2), a second-order chain two. Sample-size caveat: the plug-in
H(i-tuple) is biased low by about (K_i − 1)/(2L ln b) for K_i observed tuples in L
samples (Miller–Madow), so trust Ĥ_i only while K_i ≪ L.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from netsim.validate import ConfigError, check_int

__all__ = ["TransitionEstimate", "MarkovOrder", "transition_matrix", "conditional_entropies", "markov_order"]


class TransitionEstimate(NamedTuple):
    """States (sorted), P̂ (rows of unvisited-from states are NaN) and the transition counts."""

    states: np.ndarray
    P: np.ndarray
    counts: np.ndarray


def _codes(sequence: Sequence[Any] | np.ndarray, minimum: int) -> tuple[np.ndarray, np.ndarray]:
    seq = np.asarray(sequence)
    if seq.ndim != 1 or len(seq) < minimum:
        raise ConfigError(f"sequence must be 1-D with at least {minimum} observations, got shape {seq.shape}")
    states, codes = np.unique(seq, return_inverse=True)
    return states, codes.astype(np.int64)


def transition_matrix(sequence: Sequence[Any] | np.ndarray) -> TransitionEstimate:
    """Maximum-likelihood P̂_ij = n_ij / Σ_j n_ij from one observed state sequence."""
    states, x = _codes(sequence, 2)
    N = len(states)
    counts = np.bincount(x[:-1] * N + x[1:], minlength=N * N).reshape(N, N)
    rows = counts.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        P = np.where(rows > 0, counts / rows, np.nan)
    return TransitionEstimate(states, P, counts)


def _block_entropy(x: np.ndarray, N: int, i: int, base: float) -> tuple[float, int]:
    """Plug-in entropy of the overlapping i-tuples and the number of distinct ones."""
    L = len(x) - i + 1
    code = np.zeros(L, dtype=np.int64)
    for j in range(i):  # mixed-radix code of (x_k, …, x_{k+i−1}); unique() keeps it sparse
        code = code * N + x[j : j + L]
    _, c = np.unique(code, return_counts=True)
    p = c / L
    return float(-(p * np.log(p)).sum() / np.log(base)), len(c)


def conditional_entropies(
    sequence: Sequence[Any] | np.ndarray, max_order: int = 3, base: float = 2, n_states: int | None = None
) -> np.ndarray:
    """[Ĥ_0, Ĥ_1, …, Ĥ_max_order]; ``n_states`` for H_0 (default: the states seen)."""
    m = check_int("max_order", max_order, minimum=1)
    states, x = _codes(sequence, m + 1)
    N = len(states) if n_states is None else check_int("n_states", n_states, minimum=len(states))
    if N ** (m + 1) > np.iinfo(np.int64).max:
        raise ConfigError(f"max_order = {m} is too high for {N} states (tuple codes overflow)")
    H = [np.log(N) / np.log(base)]
    prev = 0.0
    for i in range(1, m + 1):
        h, _ = _block_entropy(x, len(states), i, base)
        H.append(h - prev)
        prev = h
    return np.array(H)


@dataclass(frozen=True)
class MarkovOrder:
    """The order where Ĥ_i flattens, with the curve and the sample-size check behind it."""

    order: int | None  # None: still dropping at max_order
    entropies: np.ndarray
    tol: float
    reliable: bool  # every tuple count K_i ≤ L/10
    note: str


def markov_order(
    sequence: Sequence[Any] | np.ndarray, max_order: int = 2, base: float = 2, tol: float | None = None
) -> MarkovOrder:
    """Smallest m ≤ ``max_order`` with Ĥ_j − Ĥ_{j+1} ≤ tol for all j > m (i.i.d.: 0, first-order: 1).

    Needs Ĥ up to order max_order + 2. ``tol`` defaults to 3× the Miller–Madow bias of the
    highest tuple entropy plus 1 % of Ĥ_1.
    """
    m = check_int("max_order", max_order, minimum=0)
    top = m + 2
    states, x = _codes(sequence, top + 1)
    H = conditional_entropies(sequence, top, base)
    L = len(x)
    K = _block_entropy(x, len(states), top, base)[1]
    bias = (K - 1) / (2 * (L - top + 1) * np.log(base))
    tol = 3 * bias + 0.01 * H[1] if tol is None else float(tol)
    drops = H[1:-1] - H[2:]  # drops[j − 1] = Ĥ_j − Ĥ_{j+1}, j = 1…top − 1
    order = next((c for c in range(m + 1) if (drops[c:] <= tol).all()), None)
    reliable = K * 10 <= L
    note = f"{L} samples, {K} distinct {top}-tuples" + (
        "" if reliable else "; too few samples for the highest orders: treat the verdict as tentative"
    )
    return MarkovOrder(order, H, tol, reliable, note)
