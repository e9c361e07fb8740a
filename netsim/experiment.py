"""Monte Carlo experiments: runs × a parameter grid, on serial, process or Dask executors, resumable.

Layout of the output directory::

    manifest.json                         scenario, grid, seed, layout, versions, timing
    point-000/batch-00000/<table>.parquet one file per table and (grid point, run batch)
    point-000/batch-00000/meta.json       runs, wall time, rows

A batch directory is written under a temporary name and renamed when complete, so a
crash or SIGKILL loses at most the batches in flight; running the same experiment
again skips every completed batch. Grid point p draws from the streams keyed
("point", p) under the experiment seed (the true clocks come from the seed itself, so
every point shares them); within a point, run r's draws depend only on (seed, p, r)
and the engine's ``batch_runs`` — never on the executor, the workers or the order.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import platform
import shutil
import signal
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from netsim import rng
from netsim.engines import TABLES, Results, run_batch
from netsim.scenario import Scenario, load_scenario, set_field
from netsim.validate import ConfigError, check_int

__all__ = ["Experiment", "Interrupted", "Task", "read_table", "read_results", "read_scenario", "EXECUTORS"]

EXECUTORS = ("serial", "process", "dask")
TARGET_TASK_S = 0.25  # work per task: well above Dask's ~1 ms per-task overhead


class Interrupted(Exception):
    """Ctrl-C: the batches in flight were finished (or dropped); re-run to resume."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"interrupted with {done} of {total} batches done; run the same command to resume")
        self.done, self.total = done, total


@dataclass(frozen=True)
class Task:
    """Runs ``start`` … ``stop − 1`` of grid point ``point``, stored as batch ``batch``."""

    point: int
    batch: int
    start: int
    stop: int

    @property
    def name(self) -> str:
        return f"point-{self.point:03d}/batch-{self.batch:05d}"


def _estimated_run_s(scenario: Scenario, engine: str, batch_runs: int) -> float:
    """A rough cost model (2-core machine): seconds per engine batch (fast) or per run (des)."""
    K = int(scenario.section("estimator")["iterations"])
    if engine == "fast":
        return K * (2e-4 + batch_runs * scenario.n_nodes * 1.5e-6)
    return K * scenario.n_nodes * 3e-4


def _versions() -> dict[str, str]:
    import scipy
    import simpy

    from netsim import __version__

    return {
        "clocknet": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "scipy": scipy.__version__,
        "simpy": simpy.__version__,
    }


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _execute(
    spec: dict[str, Any], seed: np.random.SeedSequence, engine: str, batch_runs: int, task: Task, out: str
) -> tuple[Task, float]:
    """Run one task and store it atomically (module level: picklable for every executor)."""
    t0 = time.perf_counter()
    scenario = Scenario.from_dict(spec)
    results = run_batch(scenario, task.start, task.stop, seed=seed, engine=engine, batch_runs=batch_runs)
    final = Path(out) / task.name
    tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    rows = {}
    for name, frame in results.tables().items():
        frame.to_parquet(tmp / f"{name}.parquet", index=False)
        rows[name] = len(frame)
    wall = time.perf_counter() - t0
    meta = {"runs": [task.start, task.stop], "wall_s": wall, "rows": rows, "pid": os.getpid()}
    _write_json(tmp / "meta.json", meta)
    os.replace(tmp, final)  # atomic: the batch exists completely or not at all
    return task, wall


def _ignore_sigint() -> None:  # pool workers: the parent handles Ctrl-C
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _grid_points(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    for field, values in grid.items():
        if not isinstance(values, list | tuple) or len(values) == 0:
            raise ConfigError(f"grid[{field!r}] must be a non-empty list of values")
    fields = list(grid)
    return [dict(zip(fields, combo, strict=True)) for combo in itertools.product(*grid.values())]


class Experiment:
    """``runs`` Monte Carlo runs of ``scenario`` at every point of ``grid`` (field path → values)."""

    def __init__(
        self,
        scenario: Scenario | Mapping[str, Any] | str | Path,
        *,
        runs: int | None = None,
        seed: int | None = None,
        engine: str | None = None,
        grid: Mapping[str, Sequence[Any]] | None = None,
        batch_runs: int | None = None,
        task_runs: int | None = None,
    ) -> None:
        base = load_scenario(scenario) if seed is None else load_scenario(scenario, seed=seed)
        defaults = base.section("run")
        self.seed = check_int("seed", defaults["seed"] if seed is None else seed, minimum=0)
        self.runs = check_int("runs", defaults["runs"] if runs is None else runs, minimum=1)
        self.engine = defaults["engine"] if engine is None else engine
        if self.engine not in ("fast", "des"):
            raise ConfigError(f"engine must be 'des' or 'fast', got {self.engine!r}")
        self.batch_runs = check_int(
            "batch_runs", defaults["batch_runs"] if batch_runs is None else batch_runs, minimum=1
        )
        _grid_points(grid or {})  # reject non-list axes before copying them
        self.grid = {**base.spec["sweep"], **{k: list(v) for k, v in (grid or {}).items()}}
        for field in self.grid:
            if field.split(".")[0] in ("run", "sweep"):
                raise ConfigError(f"cannot sweep {field}: runs, seed and engine belong to the experiment")
        self.labels = _grid_points(self.grid)
        spec = base.to_dict(resolved=True)  # clocks drawn once: every point shares them
        spec["sweep"] = {}  # a point is one scenario
        self.points = []
        for label in self.labels:
            point = spec
            for field, value in label.items():
                point = set_field(point, field, value)
            self.points.append(load_scenario(point, seed=self.seed))
        self.scenario = base
        unit = self.batch_runs if self.engine == "fast" else 1
        if task_runs is None:
            per_unit = max(_estimated_run_s(p, self.engine, self.batch_runs) for p in self.points)
            task_runs = unit * max(1, math.ceil(TARGET_TASK_S / per_unit))
        self.task_runs = check_int("task_runs", task_runs, minimum=1)
        if self.task_runs % unit:
            raise ConfigError(f"task_runs must be a multiple of batch_runs ({unit}) for the fast engine")
        self.tasks = [
            Task(p, b, start, min(start + self.task_runs, self.runs))
            for p in range(len(self.points))
            for b, start in enumerate(range(0, self.runs, self.task_runs))
        ]

    # -- identity, for resuming --------------------------------------------------
    def identity(self) -> dict[str, Any]:
        """What fixes the tables: a directory holds one experiment."""
        try:
            text = json.dumps(
                {
                    "scenario": self.scenario.to_dict(resolved=True),
                    "grid": self.grid,
                    "seed": self.seed,
                    "runs": self.runs,
                    "engine": self.engine,
                    "batch_runs": self.batch_runs,
                    "task_runs": self.task_runs,
                }
            )
        except TypeError:
            raise ConfigError(
                "estimator.weights: a callable cannot be stored in a results directory; "
                "use 'unit' or 'inverse_variance' (or netsim.run for custom rules)"
            ) from None
        return json.loads(text)

    def point_seed(self, point: int) -> np.random.SeedSequence:
        return rng.seed_sequence(self.seed, "point", point)

    def pending(self, out: Path) -> list[Task]:
        return [t for t in self.tasks if not (out / t.name / "meta.json").exists()]

    def _prepare(self, out: Path) -> dict[str, Any]:
        out.mkdir(parents=True, exist_ok=True)
        manifest_path = out / "manifest.json"
        identity = self.identity()
        if manifest_path.exists():
            try:
                old = json.loads(manifest_path.read_text(encoding="utf-8"))
            except json.JSONDecodeError:
                raise ConfigError(
                    f"{manifest_path} is not valid JSON; remove it or choose another --out"
                ) from None
            if old.get("identity") != identity:
                diff = sorted(k for k in identity if old.get("identity", {}).get(k) != identity[k])
                raise ConfigError(
                    f"{out} holds a different experiment (differs in {', '.join(diff)}); choose another --out"
                )
            manifest = old
        else:
            if any(out.iterdir()):
                raise ConfigError(f"{out} is not empty and has no manifest.json; choose another --out")
            manifest = {
                "identity": identity,
                "labels": self.labels,
                "versions": _versions(),
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "timing": {"sessions": []},
            }
        for stale in out.glob("point-*/.batch-*.tmp"):  # left by a killed run
            shutil.rmtree(stale, ignore_errors=True)
        manifest["status"] = "running"
        _write_json(manifest_path, manifest)
        return manifest

    # -- running ---------------------------------------------------------------
    def run(
        self,
        out: str | Path,
        *,
        executor: str = "serial",
        workers: int | None = None,
        address: str | None = None,
        quiet: bool = False,
    ) -> Path:
        """Run every pending task into ``out``; returns ``out``. Raises ``Interrupted`` on Ctrl-C."""
        if executor not in EXECUTORS:
            raise ConfigError(f"executor must be one of {list(EXECUTORS)}, got {executor!r}")
        if workers is not None:
            check_int("workers", workers, minimum=1)
        if address is not None and executor != "dask":
            raise ConfigError("address is only used with executor = 'dask'")
        out = Path(out)
        manifest = self._prepare(out)
        todo = self.pending(out)
        t0 = time.perf_counter()
        done_runs = sum(t.stop - t.start for t in self.tasks) - sum(t.stop - t.start for t in todo)
        bar = _progress(sum(t.stop - t.start for t in self.tasks), done_runs, quiet)
        walls: list[float] = []
        try:
            for task, wall in self._dispatch(todo, out, executor, workers, address):
                walls.append(wall)
                bar.update(task.stop - task.start)
        except KeyboardInterrupt:
            raise Interrupted(len(self.tasks) - len(self.pending(out)), len(self.tasks)) from None
        finally:
            bar.close()
            session = {
                "executor": executor,
                "workers": workers,
                "tasks": len(walls),
                "wall_s": time.perf_counter() - t0,
                "task_s": sum(walls),
            }
            manifest["timing"]["sessions"].append(session)
            manifest["status"] = "complete" if not self.pending(out) else "incomplete"
            _write_json(out / "manifest.json", manifest)
        return out

    def _dispatch(
        self, todo: list[Task], out: Path, executor: str, workers: int | None, address: str | None
    ) -> Iterator[tuple[Task, float]]:
        specs = [p.to_dict(resolved=True) for p in self.points]  # once per point, not per task
        args = [
            (
                specs[t.point],
                self.point_seed(t.point),
                self.engine,
                self.batch_runs,
                t,
                str(out),
            )
            for t in todo
        ]
        if not args:
            return
        if executor == "serial":
            for a in args:
                yield _execute(*a)
        elif executor == "process":
            yield from _process_pool(args, workers or os.cpu_count() or 1)
        else:
            yield from _dask(args, workers, address)


def _process_pool(args: list[tuple[Any, ...]], workers: int) -> Iterator[tuple[Task, float]]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(args)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_ignore_sigint,
    )
    try:
        futures = [pool.submit(_execute, *a) for a in args]
        for f in as_completed(futures):
            yield f.result()
    finally:  # Ctrl-C or an error: drop what has not started, let running batches land
        pool.shutdown(wait=True, cancel_futures=True)


def _dask(
    args: list[tuple[Any, ...]], workers: int | None, address: str | None
) -> Iterator[tuple[Task, float]]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError("executor 'dask' needs dask.distributed: pip install 'clocknet[dask]'") from None
    import logging

    cluster = None
    if address is None:
        cluster = LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"address: cannot reach the Dask scheduler at {address} ({exc})") from None
    futures: list[Any] = []
    try:
        futures = [client.submit(_execute, *a, pure=False) for a in args]
        for f in as_completed(futures):
            yield f.result()
    finally:  # Ctrl-C or an error: cancel what is left, close what we opened
        client.cancel(futures)
        client.close()
        if cluster is not None:
            cluster.close()


def _progress(total: int, initial: int, quiet: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="run",
        desc="runs",
        disable=quiet or not sys.stderr.isatty(),
        dynamic_ncols=True,
    )


# -- reading results back ------------------------------------------------------------
def read_table(out: str | Path, table: str = "estimates", point: int = 0) -> pd.DataFrame:
    """One table of one grid point, all completed batches, in run order."""
    if table not in TABLES:
        raise ConfigError(f"table must be one of {list(TABLES)}, got {table!r}")
    files = sorted(Path(out).glob(f"point-{point:03d}/batch-*/{table}.parquet"))
    if not files:
        raise ConfigError(f"{out}: no completed batches for point {point}")
    frames = [pd.read_parquet(f) for f in files]
    return pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]


def read_scenario(out: str | Path, point: int = 0) -> Scenario:
    """The scenario of grid point ``point``, rebuilt from the manifest."""
    path = Path(out) / "manifest.json"
    if not path.is_file():
        raise ConfigError(f"{out} has no manifest.json: not an experiment directory")
    manifest = json.loads(path.read_text(encoding="utf-8"))
    spec = manifest["identity"]["scenario"]
    for field, value in manifest["labels"][point].items():
        spec = set_field(spec, field, value)
    return load_scenario(spec, seed=manifest["identity"]["seed"])


def read_results(out: str | Path, point: int = 0) -> Results:
    """All four tables of a grid point as ``Results``."""
    manifest = json.loads((Path(out) / "manifest.json").read_text(encoding="utf-8"))
    tables = {name: read_table(out, name, point) for name in TABLES}
    return Results(read_scenario(out, point), manifest["identity"]["engine"], **tables)
