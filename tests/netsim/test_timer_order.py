"""Node timers share SimPy's queue order exactly: key (t, NORMAL, eid), eid taken when scheduled.

A timer is its own queue entry (no Timeout); this checks, at instants where timers, SimPy
timeouts and message arrivals tie, that everything runs in scheduling order — also for a
periodic timer (rescheduled before its callback runs) and for timers a clock fault moves
(rescheduled, with new eids, when the fault is registered). All times are dyadic: exact.
"""

from __future__ import annotations

import pytest

from netsim import Application, Channel, Clock, ConfigError, ConstantDelay, Message, StaticTopology, World


class Log(Application):
    kinds = ("ping",)

    def __init__(self, log: list, world: World) -> None:
        self.log, self.world = log, world

    def on_message(self, message: Message, rx_local_s: float) -> None:
        self.log.append((self.world.now, "rx", message.src))


def test_timers_timeouts_and_arrivals_at_one_instant_run_in_scheduling_order() -> None:
    clocks = [Clock(), Clock()]
    world = World(clocks, StaticTopology(2, [(0, 1)]), Channel(ConstantDelay(0.5)))
    env, log = world.env, []
    n0, n1 = world.nodes
    world.attach(1, Log(log, world))

    def mark(tag: str):  # type: ignore[no-untyped-def]
        return lambda *_: log.append((world.now, tag))

    def timeout(delay: float, tag: str) -> None:
        env.timeout(delay).callbacks.append(mark(tag))

    def periodic() -> None:  # at 0.5 its next firing (1.0) is already queued: it precedes rx and F
        mark("P")()
        if world.now == 0.5:
            n0.send(1, "ping")  # arrives at 1.0
            n0.at_local(1.0, mark("F"))

    def fault() -> None:  # at 0.25: node 1's clock jumps by +0.25 at 0.5, so C and E move to 0.75
        mark("fault")()
        timeout(0.5, "T1")  # 0.75, queued before the moved timers
        clocks[1].step(0.5, 0.25)
        timeout(0.5, "T2")  # 0.75, queued after them

    n0.at_local(1.0, mark("A"))
    timeout(1.0, "B")
    n1.at_local(1.0, mark("C"))
    n0.every_local(0.5, periodic)
    timeout(1.0, "D")
    n1.after_local(1.0, mark("E"))
    n1.at_local(1.0, mark("X")).cancel()
    env.timeout(0.25).callbacks.append(lambda _: fault())
    world.run(1.25)
    assert [(t, tag) for t, tag, *_ in log] == [
        (0.25, "fault"),
        (0.5, "P"),
        (0.75, "T1"),
        (0.75, "C"),
        (0.75, "E"),
        (0.75, "T2"),
        (1.0, "A"),
        (1.0, "B"),
        (1.0, "D"),
        (1.0, "P"),
        (1.0, "rx"),
        (1.0, "F"),
    ]


def test_rearm_queues_like_a_new_at_local_timer_and_refuses_misuse() -> None:
    """A re-armed one-shot takes its place in the queue when re-armed, as ``at_local`` would."""
    world = World([Clock()], StaticTopology(1, []))
    node, env, log = world.nodes[0], world.env, []

    def first() -> None:
        log.append((world.now, "first"))
        env.timeout(0.5).callbacks.append(lambda _: log.append((world.now, "before")))
        timer.rearm(1.0)  # queued between the two timeouts
        env.timeout(0.5).callbacks.append(lambda _: log.append((world.now, "after")))
        with pytest.raises(ConfigError, match="rearm: the timer is still pending"):
            timer.rearm(2.0)  # pending again

    timer = node.at_local(0.5, first)
    timer.callback = lambda: log.append((world.now, "again")) if log else first()
    world.run(2.0)
    assert log == [(0.5, "first"), (1.0, "before"), (1.0, "again"), (1.0, "after")]
    with pytest.raises(ConfigError, match="in the past"):
        timer.rearm(1.5)
    periodic = node.every_local(1.0, lambda: None)
    with pytest.raises(ConfigError, match="rearm: a periodic timer re-arms itself"):
        periodic.rearm(5.0)
    periodic.cancel()
    cancelled = node.at_local(3.0, lambda: None)
    cancelled.cancel()
    with pytest.raises(
        ConfigError, match=r"rearm: the timer was cancelled \(by cancel\(\) or its node's crash\)"
    ):
        cancelled.rearm(4.0)
