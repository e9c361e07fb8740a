"""Random Waypoint against its stationary closed forms (Navidi & Camp; Bettstetter)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mobility import RandomWaypoint, mean_leg_length, rwp_mean_speed, rwp_pause_probability
from tests.conftest import within_se

R, N = 200, 100  # 20 000 independent nodes per snapshot: SE of mean speed ≈ 0.1 m/s


def _mean_and_se(x: np.ndarray) -> tuple[float, float]:
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))


def test_mean_leg_length_closed_forms() -> None:
    assert mean_leg_length(1.0, 1.0) == pytest.approx(
        (2 + math.sqrt(2) + 5 * math.log(1 + math.sqrt(2))) / 15
    )
    assert mean_leg_length(1.0, 1.0) == pytest.approx(0.5214, abs=1e-4)
    assert mean_leg_length(7.0, 7.0) == pytest.approx(7 * mean_leg_length(1.0, 1.0))
    assert mean_leg_length(3.0, 1.0) == pytest.approx(mean_leg_length(1.0, 3.0))


@pytest.mark.parametrize("area", [(1000.0, 1000.0), (300.0, 100.0)])
def test_waypoint_leg_lengths_match_closed_form(area: tuple[float, float]) -> None:
    m = RandomWaypoint(50, area_m=area, pause_s=0.0, start="uniform", replicas=1, seed=4)
    lengths = np.concatenate([np.linalg.norm(np.diff(p, axis=0), axis=1) for _, p in m.waypoints(2000.0)])
    lengths = lengths[lengths > 0]
    assert lengths.size > 2000
    mean, se = _mean_and_se(lengths)
    assert within_se(mean, mean_leg_length(*area), se)


@pytest.mark.parametrize("pause", [0.1, (0.0, 20.0)])
def test_steady_state_start_is_stationary_from_t0(pause) -> None:
    m = RandomWaypoint(N, pause_s=pause, replicas=R, seed=1)
    expected = rwp_mean_speed(m.mean_leg_m, 10.0, 50.0, m.mean_pause_s)
    for t in (0.0, 0.5, 200.0):
        mean, se = _mean_and_se(m.speeds(t))
        assert within_se(mean, expected, se), (t, mean, expected, se)
    p_pause = rwp_pause_probability(m.mean_leg_m, 10.0, 50.0, m.mean_pause_s)
    paused = (m.speeds(300.0) == 0).mean()
    assert within_se(paused, p_pause, math.sqrt(p_pause * (1 - p_pause) / (R * N)))


def test_mean_speed_without_pause() -> None:
    m = RandomWaypoint(N, pause_s=0.0, replicas=R, seed=2)
    mean, se = _mean_and_se(m.speeds(10.0))
    assert within_se(mean, 40.0 / math.log(5.0), se)
    assert rwp_mean_speed(m.mean_leg_m, 10.0, 50.0) == pytest.approx(40.0 / math.log(5.0))


def test_uniform_start_is_visibly_faster_early() -> None:
    m = RandomWaypoint(N, replicas=R, seed=3, start="uniform")
    mean, se = _mean_and_se(m.speeds(0.5))
    stationary = rwp_mean_speed(m.mean_leg_m, 10.0, 50.0, 0.1)
    assert within_se(mean, 30.0, se)  # speeds still U[10, 50]: mean 30
    assert mean - stationary > 20 * se  # ~5 m/s above the stationary 24.7 m/s


def test_positions_are_a_function_of_time_only() -> None:
    a = RandomWaypoint(20, replicas=3, seed=9)
    b = RandomWaypoint(20, replicas=3, seed=9)
    for t in np.linspace(0, 300, 61):
        a.positions(float(t))
    np.testing.assert_array_equal(a.positions(300.0), b.positions(300.0))
    np.testing.assert_array_equal(a.positions(12.5), b.positions(12.5))  # backwards: replay
    inside = a.sample(np.linspace(0, 500, 101))
    assert inside.min() >= 0 and inside[..., 0].max() <= 1000 and inside[..., 1].max() <= 1000


def test_speed_is_the_derivative_of_position() -> None:
    m = RandomWaypoint(30, replicas=2, seed=5)
    t, h = 37.0, 1e-6
    velocity = (m.positions(t + h) - m.positions(t - h)) / (2 * h)
    speed = m.speeds(t)
    smooth = np.abs(np.linalg.norm(velocity, axis=-1) - speed) < 1e-3
    assert smooth.mean() > 0.99  # all but the nodes at a waypoint within ±h
