"""Mobility models refuse what cannot be simulated; the closed forms never overflow."""

from __future__ import annotations

import math

import pytest

from mobility import MarkovTopology, RandomWalk, RandomWaypoint
from mobility.formulas import mean_leg_length
from netsim import ConfigError

SQUARE = (2 + math.sqrt(2) + 5 * math.log(1 + math.sqrt(2))) / 15


def _ghosh(a: float, b: float) -> float:
    """Ghosh's form as printed (fine for moderate aspect ratios)."""
    d = math.hypot(a, b)
    return (
        a**3 / b**2
        + b**3 / a**2
        + d * (3 - a**2 / b**2 - b**2 / a**2)
        + 2.5 * (b**2 / a * math.log((a + d) / b) + a**2 / b * math.log((b + d) / a))
    ) / 15


@pytest.mark.parametrize(("a", "b"), [(1.0, 1.0), (1000.0, 500.0), (3.0, 7.0), (1.0, 0.01)])
def test_mean_leg_length_matches_ghosh(a: float, b: float) -> None:
    assert mean_leg_length(a, b) == pytest.approx(_ghosh(a, b), rel=1e-12)
    assert mean_leg_length(a, b) == mean_leg_length(b, a)


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        (1e308, 1e308, SQUARE * 1e308),  # Ghosh's form overflows (OverflowError)
        (1e9, 1e-300, 1e9 / 3),  # and divides by zero: the limit is a segment, E|U1 − U2| = a/3
        (1e308, 1e-308, 1e308 / 3),
    ],
)
def test_mean_leg_length_is_overflow_safe(a: float, b: float, expected: float) -> None:
    assert mean_leg_length(a, b) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: RandomWaypoint(3, area_m=(1e308, 1e308)), "area_m[0]"),
        (lambda: RandomWaypoint(3, speed_mps=(1.0, 1e300)), "speed_mps[1] (v_max)"),
        (lambda: RandomWaypoint(3, pause_s=1e308), "pause_s[1] (p_max)"),
        (lambda: RandomWaypoint(3, speed_mps=list(range(10**6))), "speed_mps"),
        (lambda: RandomWalk(3, step_std_m=1e308), "step_std_m"),
        (lambda: RandomWalk(3, area_m=5), "area_m"),  # type: ignore[arg-type]
        (lambda: MarkovTopology(2, [[[0, 1]]], [[1.0]], initial=[math.nan]), "initial"),
        (lambda: MarkovTopology(2, [[[0, 1]]], [["1.0"]]), "transition"),
        (lambda: MarkovTopology(2, [[[0, 1]]], [[1.0]], initial=list(range(10**6))), "initial"),
    ],
)
def test_refused_with_one_line(build, field: str) -> None:
    with pytest.raises(ConfigError) as info:
        build()
    message = str(info.value)
    assert message.startswith(field) and "\n" not in message and len(message) < 300, message[:400]
