"""The channel: unicast and broadcast with per-link delay and loss.

Reachability is decided from the topology at send time. Every directed link (u, v)
gets its own stream (``netsim.rng`` key ``("link", u, v)``), created when the link is
first used, so a draw never depends on traffic elsewhere. The stream alternates a
block of loss indicators and a block of delays; the n-th message on the link gets
the n-th of each (its delay is drawn even when it is lost). A delivery is one
scheduled SimPy event whose callback is the
receiver's handler: no Store and no process per message.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import simpy
from simpy.events import NORMAL

from netsim import rng
from netsim.delay import ConstantDelay, DelayModel
from netsim.loss import LossModel, NoLoss
from netsim.trace import Table
from netsim.validate import ConfigError

if TYPE_CHECKING:
    from netsim.topology import Topology

__all__ = ["BROADCAST", "LOST", "Message", "Channel"]

BROADCAST = -1

LOST = -1.0  # the delay a link stream yields for a lost message


@dataclass(frozen=True, slots=True)
class Message:
    """A frame on the air. Timestamps in ``payload`` are the sender's clock readings."""

    src: int
    dst: int  # BROADCAST for a broadcast
    kind: str
    payload: Any = None


class Channel:
    """Delay model + loss model, applied independently on every directed link."""

    def __init__(
        self,
        delay: DelayModel | None = None,
        loss: LossModel | None = None,
        *,
        seed: int | np.random.SeedSequence = 0,
    ) -> None:
        self.delay = delay if delay is not None else ConstantDelay(0.0)
        self.loss = loss if loss is not None else NoLoss()
        if not isinstance(self.delay, DelayModel):
            raise ConfigError(f"delay must be a DelayModel, got {self.delay!r}")
        if not isinstance(self.loss, LossModel):
            raise ConfigError(f"loss must be a LossModel, got {self.loss!r}")
        self._seed = seed
        self._out: dict[int, dict[int, Iterator[float]]] = {}  # src → dst → link stream
        self._env: simpy.Environment | None = None

    def bind(
        self,
        env: simpy.Environment,
        topology: Topology,
        receivers: list[Callable[[simpy.Event], None]],
        messages: Table,
        run: int,
    ) -> None:
        """Connect to a world: its clock, topology, receive handlers and trace table."""
        if self._env is not None:
            raise ConfigError("a Channel belongs to one World; create a new Channel per World")
        self._env, self._topology, self._receivers = env, topology, receivers
        self._record, self._run = messages.append, run

    def link(self, src: int, dst: int) -> Iterator[float]:
        """Directed link src → dst: per message, its delay (s), or ``LOST``."""
        out = self._out.setdefault(src, {})
        link = out.get(dst)
        if link is None:
            link = out[dst] = self._link_stream(src, dst)
        return link

    def _link_stream(self, src: int, dst: int) -> Iterator[float]:
        gen = rng.generator(self._seed, "link", src, dst)
        losses, delays = self.loss.blocks(gen), self.delay.blocks(gen)
        for lost, delay in zip(losses, delays):
            yield from np.where(lost, LOST, delay).tolist()

    def send(self, message: Message) -> None:
        """Transmit ``message`` now: to ``message.dst``, or to every neighbour if broadcast."""
        env = self._env
        assert env is not None, "Channel.send before bind"
        now = env.now
        src, kind = message.src, message.kind
        neighbors = self._topology.neighbors(src, now)
        record, run = self._record, self._run
        if message.dst == BROADCAST:
            targets: tuple[int, ...] = neighbors
        elif message.dst in neighbors:
            targets = (message.dst,)
        else:
            record(run, now, math.nan, src, message.dst, kind, True)
            return
        out = self._out.get(src) or self._out.setdefault(src, {})
        receivers = self._receivers
        for dst in targets:
            link = out.get(dst)
            if link is None:
                link = self.link(src, dst)
            delay = next(link)
            if delay == -1.0:  # LOST
                record(run, now, math.nan, src, dst, kind, True)
            else:
                record(run, now, now + delay, src, dst, kind, False)
                _Delivery(env, delay, message, receivers[dst])


class _Delivery(simpy.Event):
    """One message arriving at one receiver: an already-triggered event whose only
    callback is the receiver's handler (inlined ``Timeout``, without its checks)."""

    def __init__(
        self, env: simpy.Environment, delay: float, message: Message, receive: Callable[[simpy.Event], None]
    ) -> None:
        self.env = env
        self.callbacks = [receive]
        self._value = message
        self._ok = True
        env.schedule(self, NORMAL, delay)
