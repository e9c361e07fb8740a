"""Parameter checks shared by every model: one clear line naming the field and the rule."""

from __future__ import annotations

import math
from typing import Any

__all__ = [
    "ConfigError",
    "check_finite",
    "check_positive",
    "check_nonnegative",
    "check_probability",
    "check_int",
]


class ConfigError(ValueError):
    """Invalid parameter: the message names the field and the rule it breaks."""


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np

            if isinstance(value, np.floating | np.integer):
                return float(value)
        except ImportError:  # pragma: no cover - numpy is a dependency
            pass
        raise ConfigError(f"{name} must be a number, got {value!r}")
    return float(value)


def check_finite(name: str, value: Any) -> float:
    """Return ``value`` as float; reject non-numbers, NaN and ±inf."""
    x = _as_float(name, value)
    if not math.isfinite(x):
        raise ConfigError(f"{name} must be finite, got {x}")
    return x


def check_positive(name: str, value: Any, *, allow_inf: bool = False) -> float:
    """Return ``value`` as float; it must be > 0 (and finite unless ``allow_inf``)."""
    x = _as_float(name, value)
    if math.isnan(x) or x <= 0 or (math.isinf(x) and not allow_inf):
        raise ConfigError(f"{name} must be > 0 and finite, got {x}")
    return x


def check_nonnegative(name: str, value: Any) -> float:
    """Return ``value`` as float; it must be finite and ≥ 0."""
    x = _as_float(name, value)
    if not math.isfinite(x) or x < 0:
        raise ConfigError(f"{name} must be >= 0 and finite, got {x}")
    return x


def check_probability(name: str, value: Any) -> float:
    """Return ``value`` as float; it must lie in [0, 1]."""
    x = _as_float(name, value)
    if not 0.0 <= x <= 1.0:  # also rejects NaN
        raise ConfigError(f"{name} must be a probability in [0, 1], got {x}")
    return x


def check_int(name: str, value: Any, *, minimum: int | None = None) -> int:
    """Return ``value`` as int; reject bools, floats and values below ``minimum``."""
    import numpy as np

    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    n = int(value)
    if minimum is not None and n < minimum:
        raise ConfigError(f"{name} must be >= {minimum}, got {n}")
    return n
