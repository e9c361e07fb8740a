"""Time-and-frequency stability of a clock's phase series: ADEV, MDEV, TDEV, MTIE (via allantools).

A *phase series* x is a clock's time error in seconds on an even grid τ₀ apart: a node's
hardware clock against true time (the ``free`` protocol's ``time`` rows), a logical clock
L_u − t, or the difference of two. The deviations are the standard estimators of
time-and-frequency metrology (NIST SP 1065), computed by ``allantools`` — overlapping Allan
deviation (``adev``), modified ADEV (``mdev``), time deviation (``tdev`` = τ·MDEV/√3) and the
maximum time interval error (``mtie``) — at τ = m·τ₀ for m = 1, 2, 4, … ("octave") or given.
Confidence intervals (``lo``, ``hi``) are the χ² intervals of Greenhall's equivalent degrees
of freedom (the simple formula where allantools lacks his case) for the noise type the caller
assumes (``alpha``: 2 white PM, 1 flicker PM, 0 white FM, −1 flicker FM, −2 random-walk FM);
MTIE has none (NaN).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from netsim.validate import ConfigError

__all__ = ["KINDS", "deviation", "phase_series"]

KINDS = ("adev", "mdev", "tdev", "mtie")
_FUNCTIONS = {"adev": "oadev", "mdev": "mdev", "tdev": "tdev", "mtie": "mtie"}
ALPHAS = (2, 1, 0, -1, -2)  # power-law noise types, S_y(f) ∝ f^alpha


def deviation(
    x_s: Sequence[float] | np.ndarray,
    tau0_s: float,
    kind: str = "adev",
    *,
    taus_s: str | Sequence[float] = "octave",
    alpha: int = 0,
    ci: float = 0.683,
) -> pd.DataFrame:
    """``kind`` of the phase series ``x_s`` (s, every ``tau0_s``): columns tau_s, dev, lo, hi, n.

    ``dev`` is a fractional frequency for adev/mdev and seconds for tdev/mtie; ``n`` the terms
    the estimate averages (allantools'). ``taus_s``: "octave", "decade", "all" or averaging
    times in s (multiples of τ₀). ``alpha`` and ``ci`` set the confidence interval."""
    import allantools

    x = np.asarray(x_s, dtype=float)
    if kind not in KINDS:
        raise ConfigError(f"kind must be one of {list(KINDS)}, got {kind!r}")
    if x.ndim != 1 or len(x) < 3:
        raise ConfigError(f"x_s must be a 1-d phase series of at least 3 samples, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ConfigError("x_s has NaN or inf samples: the estimators need an unbroken, evenly spaced series")
    if not (math.isfinite(tau0_s) and tau0_s > 0):
        raise ConfigError(f"tau0_s must be a positive number of seconds, got {tau0_s!r}")
    if alpha not in ALPHAS:
        raise ConfigError(f"alpha must be one of {list(ALPHAS)} (the noise type), got {alpha!r}")
    if not 0 < ci < 1:
        raise ConfigError(f"ci must lie in (0, 1), got {ci!r}")
    function = getattr(allantools, _FUNCTIONS[kind])
    taus, devs, _, ns = function(x, rate=1.0 / tau0_s, data_type="phase", taus=taus_s)
    lo, hi = np.full(len(taus), math.nan), np.full(len(taus), math.nan)
    if kind != "mtie":
        for i, (tau, dev) in enumerate(zip(taus, devs)):
            m = int(round(tau / tau0_s))
            try:
                edf = allantools.edf_greenhall(
                    alpha=alpha, d=2, m=m, N=len(x), overlapping=True, modified=kind != "adev"
                )
            except NotImplementedError:  # allantools lacks Greenhall's case 4 (white PM, m near N/2)
                edf = allantools.edf_simple(len(x), m, alpha)
            lo[i], hi[i] = allantools.confidence_interval(dev=dev, edf=edf, ci=ci)
    return pd.DataFrame(
        {"tau_s": np.asarray(taus, float), "dev": np.asarray(devs, float), "lo": lo, "hi": hi, "n": ns}
    )


def phase_series(
    estimates: pd.DataFrame, run: int, node: int, quantity: str = "time"
) -> tuple[np.ndarray, float]:
    """One node's phase series in one run from an ``estimates`` table — its ``error`` (for
    ``time``: L_u − t, s) at the observer's samples, in t order — and the spacing τ₀ (s).
    Refused when a sample is missing (a node without a clock) or the spacing is uneven."""
    rows = estimates[
        (estimates["run"] == run) & (estimates["node"] == node) & (estimates["quantity"] == quantity)
    ].sort_values("t")
    if len(rows) < 3:
        raise ConfigError(f"run {run}, node {node}: fewer than 3 {quantity} samples, no series")
    t, x = rows["t"].to_numpy(float), rows["error"].to_numpy(float)
    steps = np.diff(t)
    if not np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        raise ConfigError(f"run {run}, node {node}: the {quantity} samples are not evenly spaced")
    if not np.isfinite(x).all():
        first = float(t[~np.isfinite(x)][0])
        raise ConfigError(
            f"run {run}, node {node}: no {quantity} estimate at t = {first:g} s; take the series "
            "from where the node holds a clock"
        )
    return x, float(steps[0])
