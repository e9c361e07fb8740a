"""The radio path of the channel: delay parts, ``mac`` timestamps, asymmetry and a CSMA shared medium.

``RadioPath(channel, radio, seed)`` takes over ``channel.send`` (``Channel.set_radio``); the
channel's default path is not touched. Two MACs (``netsim.radio`` defines the parts):

* ``radio.csma is None`` (``channel.mac = "none"``): independent links, as today; per
  (message, receiver) the link stream's verdict gives the loss and the access part, then
  the frame's airtime, propagation, the asymmetry, reception and receive parts.
* ``Csma`` (``channel.mac = "csma"``): a kernel component beside the channel. Each node's
  MAC takes its frames one at a time (FIFO), runs 802.15.4 unslotted CSMA-CA (carrier sense:
  a frame on the air from a node this one hears now, overlapping the CCA window), transmits
  after the turnaround for ``airtime_s``; at each node in range of the sender at the
  assessment that cleared it (its *audience*), a frame overlapping another audible frame is
  lost (``collision``; both, unless ``capture_db`` lets the stronger through), a frame
  overlapping the receiver's own transmission is lost (``half_duplex``), and a frame whose
  CSMA gave up is lost for every receiver (``access``). The rows are decided when the frame
  ends (a verdict is final then: any overlapping frame has started by then, since a frame is
  registered a turnaround before it starts and propagation is far shorter); they keep
  t_send = the application's send and the delay to the application's delivery, so the
  ``messages`` table is no longer sorted by t_send (nothing reading it assumes so).

Faults apply as on the channel's fault path (``Channel.link_verdict``, ``is_down``), judged
at the frame's start: down > blackout > burst > half_duplex > collision > loss; a delay spike
delays the delivery to the application (not a ``mac`` stamp). A frame still queued or in
backoff when its sender crashes is dropped without a row (a down node sends nothing). Every
draw is on its own stream: a node's send part and transmit jitter ("radio_tx", u), its
backoffs ("mac", u), a directed link's reception, receive and receive jitter ("radio_rx",
u, v) and its asymmetry ("asymmetry", u, v) — all under the channel's seed.

What an error budget needs: ``radio`` (the parts' models: ``Radio.variance``) and, with
``keep_parts=True``, ``parts``: per delivered (message, receiver) one ``Parts`` row (and
``frames``: per frame the medium put on the air, its sender, send time, start and end).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from heapq import heappush
from typing import Any, NamedTuple

import numpy as np
from simpy.events import NORMAL

from netsim import rng
from netsim.channel import BROADCAST, LOST, Channel, Message, _Delivery
from netsim.radio import Radio, propagation_s
from netsim.trace import LOST_AS
from netsim.validate import ConfigError

__all__ = ["Parts", "RadioPath"]

_SEVERE = ("down", "blackout", "burst")  # fault causes that take precedence over the medium's


class Parts(NamedTuple):
    """One delivered (message, receiver): its delay parts (s) and its timestamp error's inputs."""

    src: int
    dst: int
    t_send: float
    send: float
    access: float
    transmission: float
    propagation: float
    reception: float
    receive: float
    asymmetry: float
    spike: float
    jitter_tx: float
    jitter_rx: float


class _Event:
    """A SimPy queue entry calling ``callbacks[0](self)`` (``_Delivery``'s trick, for the MAC)."""

    __slots__ = ("callbacks", "_value")
    _ok = True


class _Frame:
    """A frame in a node's MAC: its message, draws and, once cleared, its time on the air."""

    __slots__ = (
        "src",
        "message",
        "t_app",
        "send_s",
        "jitter_tx",
        "nb",
        "be",
        "t_start",
        "t_end",
        "audience",
        "targets",
        "callbacks",
        "_value",
    )
    _ok = True


class RadioPath:
    """The channel's send path for a ``Radio``; built after the world bound the channel."""

    def __init__(
        self, channel: Channel, radio: Radio, seed: int | np.random.SeedSequence, *, keep_parts: bool = False
    ) -> None:
        if not isinstance(radio, Radio):
            raise ConfigError(f"radio must be a netsim.radio.Radio, got {radio!r}")
        if channel._env is None:
            raise ConfigError("RadioPath: bind the channel to a world first (World(...) does)")
        self.channel, self.radio, self._seed = channel, radio, seed
        self._env = channel._env
        self._nodes = [getattr(receive, "__self__", None) for receive in channel._receivers]
        self._mac_stamps = radio.timestamp == "mac"
        if self._mac_stamps and any(not hasattr(n, "_deliver_stamped") for n in self._nodes):
            raise ConfigError("timestamp = 'mac' needs the channel's receivers to be Node._deliver")
        if self._mac_stamps:
            self._stamped = [(self._deliver_mac,)] * len(self._nodes)
        self._tx: dict[int, Iterator[tuple[float, float]]] = {}
        self._rx: dict[tuple[int, int], Iterator[tuple[float, float, float]]] = {}
        self._rx_family = rng.Family(seed, "radio_rx")
        self._asym: dict[tuple[int, int], float] = {}
        self.parts: list[Parts] | None = [] if keep_parts else None
        # with keep_parts, per frame put on the air: (src, t_app, t_start, t_end)
        self.frames: list[tuple[int, float, float, float]] | None = [] if keep_parts else None
        csma = radio.csma
        self.csma = csma
        if csma is not None:
            self._mac: dict[int, np.random.Generator] = {}
            self._busy: set[int] = set()
            self._queued: dict[int, deque[_Frame]] = {}
            self._air: list[_Frame] = []  # frames on the air, about to be, or recently ended
            sizes = radio.frame_bytes.values() if hasattr(radio.frame_bytes, "values") else [radio.frame_bytes]
            self._keep_s = max(sizes) * 8 / radio.bit_rate_bps + 1e-3  # an ended frame's reach
            self.dropped_down = 0  # frames dropped in the MAC because their sender crashed
        self.send = self._send_csma if csma is not None else self._send_links

    # -- draws -------------------------------------------------------------------
    def _tx_draw(self, src: int) -> tuple[float, float]:
        stream = self._tx.get(src)
        if stream is None:
            stream = self._tx[src] = self.radio.tx_draws(rng.generator(self._seed, "radio_tx", src))
        return next(stream)

    def _rx_draw(self, src: int, dst: int) -> tuple[float, float, float]:
        stream = self._rx.get((src, dst))
        if stream is None:
            stream = self._rx[src, dst] = self.radio.rx_draws(self._rx_family.generator(src, dst))
        return next(stream)

    def asymmetry_s(self, src: int, dst: int) -> float:
        """The directed link's constant extra delay (s)."""
        extra = self._asym.get((src, dst))
        if extra is None:
            asym = self.radio.asymmetry
            extra = self._asym[src, dst] = 0.0 if asym is None else asym.extra_s(self._seed, src, dst)
        return extra

    def _propagation(self, src: int, dst: int, t: float) -> float:
        channel = self.channel
        return propagation_s(channel.distance_m(src, dst, t)) if channel.positions is not None else 0.0

    # -- delivery ------------------------------------------------------------------
    def _arrive(
        self, message: Message, dst: int, t_app: float, send_s: float, t_start: float, jitter_tx: float
    ) -> tuple[float, Any]:
        """The frame from ``t_start`` reaching ``dst``'s application: (time, what to schedule)."""
        src, radio = message.src, self.radio
        airtime = radio.airtime_s(message.kind)
        prop = self._propagation(src, dst, t_start)
        asym = self.asymmetry_s(src, dst)
        reception, receive, jitter_rx = self._rx_draw(src, dst)
        t_deliver = t_start + airtime + prop + asym + reception + receive
        if self.parts is not None:
            access = t_start - t_app - send_s
            self.parts.append(
                Parts(src, dst, t_app, send_s, access, airtime, prop, reception, receive, asym, 0.0, jitter_tx, jitter_rx)
            )
        if self._mac_stamps:
            t_sfd_tx = t_start + radio.sfd_s
            value = (message, t_app, t_sfd_tx, t_sfd_tx + prop + asym, jitter_rx - jitter_tx)
            return t_deliver, (self._stamped[dst], value)
        return t_deliver, (self.channel._callbacks[dst], message)

    def _schedule(self, t: float, entry: tuple[Any, Any]) -> None:
        delivery = _Delivery()
        delivery.callbacks, delivery._value = entry
        env = self._env
        heappush(env._queue, (t, NORMAL, next(env._eid), delivery))

    def _deliver_mac(self, event: Any) -> None:
        """A ``mac``-stamped delivery: rx_local = read_v(t_sfd_rx) + j_rx − (τ_u(t_sfd_tx) + j_tx − τ_u(t_app))."""
        message, t_app, t_sfd_tx, t_sfd_rx, jitter = event._value
        sender, receiver = self._nodes[message.src], self._nodes[event._dst]
        local_u = sender.clock.local
        rx_local = receiver._read(t_sfd_rx) + jitter - (local_u(t_sfd_tx) - local_u(t_app))
        receiver._deliver_stamped(message, rx_local)

    # -- mac = "none": independent links ------------------------------------------------
    def _send_links(self, message: Message) -> None:
        channel = self.channel
        now = self._env._now
        src = message.src
        targets = channel._targets(message, now)  # a unicast out of range: its row, cause range
        if not targets:
            return
        send_s, jitter_tx = self._tx_draw(src)
        sends = channel._sends
        sends.heads += (channel._run, now, src, message.kind, targets)
        active = channel.active_windows(now) if channel._windows else []
        faulty = channel._faulty
        for dst in targets:
            cause, access, spike = channel.link_verdict(src, dst, now, active)
            if not cause:
                t_deliver, entry = self._arrive(message, dst, now, send_s, now + send_s + access, jitter_tx)
                t_deliver += spike
                if faulty and channel.is_down(dst, now, t_deliver):
                    cause = "down"
            if cause:
                sends.rows.append(LOST_AS[cause])
            else:
                sends.rows.append(t_deliver - now)
                self._deliver_at(t_deliver, entry, dst, spike)
        if len(sends.rows) >= sends.limit:
            sends.pack()

    def _deliver_at(self, t: float, entry: tuple[Any, Any], dst: int, spike: float) -> None:
        if spike and self.parts is not None:
            self.parts[-1] = self.parts[-1]._replace(spike=spike)
        if self._mac_stamps:
            callbacks, value = entry
            delivery = _Stamped()
            delivery.callbacks, delivery._value, delivery._dst = callbacks, value, dst
            env = self._env
            heappush(env._queue, (t, NORMAL, next(env._eid), delivery))
        else:
            self._schedule(t, entry)

    # -- mac = "csma": the shared medium -------------------------------------------------
    def _send_csma(self, message: Message) -> None:
        env = self._env
        now = env._now
        frame = _Frame()
        frame.src, frame.message, frame.t_app = message.src, message, now
        frame.send_s, frame.jitter_tx = self._tx_draw(message.src)
        self._at(frame, now + frame.send_s, self._mac_in)

    def _at(self, frame: _Frame, t: float, handler: Any) -> None:
        frame.callbacks = (handler,)
        env = self._env
        heappush(env._queue, (t, NORMAL, next(env._eid), frame))

    def _mac_in(self, frame: _Frame) -> None:
        """The frame reaches its sender's MAC (after the send part): queued behind a busy MAC."""
        src = frame.src
        if src in self._busy:
            self._queued.setdefault(src, deque()).append(frame)
            return
        self._busy.add(src)
        self._start_csma(frame)

    def _start_csma(self, frame: _Frame) -> None:
        frame.nb, frame.be = 0, self.csma.min_be  # type: ignore[union-attr]
        self._backoff(frame)

    def _backoff(self, frame: _Frame) -> None:
        csma = self.csma
        assert csma is not None
        gen = self._mac.get(frame.src)
        if gen is None:
            gen = self._mac[frame.src] = rng.generator(self._seed, "mac", frame.src)
        slots = int(gen.integers(0, 1 << frame.be))
        self._at(frame, self._env._now + slots * csma.unit_backoff_s + csma.cca_s, self._cca)

    def _cca(self, frame: _Frame) -> None:
        """The clear-channel assessment over [now − cca_s, now] ends: transmit, back off or give up."""
        csma, channel = self.csma, self.channel
        assert csma is not None
        now, src = self._env._now, frame.src
        if src in channel._down:  # crashed while in the MAC: nothing is sent
            self.dropped_down += 1
            self._next(src)
            return
        hears = channel._topology.neighbors(src, now)
        since = now - csma.cca_s
        busy = False
        for other in self._air:
            if other.src in hears and other.t_start < now and other.t_end > since:
                p = self._propagation(other.src, src, other.t_start) if channel.positions is not None else 0.0
                if other.t_start + p < now and other.t_end + p > since:
                    busy = True
                    break
        if busy:
            frame.nb += 1
            if frame.nb > csma.max_backoffs:
                self._give_up(frame, hears)
                return
            frame.be = min(frame.be + 1, csma.max_be)
            self._backoff(frame)
            return
        message = frame.message
        audience = hears if type(hears) is tuple else tuple(hears)
        frame.audience = audience
        if message.dst == BROADCAST:
            frame.targets = audience
        else:
            frame.targets = (message.dst,)  # out of range: a row with cause range, the frame still sent
        frame.t_start = now + csma.turnaround_s
        frame.t_end = frame.t_start + self.radio.airtime_s(message.kind)
        self._air.append(frame)
        if self.frames is not None:
            self.frames.append((src, frame.t_app, frame.t_start, frame.t_end))
        self._at(frame, frame.t_end, self._end)

    def _give_up(self, frame: _Frame, hears: Any) -> None:
        """CSMA failed (macMaxCSMABackoffs): lost for every receiver, cause ``access``."""
        message, channel = frame.message, self.channel
        if message.dst == BROADCAST:
            targets = hears if type(hears) is tuple else tuple(hears)
        else:
            targets = (message.dst,)
        if targets:
            sends = channel._sends
            sends.heads += (channel._run, frame.t_app, frame.src, message.kind, targets)
            in_range = message.dst == BROADCAST or message.dst in hears
            sends.rows.extend([LOST_AS["access" if in_range else "range"]] * len(targets))
            if len(sends.rows) >= sends.limit:
                sends.pack()
        self._next(frame.src)

    def _next(self, src: int) -> None:
        queued = self._queued.get(src)
        if queued:
            self._start_csma(queued.popleft())
        else:
            self._busy.discard(src)

    def _end(self, frame: _Frame) -> None:
        """The frame's last bit left: every receiver's verdict, its row and its delivery."""
        channel, csma = self.channel, self.csma
        assert csma is not None
        now, src, message = self._env._now, frame.src, frame.message
        t_start, t_app = frame.t_start, frame.t_app
        cutoff = now - self._keep_s
        air = self._air = [g for g in self._air if g.t_end >= cutoff]
        overlapping = [g for g in air if g is not frame and g.t_start < now + 1e-3 and g.t_end > t_start - 1e-3]
        targets = frame.targets
        sends = channel._sends
        sends.heads += (channel._run, t_app, src, message.kind, targets)
        active = channel.active_windows(t_start) if channel._windows else []
        faulty, positions = channel._faulty, channel.positions is not None
        in_range = message.dst == BROADCAST or message.dst in frame.audience
        for dst in targets:
            if not in_range:
                sends.rows.append(LOST_AS["range"])
                continue
            cause, _, spike = channel.link_verdict(src, dst, t_start, active)
            if cause not in _SEVERE and overlapping:
                medium = self._medium_verdict(frame, dst, overlapping, positions)
                if medium:
                    cause = medium
            if not cause:
                t_deliver, entry = self._arrive(message, dst, t_app, frame.send_s, t_start, frame.jitter_tx)
                t_deliver += spike
                if faulty and channel.is_down(dst, t_start, t_deliver):
                    cause = "down"
            elif faulty and cause != "down" and channel.is_down(dst, t_start, t_start):
                cause = "down"
            if cause:
                sends.rows.append(LOST_AS[cause])
            else:
                sends.rows.append(t_deliver - t_app)
                self._deliver_at(t_deliver, entry, dst, spike)
        if len(sends.rows) >= sends.limit:
            sends.pack()
        self._next(src)

    def _medium_verdict(self, frame: _Frame, dst: int, overlapping: list[_Frame], positions: bool) -> str:
        """At ``dst``: ``half_duplex`` if it transmitted during the frame, ``collision`` if another
        frame it hears overlapped it there (and capture does not save it), else ""."""
        src = frame.src
        p = self._propagation(src, dst, frame.t_start) if positions else 0.0
        start, end = frame.t_start + p, frame.t_end + p
        interferers = []
        for g in overlapping:
            if g.src == dst:
                if g.t_start < end and g.t_end > start:
                    return "half_duplex"
                continue
            if dst in g.audience:
                q = self._propagation(g.src, dst, g.t_start) if positions else 0.0
                if g.t_start + q < end and g.t_end + q > start:
                    interferers.append(g)
        if not interferers:
            return ""
        capture_db = self.csma.capture_db  # type: ignore[union-attr]
        if capture_db is not None and positions:
            n = self.csma.path_loss_exponent  # type: ignore[union-attr]
            channel = self.channel
            d = channel.distance_m(src, dst, frame.t_start)
            interference = sum(channel.distance_m(g.src, dst, g.t_start) ** -n for g in interferers)
            if d > 0 and 10 * math.log10(d**-n / interference) >= capture_db:
                return ""
        return "collision"


class _Stamped(_Delivery):
    """A ``mac``-stamped delivery: ``_value`` = (message, t_app, t_sfd_tx, t_sfd_rx, jitter), for ``_dst``."""

    __slots__ = ("_dst",)


assert LOST_AS["loss"] == LOST
