"""Message loss models: one instance per channel, its draws per directed link.

``blocks(gen)`` yields boolean arrays (True = the message is lost), one entry per
message sent on the link whose stream ``gen`` is, in send order; ``stream(gen)`` yields
them one by one.
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from netsim.validate import ConfigError, check_probability

__all__ = ["BLOCK", "LossModel", "NoLoss", "BernoulliLoss", "GilbertElliottLoss"]

BLOCK = 64  # messages per block of draws


class LossModel(ABC):
    """Base class: per-link loss process with a known stationary ``loss_rate``."""

    @property
    @abstractmethod
    def loss_rate(self) -> float:
        """Stationary probability that a message is lost."""

    @property
    @abstractmethod
    def mean_burst_length(self) -> float:
        """Expected length of a maximal run of consecutive losses (inf if all lost)."""

    @abstractmethod
    def blocks(self, gen: np.random.Generator) -> Iterator[np.ndarray]:
        """Endless blocks of ``BLOCK`` loss indicators for one directed link, drawn from ``gen``."""

    def stream(self, gen: np.random.Generator) -> Iterator[bool]:
        """The indicators of ``blocks(gen)`` one at a time."""
        for block in self.blocks(gen):
            yield from block.tolist()


@dataclass(frozen=True)
class NoLoss(LossModel):
    """Every message arrives."""

    @property
    def loss_rate(self) -> float:
        return 0.0

    @property
    def mean_burst_length(self) -> float:
        return 0.0

    def blocks(self, gen: np.random.Generator) -> Iterator[np.ndarray]:
        return itertools.repeat(np.zeros(BLOCK, dtype=bool))


@dataclass(frozen=True)
class BernoulliLoss(LossModel):
    """Each message is lost independently with probability ``p``."""

    p: float

    def __post_init__(self) -> None:
        check_probability("p", self.p)

    @property
    def loss_rate(self) -> float:
        return float(self.p)

    @property
    def mean_burst_length(self) -> float:
        return 1.0 / (1.0 - self.p) if self.p < 1 else float("inf")

    def blocks(self, gen: np.random.Generator) -> Iterator[np.ndarray]:
        while True:
            yield gen.random(BLOCK) < self.p


@dataclass(frozen=True)
class GilbertElliottLoss(LossModel):
    """Two-state burst loss: Good/Bad Markov chain stepped once per message.

    Per message the state first moves (G→B with ``p_good_to_bad``, B→G with
    ``p_bad_to_good``), then the message is lost with ``loss_good`` or ``loss_bad``.
    The first state is drawn from the stationary law π_B = p_gb / (p_gb + p_bg), so
    the loss process is stationary from the first message.
    """

    p_good_to_bad: float
    p_bad_to_good: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self) -> None:
        check_probability("p_good_to_bad", self.p_good_to_bad)
        check_probability("p_bad_to_good", self.p_bad_to_good)
        check_probability("loss_good", self.loss_good)
        check_probability("loss_bad", self.loss_bad)
        if self.p_good_to_bad + self.p_bad_to_good == 0:
            raise ConfigError("p_good_to_bad and p_bad_to_good must not both be 0 (no stationary law)")

    @property
    def pi_bad(self) -> float:
        """Stationary probability of the Bad state."""
        return self.p_good_to_bad / (self.p_good_to_bad + self.p_bad_to_good)

    @property
    def loss_rate(self) -> float:
        return (1 - self.pi_bad) * self.loss_good + self.pi_bad * self.loss_bad

    @property
    def mean_burst_length(self) -> float:
        """P(loss) / P(delivered then lost): the mean run of consecutive losses."""
        h = np.array([self.loss_good, self.loss_bad])
        pi = np.array([1 - self.pi_bad, self.pi_bad])
        P = np.array(
            [
                [1 - self.p_good_to_bad, self.p_good_to_bad],
                [self.p_bad_to_good, 1 - self.p_bad_to_good],
            ]
        )
        starts = float(pi @ np.diag(1 - h) @ P @ h)  # P(X_{n-1} delivered, X_n lost)
        loss = float(pi @ h)
        return loss / starts if starts > 0 else (float("inf") if loss > 0 else 0.0)

    def blocks(self, gen: np.random.Generator) -> Iterator[np.ndarray]:
        p_gb, p_bg = self.p_good_to_bad, self.p_bad_to_good
        h_g, h_b = self.loss_good, self.loss_bad
        bad = bool(gen.random() < self.pi_bad)
        while True:
            block = np.empty(BLOCK, dtype=bool)
            for i, (move, drop) in enumerate(gen.random((BLOCK, 2)).tolist()):
                bad = (move >= p_bg) if bad else (move < p_gb)
                block[i] = drop < (h_b if bad else h_g)
            yield block
