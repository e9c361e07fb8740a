"""Mobility throughput.

(a) Random Waypoint, 100 nodes in 1000 m × 1000 m, v ∈ [10, 50] m/s, pause 0.1 s,
    1000 replicas × 1000 steps of 0.1 s: node-steps per second.
(b) One connectivity snapshot of 10 000 uniform nodes (mean degree ≈ 7, link failure
    0.1): our provider (search, failure draw, canonical sorted edges) against a bare
    ``cKDTree(points).query_pairs(r, output_type='ndarray')`` in the same run.
Last line: ``ratio: <our snapshot time ÷ bare cKDTree time>`` (target ≤ 1.5).
"""

from __future__ import annotations

import math
import time

from scipy.spatial import cKDTree

from mobility import RandomWaypoint, RangeTopology, StaticPositions


def rwp_rate(replicas: int = 1000, n_nodes: int = 100, steps: int = 1000, dt: float = 0.1) -> float:
    model = RandomWaypoint(n_nodes, replicas=replicas, seed=1)
    start = time.perf_counter()
    for k in range(steps):
        model.positions(k * dt)
    return replicas * n_nodes * steps / (time.perf_counter() - start)


def best_time(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    rate = rwp_rate()
    print(f"(a) RWP 1000 replicas x 100 nodes x 1000 steps: {rate:,.0f} node-steps/s")
    n = 10_000
    radius = math.sqrt(7.0 / (n * math.pi))  # mean degree ≈ 7 in the unit square (less at the edges)
    model = StaticPositions(n_nodes=n, seed=2)
    points = model.positions(0.0)[0]
    bare = ours = math.inf
    for _ in range(5):  # interleaved, best of 5 each
        bare = min(bare, best_time(lambda: cKDTree(points).query_pairs(radius, output_type="ndarray"), 1))
        ours = min(ours, best_time(lambda: RangeTopology(model, radius, failure_p=0.1).edges(0.0), 1))
    degree = 2 * len(RangeTopology(model, radius).edges(0.0)) / n
    print(
        f"(b) snapshot of {n} nodes, mean degree {degree:.2f}: ours {ours * 1e3:.2f} ms, "
        f"bare cKDTree.query_pairs {bare * 1e3:.2f} ms"
    )
    print(f"ratio: {ours / bare:.3f}")


if __name__ == "__main__":
    main()
