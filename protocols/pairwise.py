"""Pairwise synchronization: relative skew and offset from a two-way exchange (design §5).

Round i: u sends at T1ᵢ (u's clock), v receives at T2ᵢ and answers at T3ᵢ (v's
clock), u receives at T4ᵢ. With τ_u = a·τ_v + b (a = α_uv = α_u/α_v, b = β_uv) and a
symmetric one-way delay c (in u's clock units):

    T1ᵢ = a·T2ᵢ + b − c   (forward)        T4ᵢ = a·T3ᵢ + b + c   (backward)

``estimate_pairwise`` solves these 2m equations for (a, b, c) by least squares. The
estimator is a pure function: no SimPy, no clocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from netsim.validate import ConfigError

__all__ = ["PairwiseEstimate", "estimate_pairwise"]


@dataclass(frozen=True)
class PairwiseEstimate:
    """α̂_uv, β̂_uv and what is known of their precision.

    ``log_alpha_var`` and ``beta_var`` estimate Var[log α̂_uv] and Var[β̂_uv] (NaN when
    the rounds leave no residual degrees of freedom); ``tau_v_mid_s`` is the centroid
    of v's timestamps and ``offset_mid_s`` = (a − 1)·τ̄_v + b the offset τ_u − τ_v there,
    with variance ``offset_mid_var`` (σ²/(2m) for delay jitter σ).
    """

    alpha: float
    beta: float
    delay: float
    residual_var: float
    log_alpha_var: float
    beta_var: float
    tau_v_mid_s: float
    offset_mid_s: float
    offset_mid_var: float
    rounds: int


def estimate_pairwise(t1: np.ndarray, t2: np.ndarray, t3: np.ndarray, t4: np.ndarray) -> PairwiseEstimate:
    """Least squares on T_u = a·T_v + b ∓ c over the m complete rounds given.

    With m = 1 the skew is not identifiable: a is taken as 1 and b is the classic
    two-way offset ((T1 − T2) + (T4 − T3))/2, i.e. −((T2 − T1) − (T4 − T3))/2 in the
    convention τ_u = τ_v + β_uv; c = ((T4 − T1) − (T3 − T2))/2.
    """
    t1, t2, t3, t4 = (np.asarray(x, dtype=float) for x in (t1, t2, t3, t4))
    m = len(t1)
    if m == 0 or not (len(t2) == len(t3) == len(t4) == m):
        raise ConfigError(
            f"rounds must be non-empty arrays of equal length, got {[len(x) for x in (t1, t2, t3, t4)]}"
        )
    if m == 1:
        b = ((t1[0] - t2[0]) + (t4[0] - t3[0])) / 2
        c = ((t4[0] - t1[0]) - (t3[0] - t2[0])) / 2
        nan = math.nan
        return PairwiseEstimate(1.0, b, c, nan, nan, nan, float(t2[0]), b, nan, 1)
    tau_v = np.concatenate([t2, t3])
    tau_u = np.concatenate([t1, t4])
    sign = np.concatenate([-np.ones(m), np.ones(m)])
    mid = tau_v.mean()
    X = np.column_stack([tau_v - mid, np.ones(2 * m), sign])  # centred: well conditioned
    coef, *_ = np.linalg.lstsq(X, tau_u - mid, rcond=None)
    a, b_mid, c = coef  # τ_u − mid = a(τ_v − mid) + b_mid ∓ c
    beta = b_mid + mid - a * mid
    dof = 2 * m - 3
    resid = tau_u - mid - X @ coef
    s2 = float(resid @ resid / dof) if dof > 0 else math.nan
    cov = s2 * np.linalg.inv(X.T @ X)
    var_a, var_bmid, cov_ab = cov[0, 0], cov[1, 1], cov[0, 1]
    # β = b_mid + (1 − a)·mid  → Var β = Var b_mid + mid² Var a − 2 mid Cov(a, b_mid)
    beta_var = var_bmid + mid**2 * var_a - 2 * mid * cov_ab
    return PairwiseEstimate(
        alpha=float(a),
        beta=float(beta),
        delay=float(c),
        residual_var=s2,
        log_alpha_var=float(var_a / a**2),
        beta_var=float(beta_var),
        tau_v_mid_s=float(mid),
        offset_mid_s=float(b_mid),
        offset_mid_var=float(var_bmid),
        rounds=m,
    )
