"""The two engines behind ``netsim.run``: packet-level ``des`` and measurement-level ``fast``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from netsim.lab import cost
from netsim.lab.scenario import Scenario, load_scenario
from netsim.validate import ConfigError, check_int, show

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Results", "check_engine", "run", "run_batch", "TABLES"]

TABLES = ("estimates", "measurements", "messages", "topology", "faults", "moments", "budget")
Seed = int | np.random.SeedSequence


def _empty() -> pd.DataFrame:
    import pandas as pd  # on first use: setting up a run stays free of pandas

    return pd.DataFrame()


@dataclass(frozen=True)
class Results:
    """Tidy tables of a run (design.md §7); ``messages`` is empty for the fast engine.

    ``faults``: one row per scheduled fault spec and run (empty without ``[[faults]]``).
    ``moments``: exact partial sums per (quantity, node, k) when record.estimates =
    "moments" (then ``estimates`` is empty; ``analysis.moments`` merges and summarizes).
    ``budget``: per des run with a radio (``channel.timestamp``/``mac``/``radio``/``asymmetry``)
    the error budget of the delivered messages' timestamps, one row per part they saw.
    """

    scenario: Scenario
    engine: str
    estimates: pd.DataFrame
    measurements: pd.DataFrame
    messages: pd.DataFrame
    topology: pd.DataFrame
    faults: pd.DataFrame
    moments: pd.DataFrame = field(default_factory=lambda: _empty())
    budget: pd.DataFrame = field(default_factory=lambda: _empty())

    def tables(self) -> dict[str, pd.DataFrame]:
        return {name: getattr(self, name) for name in TABLES}


def _check_seed(seed: Any) -> Seed:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    return check_int("seed", seed, minimum=0)


def run(
    scenario: Scenario | Mapping[str, Any],
    *,
    runs: int | None = None,
    seed: Seed | None = None,
    engine: str | None = None,
    batch_runs: int | None = None,
) -> Results:
    """Monte Carlo ``runs`` of ``scenario`` on ``engine`` ("des" | "fast"); defaults: the scenario's ``run``.

    Run r's randomness comes from the streams of its batch (fast: ``batch_runs`` runs
    advanced together; des: one run per world), so the tables for given (seed, runs,
    batch_runs) never depend on how the work is spread.

    One scenario, one point: a scenario with a non-empty ``sweep`` table is refused (it
    is a grid; ``netsim.lab.experiment.Experiment`` or ``clocknet run`` runs and validates it).
    The tables are held in memory: what would not fit in the free memory (``netsim.lab.cost``)
    is refused before anything runs.
    """
    if seed is not None:
        seed = _check_seed(seed)
    # a dict draws its distribution-valued clocks from the run seed (default: its run.seed)
    engine_set = None if engine is None or isinstance(scenario, Scenario) else {"run.engine": engine}
    spec = (
        scenario
        if isinstance(scenario, Scenario)
        else load_scenario(scenario, overrides=engine_set, seed=seed)
    )
    if spec.spec["sweep"]:
        raise ConfigError(
            f"sweep: netsim.run runs one scenario, this one sweeps {show(list(spec.spec['sweep']))}; "
            "use netsim.lab.experiment.Experiment (or clocknet run) for a grid"
        )
    defaults = spec.section("run")
    runs = check_int("runs", defaults["runs"] if runs is None else runs, minimum=1)
    engine = defaults["engine"] if engine is None else engine
    batch_runs = check_int(
        "batch_runs", defaults["batch_runs"] if batch_runs is None else batch_runs, minimum=1
    )
    check_engine(spec, engine)
    need = cost.estimate(spec, runs, engine, batch_runs)
    cost.check_compute(need, f"netsim.run of {runs} runs")
    cost.check_memory(
        need,
        cost.available_memory(),
        f"netsim.run of {runs} runs",
        "use fewer runs, keep fewer tables (record.*), or netsim.lab.experiment.Experiment, "
        "which stores its batches on disk",
    )
    return run_batch(
        spec,
        0,
        runs,
        seed=defaults["seed"] if seed is None else seed,
        engine=engine,
        batch_runs=batch_runs,
    )


def check_engine(scenario: Scenario, engine: str) -> None:
    """Refuse, in one line, what ``engine`` cannot run: the fast engine models the relative estimator only."""
    if engine not in ("des", "fast"):
        raise ConfigError(f"engine must be 'des' or 'fast', got {engine!r}")
    if engine != "fast":
        return
    name = scenario.protocol_name
    if name != "relative":
        from protocols.registry import factory_label

        raise ConfigError(
            f"protocol.name = {factory_label(name)}: the fast engine models the relative estimator only; "
            "use engine = 'des'"
        )
    from netsim.lab.faultspec import check_fast

    check_fast(scenario.section("faults"))
    for table, key in (("run", "duration_s"), ("record", "sample_s")):
        if key in scenario.section(table):
            raise ConfigError(
                f"{table}.{key} is a des setting; the fast engine runs estimator.iterations synchronous "
                "iterations (use engine = 'des', or drop it)"
            )


def run_batch(
    scenario: Scenario, start: int, stop: int, *, seed: Seed, engine: str, batch_runs: int
) -> Results:
    """Runs ``start`` … ``stop − 1`` exactly as ``run`` draws them (fast: ``start`` on a batch boundary)."""
    seed = _check_seed(seed)
    check_int("batch_runs", batch_runs, minimum=1)
    check_int("start", start, minimum=0)
    check_int("stop", stop, minimum=start + 1)
    check_engine(scenario, engine)
    if engine == "fast":
        from netsim.lab.engines.fast import run_fast

        if start % batch_runs:
            raise ConfigError(f"start must be a multiple of batch_runs ({batch_runs}) for the fast engine")
        return run_fast(scenario, start=start, stop=stop, seed=seed, batch_runs=batch_runs)
    if engine == "des":
        from netsim.lab.engines.des import run_des

        return run_des(scenario, start=start, stop=stop, seed=seed)
    raise ConfigError(f"engine must be 'des' or 'fast', got {engine!r}")
