"""The radio's delay parts, where timestamps are taken, asymmetric links and the CSMA parameters.

A message's delay from the sender's application to the receiver's is the sum of six parts
(Maróti et al., "The Flooding Time Synchronization Protocol", SenSys 2004, sec. 3 and Table 1):

* send — the sender's software, from the application's send to the MAC (``send``, a delay model);
* access — the MAC's wait for the channel: under ``mac = "none"`` the link's ``channel.delay``
  draw (the independent-links model of today), under ``mac = "csma"`` the medium's backoffs,
  clear-channel assessments and rx/tx turnaround (``netsim.medium``);
* transmission — the frame's airtime, ``frame_bytes``·8 / ``bit_rate_bps`` (deterministic);
* propagation — distance / c (0 without node positions: < 1 µs up to 300 m, FTSP Table 1);
* reception — the receiver's radio after the frame's last bit: decoding and interrupt
  handling (``reception``, a delay model);
* receive — the receiver's software, to the application (``receive``, a delay model).

An ``app`` timestamp (``timestamp = "app"``) sees all of them: the receiver's ``rx_local_s``
is its clock when the message reaches the application. A ``mac`` timestamp is taken at the
start-of-frame delimiter (SFD) on both sides, as TinyOS's CC2420 stack does (tinyos-main
c4fcab7, ``tos/chips/cc2420/transmit/CC2420TransmitP.nc:294-304``: at the transmit SFD capture
the event time in the frame's time-sync footer becomes event_time − t_sfd_tx;
``receive/CC2420ReceiveP.nc:186-191, 632-633``: the receive SFD capture time is the packet's
timestamp; ``CC2420TimeSyncMessageP.nc:255-257``: eventTime = footer + rx timestamp): the
receiver's ``rx_local_s`` is read_v(t_sfd_rx) + j_rx − (τ_u(t_sfd_tx) + j_tx − τ_u(t_app)),
j_tx, j_rx ~ N(0, ``stamp_jitter_s``²) the two captures' jitter, so ``rx_local_s`` − the
sender's stamp sees propagation + jitter (+ the skew·(send + access) unit mismatch, as in
TinyOS) and none of the other parts; the message still reaches the application at the full
delay.

Asymmetry (``Asymmetry``): a constant extra delay per directed link, drawn once per link from
its own stream or given, in the receiver's radio chain (as a per-chip SFD-detection latency
would be): both timestamps see it, so a two-way exchange's offset is biased by
(d_uv − d_vu)/2 whichever is used.

Defaults for an IEEE 802.15.4 / CC2420-class radio (2.4 GHz O-QPSK, 250 kbit/s; IEEE
802.15.4-2006 sec. 6.5.3.2, 7.4.2: aUnitBackoffPeriod 20 symbols = 320 µs, CCA 8 symbols =
128 µs, aTurnaroundTime 12 symbols = 192 µs, macMinBE 3, macMaxBE 5, macMaxCSMABackoffs 4),
with the radio-independent parts after FTSP's Table 1 (interrupt handling 5–30 µs as the
reception part; the send and receive software times are U[0, 1 ms], well below the table's
0–100 ms for a loaded Mica2, so that default protocol timings keep their message order).
"""

from __future__ import annotations

import itertools
import math
from array import array
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from netsim import rng
from netsim.delay import BLOCK, DelayModel, UniformDelay
from netsim.validate import MAX_TIME_S, ConfigError, check_int, check_nonnegative, check_positive, show

__all__ = [
    "C_MPS",
    "CHANNEL_KEYS",
    "PARTS",
    "SEEN",
    "SHR_BYTES",
    "TIMESTAMPS",
    "Asymmetry",
    "Csma",
    "Radio",
    "first_frame_success",
]

C_MPS = 299_792_458.0  # speed of light (m/s)
SHR_BYTES = 5  # 802.15.4 synchronization header: 4 preamble bytes + the SFD (the stamp is at its end)
TIMESTAMPS = ("app", "mac")
CHANNEL_KEYS = ("timestamp", "mac", "radio", "asymmetry")  # a scenario's channel keys for the radio
PARTS = ("send", "access", "transmission", "propagation", "reception", "receive", "asymmetry")
# what a timestamp pair (sender's stamp, receiver's rx_local_s) sees of a delivered message:
# an app pair every part and a fault's delay spike; a mac pair the SFD-to-SFD path and the captures' jitter
SEEN = {
    "app": (*PARTS, "spike"),
    "mac": ("propagation", "asymmetry", "jitter"),
}


@dataclass(frozen=True)
class Csma:
    """IEEE 802.15.4 unslotted CSMA-CA (802.15.4-2006 sec. 7.5.1.4), as the CC2420 runs it.

    Per frame: NB = 0, BE = ``min_be``; wait a random integer in [0, 2^BE − 1] of
    ``unit_backoff_s``, assess the channel for ``cca_s``; idle → ``turnaround_s`` (rx→tx), then
    transmit; busy → NB + 1, BE = min(BE + 1, ``max_be``), and after ``max_backoffs`` + 1 busy
    assessments the frame is dropped (cause ``access``). ``capture_db``: None (two overlapping
    frames at a receiver are both lost) or the signal-to-interference ratio (dB) above which the
    stronger survives, with powers from a log-distance law of exponent ``path_loss_exponent``
    (only the power ratio matters: 10·n·log10(d_interferer / d_frame)).
    """

    unit_backoff_s: float = 320e-6
    cca_s: float = 128e-6
    turnaround_s: float = 192e-6
    min_be: int = 3
    max_be: int = 5
    max_backoffs: int = 4
    capture_db: float | None = None
    path_loss_exponent: float = 3.0

    def __post_init__(self) -> None:
        for name in ("unit_backoff_s", "cca_s", "turnaround_s"):
            check_positive(name, getattr(self, name), maximum=1.0, unit=" s")
        check_int("min_be", self.min_be, minimum=0)
        check_int("max_be", self.max_be, minimum=0)
        if self.max_be > 16:
            raise ConfigError(f"max_be must be <= 16, got {self.max_be}")
        if self.min_be > self.max_be:
            raise ConfigError(f"min_be must be <= max_be, got {self.min_be} > {self.max_be}")
        check_int("max_backoffs", self.max_backoffs, minimum=0)
        if self.max_backoffs > 64:
            raise ConfigError(f"max_backoffs must be <= 64, got {self.max_backoffs}")
        if self.capture_db is not None:
            check_nonnegative("capture_db", self.capture_db, maximum=200.0, unit=" dB")
        check_positive("path_loss_exponent", self.path_loss_exponent, maximum=10.0)


def first_frame_success(n: int, window: int) -> float:
    """P(the first frame of ``n`` contenders is collision-free): n nodes in range of each other start
    CSMA at the same instant, each draws one backoff uniform on {0, …, W−1} slots (W = ``window`` =
    2^macMinBE); a slot is longer than CCA + turnaround, so the smallest draw transmits alone iff it
    is unique (the others' assessments then fall inside its frame and defer):
    Σ_k n·(1/W)·((W−k−1)/W)^{n−1}."""
    check_int("n", n, minimum=1)
    check_int("window", window, minimum=1)
    return sum(n / window * ((window - k - 1) / window) ** (n - 1) for k in range(window))


@dataclass(frozen=True)
class Asymmetry:
    """Per directed link a constant extra delay (s): ``links[(u, v)]`` if given, else a draw of ``law``.

    ``law``: None (0), a number, or ("uniform", lo, hi) drawn once per directed link on the stream
    ("asymmetry", u, v) under the radio path's seed (so d_uv ≠ d_vu and no draw depends on traffic)."""

    law: tuple[str, float, float] | float | None = None
    links: Mapping[tuple[int, int], float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.law, tuple):
            kind, lo, hi = self.law
            if kind != "uniform":
                raise ConfigError(f"asymmetry law must be uniform, got {show(kind)}")
            check_nonnegative("extra_s[0]", lo, maximum=MAX_TIME_S, unit=" s")
            check_nonnegative("extra_s[1]", hi, maximum=MAX_TIME_S, unit=" s")
            if hi < lo:
                raise ConfigError(f"extra_s: uniform [lo, hi] needs hi >= lo, got [{lo:g}, {hi:g}]")
        elif self.law is not None:
            check_nonnegative("extra_s", self.law, maximum=MAX_TIME_S, unit=" s")
        for (u, v), extra in self.links.items():
            check_nonnegative(f"links[{u}, {v}]", extra, maximum=MAX_TIME_S, unit=" s")

    def extra_s(self, seed: int | np.random.SeedSequence, u: int, v: int) -> float:
        """The constant extra delay of the directed link u → v."""
        given = self.links.get((u, v))
        if given is not None:
            return float(given)
        if self.law is None:
            return 0.0
        if isinstance(self.law, tuple):
            _, lo, hi = self.law
            return float(rng.generator(seed, "asymmetry", u, v).uniform(lo, hi))
        return float(self.law)


_SOFTWARE = UniformDelay(0.0, 1e-3)
_INTERRUPT = UniformDelay(5e-6, 30e-6)


@dataclass(frozen=True)
class Radio:
    """Where timestamps are taken, the delay parts' models, the frame sizes and the MAC.

    ``frame_bytes``: the PHY frame's size (synchronization header, length byte, MAC header,
    payload, FCS), one number or per message kind ({kind: bytes}, "default" for the rest, else 40).
    ``csma``: None for ``mac = "none"`` (independent links), else the medium's parameters.
    """

    timestamp: str = "app"
    bit_rate_bps: float = 250e3
    frame_bytes: int | Mapping[str, int] = 40
    send: DelayModel = _SOFTWARE
    reception: DelayModel = _INTERRUPT
    receive: DelayModel = _SOFTWARE
    stamp_jitter_s: float = 1e-6
    asymmetry: Asymmetry | None = None
    csma: Csma | None = None

    def __post_init__(self) -> None:
        if self.timestamp not in TIMESTAMPS:
            raise ConfigError(f"timestamp must be 'app' or 'mac', got {show(self.timestamp)}")
        check_positive("bit_rate_bps", self.bit_rate_bps, maximum=1e12)
        sizes = self.frame_bytes.values() if isinstance(self.frame_bytes, Mapping) else [self.frame_bytes]
        for size in sizes:
            check_int("frame_bytes", size, minimum=SHR_BYTES + 1)
            if size > 1_000_000:
                raise ConfigError(f"frame_bytes must be <= 1000000, got {size}")
        for name in ("send", "reception", "receive"):
            if not isinstance(getattr(self, name), DelayModel):
                raise ConfigError(f"{name} must be a DelayModel, got {getattr(self, name)!r}")
        check_nonnegative("stamp_jitter_s", self.stamp_jitter_s, maximum=1.0, unit=" s")

    def frame_size(self, kind: str) -> int:
        """The PHY frame's bytes for a message of ``kind``."""
        sizes = self.frame_bytes
        if isinstance(sizes, Mapping):
            return int(sizes.get(kind, sizes.get("default", 40)))
        return int(sizes)

    def airtime_s(self, kind: str) -> float:
        """The transmission part: the frame's bytes × 8 / bit rate."""
        return self.frame_size(kind) * 8 / self.bit_rate_bps

    @property
    def sfd_s(self) -> float:
        """From the frame's first bit to the end of its SFD, where a ``mac`` stamp is taken."""
        return SHR_BYTES * 8 / self.bit_rate_bps

    def tx_draws(self, gen: np.random.Generator) -> Iterator[float]:
        """A sender's per-frame draws, one float at a time: the send part, then the transmit-stamp
        jitter if ``jittered`` (else it is 0: an ``app`` stamp has no capture), a block at a time."""
        return _flat(self.send.blocks(gen), *self._jitter_blocks(gen))

    def rx_draws(self, gen: np.random.Generator) -> Iterator[float]:
        """A directed link's per-frame draws, one float at a time: the reception part, the receive
        part, then the receive-stamp jitter if ``jittered``."""
        return _flat(self.reception.blocks(gen), self.receive.blocks(gen), *self._jitter_blocks(gen))

    @property
    def jittered(self) -> bool:
        """Whether the stamps' capture jitter is drawn (``mac`` stamps, ``stamp_jitter_s`` > 0)."""
        return self._capture_jitter_s > 0

    def _jitter_blocks(self, gen: np.random.Generator) -> tuple[Iterator[np.ndarray], ...]:
        return (_normal_blocks(gen, self._capture_jitter_s),) if self.jittered else ()

    @property
    def _capture_jitter_s(self) -> float:
        return self.stamp_jitter_s if self.timestamp == "mac" else 0.0

    def variance(self, part: str) -> float:
        """The variance (s²) of a part's model (0 for the deterministic ones; access: see the MAC)."""
        if part in ("send", "reception", "receive"):
            return float(getattr(self, part).variance)
        if part in ("transmission", "propagation", "asymmetry"):
            return 0.0
        raise ConfigError(f"variance: part must be one of {list(PARTS)} but access, got {show(part)}")

    def stamp_variance(self) -> float:
        """Var of a ``mac`` stamp pair's error on a fixed link: the two captures' jitter (0 for ``app``)."""
        return 2 * self._capture_jitter_s**2


def _normal_blocks(gen: np.random.Generator, std: float) -> Iterator[np.ndarray]:
    while True:
        yield gen.normal(0.0, std, BLOCK)


def _flat(*blocks: Iterator[np.ndarray]) -> Iterator[float]:
    """Per message one draw of each of ``blocks``, in their order, as a flat stream of floats; a block
    of each is drawn at a time, in that order."""
    return itertools.chain.from_iterable(map(_interleaved, *blocks))


def _interleaved(*block: np.ndarray) -> array[float]:
    """The blocks' values message by message, [a0, b0, a1, b1, …], as doubles: an ``array``, not a
    list of tuples, so that a link's pending draws take 8 bytes each, become floats one at a time
    and give the cyclic GC nothing to scan (the benchmark's csma run, 656 links: ~40 % fewer cache
    misses under a 1 MB cache model than with a tuple and three floats kept per message)."""
    return array("d", np.array(block, dtype=np.float64).T.tobytes())  # (k, n) → C order of its transpose


def propagation_s(distance_m: float) -> float:
    """distance / c; 0 when the distance is unknown (NaN: no positions)."""
    return 0.0 if math.isnan(distance_m) else distance_m / C_MPS
