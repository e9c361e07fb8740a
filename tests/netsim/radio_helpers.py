"""Small worlds for the radio tests: perfect (or given) clocks, a static graph, a radio path."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from netsim.channel import Channel
from netsim.clock import Clock
from netsim.delay import ConstantDelay, DelayModel
from netsim.loss import LossModel
from netsim.medium import RadioPath
from netsim.node import Application
from netsim.radio import Radio
from netsim.topology import StaticTopology
from netsim.world import World


def radio_world(
    n: int,
    edges: Sequence[tuple[int, int]],
    radio: Radio,
    *,
    delay: DelayModel | None = None,
    loss: LossModel | None = None,
    positions: np.ndarray | None = None,
    offsets_s: Sequence[float] | None = None,
    seed: int = 0,
) -> tuple[World, RadioPath]:
    """A world of ``n`` nodes with skew 0 (offsets ``offsets_s``) whose channel sends through ``radio``."""
    offsets = offsets_s if offsets_s is not None else [0.0] * n
    clocks = [Clock(0.0, float(o)) for o in offsets]
    channel = Channel(delay if delay is not None else ConstantDelay(0.0), loss, seed=seed)
    if positions is not None:
        where = np.asarray(positions, dtype=float)
        channel.set_positions(lambda t: where)
    world = World(clocks, StaticTopology(n, list(edges)), channel)
    path = RadioPath(channel, radio, seed, keep_parts=True)
    channel.set_radio(path)
    return world, path


class Pinger(Application):
    """Sends ``kind`` with its clock stamp to ``dst`` (or broadcast) at each global instant of ``times``;
    keeps (sender, tx stamp, rx_local_s) of what it receives."""

    kinds = ("ping",)

    def __init__(
        self, times: Sequence[float] = (), dst: int | None = None, payload: Callable[[], Any] | None = None
    ):
        self.times, self.dst = list(times), dst
        self.got: list[tuple[int, float, float]] = []

    def start(self) -> None:
        for t in self.times:  # skew 0, so local = global + offset
            self.node.at_local(t + self.node.local_s(), self.fire)

    def fire(self) -> None:
        stamp = self.node.timestamp()
        if self.dst is None:
            self.node.broadcast("ping", stamp)
        else:
            self.node.send(self.dst, "ping", stamp)

    def on_message(self, message: Any, rx_local_s: float) -> None:
        self.got.append((message.src, message.payload, rx_local_s))
