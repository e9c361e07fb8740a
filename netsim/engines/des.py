"""The packet-level engine: one SimPy world per run, nodes running ``RelativeSync``."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from netsim import rng
from netsim.channel import Channel
from netsim.clock import Clock
from netsim.scenario import Scenario

if TYPE_CHECKING:
    from netsim.engines import Results
from netsim.trace import Trace
from netsim.world import World
from protocols.relative import WEIGHTS
from protocols.sync import RelativeSync

__all__ = ["run_des", "build_world"]


def build_world(scenario: Scenario, run: int, seed: Any, trace: Trace) -> World:
    """The world of run ``run``: clocks, topology, channel and a RelativeSync per node."""
    ss = rng.seed_sequence(seed, "des", run)
    clk = scenario.section("clocks")
    drift = scenario.drift()
    refs = set(scenario.references)
    clocks = [
        Clock(
            s,
            o,
            drift=None if u in refs else drift,  # references keep disciplined clocks: they define x_r
            resolution_s=clk["resolution_s"],
            read_jitter_s=clk["read_jitter_s"],
            seed=rng.child(ss, "clock", u),
        )
        for u, (s, o) in enumerate(zip(scenario.skew_ppm, scenario.offset_s))
    ]
    topology = scenario.topology(replicas=1, seed=rng.child(ss, "topology"))
    channel = Channel(scenario.delay_model(), scenario.loss_model(), seed=rng.child(ss, "channel"))
    world = World(clocks, topology, channel, run=run, trace=trace)
    est, sync = scenario.section("estimator"), scenario.section("sync")
    weights = est["weights"] if callable(est["weights"]) else WEIGHTS[est["weights"]]
    xs, xo = scenario.log_skew, scenario.offset_truth()
    compensated = est["offset_model"] == "skew_compensated"
    estimates, measurements = trace["estimates"], trace["measurements"]

    def truth(u: int, t: float) -> tuple[float, float]:
        """(log α_u, β_u or β_u/α_u) of the clock's local affine model at t (constant without drift)."""
        if drift is None or u in refs:
            return float(xs[u]), float(xo[u])
        alpha = clocks[u].skew_at(t)
        beta = clocks[u].local(t) - alpha * t
        return math.log(alpha), beta / alpha if compensated else beta

    def on_update(u: int, k: int, tau: float, x_s: float, x_o: float) -> None:
        t = world.now
        s_u, o_u = truth(u, t)
        estimates.append(run, u, "log_skew", k, t, x_s, s_u, x_s - s_u)
        estimates.append(run, u, "offset", k, t, x_o, o_u, x_o - o_u)
        alpha = math.exp(x_s)
        t_hat = tau / alpha - x_o if compensated else (tau - x_o) / alpha
        estimates.append(run, u, "time", k, t, t_hat, t, t_hat - t)

    def on_measurement(u: int, v: int, zeta_s: float, zeta_o: float, rounds: int) -> None:
        t = world.now
        (s_u, o_u), (s_v, o_v) = truth(u, t), truth(v, t)
        measurements.append(run, t, u, v, "log_skew", zeta_s, s_u - s_v, rounds)
        measurements.append(run, t, u, v, "offset", zeta_o, o_u - o_v, rounds)

    def observe():  # the observer's view of the topology, once per iteration interval
        table, step = trace["topology"], float(est["iteration_s"])
        while True:
            t = world.now
            gid = topology.graph_id(t) if hasattr(topology, "graph_id") else -1
            table.append(run, t, gid, len(topology.edges(t)))
            yield world.env.timeout(step)

    if trace["topology"].enabled:
        world.env.process(observe())
    for u, node in enumerate(world.nodes):
        node.attach(
            RelativeSync(
                iteration_s=float(est["iteration_s"]),
                rounds=int(sync["rounds"]),
                min_rounds=int(sync["min_rounds"]),
                spacing_s=float(sync["spacing_s"]),
                start_s=float(sync["start_s"]),
                weights=weights,
                offset_model=est["offset_model"],
                k0=int(est["k0"]),
                window=int(sync["window"]),
                window_s=None if sync["window_s"] is None else float(sync["window_s"]),
                fit=sync["fit"],
                reference=(float(xs[u]), float(xo[u])) if u in refs else None,
                initial=(float(est["initial_log_skew"]), float(est["initial_offset"])),
                on_update=on_update,
                on_measurement=on_measurement,
            )
        )
    return world


def run_des(scenario: Scenario, *, start: int, stop: int, seed: Any) -> Results:
    """Runs start … stop − 1, each its own world on the streams keyed ("des", run)."""
    from netsim.engines import TABLES, Results

    est = scenario.section("estimator")
    trace = Trace(record=dict(scenario.section("record")))
    # every node completes `iterations` local iterations: slowest clock, latest start
    alpha_min = min(1 + np.array(scenario.skew_ppm) * 1e-6)
    until = (int(est["iterations"]) + 0.5) * float(est["iteration_s"]) / alpha_min
    for run in range(start, stop):
        build_world(scenario, run, seed, trace).run(until)
    frames = {name: trace.to_frame(name) for name in TABLES}
    estimates = frames.pop("estimates")
    frames["estimates"] = estimates[estimates["k"] <= int(est["iterations"])].reset_index(drop=True)
    return Results(scenario, "des", **frames)
