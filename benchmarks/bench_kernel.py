"""Kernel throughput: delivered messages per CPU second vs bare SimPy timeout resumes.

100 nodes on a static random geometric graph (range set for mean degree 8 away from
the boundary; the actual mean degree is printed), each broadcasting a
beacon every second of its own clock, exponential delays (mean 1 ms, min 0.1 ms),
10 % Bernoulli loss, message trace on. The baseline, measured in the same run, is
SimPy's raw rate of ``yield env.timeout(...)`` resumes in 100 looping processes. Rates
are per CPU second of this process (``time.process_time``), each the best of
``--repeats`` interleaved measurements.

Side by side: wsnsimpy (a SimPy-based WSN simulator, PyPI ``wsnsimpy`` 1.0.1) on the
same workload as closely as it allows — the same 100 points and range, one broadcast
per second per node (random phase), 10 % of receptions dropped, each delivery counted
and its timestamps kept as our beacon keeps them; its delay is its own (distance / 10⁶ s).
It is installed by this benchmark only, into a temporary directory (``pip install
--target``), never as a dependency; if that fails, one line says so and the rest runs.
The shared medium's cost: the same network, beacons at random phases (the demo's all fire at
1 s of their clocks: a collision storm each second), with ``channel.mac = "csma"``
(``netsim.medium``: 802.15.4 CSMA-CA, collisions; the radio's default parts) against the
default independent links, in CPU µs per delivered message (target ≤ 2×).
Last line: ``ratio: <delivered msgs/s ÷ raw timeout resumes/s>`` (target ≥ 0.5).
"""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
import tempfile
import time
from typing import Any

import simpy

from netsim import rng
from netsim.channel import Channel
from netsim.clock import Clock
from netsim.delay import ExponentialDelay
from netsim.lab.demo import build_demo, random_geometric_points, random_geometric_topology
from netsim.loss import BernoulliLoss
from netsim.medium import RadioPath
from netsim.radio import Csma, Radio
from netsim.world import World
from protocols.beacon import Beacon

WSNSIMPY = "wsnsimpy==1.0.1"

# CPU seconds of this process: the machine's other load (a shared 2-core box) stretches wall
# time by a factor that varies within one run, CPU time much less; on an idle machine they agree.
_clock = time.process_time


def raw_timeout_rate(n_events: int) -> float:
    """Resumes per second of bare ``env.timeout`` loops (100 processes)."""
    env = simpy.Environment()
    per_proc = n_events // 100

    def loop(env: simpy.Environment, step: float):
        for _ in range(per_proc):
            yield env.timeout(step)

    for i in range(100):
        env.process(loop(env, 1.0 + i * 1e-3))
    start = _clock()
    env.run()
    return per_proc * 100 / (_clock() - start)


def kernel_rate(duration_s: float, mean_degree: float) -> tuple[float, int, float]:
    """Delivered messages per CPU second, how many, and the graph's actual mean degree."""
    world = build_demo(100, seed=1, loss_p=0.1, mean_degree=mean_degree)
    degree = 2 * len(world.topology.edges(0.0)) / 100
    start = _clock()
    world.run(duration_s)
    elapsed = _clock() - start
    delivered = int((~world.trace.to_frame("messages")["lost"]).sum())
    return delivered / elapsed, delivered, degree


def mac_cost(duration_s: float, mac: str) -> tuple[float, int]:
    """CPU µs per delivered message on the 100-node beaconing network, and how many, under ``mac``:
    "none" (the default channel: independent links) or "csma" (the shared medium)."""
    topology = random_geometric_topology(100, 8.0, seed=1)
    draw = rng.generator(1, "clocks")
    clocks = [
        Clock(s, o)
        for s, o in zip(draw.uniform(-50.0, 50.0, 100).tolist(), draw.uniform(0.0, 1.0, 100).tolist())
    ]
    channel = Channel(ExponentialDelay(1e-3, 1e-4), BernoulliLoss(0.1), seed=rng.seed_sequence(1, "channel"))
    world = World(clocks, topology, channel)
    phases = draw.uniform(0.0, 1.0, 100).tolist()  # beacons at random phases (the demo's all fire at 1 s)
    for node, phase in zip(world.nodes, phases):
        node.attach(Beacon(1.0, first_local_s=node.local_s() + phase))
    if mac == "csma":
        channel.set_radio(RadioPath(channel, Radio(csma=Csma()), rng.seed_sequence(1, "radio")))
    start = _clock()
    world.run(duration_s)
    elapsed = _clock() - start
    delivered = int((~world.trace.to_frame("messages")["lost"]).sum())
    return elapsed / delivered * 1e6, delivered


def install_wsnsimpy(target: str) -> Any:
    """``wsnsimpy.wsnsimpy`` installed into ``target`` (pure Python, no dependencies but SimPy)."""
    cmd = [sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
    done = subprocess.run(
        [*cmd, "--target", target, "--no-deps", WSNSIMPY], capture_output=True, text=True, timeout=300
    )
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines() or [f"pip exited {done.returncode}"]
        raise RuntimeError(lines[-1])
    sys.path.insert(0, target)
    return importlib.import_module("wsnsimpy.wsnsimpy")


def wsnsimpy_rate(
    wsp: Any, duration_s: float, mean_degree: float, loss_p: float = 0.1
) -> tuple[float, int, float]:
    """wsnsimpy's delivered messages per CPU second, how many, and its graph's mean degree."""
    points, radius = random_geometric_points(100, mean_degree, seed=1)

    class BeaconNode(wsp.Node):  # type: ignore[misc,name-defined]
        tx_range = radius

        def init(self) -> None:
            self.received, self.heard = 0, {}
            self.phase = self.sim.random.random()

        def run(self) -> Any:
            yield self.timeout(self.phase)
            while True:
                self.send(wsp.BROADCAST_ADDR, self.now)
                yield self.timeout(1.0)

        def on_receive(self, sender: int, stamp: float) -> None:
            if self.sim.random.random() >= loss_p:
                self.received += 1
                self.heard[sender] = (stamp, self.now)

    sim = wsp.Simulator(until=duration_s, timescale=0, seed=1)  # timescale 0: as fast as possible
    for x, y in points.tolist():
        sim.add_node(BeaconNode, (x, y))
    degree = sum(len(node.neighbors) for node in sim.nodes) / len(sim.nodes)
    start = _clock()
    sim.run()
    elapsed = _clock() - start
    delivered = sum(node.received for node in sim.nodes)
    return delivered / elapsed, delivered, degree


def wsnsimpy_lines(duration_s: float, kernel: float) -> list[str]:
    """wsnsimpy's figures beside the kernel's, or the one line saying why there are none."""
    with tempfile.TemporaryDirectory(prefix="bench-wsnsimpy-") as target:
        try:
            wsp = install_wsnsimpy(target)
        except Exception as exc:  # noqa: BLE001 — any failure: skip with a note
            why = f"{type(exc).__name__}: {exc}"
            return [f"wsnsimpy: skipped, could not install or import {WSNSIMPY} ({why})"]
        try:
            rate, delivered, degree = wsnsimpy_rate(wsp, duration_s, 8.0)
        finally:
            sys.path.remove(target)
            for name in [m for m in sys.modules if m == "wsnsimpy" or m.startswith("wsnsimpy.")]:
                del sys.modules[name]
    return [
        f"wsnsimpy {WSNSIMPY.split('==')[1]}: {rate:,.0f} delivered msgs/s "
        f"({delivered} in {duration_s:g} simulated s, mean degree {degree:.2f})",
        f"clocknet ÷ wsnsimpy: {kernel / rate:.2f}×",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=600.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    best_kernel, best_raw, delivered = 0.0, 0.0, 0
    for _ in range(args.repeats):  # interleave to share the machine's noise
        rate, delivered, degree = kernel_rate(args.duration_s, 8.0)
        best_kernel = max(best_kernel, rate)
        best_raw = max(best_raw, raw_timeout_rate(delivered))
    sparse, _, sparse_degree = kernel_rate(args.duration_s / 2, 3.0)
    print(f"delivered messages: {delivered} in {args.duration_s:g} simulated s (mean degree {degree:.2f})")
    print(f"kernel: {best_kernel:,.0f} delivered msgs/s (best of {args.repeats})")
    print(f"kernel, mean degree {sparse_degree:.2f}: {sparse:,.0f} delivered msgs/s")
    for line in wsnsimpy_lines(args.duration_s, best_kernel):
        print(line)
    runs: dict[str, list[float]] = {"none": [], "csma": []}
    for _ in range(args.repeats):  # interleaved: the machine's load drifts between runs
        for mac in runs:
            runs[mac].append(mac_cost(args.duration_s / 2, mac)[0])
    costs = {mac: min(times) for mac, times in runs.items()}
    print(
        f"mac csma vs none: {costs['csma']:.1f} vs {costs['none']:.1f} CPU µs per delivered message "
        f"({costs['csma'] / costs['none']:.2f}×, target ≤ 2×)"
    )
    print(f"raw SimPy timeout resumes: {best_raw:,.0f} /s")
    print(f"ratio: {best_kernel / best_raw:.3f}")


if __name__ == "__main__":
    main()
