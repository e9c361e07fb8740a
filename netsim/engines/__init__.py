"""The two engines behind ``netsim.run``: packet-level ``des`` and measurement-level ``fast``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

from netsim.scenario import Scenario, as_scenario
from netsim.validate import ConfigError, check_int

__all__ = ["Results", "run"]


@dataclass(frozen=True)
class Results:
    """Tidy tables of a run (design.md §7); ``messages`` is empty for the fast engine."""

    scenario: Scenario
    engine: str
    estimates: pd.DataFrame
    measurements: pd.DataFrame
    messages: pd.DataFrame
    topology: pd.DataFrame


def run(
    scenario: Scenario | Mapping[str, Any],
    *,
    runs: int = 1,
    seed: int = 0,
    engine: str = "fast",
    batch_runs: int = 100,
) -> Results:
    """Monte Carlo ``runs`` of ``scenario`` on ``engine`` ("des" | "fast").

    Run r's randomness comes from the streams of its batch (fast: ``batch_runs`` runs
    advanced together; des: one run per world), so the tables for given (seed, runs)
    never depend on how the work is spread.
    """
    check_int("runs", runs, minimum=1)
    check_int("seed", seed, minimum=0)
    check_int("batch_runs", batch_runs, minimum=1)
    spec = as_scenario(scenario, seed)
    if engine == "fast":
        from netsim.engines.fast import run_fast

        return run_fast(spec, runs=runs, seed=seed, batch_runs=batch_runs)
    if engine == "des":
        from netsim.engines.des import run_des

        return run_des(spec, runs=runs, seed=seed)
    raise ConfigError(f"engine must be 'des' or 'fast', got {engine!r}")
