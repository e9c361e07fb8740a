"""Nodes on local time, the channel, and the exact order of events."""

from __future__ import annotations

import math

import numpy as np
import pytest

from netsim import (
    BROADCAST,
    Application,
    Channel,
    Clock,
    ConstantDelay,
    Drift,
    Message,
    StaticTopology,
    World,
)
from netsim.loss import BernoulliLoss


class Recorder(Application):
    """Logs (global time, event) — the test, not the node, reads global time."""

    kinds = ("ping",)

    def __init__(self, log: list, world_ref: list) -> None:
        self.log, self.world_ref = log, world_ref

    def on_message(self, message: Message, rx_local_s: float) -> None:
        self.log.append((self.world_ref[0].now, "rx", self.node.id, message.src, message.payload, rx_local_s))


def line(n: int) -> StaticTopology:
    return StaticTopology(n, [(i, i + 1) for i in range(n - 1)])


@pytest.mark.parametrize("resolution_s", [0.0, 1e-3])
@pytest.mark.parametrize("drift", [None, Drift(3.0, 0.2, (-50, 50))])
def test_timer_fires_when_the_clock_reads_tau(resolution_s: float, drift: Drift | None) -> None:
    clock = Clock(25.0, 3.0, drift=drift, resolution_s=resolution_s, seed=4)
    world = World([clock], StaticTopology(1, []))
    node = world.nodes[0]
    fired: list[tuple[float, float]] = []
    targets = [3.0004, 3.5, 7.25, 10.0001, 42.0]
    for tau in targets:
        node.at_local(tau, lambda tau=tau: fired.append((tau, clock.local(world.now))))
    world.run(50.0)
    assert [f[0] for f in fired] == targets
    for tau, reading in fired:
        # the counter has reached the target, and by less than one tick
        assert tau - 1e-9 <= reading <= tau + resolution_s + 1e-9
        assert clock.read(clock.to_global(reading)) >= tau - resolution_s - 1e-12


def test_periodic_timer_interval_is_period_over_alpha() -> None:
    period = 0.25
    clocks = [Clock(100.0, 0.5), Clock(-70.0, 2.0)]
    world = World(clocks, StaticTopology(2, []))
    times: dict[int, list[float]] = {0: [], 1: []}
    for node in world.nodes:
        node.every_local(period, lambda u=node.id: times[u].append(world.now))
    world.run(100.0)
    for u, clock in enumerate(clocks):
        gaps = np.diff(times[u])
        assert len(gaps) > 350
        np.testing.assert_allclose(gaps, period / clock.alpha, rtol=1e-9)
        # each firing is exactly where the clock reads first + k·P
        first = clock.local(0.0) + period
        expected = [(first + k * period - clock.beta) / clock.alpha for k in range(len(times[u]))]
        np.testing.assert_allclose(times[u], expected, rtol=1e-12)


def test_after_local_and_cancel() -> None:
    clock = Clock(500.0, 0.0)
    world = World([clock], StaticTopology(1, []))
    node = world.nodes[0]
    log: list[str] = []
    node.after_local(2.0, lambda: log.append(f"a@{world.now:.9f}"))
    dead = node.after_local(1.0, lambda: log.append("cancelled"))
    dead.cancel()
    tick = node.every_local(1.0, lambda: log.append("tick"))
    node.after_local(3.5, tick.cancel)
    world.run(10.0)
    assert log == ["tick", f"a@{2.0 / clock.alpha:.9f}", "tick", "tick"]


def test_three_node_broadcast_exact_event_order() -> None:
    """Line 0 – 1 – 2; constant delays; node 1 broadcasts, node 0 unicasts to 2 (not a neighbour)."""
    log: list = []
    ref: list = []
    clocks = [Clock(0.0, 0.0), Clock(1e5, 1.0), Clock(-5e4, 0.0)]  # α = 1, 1.1, 0.95
    world = World(clocks, line(3), Channel(ConstantDelay(0.01)))
    ref.append(world)
    apps = [world.attach(u, Recorder(log, ref)) for u in range(3)]
    n1 = world.nodes[1]
    n0 = world.nodes[0]
    # node 1's clock reads 1.11 at t = 0.1 → broadcast at t = 0.1
    n1.at_local(1.11, lambda: (log.append((world.now, "tx", 1)), n1.broadcast("ping", n1.timestamp())))
    n0.at_local(
        0.2, lambda: (log.append((world.now, "tx", 0)), n0.send(2, "ping", "x"), n0.send(1, "ping", "y"))
    )
    world.run(1.0)
    assert apps[0].node is world.nodes[0]
    expect = [
        (0.1, "tx", 1),
        (0.11, "rx", 0, 1, 1.11, 0.11),
        (0.11, "rx", 2, 1, 1.11, 0.95 * 0.11),
        (0.2, "tx", 0),
        (0.21, "rx", 1, 0, "y", 1.0 + 1.1 * 0.21),
    ]
    assert len(log) == len(expect)
    for got, want in zip(log, expect):
        assert got[1:] == pytest.approx(want[1:])
        assert got[0] == pytest.approx(want[0], abs=1e-12)
    frame = world.trace.to_frame("messages")
    assert frame[["src", "dst", "lost"]].values.tolist() == [
        [1, 0, False],
        [1, 2, False],
        [0, 2, True],  # unreachable: 2 is not 0's neighbour
        [0, 1, False],
    ]
    assert np.isnan(frame["t_recv"][2])
    np.testing.assert_allclose(frame["t_recv"] - frame["t_send"], [0.01, 0.01, np.nan, 0.01])


def test_same_time_events_run_in_scheduling_order() -> None:
    world = World([Clock(), Clock()], StaticTopology(2, [(0, 1)]))
    order: list[int] = []
    for u in (1, 0, 1, 0):
        world.nodes[u].at_local(1.0, lambda u=u: order.append(u))
    world.run(2.0)
    assert order == [1, 0, 1, 0]


def test_loss_on_the_air_per_link() -> None:
    p, n_rounds = 0.3, 4000
    world = World(
        [Clock(), Clock(), Clock()],
        StaticTopology(3, [(0, 1), (0, 2)]),
        Channel(ConstantDelay(1e-3), BernoulliLoss(p), seed=2),
    )
    log: list = []
    for u in range(3):
        world.attach(u, Recorder(log, [world]))
    world.nodes[0].every_local(0.01, lambda: world.nodes[0].broadcast("ping", None))
    world.run(n_rounds * 0.01 + 0.005)
    frame = world.trace.to_frame("messages")
    assert set(frame["dst"]) == {1, 2}
    for dst in (1, 2):
        lost = frame.loc[frame["dst"] == dst, "lost"]
        assert abs(lost.mean() - p) < 5 * math.sqrt(p * (1 - p) / len(lost))
    # the two links' loss streams are independent, not copies of each other
    a = frame.loc[frame["dst"] == 1, "lost"].to_numpy()
    b = frame.loc[frame["dst"] == 2, "lost"].to_numpy()
    assert (a != b).any()
    assert sum(1 for e in log if e[1] == "rx") == (~frame["lost"]).sum()


def test_message_is_frozen() -> None:
    m = Message(0, BROADCAST, "ping", 1.0)
    with pytest.raises(AttributeError):
        m.src = 3  # type: ignore[misc]


def test_unhandled_kinds_are_counted() -> None:
    world = World([Clock(), Clock()], StaticTopology(2, [(0, 1)]))
    world.nodes[0].at_local(0.5, lambda: world.nodes[0].send(1, "mystery"))
    world.run(1.0)
    assert world.nodes[1].unhandled == 1
