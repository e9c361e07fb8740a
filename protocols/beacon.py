"""A periodic local-time beacon: the smallest application, used by demos and tests."""

from __future__ import annotations

from netsim.channel import Message
from netsim.node import Application

__all__ = ["Beacon"]


class Beacon(Application):
    """Broadcast a ``beacon`` carrying the send timestamp every ``period_s`` of the local clock.

    ``heard[v]`` holds the last (tx timestamp on v's clock, rx timestamp on ours)
    pair from v, ``received`` counts beacons heard and ``sent`` beacons sent.
    """

    kinds = ("beacon",)

    def __init__(self, period_s: float, first_local_s: float | None = None) -> None:
        self.period_s = period_s
        self.first_local_s = first_local_s
        self.heard: dict[int, tuple[float, float]] = {}
        self.sent = 0
        self.received = 0

    def start(self) -> None:
        self.node.every_local(self.period_s, self._beacon, first_local_s=self.first_local_s)

    def _beacon(self) -> None:
        self.sent += 1
        self.node.broadcast("beacon", self.node.timestamp())

    def on_message(self, message: Message, rx_local_s: float) -> None:
        self.received += 1
        self.heard[message.src] = (message.payload, rx_local_s)
