"""The paper's estimator (eq. ``algo``): one pure update law shared by both engines.

x̂_u ← (w_uu x̂_u + Σ_v w_vu (x̂_v + ζ_uv)) / (w_uu + Σ_v w_vu) for u ∉ V_r; with no
measurement x̂_u is kept; reference nodes hold their true value.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from netsim.validate import ConfigError

__all__ = [
    "update",
    "update_batch",
    "Weights",
    "VectorWeights",
    "WEIGHTS",
    "VECTOR_WEIGHTS",
    "unit_weight",
    "inverse_variance_weight",
    "unit_weights",
    "inverse_variance_weights",
]

# weight of neighbour v's measurement at node u, from the measurement's variance
Weights = Callable[[int, int, float], float]
# the same rule over arrays (u, v, variance), broadcast together
VectorWeights = Callable[[np.ndarray, np.ndarray, np.ndarray | float], np.ndarray]


def unit_weight(u: int, v: int, variance: float) -> float:
    """The paper's simulations: every weight 1."""
    return 1.0


def inverse_variance_weight(u: int, v: int, variance: float) -> float:
    """1/Var[ζ_uv]; unit weight when the variance is unknown (NaN) or not positive."""
    return 1.0 / variance if variance > 0 and np.isfinite(variance) else 1.0


def unit_weights(u: np.ndarray, v: np.ndarray, variance: np.ndarray | float) -> np.ndarray:
    """``unit_weight`` over arrays: all ones."""
    return np.ones(np.broadcast(u, v, variance).shape)


def inverse_variance_weights(u: np.ndarray, v: np.ndarray, variance: np.ndarray | float) -> np.ndarray:
    """``inverse_variance_weight`` over arrays, bit for bit."""
    var = np.broadcast_to(np.asarray(variance, dtype=float), np.broadcast(u, v, variance).shape)
    out = np.ones(var.shape)
    with np.errstate(over="ignore"):  # 1/subnormal is inf, as in Python
        np.divide(1.0, var, out=out, where=(var > 0) & np.isfinite(var))
    return out


WEIGHTS: dict[str, Weights] = {"unit": unit_weight, "inverse_variance": inverse_variance_weight}
VECTOR_WEIGHTS: dict[str, VectorWeights] = {
    "unit": unit_weights,
    "inverse_variance": inverse_variance_weights,
}


def update(x_u: float, w_uu: float, neighbours: Sequence[tuple[float, float, float]]) -> float:
    """One update of eq. ``algo`` at a non-reference node.

    ``neighbours`` holds (w_vu, x̂_v, ζ_uv) per measurement. Weights must be > 0;
    only their ratios matter.
    """
    if w_uu <= 0:
        raise ConfigError(f"w_uu must be > 0, got {w_uu}")
    num, den = w_uu * x_u, w_uu
    for w, x_v, zeta in neighbours:
        if w <= 0:
            raise ConfigError(f"weights must be > 0, got {w}")
        num += w * (x_v + zeta)
        den += w
    return num / den


def update_batch(
    x: np.ndarray,
    src: np.ndarray,
    dst: np.ndarray,
    zeta: np.ndarray,
    w: np.ndarray,
    w_self: np.ndarray,
    fixed: np.ndarray,
) -> np.ndarray:
    """Eq. ``algo`` for every node at once (flat node indices, e.g. run·n + u).

    Directed measurements i: node ``dst[i]`` uses neighbour ``src[i]``'s estimate with
    ζ_{dst,src} = ``zeta[i]`` and weight ``w[i]``; ``fixed`` marks reference nodes.
    """
    num = w_self * x + np.bincount(dst, w * (x[src] + zeta), minlength=len(x))
    den = w_self + np.bincount(dst, w, minlength=len(x))
    return np.where(fixed, x, num / den)
