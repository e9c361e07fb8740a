"""The error budget of the timestamps protocols saw, over runs (the ``budget`` table, des with a radio).

Per run the table has, for each delay part a timestamp pair saw (``netsim.radio.SEEN``: every
part for ``app`` stamps, propagation + asymmetry + the captures' jitter for ``mac`` stamps),
the number n of delivered (message, receiver) pairs, the part's mean and variance over them.
``pooled`` merges the runs: n = Σ n_r, mean = Σ n_r m_r / n, variance = Σ n_r (v_r + (m_r −
mean)²) / n (the population variance of all deliveries together), and each part's share of the
parts' summed variance — the parts are independent given the link, so that is its share of the
stamps' error variance (a constant part, such as an asymmetric link's, moves the mean, not the
variance: it is a bias no exchange can see).
"""

from __future__ import annotations

import pandas as pd

__all__ = ["pooled"]


def pooled(budget: pd.DataFrame) -> pd.DataFrame:
    """One row per part (in the table's order): part, n, mean_us, sd_us, share (of the variance)."""
    if budget.empty:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in ("part", "n", "mean_us", "sd_us", "share")})
    b = budget.assign(part=budget["part"].astype(str))
    order = list(dict.fromkeys(b["part"]))
    rows = []
    for part in order:
        r = b[b["part"] == part]
        n = r["n"].to_numpy(dtype=float)
        total = n.sum()
        mean = float((n * r["mean_s"]).sum() / total) if total else float("nan")
        var = float((n * (r["var_s2"] + (r["mean_s"] - mean) ** 2)).sum() / total) if total else float("nan")
        rows.append({"part": part, "n": int(total), "mean_us": mean * 1e6, "var": var})
    out = pd.DataFrame(rows)
    summed = out["var"].sum()
    out["share"] = out["var"] / summed if summed > 0 else float("nan")
    out["sd_us"] = out["var"] ** 0.5 * 1e6
    return out[["part", "n", "mean_us", "sd_us", "share"]]
