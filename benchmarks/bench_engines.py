"""Engines: node-iterations per second, fast vs des, on the same 100-node RWP scenario.

The paper's sec. 5.2 network (100 nodes, 1000 m × 1000 m, RWP v ∈ [10, 50] m/s, pause
0.1 s, range 100 m, link failure 0.1, noise N(0, 1e-4)). fast: 100 runs × 100
iterations at once; des: 1 run × 30 iterations of two-way sync (4 rounds) over an
exponential-delay, 10 %-loss channel. Last line: ``ratio: <fast ÷ des node-iterations/s>``
(target ≥ 50).
"""

from __future__ import annotations

import time

import netsim

SCENARIO = {
    "network": {
        "nodes": 100,
        "references": [0],
        "skew_ppm": {"uniform": [-50.0, 50.0]},
        "offset_s": {"uniform": [0.0, 0.01]},
    },
    "topology": {
        "kind": "rwp",
        "area_m": [1000.0, 1000.0],
        "speed_mps": [10.0, 50.0],
        "pause_s": 0.1,
        "range_m": 100.0,
        "failure_p": 0.1,
    },
    "measurement": {"noise_mean": 0.0, "noise_var": 1e-4},
    "estimator": {"iterations": 100, "iteration_s": 1.0},
    "channel": {
        "delay": {"kind": "exponential", "mean_s": 1e-3, "min_s": 1e-4},
        "loss": {"kind": "bernoulli", "p": 0.1},
    },
}


def main() -> None:
    runs, iterations = 100, 100
    start = time.perf_counter()
    netsim.run(SCENARIO, runs=runs, seed=1, engine="fast")
    fast = runs * 100 * iterations / (time.perf_counter() - start)
    des_iterations = 30
    spec = {**SCENARIO, "estimator": {"iterations": des_iterations, "iteration_s": 1.0}}
    start = time.perf_counter()
    res = netsim.run(spec, runs=1, seed=1, engine="des")
    elapsed = time.perf_counter() - start
    des = 100 * des_iterations / elapsed
    delivered = int((~res.messages["lost"]).sum())
    print(f"fast: {fast:,.0f} node-iterations/s ({runs} runs x 100 nodes x {iterations} iterations)")
    print(
        f"des: {des:,.0f} node-iterations/s (1 run x 100 nodes x {des_iterations} iterations), "
        f"{delivered / elapsed:,.0f} delivered msgs/s"
    )
    print(f"ratio: {fast / des:.1f}")


if __name__ == "__main__":
    main()
