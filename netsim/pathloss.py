"""Loss that depends on distance: log-distance path loss, log-normal shadowing, PRR from SNR.

The link budget of Zuniga & Krishnamachari ("Analyzing the transitional region in low
power wireless links", SECON 2004; journal form "An analysis of unreliability and
asymmetry in low-power wireless links", ACM TOSN 3(2), 2007), all powers in dBm:

* received power  P_r(d) = P_t − PL(d0) − 10·η·log10(d/d0) + X_σ, X_σ ~ N(0, σ²) drawn
  once per undirected link (the same for both directions, as their ``LinkLayerModel``
  does), d clamped to ≥ d0 (the model holds beyond the reference distance only);
* SNR = P_r − P_n (dB), P_n the receiver's noise floor;
* packet reception ratio PRR = (1 − BER(SNR))^(8·f) for a frame of f bytes, every bit
  independent (Zuniga's NRZ case; for their Manchester-coded Mica2, ρ = 2, give twice the
  bytes: their unencoded preamble then counts double too).

BER per ``modulation`` (SNR as a power ratio γ):

* ``"oqpsk"`` — IEEE 802.15.4 2.4 GHz O-QPSK with 16-ary DSSS (the CC2420's):
  BER = (8/15)(1/16) Σ_{k=2}^{16} (−1)^k C(16, k) exp(20·γ·(1/k − 1)) (IEEE 802.15.4-2006
  E.4.1.7; ns-3 ``LrWpanErrorModel``, which also clips BER ≤ 1; here ≤ ½, its γ → 0 limit);
* ``"ncfsk"`` — non-coherent FSK, Zuniga's Mica2 (CC1000) case: BER = ½·exp(−γ/2 · B_N/R),
  E_b/N_0 = γ·B_N/R with B_N the noise bandwidth and R the bit rate (30 kHz / 19.2 kbps).

Hardware variance (their TOSN paper and ``LinkLayerModel.obtainRadioPtPn``): each
node's noise floor and output power are offset by a correlated Gaussian pair with covariance
``hardware_cov_db2`` = [[S_nn, S_nt], [S_nt, S_tt]] (dB²; Mica2: [[3.7, −3.3], [−3.3, 6.0]]),
drawn once per node: P_t(u) = P_t + T_u, P_n(v) = P_n + N_v. That is what makes their links
asymmetric (the shadowing is symmetric); None (the default) leaves links symmetric.

Defaults are a CC2420-class radio at 2.4 GHz: P_t = 0 dBm (the CC2420's highest setting);
PL(d0 = 1 m) = 40 dB (Friis free space at λ = 0.125 m: 20·log10(4π/λ) ≈ 40.0 dB); η = 3
(Zuniga's ``LinkLayerModel`` default; Rappaport, "Wireless Communications", sec. 4.9, gives
2.7–3.5 for urban outdoor paths); σ = 4 dB (their configurations use 3–3.2 dB, Rappaport's
measured spreads run from ~4 to 12 dB); P_n = −100 dBm (thermal noise −174 dBm/Hz over the
2 MHz channel is −111 dBm; an ~11 dB receiver noise figure is assumed; with the O-QPSK curve a
20-byte frame then has 1 % PER at −99.6 dBm, beyond the CC2420 datasheet's −95 dBm typical
sensitivity: real receivers lose a few dB to implementation); 50-byte frames (Zuniga's
``FRAME_LENGTH``). With them PRR is ½ at 110 m, 0.999 at 89 m and 0.001 at 126 m
(``cutoff_m``, σ = 0): an outdoor range; indoors, raise η or PL(d0).

``PathLoss`` is the model (pure functions of distance and offsets); ``LinkBudget`` is the model
on one channel's nodes: its per-link shadowing and per-node hardware from their own
streams, the nodes' distances at a time, and each directed link's verdicts per frame.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from netsim import rng
from netsim.delay import DelayModel
from netsim.loss import BLOCK, BernoulliLoss, LossModel
from netsim.trace import LOST_AS
from netsim.validate import (
    MAX_LENGTH_M,
    ConfigError,
    check_bounded,
    check_int,
    check_nonnegative,
    check_positive,
    show,
)

__all__ = ["MODULATIONS", "PathLoss", "LinkBudget", "ber", "prr_from_snr"]

MODULATIONS = ("oqpsk", "ncfsk")
MAX_DB = 300.0  # powers and losses in dB(m): any sum of a few stays far inside float64's 10^±308
MAX_SIGMA_DB = 50.0  # shadowing and hardware spreads: measured ones are 2–14 dB
MAX_EXPONENT = 10.0  # η: measured ones are 1.6–6
MAX_FRAME_BYTES = 65_535
MICA2_BANDWIDTH_RATIO = 30e3 / 19.2e3  # B_N/R of the CC1000 (Zuniga & Krishnamachari, sec. 4)

_K = np.arange(2, 17)
_OQPSK_COEF = np.array([(-1) ** k * math.comb(16, k) for k in range(2, 17)], dtype=float)
_OQPSK_RATE = 20.0 * (1.0 / _K - 1.0)
_OQPSK_TERMS = tuple(zip(_OQPSK_COEF.tolist(), _OQPSK_RATE.tolist()))
_OQPSK_SCALE = (8.0 / 15.0) * (1.0 / 16.0)
_LOST = LOST_AS["loss"]  # the link's verdict for a lost frame (netsim.channel.LOST)


def ber(snr_db: Any, modulation: str = "oqpsk", noise_bandwidth_ratio: float = MICA2_BANDWIDTH_RATIO) -> Any:
    """Bit error rate at ``snr_db`` (dB; a number or an array) for ``modulation``, in [0, ½]."""
    if modulation not in MODULATIONS:
        raise ConfigError(f"modulation must be one of {list(MODULATIONS)}, got {show(modulation)}")
    if np.ndim(snr_db) == 0:
        return _ber_float(float(snr_db), modulation, noise_bandwidth_ratio)
    g = np.power(10.0, np.asarray(snr_db, dtype=float) / 10.0)
    if modulation == "oqpsk":
        out = _OQPSK_SCALE * (_OQPSK_COEF * np.exp(np.multiply.outer(g, _OQPSK_RATE))).sum(axis=-1)
    else:
        out = 0.5 * np.exp(-0.5 * g * noise_bandwidth_ratio)
    return np.clip(out, 0.0, 0.5)


def _ber_float(snr_db: float, modulation: str, noise_bandwidth_ratio: float) -> float:
    """``ber`` of one frame, in floats (5× faster than through numpy)."""
    gamma = 10.0 ** (snr_db / 10.0)
    if modulation == "oqpsk":
        total, exp = 0.0, math.exp
        for c, r in _OQPSK_TERMS:
            total += c * exp(r * gamma)
        b = _OQPSK_SCALE * total
    else:
        b = 0.5 * math.exp(-0.5 * gamma * noise_bandwidth_ratio)
    return min(max(b, 0.0), 0.5)


def prr_from_snr(
    snr_db: Any,
    frame_bytes: int,
    modulation: str = "oqpsk",
    noise_bandwidth_ratio: float = MICA2_BANDWIDTH_RATIO,
) -> Any:
    """Packet reception ratio (1 − BER)^(8·frame_bytes) at ``snr_db`` (dB; a number or an array)."""
    b = ber(snr_db, modulation, noise_bandwidth_ratio)
    if isinstance(b, float):
        return math.exp(8.0 * frame_bytes * math.log1p(-b))
    return np.exp(8.0 * frame_bytes * np.log1p(-b))


@dataclass(frozen=True)
class PathLoss(LossModel):
    """Reception per frame from the link's distance (module docstring: the model and its sources).

    Parameters (units in the names): transmit power, path loss at the reference distance,
    the reference distance, path-loss exponent η, shadowing std σ, noise floor, modulation
    ("oqpsk" | "ncfsk"), frame size, B_N/R (ncfsk only), hardware covariance (or None).
    """

    tx_power_dbm: float = 0.0
    pl_d0_db: float = 40.0
    d0_m: float = 1.0
    exponent: float = 3.0
    shadowing_db: float = 4.0
    noise_floor_dbm: float = -100.0
    modulation: str = "oqpsk"
    frame_bytes: int = 50
    noise_bandwidth_ratio: float = MICA2_BANDWIDTH_RATIO
    hardware_cov_db2: Any = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "tx_power_dbm", check_bounded("tx_power_dbm", self.tx_power_dbm, MAX_DB, " dBm"))
        set_(self, "pl_d0_db", check_bounded("pl_d0_db", self.pl_d0_db, MAX_DB, " dB"))
        set_(self, "d0_m", check_positive("d0_m", self.d0_m, maximum=MAX_LENGTH_M, unit=" m"))
        set_(self, "exponent", check_positive("exponent", self.exponent, maximum=MAX_EXPONENT))
        shadow = check_nonnegative("shadowing_db", self.shadowing_db, maximum=MAX_SIGMA_DB, unit=" dB")
        set_(self, "shadowing_db", shadow)
        noise = check_bounded("noise_floor_dbm", self.noise_floor_dbm, MAX_DB, " dBm")
        set_(self, "noise_floor_dbm", noise)
        if not isinstance(self.modulation, str) or self.modulation not in MODULATIONS:
            raise ConfigError(f"modulation must be one of {list(MODULATIONS)}, got {show(self.modulation)}")
        frame = check_int("frame_bytes", self.frame_bytes, minimum=1)
        if frame > MAX_FRAME_BYTES:
            raise ConfigError(f"frame_bytes must be <= {MAX_FRAME_BYTES}, got {frame}")
        set_(self, "frame_bytes", frame)
        ratio = check_positive("noise_bandwidth_ratio", self.noise_bandwidth_ratio, maximum=1e6)
        set_(self, "noise_bandwidth_ratio", ratio)
        set_(self, "hardware_cov_db2", _check_cov(self.hardware_cov_db2))

    # -- the stationary questions of a LossModel -----------------------------------
    @property
    def loss_rate(self) -> float:
        """NaN: the loss rate depends on each link's distance and shadowing (``at`` gives a link's)."""
        return math.nan

    @property
    def mean_burst_length(self) -> float:
        """NaN, as ``loss_rate``: a static link's losses are i.i.d. (``at(d).mean_burst_length``)."""
        return math.nan

    def at(self, distance_m: float, shadow_db: float = 0.0) -> BernoulliLoss:
        """The law of a static link at ``distance_m`` with shadowing ``shadow_db`` (no hardware
        offsets): i.i.d. losses with p = 1 − PRR, which answers its stationary questions."""
        return BernoulliLoss(1.0 - float(self.prr(distance_m, shadow_db)))

    def blocks(self, gen: np.random.Generator) -> Iterator[np.ndarray]:
        raise ConfigError(
            "path_loss decides per frame from the link's distance: the channel's LinkBudget does"
        )

    def uniforms(self, gen: np.random.Generator) -> Iterator[np.ndarray]:
        """Endless blocks of ``BLOCK`` uniforms on [0, 1), one per frame: lost iff u < 1 − PRR. The
        same draws as ``BernoulliLoss.blocks``: at a constant PRR a link is BernoulliLoss(1 − PRR)'s."""
        while True:
            yield gen.random(BLOCK)

    # -- the link budget -------------------------------------------------------------
    def rssi_dbm(self, distance_m: Any, shadow_db: Any = 0.0, tx_offset_db: Any = 0.0) -> Any:
        """Received power P_t + T_u − PL(d0) − 10·η·log10(max(d, d0)/d0) + X (dBm) at ``distance_m``
        (a number or an array) with shadowing ``shadow_db`` and the sender's power offset."""
        if np.ndim(distance_m) == 0 and np.ndim(shadow_db) == 0 and np.ndim(tx_offset_db) == 0:
            return self._rssi_float(float(distance_m), float(shadow_db), float(tx_offset_db))
        d = np.asarray(distance_m, dtype=float)
        if np.isnan(d).any():
            raise ConfigError(f"path_loss needs a distance, got {show(distance_m)}")
        ratio = np.maximum(d, self.d0_m) / self.d0_m
        loss_db = self.pl_d0_db + 10.0 * self.exponent * np.log10(ratio)
        return self.tx_power_dbm + tx_offset_db - loss_db + shadow_db

    def _rssi_float(self, distance_m: float, shadow_db: float, tx_offset_db: float) -> float:
        if math.isnan(distance_m):
            raise ConfigError(f"path_loss needs a distance, got {distance_m}")
        loss_db = self.pl_d0_db + 10.0 * self.exponent * math.log10(max(distance_m, self.d0_m) / self.d0_m)
        return self.tx_power_dbm + tx_offset_db - loss_db + shadow_db

    def frame_prr(
        self, distance_m: float, shadow_db: float, tx_offset_db: float, noise_offset_db: float
    ) -> float:
        """``prr`` of one frame, in floats: what a link computes per frame (``prr`` gives the same)."""
        rssi = self._rssi_float(distance_m, shadow_db, tx_offset_db)
        b = _ber_float(
            rssi - (self.noise_floor_dbm + noise_offset_db), self.modulation, self.noise_bandwidth_ratio
        )
        return math.exp(8.0 * self.frame_bytes * math.log1p(-b))

    def snr_db(
        self, distance_m: Any, shadow_db: Any = 0.0, tx_offset_db: Any = 0.0, noise_offset_db: Any = 0.0
    ) -> Any:
        """SNR = RSSI − (P_n + N_v) in dB."""
        return self.rssi_dbm(distance_m, shadow_db, tx_offset_db) - (self.noise_floor_dbm + noise_offset_db)

    def prr_at_snr(self, snr_db: Any) -> Any:
        """PRR at ``snr_db`` for this modulation and frame size."""
        return prr_from_snr(snr_db, self.frame_bytes, self.modulation, self.noise_bandwidth_ratio)

    def prr(
        self, distance_m: Any, shadow_db: Any = 0.0, tx_offset_db: Any = 0.0, noise_offset_db: Any = 0.0
    ) -> Any:
        """PRR(d, X) of a frame at ``distance_m`` (a number or an array)."""
        if all(np.ndim(x) == 0 for x in (distance_m, shadow_db, tx_offset_db, noise_offset_db)):
            return self.frame_prr(
                float(distance_m), float(shadow_db), float(tx_offset_db), float(noise_offset_db)
            )
        return self.prr_at_snr(self.snr_db(distance_m, shadow_db, tx_offset_db, noise_offset_db))

    @property
    def spread_db(self) -> float:
        """The std of a link's SNR offset X + T_u − N_v (dB): shadowing and two nodes' hardware."""
        cov = self.hardware_cov_db2
        hardware = 0.0 if cov is None else cov[0][0] + cov[1][1]  # N_v and T_u of two nodes: independent
        return math.sqrt(self.shadowing_db**2 + hardware)

    def expected_prr(self, distance_m: Any) -> Any:
        """E[PRR(d, ·)] over the shadowing and hardware laws, N(0, ``spread_db``²): the mean reception
        ratio of links at ``distance_m``. Trapezoid rule over ±12 std with steps ≤ 0.25 dB and ≤ std/16
        (PRR rises over ~3 dB of SNR; for such a smooth integrand the rule converges geometrically)."""
        s = self.spread_db
        if s == 0.0:
            return self.prr(distance_m)
        steps = math.ceil(24.0 * s / min(0.25, s / 16.0))
        x = np.linspace(-12.0 * s, 12.0 * s, steps + 1)
        w = np.exp(-0.5 * (x / s) ** 2)
        w[[0, -1]] *= 0.5
        d = np.asarray(distance_m, dtype=float)
        out = self.prr(np.multiply.outer(d, np.ones_like(x)), x) @ (w / w.sum())
        return float(out) if np.ndim(out) == 0 else out

    def snr_for_prr(self, prr: float) -> float:
        """The SNR (dB) at which PRR equals ``prr`` ∈ (0, 1) (bisection: PRR rises with SNR)."""
        if not 0.0 < prr < 1.0:
            raise ConfigError(f"prr must be in (0, 1), got {show(prr)}")
        lo, hi = -MAX_DB, MAX_DB
        if not self.prr_at_snr(lo) < prr <= self.prr_at_snr(hi):
            raise ConfigError(f"prr = {prr:g} is not reached between {lo:g} and {hi:g} dB of SNR")
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if self.prr_at_snr(mid) < prr:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-12:
                break
        return 0.5 * (lo + hi)

    def cutoff_m(self, prr: float = 1e-3, shadow_db: float = 0.0) -> float:
        """The distance (m) beyond which PRR < ``prr`` for a link with shadowing ``shadow_db`` and no
        hardware offsets: a ``range_m`` that makes the topology's range "can hear at all". With
        ``shadow_db = k·σ`` it covers the links up to k standard deviations luckier than the median
        (d0 if PRR is below ``prr`` already there)."""
        margin = self.tx_power_dbm - self.pl_d0_db + shadow_db - self.noise_floor_dbm - self.snr_for_prr(prr)
        return float(self.d0_m * 10.0 ** (max(margin, 0.0) / (10.0 * self.exponent)))


def _check_cov(value: Any) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """None, or a symmetric positive semi-definite 2 × 2 covariance [[S_nn, S_nt], [S_nt, S_tt]] (dB²)."""
    if value is None:
        return None
    field = "hardware_cov_db2"
    rows = value if isinstance(value, list | tuple) else None
    if rows is None or len(rows) != 2 or any(not isinstance(r, list | tuple) or len(r) != 2 for r in rows):
        raise ConfigError(f"{field} must be [[S_nn, S_nt], [S_nt, S_tt]] (dB²), got {show(value)}")
    bound = MAX_SIGMA_DB**2
    s = [[check_bounded(f"{field}[{i}][{j}]", rows[i][j], bound, " dB²") for j in (0, 1)] for i in (0, 1)]
    if s[0][1] != s[1][0]:
        raise ConfigError(f"{field} must be symmetric, got {s[0][1]:g} and {s[1][0]:g} off the diagonal")
    if s[0][0] < 0 or s[1][1] < 0:
        raise ConfigError(f"{field} must have variances >= 0 on its diagonal, got {s[0][0]:g}, {s[1][1]:g}")
    if s[0][1] ** 2 > s[0][0] * s[1][1]:
        raise ConfigError(f"{field} must have |S_nt| <= sqrt(S_nn·S_tt) (a covariance), got {s[0][1]:g}")
    return ((s[0][0], s[0][1]), (s[1][0], s[1][1]))


class LinkBudget:
    """``PathLoss`` on one channel's nodes: shadowing per undirected link (stream ("shadow", u, v),
    u < v), hardware offsets per node (stream ("hardware", u)), both under the channel's seed and
    drawn on first use; the nodes' positions at a global time; each directed link's verdicts.

    The MAC's capture rule can read ``rssi_dbm(u, v, t)`` (or ``model.rssi_dbm(distance, shadow)``
    with ``shadow_db(u, v)``) and ``noise_floor_dbm(v)``.
    """

    def __init__(
        self,
        model: PathLoss,
        seed: int | np.random.SeedSequence,
        positions: Callable[[float], np.ndarray],
        clock: Callable[[], float],
    ) -> None:
        self.model, self._seed, self._positions, self._clock = model, seed, positions, clock
        self._shadow: dict[tuple[int, int], float] = {}
        self._hardware: dict[int, tuple[float, float]] = {}  # u → (N_u, T_u) dB
        cov = model.hardware_cov_db2
        if cov is None:
            self._chol = None
        else:  # Zuniga's LinkLayerModel: N = t11·z1, T = t12·z1 + t22·z2
            s11, s12, s22 = cov[0][0], cov[0][1], cov[1][1]
            t11 = math.sqrt(s11)
            t12 = s12 / t11 if t11 > 0 else 0.0
            self._chol = (t11, t12, math.sqrt(max(s22 - t12 * t12, 0.0)))
        self._where_t = math.nan
        self._where: np.ndarray | None = None

    def shadow_db(self, u: int, v: int) -> float:
        """X_uv (dB): the link's shadowing, the same for u → v and v → u, drawn once."""
        key = (u, v) if u < v else (v, u)
        x = self._shadow.get(key)
        if x is None:
            sigma = self.model.shadowing_db
            x = float(rng.generator(self._seed, "shadow", *key).normal(0.0, sigma)) if sigma else 0.0
            self._shadow[key] = x
        return x

    def _offsets(self, u: int) -> tuple[float, float]:
        got = self._hardware.get(u)
        if got is None:
            if self._chol is None:
                got = (0.0, 0.0)
            else:
                z1, z2 = rng.generator(self._seed, "hardware", u).standard_normal(2).tolist()
                t11, t12, t22 = self._chol
                got = (t11 * z1, t12 * z1 + t22 * z2)
            self._hardware[u] = got
        return got

    def tx_offset_db(self, u: int) -> float:
        """T_u (dB): node u's output power offset (0 without hardware variance)."""
        return self._offsets(u)[1]

    def noise_floor_dbm(self, v: int) -> float:
        """P_n + N_v (dBm): node v's noise floor."""
        return self.model.noise_floor_dbm + self._offsets(v)[0]

    def distance_m(self, u: int, v: int, t: float) -> float:
        """The distance between u and v at global time t (m); positions kept for the last t asked."""
        if t != self._where_t:
            self._where, self._where_t = self._positions(t), t
        where = self._where
        assert where is not None
        return float(math.dist(where[u], where[v]))

    def rssi_dbm(self, u: int, v: int, t: float) -> float:
        """The power v receives from u's frame sent at t (dBm)."""
        return self.model.rssi_dbm(self.distance_m(u, v, t), self.shadow_db(u, v), self.tx_offset_db(u))

    def snr_db(self, u: int, v: int, t: float) -> float:
        """SNR of u's frame at v, sent at t (dB)."""
        return self.rssi_dbm(u, v, t) - self.noise_floor_dbm(v)

    def prr(self, u: int, v: int, t: float) -> float:
        """The probability that v receives u's frame sent at t."""
        return float(self.model.prr_at_snr(self.snr_db(u, v, t)))

    def prr_at_distance(self, u: int, v: int, distance_m: float) -> float:
        """The probability that v receives u's frame from ``distance_m`` away."""
        return self.model.frame_prr(
            distance_m, self.shadow_db(u, v), self.tx_offset_db(u), self._offsets(v)[0]
        )

    def link(self, src: int, dst: int, gen: np.random.Generator, delay: DelayModel) -> Iterator[float]:
        """Directed link src → dst: per frame its delay (s), or ``LOST``, decided at send time."""
        return _Link(self, src, dst, gen, delay)


def _pairs(uniforms: np.ndarray, delays: np.ndarray) -> Iterator[tuple[float, float]]:
    return zip(uniforms.tolist(), delays.tolist())


class _Link:
    """One directed link's verdicts: the n-th frame takes the n-th (uniform, delay) of the link's
    stream (blocks of uniforms then delays, as the plain link's) and is lost iff u < 1 − PRR(d(t)),
    d(t) the distance when ``next`` is called (the channel calls it at send time)."""

    __slots__ = ("_radio", "_src", "_dst", "_draws", "_budget", "_distance_m", "_p_lost")

    def __init__(
        self, radio: LinkBudget, src: int, dst: int, gen: np.random.Generator, delay: DelayModel
    ) -> None:
        self._radio, self._src, self._dst = radio, src, dst
        model = radio.model
        self._draws = itertools.chain.from_iterable(map(_pairs, model.uniforms(gen), delay.blocks(gen)))
        # the link's fixed part: shadowing, the sender's power offset, the receiver's noise offset
        self._budget = (radio.shadow_db(src, dst), radio.tx_offset_db(src), radio._offsets(dst)[0])
        self._distance_m = math.nan
        self._p_lost = math.nan

    def __iter__(self) -> _Link:
        return self

    def __next__(self) -> float:
        u, delay = next(self._draws)
        radio = self._radio
        d = radio.distance_m(self._src, self._dst, radio._clock())
        if d != self._distance_m:  # a static link computes its PRR once
            self._distance_m = d
            self._p_lost = 1.0 - radio.model.frame_prr(d, *self._budget)
        return _LOST if u < self._p_lost else delay
