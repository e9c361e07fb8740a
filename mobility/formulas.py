"""Closed forms the mobility models are checked against (and users can quote)."""

from __future__ import annotations

import math

__all__ = [
    "mean_leg_length",
    "rwp_mean_speed",
    "rwp_pause_probability",
    "unit_square_expected_degree",
]


def mean_leg_length(width_m: float, height_m: float) -> float:
    """E|P1 − P2| for P1, P2 uniform in a width × height rectangle (Ghosh 1951).

    For a square of side a this is a(2 + √2 + 5 ln(1 + √2))/15 ≈ 0.5214 a. Evaluated as
    s·f(r), s the longer side and r ≤ 1 the aspect ratio, with the cancelling terms of
    Ghosh's form simplified away, so no intermediate overflows or loses digits.
    """
    s, short = max(width_m, height_m), min(width_m, height_m)
    r = short / s
    if r == 0.0:  # the ratio underflows: a segment of length s, E|U1 − U2| = s/3
        return s / 3
    d = math.hypot(1.0, r)  # the diagonal of the 1 × r rectangle
    # Ghosh on 1 × r: 1/r² + r³ + d(3 − 1/r² − r²) + 2.5(r² ln((1 + d)/r) + ln(r + d)/r);
    # (1 − d)/r² = −1/(d + 1), r²(r − d) = −r²/(d + r), ln(r + d) = log1p(r + r²/(d + 1))
    f = (
        3 * d
        - 1 / (d + 1)
        - r * r / (d + r)
        + 2.5 * (r * r * (math.log1p(d) - math.log(r)) + math.log1p(r + r * r / (d + 1)) / r)
    )
    return s * (f / 15)


def _mean_inverse_speed(v_min: float, v_max: float) -> float:
    """E[1/V] for V ~ U[v_min, v_max]."""
    return math.log(v_max / v_min) / (v_max - v_min) if v_max > v_min else 1 / v_min


def rwp_pause_probability(mean_leg_m: float, v_min: float, v_max: float, mean_pause_s: float) -> float:
    """Stationary probability that a Random Waypoint node is paused."""
    moving = mean_leg_m * _mean_inverse_speed(v_min, v_max)
    return mean_pause_s / (mean_pause_s + moving)


def rwp_mean_speed(mean_leg_m: float, v_min: float, v_max: float, mean_pause_s: float = 0.0) -> float:
    """Stationary (time-average) RWP speed E[V] = E[L] / (E[L]·E[1/V] + E[P]).

    Without pause this is (v_max − v_min)/ln(v_max/v_min).
    """
    return mean_leg_m / (mean_leg_m * _mean_inverse_speed(v_min, v_max) + mean_pause_s)


def unit_square_expected_degree(n_nodes: int, range_m: float) -> float:
    """E[degree] of n uniform nodes in the unit square, unit-disk range r ≤ 1.

    (n − 1)·P(|P1 − P2| ≤ r) = (n − 1)(πr² − 8r³/3 + r⁴/2).
    """
    r = range_m
    return (n_nodes - 1) * (math.pi * r**2 - 8 * r**3 / 3 + r**4 / 2)
