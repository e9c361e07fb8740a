"""Shared test helpers."""

from __future__ import annotations

import math


def within_se(estimate: float, expected: float, se: float, k: float = 5.0) -> bool:
    """True if ``estimate`` lies within ``k`` standard errors of ``expected``."""
    return abs(estimate - expected) <= k * se + 1e-15 * max(1.0, abs(expected)) and math.isfinite(estimate)
