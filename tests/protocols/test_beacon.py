"""The beacon demo application on drifting clocks."""

from __future__ import annotations

import pytest

from netsim import Channel, Clock, ConstantDelay, StaticTopology, World
from protocols import Beacon


def test_beacons_carry_sender_timestamps_and_reveal_relative_clocks() -> None:
    """Two fixed clocks, constant delay d: rx_v = α_v (t_tx + d) + β_v with tx_u = α_u t_tx + β_u."""
    clocks = [Clock(80.0, 0.3), Clock(-40.0, 1.7)]
    d = 2e-3
    world = World(clocks, StaticTopology(2, [(0, 1)]), Channel(ConstantDelay(d)))
    apps = [world.attach(u, Beacon(period_s=0.5)) for u in range(2)]
    world.run(30.0)
    for u, v in ((0, 1), (1, 0)):
        tx, rx = apps[v].heard[u]
        t_tx = clocks[u].to_global(tx)
        assert rx == pytest.approx(clocks[v].local(t_tx + d), abs=1e-12)
    # beacons sent on each node's own clock: ⌊(τ(30) − τ(0)) / P⌋ of them
    for app, clock in zip(apps, clocks):
        assert app.sent == int((clock.local(30.0) - clock.local(0.0)) // 0.5)
        assert app.received == apps[1 - clocks.index(clock)].sent
