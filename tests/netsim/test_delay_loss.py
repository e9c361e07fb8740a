"""Delay and loss models against their closed forms."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from netsim.delay import (
    ConstantDelay,
    DelayModel,
    ExponentialDelay,
    GammaDelay,
    TruncatedNormalDelay,
    UniformDelay,
)
from netsim.loss import BernoulliLoss, GilbertElliottLoss, NoLoss
from tests.conftest import within_se

N = 200_000  # samples per model: SE of the mean = σ/√N ≈ 0.2 % of σ


@pytest.mark.parametrize(
    "model",
    [
        UniformDelay(1e-3, 5e-3),
        ExponentialDelay(2e-3),
        ExponentialDelay(2e-3, min_s=5e-4),
        GammaDelay(shape=2.5, scale_s=4e-4, min_s=1e-4),
        TruncatedNormalDelay(loc_s=1e-3, scale_s=1e-3),  # heavy truncation at 0
        TruncatedNormalDelay(loc_s=1e-3, scale_s=2e-4, low_s=8e-4, high_s=1.5e-3),
    ],
    ids=repr,
)
def test_delay_moments_match_closed_form(model: DelayModel) -> None:
    x = np.fromiter(itertools.islice(model.stream(np.random.default_rng(7)), N), float)
    # SE of the mean: √(var/N); SE of the sample variance: √((μ4 − σ⁴)/N) from the sample's μ4.
    assert within_se(x.mean(), model.mean, math.sqrt(model.variance / N))
    mu4 = np.mean((x - x.mean()) ** 4)
    assert within_se(x.var(), model.variance, math.sqrt((mu4 - x.var() ** 2) / N))


def test_closed_forms_by_hand() -> None:
    assert UniformDelay(1.0, 3.0).variance == pytest.approx(4 / 12)
    assert ExponentialDelay(3.0, 1.0).variance == pytest.approx(4.0)
    assert GammaDelay(2.0, 3.0, 1.0).mean == pytest.approx(7.0)
    assert GammaDelay(2.0, 3.0).variance == pytest.approx(18.0)
    # N(0,1) truncated to [0, ∞): mean √(2/π), variance 1 − 2/π
    half = TruncatedNormalDelay(0.0, 1.0)
    assert half.mean == pytest.approx(math.sqrt(2 / math.pi), rel=1e-12)
    assert half.variance == pytest.approx(1 - 2 / math.pi, rel=1e-12)
    c = ConstantDelay(0.25)
    assert (c.mean, c.variance) == (0.25, 0.0)
    assert list(itertools.islice(c.stream(np.random.default_rng()), 3)) == [0.25] * 3


def _losses(model, n: int, seed: int = 3) -> np.ndarray:
    return np.fromiter(itertools.islice(model.stream(np.random.default_rng(seed)), n), bool)


def test_bernoulli_loss_rate() -> None:
    p, n = 0.1, 100_000
    lost = _losses(BernoulliLoss(p), n)
    assert within_se(lost.mean(), p, math.sqrt(p * (1 - p) / n))
    assert not _losses(NoLoss(), 1000).any()
    assert _losses(BernoulliLoss(1.0), 1000).all()


def _bursts(lost: np.ndarray) -> np.ndarray:
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


@pytest.mark.parametrize(
    "model",
    [
        GilbertElliottLoss(0.05, 0.3),  # Gilbert: lose all in Bad, none in Good
        GilbertElliottLoss(0.02, 0.1, loss_good=0.01, loss_bad=0.7),
    ],
    ids=repr,
)
def test_gilbert_elliott_stationary_rate_and_burst_length(model: GilbertElliottLoss) -> None:
    n = 400_000
    lost = _losses(model, n)
    # Correlated samples: SE from batch means (400 batches of 1000, ≫ the mixing time 1/(p+r)).
    batches = lost.reshape(400, -1).mean(axis=1)
    assert within_se(lost.mean(), model.loss_rate, batches.std(ddof=1) / math.sqrt(len(batches)))
    bursts = _bursts(lost)
    assert within_se(bursts.mean(), model.mean_burst_length, bursts.std(ddof=1) / math.sqrt(len(bursts)))


def test_gilbert_closed_forms() -> None:
    ge = GilbertElliottLoss(0.05, 0.3)
    assert ge.loss_rate == pytest.approx(0.05 / 0.35)
    assert ge.mean_burst_length == pytest.approx(1 / 0.3)  # bursts are Bad sojourns
    assert BernoulliLoss(0.2).mean_burst_length == pytest.approx(1 / 0.8)
