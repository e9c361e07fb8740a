"""The world: one SimPy environment, the nodes, the channel, the topology and the trace."""

from __future__ import annotations

import gc
from collections.abc import Sequence

import simpy

from netsim.channel import Channel
from netsim.clock import Clock
from netsim.node import Application, Node
from netsim.topology import Topology, node_ids
from netsim.trace import Trace
from netsim.validate import ConfigError, check_int, check_positive

__all__ = ["World"]

# Young-generation threshold of the cyclic GC while a world runs: the kernel's hot path
# makes no reference cycles (its objects die by reference counting), but the default (700)
# still runs collections that promote the pending events to the old generation, whose
# full passes then grow with the network (measured: 30 % of a 1000-node run's time).
GC_YOUNG = 100_000


class World:
    """A simulation of ``len(clocks)`` nodes; node u owns ``clocks[u]``."""

    def __init__(
        self,
        clocks: Sequence[Clock],
        topology: Topology,
        channel: Channel | None = None,
        *,
        run: int = 0,
        trace: Trace | None = None,
    ) -> None:
        if len(clocks) != topology.n_nodes:
            raise ConfigError(
                f"clocks must have one clock per node: {len(clocks)} for {topology.n_nodes} nodes"
            )
        self.run_id = check_int("run", run, minimum=0)
        self.env = simpy.Environment()
        self.topology = topology
        self.channel = channel if channel is not None else Channel()
        self.trace = trace if trace is not None else Trace()
        ids = node_ids(len(clocks))
        self.nodes = tuple(Node(ids[u], c, self.env, self.channel, topology) for u, c in enumerate(clocks))
        self.channel.bind(
            self.env, topology, [n._deliver for n in self.nodes], self.trace["messages"], self.run_id
        )
        self._started = False

    def attach(self, node_id: int, app: Application) -> Application:
        """Run ``app`` on node ``node_id``."""
        return self.nodes[node_id].attach(app)

    @property
    def now(self) -> float:
        """Global time (s): for observers and tests, never for node code."""
        return float(self.env.now)

    def run(self, until_s: float) -> None:
        """Start the applications (first call only) and simulate up to global time ``until_s``."""
        until = check_positive("until_s", until_s)
        if until <= self.env.now:
            raise ConfigError(f"until_s must be later than now ({self.env.now}), got {until}")
        if not self._started:
            self._started = True
            for node in self.nodes:
                for app in node.apps:
                    app.start()
        old = gc.get_threshold()
        gc.set_threshold(max(old[0], GC_YOUNG), *old[1:])
        try:
            self.env.run(until=until)
        finally:
            gc.set_threshold(*old)
