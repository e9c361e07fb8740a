"""des statistics with the history window switched off, against the code before the window existed.

Golden values: commit e853083 (the parent of 12b704c, which added the pair history window),
run from a throwaway worktree with the script in ``_stats`` below (same scenario, seed, runs).
"""

from __future__ import annotations

import numpy as np

import netsim
from tests.golden import close

RUNS, WARM_S = 16, 100.0
OVERRIDES = {
    "network.nodes": 12,
    "topology.area_m": [250.0, 250.0],
    "estimator.iterations": 30,
    "record.measurements": False,
    "network.draw": "once",  # the figures below were measured on one set of crystals for every run
}
# per-run RMSE over the 11 non-reference nodes and the samples t ≥ 100 s: mean over 16 runs, its SE
BEFORE = {
    "time_us": (258.0206327143628, 7.455901060889627),
    "log_skew_ppm": (2.045404651428834, 0.07009842202592483),
}


def _stats(extra: dict) -> dict[str, tuple[float, float]]:
    s = netsim.load_scenario("des-rwp50", overrides={**OVERRIDES, **extra})
    e = netsim.run(s, runs=RUNS, seed=0, engine="des").estimates
    e = e[~e.node.isin(s.references) & (e.t >= WARM_S)]
    out = {}
    for q, key in (("time", "time_us"), ("log_skew", "log_skew_ppm")):
        x = e[e.quantity == q]
        per_run = (x.groupby("run").error.apply(lambda v: np.sqrt((v**2).mean())) * 1e6).to_numpy()
        out[key] = (float(per_run.mean()), float(per_run.std(ddof=1) / np.sqrt(RUNS)))
    return out


def test_window_one_gives_the_statistics_of_the_estimator_before_the_window() -> None:
    """Reduced des-rwp50 (12 nodes, 250 m square, 30 iterations of 10 s), seed 0, 16 runs.

    sync.window = 1, fit = "ls" (one session per fit) against the golden figures: each
    statistic within 4 SE, SE = √(SE_before² + SE_now²) of the two 16-run means. The
    log-skew rows are recorded at the nodes' own updates in both codes and agree to float
    rounding (identical on the machine that made them, 5e-13 relative on another CPU); the
    time rows moved to the observer's common instants j·T (the seam), between updates, where
    the error has grown by up to a skew error × the time since the update: seen 284.0 ± 7.6 µs
    against 258.0 ± 7.5 µs (2.4 SE).
    """
    now = _stats({"sync.window": 1, "sync.fit": "ls"})
    for key, (before, se_before) in BEFORE.items():
        mean, se = now[key]
        assert abs(mean - before) < 4 * np.hypot(se, se_before), (key, mean, before)
    assert close(now["log_skew_ppm"][0], BEFORE["log_skew_ppm"][0])


def _per_run(extra: dict) -> dict[str, np.ndarray]:
    """Per-run time RMSE (µs) over non-reference nodes: after the warm-up (t ≥ 100 s) and the last 50 s."""
    s = netsim.load_scenario("des-rwp50", overrides={**OVERRIDES, **extra})
    e = netsim.run(s, runs=RUNS, seed=0, engine="des").estimates
    e = e[~e.node.isin(s.references) & (e.quantity == "time")]
    rmse = lambda x: (x.groupby("run").error.apply(lambda v: np.sqrt((v**2).mean())) * 1e6).to_numpy()  # noqa: E731
    return {"warm": rmse(e[e.t >= WARM_S]), "late": rmse(e[e.t >= e.t.max() - 50.0])}


def test_the_window_defaults_are_no_worse_than_one_session_on_des_rwp50() -> None:
    """Reduced des-rwp50, seed 0, 16 runs, paired (same seeds): defaults against window = 1, fit = ls.

    Issue 11: the window's offset, reported at the window's centroid (up to hundreds of s
    old), carried the estimates' relative skew error × its age (seen 400 ± 16 µs against
    284 ± 8 µs), and no pair measured before its second session. Bound: the paired
    difference d = RMSE_defaults − RMSE_window1 per run has mean ≤ 2 SE(d) (one-sided,
    ~2.5 % false alarm if the two were equal; seen mean d = −16.0 µs, SE 7.8, with des-rwp50's
    offset_at = min_variance; +4.7 ± 7.6 at tau_star; the regression gave +116 µs, > 10 SE). In the
    last 50 s, where the transient has decayed and the window's ppb-level skews pay, the defaults
    must be at least 1.25× better (RMS over runs; seen 50 vs 105 µs, 2.1×; 65 at tau_star; the
    regression: ≈ 200 µs).
    """
    new = _per_run({})
    one = _per_run({"sync.window": 1, "sync.fit": "ls"})
    d = new["warm"] - one["warm"]
    se = d.std(ddof=1) / np.sqrt(RUNS)
    assert d.mean() <= 2 * se, (new["warm"].mean(), one["warm"].mean(), d.mean(), se)
    late_new, late_one = (float(np.sqrt((x["late"] ** 2).mean())) for x in (new, one))
    assert 1.25 * late_new < late_one, (late_new, late_one)
