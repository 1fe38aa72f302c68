"""Fly Monte Carlo campaigns: every local core, or a Dask cluster; resumable; nothing lost.

:func:`run_campaign` draws ``n`` encounters from an
:class:`~evade.campaign.distribution.EncounterDistribution` and flies each one
TWICE from identical conditions: with avoidance on (``_on`` columns) and off,
the unequipped baseline flying its course (``_off`` columns,
``scenario.with_changes(avoidance=False)``). One Parquet row per encounter:
``encounter`` (index), ``seed``, ``status`` (``"ok"`` / ``"error"``),
``error`` (message), the sampled parameters flattened
(:func:`~evade.campaign.distribution.encounter_parameters`), ``scenario_json``
(the full scenario, so any row can be re-flown alone:
:func:`scenario_for_encounter`) and the metrics of both runs
(:func:`~evade.campaign.daa_metrics.encounter_metrics`, plus ``wall_s``).

Where it runs
-------------
* ``workers=None`` (default): a process pool with one worker per core
  (``os.cpu_count()``), ``spawn`` context (no fork of a parent holding
  threads, the same start-up on every OS). The parent first flies a 1 s
  encounter, which compiles the numba kernels or loads them from the disk
  cache, so the workers only load the cache.
* ``workers=1``: in the calling process (no pool; for debugging).
* ``scheduler="tcp://host:8786"`` (or a ``distributed.Client``): on a Dask
  cluster (``pip install evade[campaign]``); every worker needs ``evade``
  installed. The rows are identical to a local run's (the timing columns
  aside, :data:`~evade.campaign.daa_metrics.TIMING_METRICS`).

The eq. (7) tracking gain is designed once per trim and cached
(:func:`evade.control.cached_tracking_gain`, in memory and on disk): designing
it costs 0.15-2 s, longer than flying an encounter, and the distribution
samples cruise speed and altitude on a grid so that each gain is designed once
per machine and code version.

Storage, interrupts, resume
---------------------------
Finished rows are appended to ``<out>.parts/part-*.parquet`` every few rows
(each part written to a temporary name and renamed, so a part is whole or
absent); at the end, or on Ctrl-C, the parts are merged into ``<out>`` (again
via a temporary file and an atomic rename) and removed. Killing the process
hard leaves the parts, which the next run reads. ``resume=True`` keeps every
``"ok"`` row and flies the rest (missing and ``"error"`` rows, so a transient
failure is retried); ``<out stem>.campaign.json`` records the seed,
distribution and thresholds, and resuming with different ones is refused.
Without ``resume`` (or ``overwrite``) existing results are never replaced.

Failures
--------
An encounter that raises becomes a row with ``status = "error"`` and the
message; its seed is in the summary. A worker process that dies (segfault,
``os._exit``, out of memory) breaks a process pool: every encounter that was
queued or in flight at that moment is re-flown alone in a fresh one-worker
pool, which identifies the encounter that kills its worker (row ``"error"``,
"worker process died") while the others complete normally. On Dask the
scheduler re-runs the tasks of a lost worker and gives up on a task that has
killed ``distributed.scheduler.allowed-failures`` workers (``KilledWorker``),
which becomes an ``"error"`` row the same way.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import math
import multiprocessing
import os
import signal
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import ConfigError
from .daa_metrics import (
    DEFAULT_NMAC,
    DEFAULT_WELL_CLEAR,
    Threshold,
    encounter_metrics,
    metric_types,
    parse_threshold,
)
from .distribution import (
    EncounterDistribution,
    encounter_parameters,
    encounter_seed,
    sample_encounter,
)

FORMAT_VERSION = 1
RESULTS_NAME = "encounters.parquet"
PAIRED_RUNS = (("_on", True), ("_off", False))
"""(column suffix, avoidance) of the two flights of every campaign encounter."""

_ARROW_TYPES = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(),
                "str": pa.string()}

# ----------------------------------------------------------------------------------------
# worker processes


def prepare_process(warm: bool = False) -> None:
    """Set up the current process to fly campaign encounters (idempotent).

    The tracking-gain design is cached by :func:`evade.control.cached_tracking_gain`
    (in memory and on disk), so each worker designs each gain at most once.
    ``warm=True`` flies a 1 s encounter, which compiles the numba kernels or
    loads them from the disk cache.
    """
    if warm:
        warm_up()


def warm_up(distribution: EncounterDistribution | None = None) -> float:
    """Fly a 1 s encounter with and without avoidance; return the seconds it took."""
    from ..sim import simulate

    started = time.perf_counter()
    scenario = sample_encounter(distribution, 0).with_changes(duration_s=1.0)
    simulate(scenario)
    simulate(scenario.with_changes(avoidance=False))
    return time.perf_counter() - started


def _pool_initializer() -> None:
    # Ctrl-C is the parent's business: it stops the pool and keeps what finished
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    prepare_process()


def _describe_error(error: BaseException) -> str:
    frames = traceback.extract_tb(error.__traceback__)
    where = ""
    if frames:
        last = frames[-1]
        where = f" (at {Path(last.filename).name}:{last.lineno})"
    message = " ".join(str(error).split())
    return f"{type(error).__name__}: {message}{where}"


def fly_task(task: dict) -> dict:
    """Fly one task in the current process; never raises for a failing encounter.

    ``task``: ``scenario_json`` (str), ``runs`` ((suffix, avoidance), ...),
    ``nmac`` and ``well_clear`` (:class:`Threshold`), optional ``fault``
    (test hook: ``"raise"`` raises inside the task, ``"crash"`` kills the
    worker process with ``os._exit``). Returns the metrics keyed
    ``<metric><suffix>`` plus ``status`` and ``error``.
    """
    from ..sim import scenario_from_dict, simulate

    prepare_process()
    out = {"status": "ok", "error": None}
    try:
        fault = task.get("fault")
        if fault == "crash":
            os._exit(70)
        if fault == "raise":
            raise RuntimeError("injected failure (fault_injection test hook)")
        scenario = scenario_from_dict(json.loads(task["scenario_json"]))
        for suffix, avoidance in task["runs"]:
            flown = scenario if scenario.avoidance == avoidance else \
                scenario.with_changes(avoidance=avoidance)
            started = time.perf_counter()
            result = simulate(flown)
            wall = time.perf_counter() - started
            metrics = encounter_metrics(result, task["nmac"], task["well_clear"])
            metrics["wall_s"] = wall
            out.update({f"{key}{suffix}": value for key, value in metrics.items()})
    except Exception as error:  # reported in the row, by seed
        out = {"status": "error", "error": _describe_error(error)}
    return out


# ----------------------------------------------------------------------------------------
# execution backends


class Job(NamedTuple):
    """One unit of work: ``key`` (row key), ``task`` (for :func:`fly_task`), ``row``
    (the row's known columns, kept in the parent)."""

    key: int
    task: dict
    row: dict


@dataclass
class ExecutionStats:
    backend: str
    workers: int
    started: float = field(default_factory=time.perf_counter)
    arrivals: list = field(default_factory=list)  # (seconds since start, result)
    crashes: int = 0

    @property
    def wall_s(self) -> float:
        return time.perf_counter() - self.started


def _error_result(message: str) -> dict:
    return {"status": "error", "error": message}


def _run_in_process(jobs, deliver, tick):
    for job in jobs:
        deliver(job, fly_task(job.task))
        tick()


def _terminate(pool) -> None:
    """Stop ``pool`` now: cancel what is queued, end its worker processes."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            process.terminate()


def _new_pool(workers: int):
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
        initializer=_pool_initializer)


def _isolate(suspects, deliver, tick, stats):
    """Fly the encounters that were in a pool when a worker died, one at a time."""
    with _worker_environment():
        _isolate_inner(suspects, deliver, tick, stats)


def _isolate_inner(suspects, deliver, tick, stats):
    pool = None
    try:
        for job in suspects:
            if pool is None:
                pool = _new_pool(1)
            future = pool.submit(fly_task, job.task)
            try:
                result = future.result()
            except BrokenProcessPool:
                stats.crashes += 1
                result = _error_result("worker process died while flying this encounter "
                                       "(re-flown alone: it kills its worker)")
                _terminate(pool)
                pool = None
            except Exception as error:
                result = _error_result(_describe_error(error))
            deliver(job, result)
            tick()
    finally:
        if pool is not None:
            pool.shutdown(wait=True)


SINGLE_THREAD_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                             "MKL_NUM_THREADS": "1"}
"""Set (unless already set) for the pool's worker processes: one BLAS thread per
worker, as Dask's nanny does, so that W workers do not start W x cores spinning
BLAS threads for their tiny matrices."""


@contextlib.contextmanager
def _worker_environment():
    saved = {key: os.environ.get(key) for key in SINGLE_THREAD_ENVIRONMENT}
    for key, value in SINGLE_THREAD_ENVIRONMENT.items():
        os.environ.setdefault(key, value)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _run_pool(jobs: Iterator[Job], workers: int, deliver, tick, stats):
    with _worker_environment():
        _run_pool_inner(jobs, workers, deliver, tick, stats)


def _run_pool_inner(jobs: Iterator[Job], workers: int, deliver, tick, stats):
    window = 2 * workers + 2
    while True:
        pool = _new_pool(workers)
        inflight: dict = {}
        suspects: list[Job] = []
        exhausted = False
        try:
            while True:
                while not suspects and not exhausted and len(inflight) < window:
                    job = next(jobs, None)
                    if job is None:
                        exhausted = True
                        break
                    try:
                        inflight[pool.submit(fly_task, job.task)] = job
                    except BrokenProcessPool:
                        suspects.append(job)
                if not inflight and not suspects:
                    break
                done, _ = concurrent.futures.wait(
                    inflight, timeout=1.0, return_when=concurrent.futures.FIRST_COMPLETED)
                for future in done:
                    job = inflight.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        suspects.append(job)
                        continue
                    except Exception as error:  # e.g. a task that cannot be pickled
                        result = _error_result(_describe_error(error))
                    deliver(job, result)
                tick()
                if suspects:
                    # the pool is broken: every future still in it fails soon
                    concurrent.futures.wait(inflight, timeout=30.0)
                    for future, job in inflight.items():
                        if future.done() and not future.cancelled() and \
                                future.exception() is None:
                            deliver(job, future.result())
                        else:
                            suspects.append(job)
                    inflight.clear()
                    break
        except BaseException:
            _terminate(pool)
            raise
        pool.shutdown(wait=True)
        if not suspects:
            return
        stats.crashes += 1
        _isolate(suspects, deliver, tick, stats)
        if exhausted:
            return
        # else: a fresh pool goes on with the remaining jobs


def check_scheduler(scheduler) -> None:
    """ConfigError unless ``scheduler`` is None, a ``distributed.Client`` or an address
    (and dask.distributed is installed)."""
    if scheduler is None:
        return
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("scheduler", "needs dask[distributed]: pip install "
                                       "'evade[campaign]'") from None
    if isinstance(scheduler, Client):
        return
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ConfigError("scheduler", f"not a Dask scheduler address: {scheduler!r}")


def _dask_client(scheduler):
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("scheduler", "needs dask[distributed]: pip install "
                                       "'evade[campaign]'") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ConfigError("scheduler", f"not a Dask scheduler address: {scheduler!r}")
    try:
        return Client(scheduler.strip(), set_as_default=False, timeout="20s"), True
    except OSError as error:
        raise ConfigError("scheduler", f"cannot reach {scheduler}: {error}") from None


def _run_dask(jobs: Iterator[Job], scheduler, deliver, tick, stats):
    from distributed import as_completed

    client, owned = _dask_client(scheduler)
    token = uuid.uuid4().hex[:12]
    futures: dict = {}
    try:
        threads = sum(client.nthreads().values()) or 1
        stats.workers = threads
        window = 4 * threads + 2
        pending = as_completed(loop=client.loop)

        def submit() -> bool:
            job = next(jobs, None)
            if job is None:
                return False
            future = client.submit(fly_task, job.task, pure=False,
                                   key=f"evade-fly-{token}-{job.key}")
            futures[future.key] = (future, job)
            pending.add(future)
            return True

        for _ in range(window):
            if not submit():
                break
        for future in pending:
            future, job = futures.pop(future.key)
            try:
                result = future.result()
            except Exception as error:  # KilledWorker, lost worker, cancelled ...
                if type(error).__name__ == "KilledWorker":
                    stats.crashes += 1
                    result = _error_result(f"Dask worker died while flying this encounter "
                                           f"({_describe_error(error)})")
                else:
                    result = _error_result(_describe_error(error))
            future.release()
            deliver(job, result)
            tick()
            submit()
    finally:
        if futures:
            with contextlib.suppress(Exception):
                client.cancel([f for f, _ in futures.values()])
        if owned:
            with contextlib.suppress(Exception):
                client.close()


def execute(jobs: Iterable[Job], *, workers: int | None = None, scheduler=None,
            on_result: Callable[[Job, dict], None], tick: Callable[[], None] = lambda: None,
            ) -> ExecutionStats:
    """Fly ``jobs`` with the chosen backend; ``on_result(job, result)`` per finished job.

    ``result`` is what :func:`fly_task` returned, or an error result for a job
    whose worker died. ``tick`` is called at least once a second (flushing,
    progress).
    """
    jobs = iter(jobs)
    if scheduler is not None:
        stats = ExecutionStats("dask", 0)
        backend = lambda deliver: _run_dask(jobs, scheduler, deliver, tick, stats)  # noqa: E731
    else:
        count = int(workers) if workers is not None else (os.cpu_count() or 1)
        if count < 1:
            raise ConfigError("workers", "must be >= 1")
        stats = ExecutionStats("in-process" if count == 1 else "processes", count)
        if count == 1:
            backend = lambda deliver: _run_in_process(jobs, deliver, tick)  # noqa: E731
        else:
            backend = lambda deliver: _run_pool(jobs, count, deliver, tick, stats)  # noqa: E731

    def deliver(job, result):
        stats.arrivals.append((time.perf_counter() - stats.started, result))
        on_result(job, result)

    backend(deliver)
    return stats


# ----------------------------------------------------------------------------------------
# progress


@contextlib.contextmanager
def _progress(total: int, label: str, enabled: bool):
    """A rich progress bar (stderr) with rate [encounters/s] and time to completion."""
    if not enabled or total <= 0:
        yield lambda advance=1, errors=0: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task):
            speed = task.finished_speed or task.speed
            return Text(f"{speed:6.1f} enc/s" if speed else "   -- enc/s", style="cyan")

    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(bar_width=24),
                        MofNCompleteColumn(), RateColumn(), TextColumn("ETA"),
                        TimeRemainingColumn(), TimeElapsedColumn(),
                        TextColumn("{task.fields[errors]}", style="red"),
                        console=Console(stderr=True), transient=False,
                        speed_estimate_period=60.0)
    with progress:
        task_id = progress.add_task(label, total=total, errors="")

        def advance(count=1, errors=0):
            progress.update(task_id, advance=count,
                            errors=f"{errors} error(s)" if errors else "")

        yield advance


def _say(message: str, enabled: bool) -> None:
    if enabled:
        sys.stderr.write(message.rstrip() + "\n")
        sys.stderr.flush()


# ----------------------------------------------------------------------------------------
# results storage


def _schema_field(name: str, kind: str) -> pa.Field:
    return pa.field(name, _ARROW_TYPES[kind])


def result_schema(leading: dict[str, str], nmac: Threshold, well_clear: Threshold,
                  suffixes=("_on", "_off")) -> pa.Schema:
    """The Parquet schema: ``leading`` columns (name -> kind), then the metrics per suffix."""
    fields = [_schema_field(name, kind) for name, kind in leading.items()]
    types = metric_types(nmac, well_clear)
    for suffix in suffixes:
        fields += [_schema_field(f"{name}{suffix}", kind) for name, kind in types.items()]
    return pa.schema(fields)


def _parameter_kinds(max_bogeys: int) -> dict[str, str]:
    kinds = {"n_bogeys": "int", "host_cruise_speed": "float", "host_altitude": "float",
             "sensor_profile": "str", "duration_s": "float", "horizon": "int"}
    for j in range(max_bogeys):
        for key in ("speed", "incident_angle_deg", "offset_m", "vertical_offset_m",
                    "start_range_m", "closing_speed", "t_cpa_s"):
            kinds[f"bogey{j}_{key}"] = "float"
    kinds["closing_speed"] = "float"
    kinds["t_cpa_s"] = "float"
    return kinds


def _metadata_path(path: Path) -> Path:
    return path.with_name(f"{path.stem}.campaign.json")


class ResultStore:
    """Rows appended as Parquet part files, merged atomically into one file (module doc)."""

    def __init__(self, path, schema: pa.Schema, key: str, flush_rows: int = 32,
                 flush_seconds: float = 5.0):
        self.path = Path(path)
        self.parts = self.path.with_name(self.path.name + ".parts")
        self.schema = schema
        self.key = key
        self.flush_rows = max(1, int(flush_rows))
        self.flush_seconds = float(flush_seconds)
        self.session = uuid.uuid4().hex[:8]
        self.pending: list[dict] = []
        self.count = 0
        self.last_flush = time.monotonic()

    def exists(self) -> bool:
        return self.path.exists() or (self.parts.is_dir() and any(self.parts.glob("*.parquet")))

    def clear(self) -> None:
        if self.path.exists():
            self.path.unlink()
        if self.parts.is_dir():
            for part in self.parts.glob("*"):
                part.unlink()
            self.parts.rmdir()

    def add(self, row: dict) -> None:
        self.pending.append(row)
        self.maybe_flush()

    def maybe_flush(self) -> None:
        if self.pending and (len(self.pending) >= self.flush_rows or
                             time.monotonic() - self.last_flush >= self.flush_seconds):
            self.flush()

    def flush(self) -> None:
        self.last_flush = time.monotonic()
        if not self.pending:
            return
        table = pa.Table.from_pylist(self.pending, schema=self.schema)
        self.parts.mkdir(parents=True, exist_ok=True)
        # named by the flush time, so that sorting the names gives the write order
        name = self.parts / f"part-{time.time_ns():020d}-{self.session}-{self.count:06d}.parquet"
        _write_atomic(table, name)
        self.count += 1
        self.pending = []

    def read(self) -> pa.Table | None:
        """Every stored row (file and parts), the last one of each key, sorted by key."""
        tables = []
        files = [self.path] if self.path.exists() else []
        if self.parts.is_dir():
            files += sorted(self.parts.glob("part-*.parquet"))
        for file in files:
            table = pq.read_table(file)
            try:
                tables.append(table.select(self.schema.names).cast(self.schema))
            except (KeyError, ValueError, pa.ArrowInvalid) as error:
                raise ConfigError(str(file), f"results written by another evade version or "
                                             f"other settings ({error})") from None
        if not tables:
            return None
        table = pa.concat_tables(tables)
        keys = table[self.key].to_numpy()
        # keep the last row of each key (a resumed retry replaces an error row)
        _, first_from_end = np.unique(keys[::-1], return_index=True)
        keep = np.sort(len(keys) - 1 - first_from_end)
        table = table.take(pa.array(keep))
        order = np.argsort(table[self.key].to_numpy(), kind="stable")
        return table.take(pa.array(order))

    def consolidate(self) -> pa.Table | None:
        """Flush, merge everything into ``path`` atomically, remove the parts."""
        self.flush()
        table = self.read()
        if table is None:
            return None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _write_atomic(table, self.path)
        if self.parts.is_dir():
            for part in self.parts.glob("*"):
                part.unlink()
            with contextlib.suppress(OSError):
                self.parts.rmdir()
        return table


def _write_atomic(table: pa.Table, path: Path) -> None:
    path = Path(path)
    temporary = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    pq.write_table(table, temporary)
    os.replace(temporary, path)


def _to_pandas(table: pa.Table):
    """pandas with nullable integer and boolean columns (the same dtypes whether or not
    a column holds nulls, e.g. the metrics of error rows)."""
    import pandas as pd

    mapping = {pa.int64(): pd.Int64Dtype(), pa.bool_(): pd.BooleanDtype()}
    return table.to_pandas(types_mapper=mapping.get)


def _results_file(path) -> Path:
    path = Path(path)
    if path.is_dir() and not path.name.endswith(".parts"):
        candidate = path / RESULTS_NAME
        if candidate.exists() or (path / (RESULTS_NAME + ".parts")).is_dir():
            return candidate
        for name in ("sweep.parquet",):
            if (path / name).exists():
                return path / name
    if path.name.endswith(".parts"):
        return path.with_name(path.name[:-len(".parts")])
    return path


def load_results(path):
    """The results table (pandas) of a campaign or sweep: its Parquet file, its
    ``.parts`` folder left by an interrupted run, or the output folder holding them."""
    file = _results_file(path)
    parts = file.with_name(file.name + ".parts")
    tables = []
    if file.exists():
        tables.append(pq.read_table(file))
    if parts.is_dir():
        tables += [pq.read_table(p) for p in sorted(parts.glob("part-*.parquet"))]
    if not tables:
        raise ConfigError(str(path), "no results file found")
    table = pa.concat_tables(tables, promote_options="default")
    frame = _to_pandas(table)
    key = "encounter" if "encounter" in frame.columns else "run"
    if key in frame.columns:
        frame = frame.drop_duplicates(key, keep="last").sort_values(key)
    return frame.reset_index(drop=True)


def scenario_for_encounter(parquet_path, seed: int, avoidance: bool = True):
    """The scenario of the campaign encounter with ``seed``, to re-fly it alone.

    ``parquet_path``: a campaign's results file (or its folder). With
    ``avoidance=False`` the unequipped baseline of the same encounter.
    ``simulate(scenario_for_encounter(path, seed))`` reproduces the row's
    ``_on`` metrics exactly, and with ``avoidance=False`` its ``_off``
    metrics (timing columns aside).
    """
    from ..sim import scenario_from_dict

    file = _results_file(parquet_path)
    parts = file.with_name(file.name + ".parts")
    sources = ([file] if file.exists() else []) + (
        sorted(parts.glob("part-*.parquet")) if parts.is_dir() else [])
    if not sources:
        raise ConfigError(str(parquet_path), "no campaign results file found")
    found = None
    for source in sources:
        try:
            table = pq.read_table(source, columns=["seed", "scenario_json"],
                                  filters=[("seed", "==", int(seed))])
        except (KeyError, pa.ArrowInvalid):
            raise ConfigError(str(source), "not a campaign results file (needs the seed "
                                           "and scenario_json columns)") from None
        if table.num_rows:
            found = table["scenario_json"][table.num_rows - 1].as_py()
    if found is None:
        raise ConfigError("encounter", f"no encounter with seed {seed} in {file}")
    scenario = scenario_from_dict(json.loads(found))
    if bool(avoidance) != scenario.avoidance:
        scenario = scenario.with_changes(avoidance=bool(avoidance))
    return scenario


# ----------------------------------------------------------------------------------------
# campaigns


@dataclass
class CampaignResult:
    """What :func:`run_campaign` returns."""

    table: object  # pandas.DataFrame, one row per encounter
    aggregates: dict
    path: Path
    metadata_path: Path
    wall_s: float  # this session
    new_encounters: int  # flown in this session
    errors: list[dict]  # {"encounter", "seed", "error"} of every error row
    stats: dict


def _threshold_record(threshold: Threshold) -> dict:
    return {"name": threshold.name, "horizontal_m": threshold.horizontal_m,
            "vertical_m": threshold.vertical_m}


def _check_resumable(metadata: dict, expected: dict, path: Path) -> None:
    for key in ("seed", "distribution", "nmac", "well_clear", "format"):
        if metadata.get(key) != expected.get(key):
            raise ConfigError("resume", f"{path} was run with another {key} "
                                        f"({metadata.get(key)!r}); use another --out or "
                                        "--overwrite")


def session_throughput(stats: ExecutionStats, suffixes=("_on", "_off")) -> dict:
    """Steps per wall second of one execution (whole, and after the first result)."""
    wall = stats.wall_s
    ok = [(t, r) for t, r in stats.arrivals if r.get("status") == "ok"]
    steps = {s: sum(int(r.get(f"steps{s}") or 0) for _, r in ok) for s in suffixes}
    flight = {s: sum(float(r.get(f"wall_s{s}") or 0.0) for _, r in ok) for s in suffixes}
    total = sum(steps.values())
    out = {
        "wall_s": wall, "encounters": len(stats.arrivals), "backend": stats.backend,
        "workers": stats.workers,
        "startup_s": stats.arrivals[0][0] if stats.arrivals else None,
        "steps": steps,
        "encounter_steps_per_s": steps.get("_on", 0) / wall if wall > 0 and ok else None,
        "total_steps_per_s": total / wall if wall > 0 and ok else None,
        "steps_per_cpu_s": {s: (steps[s] / flight[s] if flight[s] > 0 else None)
                            for s in suffixes},
    }
    if len(ok) >= 2:
        first_t = ok[0][0]
        later = ok[1:]
        span = later[-1][0] - first_t
        on_later = sum(int(r.get("steps_on") or 0) for _, r in later)
        all_later = sum(int(r.get(f"steps{s}") or 0) for _, r in later for s in suffixes)
        out["steady_encounter_steps_per_s"] = on_later / span if span > 0 else None
        out["steady_total_steps_per_s"] = all_later / span if span > 0 else None
    return out


def campaign_jobs(distribution: EncounterDistribution, seed: int, indices: Iterable[int],
                  nmac: Threshold, well_clear: Threshold, runs=PAIRED_RUNS,
                  faults: dict[int, str] | None = None) -> Iterator[Job]:
    """The jobs of encounters ``indices`` (sampled lazily, in the parent)."""
    faults = faults or {}
    for index in indices:
        encounter = encounter_seed(seed, index)
        scenario = sample_encounter(distribution, encounter, name=f"encounter-{index}")
        scenario_json = scenario.model_dump_json()
        row = {"encounter": int(index), "seed": int(encounter),
               **encounter_parameters(scenario, distribution.max_bogeys),
               "scenario_json": scenario_json}
        task = {"scenario_json": scenario_json, "runs": tuple(runs), "nmac": nmac,
                "well_clear": well_clear, "fault": faults.get(int(index))}
        yield Job(int(index), task, row)


def run_campaign(distribution: EncounterDistribution | None = None, n: int = 1000,
                 seed: int = 0, *, out_path=RESULTS_NAME, workers: int | None = None,
                 scheduler=None, resume: bool = False, overwrite: bool = False,
                 progress: bool = True, nmac=DEFAULT_NMAC, well_clear=DEFAULT_WELL_CLEAR,
                 n_bootstrap: int = 2000, fault_injection: dict[int, str] | None = None,
                 ) -> CampaignResult:
    """Fly encounters ``0 .. n-1`` of campaign ``seed`` (module doc) and aggregate them.

    ``out_path``: the Parquet results file (its folder is created);
    ``workers``: local processes (default: every core; 1 = in this process);
    ``scheduler``: a Dask scheduler address or ``distributed.Client`` (then
    ``workers`` is ignored); ``resume``: keep the ``"ok"`` rows already in
    ``out_path`` and fly the rest; ``overwrite``: discard existing results;
    ``nmac`` / ``well_clear``: thresholds (:func:`parse_threshold`);
    ``fault_injection``: test hook, ``{encounter index: "raise" | "crash"}``.

    Ctrl-C stops the campaign, keeps every finished encounter in ``out_path``
    and re-raises ``KeyboardInterrupt``.
    """
    from .aggregate import aggregate

    distribution = distribution if distribution is not None else EncounterDistribution()
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise ConfigError("n", "must be an integer >= 1")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ConfigError("seed", "must be an integer >= 0")
    if workers is not None and int(workers) < 1:
        raise ConfigError("workers", "must be >= 1")
    check_scheduler(scheduler)
    nmac = parse_threshold(nmac, "nmac")
    well_clear = parse_threshold(well_clear, "well_clear")
    path = Path(out_path)
    if path.exists() and path.is_dir():
        path = path / RESULTS_NAME
    metadata_path = _metadata_path(path)
    leading = {"encounter": "int", "seed": "int", "status": "str", "error": "str",
               **_parameter_kinds(distribution.max_bogeys), "scenario_json": "str"}
    schema = result_schema(leading, nmac, well_clear)
    store = ResultStore(path, schema, key="encounter")
    expected = {"format": FORMAT_VERSION, "kind": "campaign", "seed": int(seed),
                "distribution": json.loads(distribution.model_dump_json()),
                "nmac": _threshold_record(nmac), "well_clear": _threshold_record(well_clear)}

    done: set[int] = set()
    metadata = dict(expected, n=int(n), sessions=[])
    if store.exists() or metadata_path.exists():
        if overwrite:
            store.clear()
            metadata_path.unlink(missing_ok=True)
        elif not resume:
            raise ConfigError("out", f"{path} already holds campaign results: --resume "
                                     "(resume=True) continues it, --overwrite "
                                     "(overwrite=True) replaces it")
        else:
            if metadata_path.exists():
                old = json.loads(metadata_path.read_text())
                _check_resumable(old, expected, path)
                metadata["sessions"] = old.get("sessions", [])
                metadata["n"] = max(int(n), int(old.get("n", n)))
            existing = store.read()
            if existing is not None:
                status = existing["status"].to_pylist()
                keys = existing["encounter"].to_pylist()
                done = {k for k, s in zip(keys, status, strict=True) if s == "ok"}
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_json_atomic(metadata_path, metadata)

    todo = [i for i in range(int(n)) if i not in done]
    count = len(todo)
    if workers is None and scheduler is None:
        workers = os.cpu_count() or 1
    if workers is not None and scheduler is None:
        workers = max(1, min(int(workers), max(count, 1)))
    errors_seen = 0
    interrupted = False
    stats = ExecutionStats("none", 0)
    started = time.perf_counter()
    if done:
        _say(f"resume: {len(done)} of {n} encounters already flown, {count} to go", progress)
    try:
        if count:
            warm_up(distribution)  # compile or load the numba cache once, before workers
            with _progress(count, f"campaign seed {seed}", progress) as advance:
                def on_result(job: Job, result: dict) -> None:
                    nonlocal errors_seen
                    row = {**job.row, **result}
                    if result.get("status") != "ok":
                        errors_seen += 1
                    store.add(row)
                    advance(1, errors_seen)

                stats = execute(
                    campaign_jobs(distribution, int(seed), todo, nmac, well_clear,
                                  faults=fault_injection),
                    workers=workers, scheduler=scheduler, on_result=on_result,
                    tick=store.maybe_flush)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        table = store.consolidate()
        wall = time.perf_counter() - started
        throughput = session_throughput(stats) if stats.arrivals else {}
        metadata["sessions"].append({
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "wall_s": wall,
            "encounters": len(stats.arrivals), "backend": stats.backend,
            "workers": stats.workers, "interrupted": interrupted,
            "encounter_steps_per_s": throughput.get("encounter_steps_per_s"),
            "total_steps_per_s": throughput.get("total_steps_per_s"),
        })
        _write_json_atomic(metadata_path, metadata)
        if interrupted:
            kept = table.num_rows if table is not None else 0
            _say(f"interrupted: {kept} finished encounter(s) kept in {path}; resume "
                 "(--resume) continues the campaign", True)
    frame = _to_pandas(table) if table is not None else None
    errors = []
    if frame is not None:
        bad = frame[frame["status"] != "ok"]
        errors = [{"encounter": int(r.encounter), "seed": int(r.seed), "error": r.error}
                  for r in bad.itertuples()]
    aggregates = aggregate(frame, n_bootstrap=n_bootstrap) if frame is not None else {}
    aggregates.update({
        "wall_s": wall, "new_encounters": len(stats.arrivals),
        "encounter_steps_per_s": throughput.get("encounter_steps_per_s"),
        "total_steps_per_s": throughput.get("total_steps_per_s"),
        "startup_s": throughput.get("startup_s"),
        "backend": stats.backend, "workers": stats.workers,
        "seed": int(seed), "results": str(path),
    })
    if errors:
        shown = ", ".join(f"seed {e['seed']} (encounter {e['encounter']}: {e['error']})"
                          for e in errors[:5])
        more = f" and {len(errors) - 5} more" if len(errors) > 5 else ""
        _say(f"{len(errors)} encounter(s) failed: {shown}{more}", progress)
    return CampaignResult(table=frame, aggregates=aggregates, path=path,
                          metadata_path=metadata_path, wall_s=wall,
                          new_encounters=len(stats.arrivals), errors=errors,
                          stats=throughput)


def _write_json_atomic(path: Path, data: dict) -> None:
    temporary = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    temporary.write_text(json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")
    os.replace(temporary, path)


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


# ----------------------------------------------------------------------------------------
# benchmark


def bench_campaign(n: int = 200, seed: int = 2026, *, workers: int | None = None,
                   scheduler=None, progress: bool = True, out_dir=None) -> dict:
    """Campaign throughput: closed-loop encounter-steps per wall second.

    Two cases over the same ``n`` encounters of the default distribution:
    ``equipped`` flies only the avoidance-on run of each encounter (the
    figure the issue's target refers to: sensing, tracking, planning, control
    and plant every step); ``paired`` is a real campaign (on + off, written to
    Parquet, aggregated). ``*_steps_per_s`` count wall time from the start
    (pool start-up included); ``steady_*`` from the first finished encounter.
    """
    import tempfile

    results: dict = {"n": int(n), "seed": int(seed),
                     "cores": os.cpu_count(), "cases": {}}
    warm_up()
    label = "bench (equipped only)"
    with _progress(int(n), label, progress) as advance:
        stats = execute(
            campaign_jobs(EncounterDistribution(), int(seed), range(int(n)),
                          parse_threshold(DEFAULT_NMAC), parse_threshold(DEFAULT_WELL_CLEAR),
                          runs=(("_on", True),)),
            workers=workers, scheduler=scheduler,
            on_result=lambda job, result: advance(1))
    equipped = session_throughput(stats, suffixes=("_on",))
    results["cases"]["equipped"] = {
        "encounters": equipped["encounters"], "workers": equipped["workers"],
        "wall_s": equipped["wall_s"], "startup_s": equipped["startup_s"],
        "steps_on": equipped["steps"]["_on"], "steps_off": 0,
        "encounter_steps_per_s": equipped["encounter_steps_per_s"],
        "steady_encounter_steps_per_s": equipped.get("steady_encounter_steps_per_s"),
        "total_steps_per_s": equipped["total_steps_per_s"],
        "steps_per_cpu_s_on": equipped["steps_per_cpu_s"]["_on"],
    }
    with tempfile.TemporaryDirectory(prefix="evade-bench-", dir=out_dir) as folder:
        campaign = run_campaign(None, int(n), int(seed), out_path=Path(folder) / RESULTS_NAME,
                                workers=workers, scheduler=scheduler, progress=progress)
    paired = campaign.stats
    results["cases"]["paired"] = {
        "encounters": paired.get("encounters"), "workers": paired.get("workers"),
        "wall_s": paired.get("wall_s"), "startup_s": paired.get("startup_s"),
        "steps_on": paired.get("steps", {}).get("_on"),
        "steps_off": paired.get("steps", {}).get("_off"),
        "encounter_steps_per_s": paired.get("encounter_steps_per_s"),
        "steady_encounter_steps_per_s": paired.get("steady_encounter_steps_per_s"),
        "total_steps_per_s": paired.get("total_steps_per_s"),
        "steady_total_steps_per_s": paired.get("steady_total_steps_per_s"),
        "steps_per_cpu_s_on": paired.get("steps_per_cpu_s", {}).get("_on"),
        "steps_per_cpu_s_off": paired.get("steps_per_cpu_s", {}).get("_off"),
    }
    results["target_encounter_steps_per_s"] = 30000
    results["encounter_steps_per_s"] = results["cases"]["equipped"]["encounter_steps_per_s"]
    results["total_steps_per_s"] = results["cases"]["paired"]["total_steps_per_s"]
    steps = results["cases"]["equipped"]["steps_on"]
    results["mean_steps_per_encounter"] = steps / n if n else None
    rate = results["encounter_steps_per_s"]
    results["encounters_per_hour"] = (rate / (steps / n) * 3600) if rate and steps else None
    return results
