"""Clocks: exact conversions, drift, resolution, jitter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from netsim.clock import Clock, Drift

TIMES = [0.0, 1e-6, 0.5, 1.0, 3.7, 99.999, 1234.5, 86400.0]


def test_affine_local_is_alpha_t_plus_beta() -> None:
    clock = Clock(skew_ppm=40.0, offset_s=2.5)
    assert clock.alpha == 1.0 + 40e-6
    for t in TIMES:
        assert clock.local(t) == pytest.approx((1 + 40e-6) * t + 2.5, rel=1e-15)


@pytest.mark.parametrize(
    "drift", [None, Drift(step_std_ppm=5.0, change_interval_s=0.7, bounds_ppm=(-60, 60))]
)
def test_to_global_inverts_local(drift: Drift | None) -> None:
    clock = Clock(skew_ppm=-30.0, offset_s=-1.25, drift=drift, seed=11)
    for t in TIMES + list(np.linspace(0, 500, 997)):
        assert clock.to_global(clock.local(t)) == pytest.approx(t, rel=1e-12, abs=1e-12)


@given(st.floats(0, 1e5), st.floats(-200, 200), st.floats(-10, 10))
def test_round_trip_property(t: float, ppm: float, beta: float) -> None:
    clock = Clock(ppm, beta, drift=Drift(1.0, 3.0, (-300, 300)), seed=3)
    assert clock.to_global(clock.local(t)) == pytest.approx(t, rel=1e-12, abs=1e-9)


def test_drift_is_piecewise_linear_continuous_and_bounded() -> None:
    drift = Drift(step_std_ppm=20.0, change_interval_s=1.0, bounds_ppm=(-25.0, 25.0))
    clock = Clock(skew_ppm=0.0, offset_s=0.0, drift=drift, seed=5)
    skews = np.array([clock.skew_at(i + 0.5) for i in range(2000)])
    ppm = (skews - 1) * 1e6
    assert ppm.min() >= -25.0 - 1e-9 and ppm.max() <= 25.0 + 1e-9
    assert (np.abs(ppm) > 24.999).any(), "a walk with 20 ppm steps must hit the bounds"
    assert len(np.unique(skews)) > 100  # the skew really walks
    # continuity at segment boundaries and the slope inside a segment
    for i in range(1, 50):
        left, right = clock.local(i - 1e-9), clock.local(i)
        assert right - left == pytest.approx(1e-9 * skews[i - 1], abs=1e-12)
        assert clock.local(i + 0.25) - clock.local(i) == pytest.approx(0.25 * skews[i], rel=1e-12)


def test_drift_is_deterministic_whatever_the_query_order() -> None:
    drift = Drift(2.0, 0.5, (-100, 100))
    forward = Clock(10.0, 0.0, drift=drift, seed=9)
    backward = Clock(10.0, 0.0, drift=drift, seed=9)
    times = np.linspace(0, 1000, 301)
    a = [forward.local(t) for t in times]
    b = [backward.local(t) for t in times[::-1]][::-1]
    assert a == b
    other = Clock(10.0, 0.0, drift=drift, seed=10)
    assert [other.local(t) for t in times] != a


def test_resolution_quantizes_down() -> None:
    clock = Clock(0.0, 0.0, resolution_s=1e-3)
    assert clock.read(0.0123456) == pytest.approx(0.012)
    assert clock.read(0.0129999) == pytest.approx(0.012)
    assert clock.tick_at_or_after(0.0121) == pytest.approx(0.013)
    for t in np.linspace(0, 10, 1001):
        r = clock.read(t)
        assert r <= t + 1e-15 and t - r < 1e-3 + 1e-12


def test_read_jitter_has_the_configured_std() -> None:
    sigma, n = 1e-5, 20_000
    clock = Clock(0.0, 0.0, read_jitter_s=sigma, seed=1)
    noise = np.array([clock.read(1.0) - 1.0 for _ in range(n)])
    # mean within 5 SE (SE = σ/√n); sample variance within 5 SE of σ² (SE ≈ σ²√(2/n))
    assert abs(noise.mean()) < 5 * sigma / math.sqrt(n)
    assert abs(noise.var() - sigma**2) < 5 * sigma**2 * math.sqrt(2 / n)
