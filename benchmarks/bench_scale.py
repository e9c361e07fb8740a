"""Scale: fast-engine node-iterations/s to 100 000 nodes, des messages/s from 50 to 1000 nodes,
and the peak memory of a 10⁵-run ``moments`` study.

* fast: the paper's sec. 5.2 RWP network (``paper-rwp100``: range 100 m, link failure 0.1,
  noise N(0, 1e-4)) with the area grown as 69 m·√n per side (mean degree ≈ 8); 1 run,
  20 iterations, best of 2 timings per size (CPU time of this process: the machine is shared).
* des: ``des-rwp50`` (RWP, range 150 m, 8-round two-way sync every 10 s, exponential delays,
  10 % loss) at the same mean degree: 1000 nodes in a 500 m·√20 square (degree 19.2), 50 nodes
  in a 425 m one (19.1; at 500 m the border leaves them 14.3), 8 iterations (80 s), message trace
  on; delivered messages per CPU second of one run, each in a fresh process after an untimed
  50-node run (imports, first calls), best of 3 with the sizes interleaved.
* moments: ``paper-rwp100`` with record.estimates = "moments", topology off, 10⁵ runs of
  20 iterations (the paper's 200 would take ≈ 10× the time; the moments' size is per k, so
  the peak grows by ≈ 10× the moments table, a few MB) through ``Experiment`` (serial,
  batches of 1000 runs); peak RSS of this process, measured in a child process.

Last line: ``ratio: <fast node-iterations/s at 100 000 nodes ÷ at 1000 nodes>`` (target ≥ 0.5).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import resource
import tempfile
import time
from pathlib import Path

import netsim
from netsim.lab.scenario import load_scenario

FAST_SIZES = (1000, 10_000, 100_000)
ITERATIONS = 20
DES_SIDE_M = {50: 425.0, 1000: 500.0 * math.sqrt(20)}  # des sizes, each at mean degree ≈ 19
DES_SIZES = tuple(DES_SIDE_M)
REPEATS = 2
DES_REPEATS = 3
MOMENT_RUNS = 100_000


def fast_rate(n: int) -> tuple[float, float]:
    """(node-iterations per CPU second, mean degree) of one fast run on n nodes."""
    side = 69.0 * math.sqrt(n / 1.0)
    spec = load_scenario(
        "paper-rwp100",
        overrides={"network.nodes": n, "topology.area_m": [side, side], "estimator.iterations": ITERATIONS},
    )
    best = math.inf
    for _ in range(REPEATS):
        start = time.process_time()
        res = netsim.run(spec, runs=1, seed=1, engine="fast")
        best = min(best, time.process_time() - start)
    return n * ITERATIONS / best, 2 * float(res.topology.n_edges.mean()) / n


def _des_spec(n: int):
    side = DES_SIDE_M[n]
    overrides = {
        "network.nodes": n,
        "topology.area_m": [side, side],
        "estimator.iterations": 8,
        "record.messages": True,
    }
    return load_scenario("des-rwp50", overrides=overrides)


def _des_child(n: int, queue: mp.Queue) -> None:
    """One timed des run on n nodes, after an untimed 50-node run (imports and first calls)."""
    netsim.run(_des_spec(50), runs=1, seed=2, engine="des")
    spec = _des_spec(n)
    start = time.process_time()
    res = netsim.run(spec, runs=1, seed=1, engine="des")
    elapsed = time.process_time() - start
    delivered = int((~res.messages.lost).sum())
    queue.put((delivered / elapsed, delivered, 2 * float(res.topology.n_edges.mean()) / n))


def _in_child(target, *args):
    """``target(*args, queue)`` in a fresh spawned process; what it put on the queue."""
    ctx = mp.get_context("spawn")
    queue: mp.Queue = ctx.Queue()
    proc = ctx.Process(target=target, args=(*args, queue))
    proc.start()
    result = queue.get()
    proc.join()
    return result


def des_rates() -> dict[int, tuple[float, int, float]]:
    """{n: (delivered messages per CPU second, delivered, mean degree)}: best of ``DES_REPEATS``
    runs per size, each in a fresh process, the sizes interleaved (the machine is shared)."""
    best: dict[int, tuple[float, int, float]] = {}
    for _ in range(DES_REPEATS):
        for n in DES_SIZES:
            rate = _in_child(_des_child, n)
            if n not in best or rate[0] > best[n][0]:
                best[n] = rate
    return best


def _moments_study(out: str, queue: mp.Queue) -> None:
    from analysis import stats
    from netsim.lab.experiment import Experiment

    spec = load_scenario(
        "paper-rwp100",
        overrides={
            "record.estimates": "moments",
            "record.topology": False,
            "estimator.iterations": ITERATIONS,
        },
    )
    start = time.perf_counter()
    exp = Experiment(spec, runs=MOMENT_RUNS, seed=0, batch_runs=1000, task_runs=8_000)
    exp.run(Path(out) / "m", quiet=True)
    table = stats.error_stats(Path(out) / "m" / "point-000")
    wall = time.perf_counter() - start
    size = sum(f.stat().st_size for f in (Path(out) / "m").rglob("*.parquet"))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    queue.put((peak, wall, size, int(table["n"].min())))


def moments_peak() -> tuple[int, float, int, int]:
    """(peak RSS bytes, wall s, Parquet bytes, runs per statistic) of the 10⁵-run moments study."""
    with tempfile.TemporaryDirectory() as out:
        return _in_child(_moments_study, out)


def main() -> None:
    fast = {}
    for n in FAST_SIZES:
        fast[n], degree = fast_rate(n)
        print(f"fast, {n:,} nodes: {fast[n]:,.0f} node-iterations/s (mean degree {degree:.1f})")
    des = {}
    for n, (des[n], delivered, degree) in des_rates().items():
        print(
            f"des, {n:,} nodes: {des[n]:,.0f} delivered msgs/s ({1e6 / des[n]:.1f} µs each; "
            f"{delivered:,} delivered in 80 s; mean degree {degree:.1f})"
        )
    print(f"des: 1000 nodes ÷ 50 nodes = {des[1000] / des[50]:.2f} at the same mean degree (target ≥ 0.8)")
    peak, wall, size, runs = moments_peak()
    print(
        f"moments study, paper-rwp100, {MOMENT_RUNS:,} runs × {ITERATIONS} iterations: peak RSS "
        f"{peak / 2**20:,.0f} MiB, results {size / 2**20:.1f} MiB, {wall:.0f} s, n = {runs:,} per statistic"
    )
    print(f"ratio: {fast[100_000] / fast[1000]:.2f}")


if __name__ == "__main__":
    main()
