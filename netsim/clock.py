"""Hardware clocks: τ_u(t) = α_u t + β_u, optionally with a bounded random-walk skew.

Global time ``t`` (seconds) is the simulator's; a node only ever sees its own clock
``τ_u``. The skew is given in ppm (α = 1 + skew_ppm·1e-6, |skew_ppm| ≤ 1e5) and the
offset in seconds (|offset_s| ≤ 1e9); see ``netsim.validate`` for why.

Optional realism, each off by default:

* frequency drift — every ``change_interval_s`` of global time the skew takes a
  Gaussian step (std ``step_std_ppm``) and is clamped to ``bounds_ppm``. The steps
  are drawn from the clock's own stream in fixed-size blocks, in segment order, so
  the clock is a deterministic function of time whatever order it is queried in;
  ``local`` and ``to_global`` are exact inverses across segments;
* tick resolution — readings are quantized down to multiples of ``resolution_s``;
* read jitter — each timestamp reading adds N(0, read_jitter_s²) to the counter
  before quantization (the timestamping latency of a real radio).
"""

from __future__ import annotations

import itertools
import math
from bisect import bisect_right
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from netsim import rng as rngmod
from netsim.validate import (
    MAX_SKEW_PPM,
    MAX_TIME_S,
    ConfigError,
    check_bounded,
    check_nonnegative,
    check_positive,
    show,
)

__all__ = ["Drift", "Clock", "PPM"]

PPM = 1e-6
_BLOCK = 256  # drift segments (and jitter draws) pre-sampled per block


def _alpha(name: str, skew_ppm: float) -> float:
    """α = 1 + ppm·1e-6 for |ppm| ≤ ``MAX_SKEW_PPM`` (α ∈ [0.9, 1.1], any real oscillator)."""
    return 1.0 + check_bounded(name, skew_ppm, MAX_SKEW_PPM, " ppm") * PPM


@dataclass(frozen=True)
class Drift:
    """Bounded random walk of the skew: a N(0, step_std_ppm²) step every interval."""

    step_std_ppm: float
    change_interval_s: float
    bounds_ppm: tuple[float, float] = (-100.0, 100.0)

    def __post_init__(self) -> None:
        check_nonnegative("drift.step_std_ppm", self.step_std_ppm)
        check_positive("drift.change_interval_s", self.change_interval_s, maximum=MAX_TIME_S, unit=" s")
        if len(self.bounds_ppm) != 2:
            raise ConfigError(f"drift.bounds_ppm must be (low, high), got {show(self.bounds_ppm)}")
        low, high = self.bounds_ppm
        _alpha("drift.bounds_ppm[0]", low)
        _alpha("drift.bounds_ppm[1]", high)
        if not low <= high:
            raise ConfigError(f"drift.bounds_ppm must have low <= high, got {show(self.bounds_ppm)}")


def _normals(gen: np.random.Generator, std: float) -> Iterator[float]:
    while True:
        yield from (gen.standard_normal(_BLOCK) * std).tolist()


class Clock:
    """A node's hardware clock.

    ``local(t)`` is the exact (unquantized) counter value τ(t); ``to_global(τ)`` its
    inverse; ``read(t)`` the timestamp a node obtains (jitter, then resolution);
    ``tick_at_or_after(τ)`` the first counter value ≥ τ that the clock can show.
    """

    def __init__(
        self,
        skew_ppm: float = 0.0,
        offset_s: float = 0.0,
        *,
        drift: Drift | None = None,
        resolution_s: float = 0.0,
        read_jitter_s: float = 0.0,
        seed: int | np.random.SeedSequence | None = None,
    ) -> None:
        self.alpha = _alpha("skew_ppm", skew_ppm)
        self.skew_ppm = float(skew_ppm)
        self.offset_s = self.beta = check_bounded("offset_s", offset_s, MAX_TIME_S, " s")
        self.resolution_s = check_nonnegative("resolution_s", resolution_s, maximum=MAX_TIME_S, unit=" s")
        self.read_jitter_s = check_nonnegative("read_jitter_s", read_jitter_s, maximum=MAX_TIME_S, unit=" s")
        self.drift = drift
        needs_stream = (drift is not None and drift.step_std_ppm > 0) or self.read_jitter_s > 0
        if needs_stream and seed is None:
            raise ConfigError("seed is required for a clock with drift or read_jitter_s")
        if drift is not None:
            low, high = drift.bounds_ppm
            if not low <= self.skew_ppm <= high:
                raise ConfigError(
                    f"skew_ppm must lie within drift.bounds_ppm {drift.bounds_ppm}, got {self.skew_ppm}"
                )
            self._dt = drift.change_interval_s
            self._ppm = self.skew_ppm
            self._skews: list[float] = []  # α_i on segment i: [iΔ, (i+1)Δ)
            self._taus: list[float] = []  # τ(iΔ)
            self._steps: Iterator[float] = (
                _normals(rngmod.generator(seed, "drift"), drift.step_std_ppm)
                if seed is not None and drift.step_std_ppm > 0
                else itertools.repeat(0.0)
            )
            self._extend(1)
        self._jitter: Iterator[float] | None = (
            _normals(rngmod.generator(seed, "jitter"), self.read_jitter_s)  # type: ignore[arg-type]
            if self.read_jitter_s > 0
            else None
        )
        if drift is None and self._jitter is None and self.resolution_s == 0:
            # the hot path of the DES: an ideal affine clock reads τ(t) = αt + β
            alpha, beta = self.alpha, self.beta
            self.read = self.local = lambda t: alpha * t + beta  # type: ignore[method-assign]

    def __repr__(self) -> str:
        extra = f", drift={self.drift}" if self.drift else ""
        return f"Clock(skew_ppm={self.skew_ppm}, offset_s={self.offset_s}{extra})"

    # -- drift segments -------------------------------------------------------
    def _extend(self, n_segments: int) -> None:
        assert self.drift is not None
        low, high = self.drift.bounds_ppm
        skews, taus = self._skews, self._taus
        while len(skews) < n_segments:
            for _ in range(_BLOCK):
                if skews:
                    tau = taus[-1] + skews[-1] * self._dt
                    self._ppm = min(max(self._ppm + next(self._steps), low), high)
                else:
                    tau = self.beta
                skews.append(1.0 + self._ppm * PPM)
                taus.append(tau)

    def skew_at(self, t: float) -> float:
        """α(t): the clock's frequency at global time t."""
        if self.drift is None:
            return self.alpha
        i = max(int(t // self._dt), 0)
        self._extend(i + 1)
        return self._skews[i]

    # -- conversions ----------------------------------------------------------
    def local(self, t: float) -> float:
        """τ(t), the exact counter value at global time ``t`` (seconds)."""
        if self.drift is None:
            return self.alpha * t + self.beta
        i = max(int(t // self._dt), 0)
        if i >= len(self._skews):
            self._extend(i + 1)
        return self._taus[i] + self._skews[i] * (t - i * self._dt)

    def to_global(self, tau: float) -> float:
        """The global time at which the counter reads ``tau`` (inverse of ``local``)."""
        if self.drift is None:
            return (tau - self.beta) / self.alpha
        taus = self._taus
        while taus[-1] <= tau:
            self._extend(len(taus) + 1)
        i = max(bisect_right(taus, tau) - 1, 0)
        return i * self._dt + (tau - taus[i]) / self._skews[i]

    def quantize(self, tau: float) -> float:
        """``tau`` rounded down to the clock's resolution."""
        res = self.resolution_s
        return math.floor(tau / res) * res if res > 0 else tau

    def read(self, t: float) -> float:
        """The timestamp the node reads at global time ``t``: τ(t) + jitter, quantized."""
        tau = self.local(t)
        if self._jitter is not None:
            tau += next(self._jitter)
        return self.quantize(tau)

    def tick_at_or_after(self, tau: float) -> float:
        """The first counter value ≥ ``tau`` the clock can show (a timer's firing tick)."""
        res = self.resolution_s
        return math.ceil(tau / res) * res if res > 0 else tau
