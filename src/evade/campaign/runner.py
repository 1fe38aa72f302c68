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

It runs where :mod:`evade.campaign.executor` runs things (every local core
by default, one process, or a Dask cluster; the rows are identical, the timing
columns aside, :data:`~evade.campaign.daa_metrics.TIMING_METRICS`) and stores
rows as :mod:`evade.campaign.store` does (part files, atomic consolidation, a
lock on the output folder, provenance). The parent first flies a 1 s
encounter, which compiles the numba kernels or loads them from the disk cache,
so the workers only load the cache.

The eq. (7) tracking gain is designed once per trim and cached
(:func:`evade.control.cached_tracking_gain`, in memory and on disk): designing
it costs 0.15-2 s, longer than flying an encounter, and the distribution
samples cruise speed and altitude on a grid so that each gain is designed once
per machine and code version.

Interrupts and resume
---------------------
Ctrl-C keeps every finished encounter; killing the process hard leaves the
parts, which the next run reads. ``resume=True`` keeps every ``"ok"`` row and
flies the rest (missing and ``"error"`` rows, so a transient failure is
retried). ``<out stem>.campaign.json`` records the seed, distribution and
thresholds; resuming is refused when it is missing, unreadable or different.
Without ``resume`` (or ``overwrite``) existing results are never replaced.

Failures
--------
An encounter that raises becomes a row with ``status = "error"`` and the
message; its seed is in the summary. A worker that dies is isolated by the
executor and its encounter becomes an ``"error"`` row ("worker process died").
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..errors import ConfigError
from ..sim.scenario import check_seed
from .daa_metrics import (
    DEFAULT_NMAC,
    DEFAULT_WELL_CLEAR,
    ORACLE_METRICS,
    Threshold,
    encounter_metrics,
    metric_types,
    oracle_metrics,
    parse_threshold,
)
from .distribution import (
    EncounterDistribution,
    encounter_parameters,
    encounter_seed,
    motion_parameter_kinds,
    sample_encounter,
)
from .executor import (
    ExecutionStats,
    Job,
    check_scheduler,
    connected,
    describe_error,
    execute,
    progress_bar,
    say,
)
from .store import (
    OutputLock,
    ResultStore,
    metadata_path,
    read_metadata,
    read_parquet,
    results_file,
    schema_of,
    to_pandas,
    write_json_atomic,
)

FORMAT_VERSION = 1
RESULTS_NAME = "encounters.parquet"
MAX_ENCOUNTERS = 10_000_000
"""Largest campaign (``--n``): about 400 core-days at today's throughput, far beyond any
machine this runs on, and small enough that the bookkeeping stays in memory."""
PAIRED_RUNS = (("_on", None), ("_off", "none"))
"""(column suffix, strategy) of the two flights of every campaign encounter: the sampled
scenario's own strategy (None) and the unequipped baseline (``"none"``)."""


def strategy_suffix(name: str) -> str:
    """The column suffix of strategy ``name`` in a comparison (``"potential-field"`` ->
    ``"_potential_field"``)."""
    return "_" + name.replace("-", "_")


def flown_scenario(scenario, strategy: str | None):
    """``scenario`` flown with ``strategy`` (None: as it is)."""
    if strategy is None:
        return scenario
    if scenario.avoidance and scenario.strategy == strategy:
        return scenario
    return scenario.with_changes(avoidance=True, strategy=strategy)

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


def fly_task(task: dict) -> dict:
    """Fly one task in the current process; never raises for a failing encounter.

    ``task``: ``scenario_json`` (str), ``runs`` ((suffix, strategy or None), ...),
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
        for suffix, strategy in task["runs"]:
            flown = flown_scenario(scenario, strategy)
            started = time.perf_counter()
            result = simulate(flown)
            wall = time.perf_counter() - started
            metrics = encounter_metrics(result, task["nmac"], task["well_clear"])
            metrics["wall_s"] = wall
            out.update({f"{key}{suffix}": value for key, value in metrics.items()})
            if strategy == "none" and task.get("oracle", True):
                out.update(oracle_metrics(result, task["nmac"]))
    except Exception as error:  # reported in the row, by seed
        out = {"status": "error", "error": describe_error(error)}
    return out


# ----------------------------------------------------------------------------------------
# results storage


def result_schema(leading: dict[str, str], nmac: Threshold, well_clear: Threshold,
                  suffixes=("_on", "_off")) -> pa.Schema:
    """The Parquet schema: ``leading`` columns (name -> kind), then the metrics per suffix."""
    columns = dict(leading)
    types = metric_types(nmac, well_clear)
    for suffix in suffixes:
        columns.update({f"{name}{suffix}": kind for name, kind in types.items()})
    columns.update(ORACLE_METRICS)
    return schema_of(columns)


def _parameter_kinds(max_bogeys: int) -> dict[str, str]:
    kinds = {"n_bogeys": "int", "host_cruise_speed": "float", "host_altitude": "float",
             "sensor_profile": "str", "sensor_noise_std": "float",
             "detection_probability": "float", "wind_speed": "float", "profile": "str",
             "duration_s": "float", "horizon": "int"}
    for j in range(max_bogeys):
        for key in ("speed", "incident_angle_deg", "offset_m", "vertical_offset_m",
                    "start_range_m", "closing_speed", "t_cpa_s"):
            kinds[f"bogey{j}_{key}"] = "float"
    kinds["closing_speed"] = "float"
    kinds["t_cpa_s"] = "float"
    kinds.update(motion_parameter_kinds(max_bogeys))  # straight, turn, climb, ... per row
    return kinds


def scenario_for_encounter(parquet_path, seed: int, avoidance: bool = True):
    """The scenario of the campaign encounter with ``seed``, to re-fly it alone.

    ``parquet_path``: a campaign's results file (or its folder). With
    ``avoidance=False`` the unequipped baseline of the same encounter.
    ``simulate(scenario_for_encounter(path, seed))`` reproduces the row's
    ``_on`` metrics exactly, and with ``avoidance=False`` its ``_off``
    metrics (timing columns aside).
    """
    from ..sim import scenario_from_dict

    file = results_file(parquet_path)
    sources = ([file] if file.exists() else []) + ResultStore(
        file, pa.schema([]), key="").part_files()
    if not sources:
        raise ConfigError(str(parquet_path), "no campaign results file found")
    found = None
    for source in sources:
        try:
            table = read_parquet(source, columns=["seed", "scenario_json"],
                                 filters=[("seed", "==", int(seed))],
                                 advice="give a campaign's encounters.parquet")
        except (KeyError, pa.ArrowInvalid):
            raise ConfigError(str(source), "not a campaign results file (needs the seed "
                                           "and scenario_json columns)") from None
        if table.num_rows:
            found = table["scenario_json"][table.num_rows - 1].as_py()
    if found is None:
        example = read_parquet(sources[0], columns=["seed"])["seed"]
        hint = (f" (SEED is a row's `seed` column, an encounter seed such as {example[0]}, "
                "not a row number)") if len(example) else " (it holds no rows)"
        raise ConfigError("encounter", f"no encounter with seed {seed} in {file}{hint}")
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


def _described_setting(key: str, value) -> str:
    """A short, readable form of one stored campaign setting for the resume error."""
    if value is None:
        return "no --set changes" if key == "changes" else f"no {key}"
    if key == "distribution":
        from .distribution import DISTRIBUTIONS

        for name, distribution in DISTRIBUTIONS.items():
            if json.loads(distribution.model_dump_json()) == value:
                return f"the {name!r} distribution"
        return "a distribution of its own (see encounters.campaign.json)"
    if key in ("nmac", "well_clear") and isinstance(value, dict) and "name" in value:
        return f"{key} {value['name']!r}"
    if key == "scenario" and isinstance(value, dict):
        return f"the scenario {value.get('name', '?')!r}"
    text = f"{key} {value!r}"
    return text if len(text) <= 120 else f"another {key} (see encounters.campaign.json)"


def _check_resumable(metadata: dict, expected: dict, path: Path) -> None:
    for key in ("seed", "distribution", "scenario", "profile", "runs", "nmac", "well_clear",
                "format", "changes"):
        if metadata.get(key) != expected.get(key):
            raise ConfigError("resume", f"{path} was run with "
                                        f"{_described_setting(key, metadata.get(key))}, not "
                                        f"{_described_setting(key, expected.get(key))}; use "
                                        "another --out or --overwrite")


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
        "encounter_steps_per_s": (steps.get(suffixes[0], 0) / wall if wall > 0 and ok
                                  else None),
        "total_steps_per_s": total / wall if wall > 0 and ok else None,
        "steps_per_cpu_s": {s: (steps[s] / flight[s] if flight[s] > 0 else None)
                            for s in suffixes},
    }
    if len(ok) >= 2:
        first_t = ok[0][0]
        later = ok[1:]
        span = later[-1][0] - first_t
        on_later = sum(int(r.get(f"steps{suffixes[0]}") or 0) for _, r in later)
        all_later = sum(int(r.get(f"steps{s}") or 0) for _, r in later for s in suffixes)
        out["steady_encounter_steps_per_s"] = on_later / span if span > 0 else None
        out["steady_total_steps_per_s"] = all_later / span if span > 0 else None
    return out


class DistributionSource:
    """Encounters drawn from an :class:`EncounterDistribution` (the default campaign),
    flown with the behaviour ``profile`` (None: the scenario default)."""

    def __init__(self, distribution: EncounterDistribution, profile: str | None = None):
        self.distribution = distribution
        self.profile = profile
        self.max_bogeys = distribution.max_bogeys
        self.min_bogeys = distribution.min_bogeys

    def scenario(self, seed: int, index: int):
        """Encounter ``index`` of campaign ``seed``."""
        return sample_encounter(self.distribution, encounter_seed(seed, index),
                                name=f"encounter-{index}", profile=self.profile)

    def parameter_kinds(self) -> dict[str, str]:
        return _parameter_kinds(self.max_bogeys)

    def parameters(self, scenario) -> dict:
        return encounter_parameters(scenario, self.max_bogeys)

    def record(self) -> dict:
        return {"distribution": json.loads(self.distribution.model_dump_json()),
                "profile": self.profile}


class ScenarioSource(DistributionSource):
    """One scenario flown again and again with a new seed per encounter (its sensor noise,
    detections and link losses differ; its geometry does not)."""

    def __init__(self, scenario, profile: str | None = None):
        changes = {"planner.time_budget_ms": 0.0, "stop_at_collision": False}
        if profile is not None:
            changes["profile"] = profile
        self.base = scenario.with_changes(**changes)
        self.profile = self.base.profile
        self.max_bogeys = max(len(scenario.bogeys), 1)
        self.min_bogeys = len(scenario.bogeys)

    def scenario(self, seed: int, index: int):
        return self.base.with_changes(seed=encounter_seed(seed, index),
                                      name=f"{self.base.name}-{index}")

    def record(self) -> dict:
        return {"scenario": json.loads(self.base.model_dump_json())}


FIXED_KEYS = ("seed", "name", "profile")
"""Scenario keys :class:`ChangedSource` refuses: the encounter's own seed and name, and
the profile (``--profile`` chooses it)."""


class ChangedSource:
    """Another source's encounters, each with the same scenario changes
    (``evade campaign --set KEY=VALUE``).

    ``changes`` maps dotted scenario keys (:meth:`evade.sim.Scenario.with_changes`,
    e.g. ``"planner.volume_power"``) to values, in SI units. They apply after the
    encounter is drawn, to both flights of the pair: the distribution's geometry is
    sampled as before, so a change to a sampled quantity (a bogey's speed) moves the
    encounter off its designed closest approach. The changes are stored in the
    campaign's metadata, so ``--resume`` refuses a campaign flown with other changes,
    and in every row's ``scenario_json``.

    Keys follow lists as in :meth:`~evade.sim.Scenario.with_changes` (``bogeys.*.speed``,
    ``bogeys.0.speed``). A numeric bogey index must exist in every encounter: with a
    source that states its fewest bogeys (``min_bogeys``) a larger one is refused here,
    before any flight; otherwise the encounter without it raises, naming its index.
    """

    def __init__(self, source, changes: dict):
        fewest = getattr(source, "min_bogeys", None)
        for key in changes:
            parts = key.split(".")
            if parts[0] in FIXED_KEYS:
                raise ConfigError(key, "cannot be changed in a campaign (each encounter has "
                                       "its own seed and name; --profile sets the profile)")
            if parts == ["bogeys"] and isinstance(changes[key], list | tuple) and \
                    not changes[key]:
                raise ConfigError(key, "an empty list leaves every encounter without "
                                       "traffic; a campaign needs at least one bogey")
            if fewest is not None and parts[0] == "bogeys" and len(parts) > 1 and \
                    parts[1].lstrip("-").isdigit() and not -fewest <= int(parts[1]) < fewest:
                counts = (f"each has {fewest} bogey{'s' if fewest > 1 else ''}"
                          if fewest == source.max_bogeys else
                          f"they have {fewest} to {source.max_bogeys} bogeys")
                raise ConfigError(key, f"not every encounter has bogeys.{parts[1]} ({counts}); "
                                       f"bogeys.* changes every bogey")
        self.source = source
        self.changes = dict(changes)

    def scenario(self, seed: int, index: int):
        """Encounter ``index`` of campaign ``seed``, changed."""
        drawn = self.source.scenario(seed, index)
        try:
            return drawn.with_changes(**self.changes)
        except ConfigError as error:
            raise ConfigError(error.field, f"{error.reason} (encounter {index})") from None

    def parameter_kinds(self) -> dict[str, str]:
        return self.source.parameter_kinds()

    def parameters(self, scenario) -> dict:
        return self.source.parameters(scenario)

    def record(self) -> dict:
        return {**self.source.record(), "changes": self.changes}


def campaign_jobs(source, seed: int, indices: Iterable[int], nmac: Threshold,
                  well_clear: Threshold, runs=PAIRED_RUNS,
                  faults: dict[int, str] | None = None) -> Iterator[Job]:
    """The jobs of encounters ``indices`` (drawn lazily, in the parent). ``source``: an
    :class:`EncounterDistribution` or an encounter source (:class:`DistributionSource`,
    :class:`ScenarioSource`). ``profile``: the behaviour profile every encounter is
    flown with (:mod:`evade.profiles`; None: the default, ``daa``)."""
    if isinstance(source, EncounterDistribution):
        source = DistributionSource(source)
    faults = faults or {}
    for index in indices:
        scenario = source.scenario(seed, index)
        scenario_json = scenario.model_dump_json()
        row = {"encounter": int(index), "seed": int(scenario.seed),
               **source.parameters(scenario), "scenario_json": scenario_json}
        task = {"scenario_json": scenario_json, "runs": tuple(runs), "nmac": nmac,
                "well_clear": well_clear, "fault": faults.get(int(index))}
        yield Job(int(index), task, row)


def run_campaign(distribution: EncounterDistribution | None = None, n: int = 1000,
                 seed: int = 0, *, out_path=RESULTS_NAME, workers: int | None = None,
                 scheduler=None, resume: bool = False, overwrite: bool = False,
                 progress: bool = True, nmac=DEFAULT_NMAC, well_clear=DEFAULT_WELL_CLEAR,
                 n_bootstrap: int = 2000, fault_injection: dict[int, str] | None = None,
                 runs=PAIRED_RUNS, source=None, profile: str | None = None) -> CampaignResult:
    """Fly encounters ``0 .. n-1`` of campaign ``seed`` (module doc) and aggregate them.

    ``runs``: ((column suffix, strategy or None), ...), the flights of every
    encounter (default: the sampled strategy as ``_on``, ``none`` as ``_off``);
    the aggregates compare the first with the one flying ``"none"``.
    ``source``: where encounters come from (default: ``distribution``; or a
    :class:`ScenarioSource`). ``profile``: the behaviour profile every encounter is
    flown with (:mod:`evade.profiles`; None: the default, ``daa``).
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
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or not 1 <= n <= MAX_ENCOUNTERS:
        raise ConfigError("n", f"must be an integer from 1 to {MAX_ENCOUNTERS}")
    check_seed(seed)
    if workers is not None and int(workers) < 1:
        raise ConfigError("workers", "must be >= 1")
    check_scheduler(scheduler)
    nmac = parse_threshold(nmac, "nmac")
    well_clear = parse_threshold(well_clear, "well_clear")
    path = Path(out_path)
    if path.exists() and path.is_dir():
        path = path / RESULTS_NAME
    runs = _check_runs(runs)
    source = source if source is not None else DistributionSource(distribution, profile)
    with connected(scheduler) as client, OutputLock(path.parent):
        return _run_campaign_locked(
            source, int(n), int(seed), path, workers, client, resume, overwrite,
            progress, nmac, well_clear, n_bootstrap, fault_injection, aggregate, runs)


def _check_runs(runs) -> tuple:
    """``runs`` as a tuple of (suffix, strategy or None), checked."""
    from ..strategies import get_strategy

    runs = tuple((str(suffix), strategy) for suffix, strategy in runs)
    if not runs or len({s for s, _ in runs}) != len(runs):
        raise ConfigError("runs", "needs at least one flight and distinct column suffixes")
    for _, strategy in runs:
        if strategy is not None:
            get_strategy(strategy)
    return runs


def _unequipped_suffix(runs) -> str | None:
    return next((suffix for suffix, strategy in runs if strategy == "none"), None)


def _run_campaign_locked(source, n, seed, path, workers, scheduler, resume, overwrite,
                         progress, nmac, well_clear, n_bootstrap, fault_injection, aggregate,
                         runs):
    provenance = metadata_path(path)
    leading = {"encounter": "int", "seed": "int", "status": "str", "error": "str",
               **source.parameter_kinds(), "scenario_json": "str"}
    suffixes = tuple(s for s, _ in runs)
    schema = result_schema(leading, nmac, well_clear, suffixes=suffixes)
    store = ResultStore(path, schema, key="encounter")
    expected = {"format": FORMAT_VERSION, "kind": "campaign", "seed": seed, **source.record(),
                "runs": [list(run) for run in runs],
                "nmac": _threshold_record(nmac), "well_clear": _threshold_record(well_clear)}

    done: set[int] = set()
    metadata = dict(expected, n=n, sessions=[])
    if store.exists() or provenance.exists():
        if overwrite:
            store.clear()
            provenance.unlink(missing_ok=True)
        elif not resume:
            raise ConfigError("out", f"{path} already holds campaign results: --resume "
                                     "(resume=True) continues it, --overwrite "
                                     "(overwrite=True) replaces it")
        else:
            if not provenance.exists():
                raise ConfigError("resume", f"{provenance} is missing, so nothing tells which "
                                            f"seed and distribution made {path}; use another "
                                            "--out or --overwrite")
            old = read_metadata(provenance)
            _check_resumable(old, expected, path)
            started_with = int(old.get("n", n))
            if n < started_with:
                # its table holds (or will hold) more rows than n: aggregates and header
                # would disagree
                raise ConfigError("n", f"{n} is fewer than the {started_with} encounters "
                                       f"{path} was started with; resume with n >= "
                                       f"{started_with} (a larger n extends it)")
            metadata["sessions"] = list(old.get("sessions") or [])
            metadata["n"] = n
            existing = store.read()
            if existing is not None:
                status = existing["status"].to_pylist()
                keys = existing["encounter"].to_pylist()
                done = {k for k, s in zip(keys, status, strict=True) if s == "ok"}
    write_json_atomic(provenance, metadata)

    count = n - sum(1 for k in done if 0 <= k < n)
    todo = (i for i in range(n) if i not in done)
    if workers is None and scheduler is None:
        workers = os.cpu_count() or 1
    if workers is not None and scheduler is None:
        workers = max(1, min(int(workers), max(count, 1)))
    errors_seen = 0
    interrupted = False
    stats = ExecutionStats("none", 0)
    started = time.perf_counter()
    if done:
        say(f"resume: {len(done)} of {n} encounters already flown, {count} to go", progress)
    try:
        if count:
            warm_up(getattr(source, "distribution", None))  # compile or load the cache once
            with progress_bar(count, f"campaign seed {seed}", progress) as advance:
                def on_result(job: Job, result: dict) -> None:
                    nonlocal errors_seen
                    row = {**job.row, **result}
                    if result.get("status") != "ok":
                        errors_seen += 1
                    store.add(row)
                    advance(1, errors_seen)

                stats = execute(
                    fly_task, campaign_jobs(source, seed, todo, nmac, well_clear, runs=runs,
                                            faults=fault_injection),
                    workers=workers, scheduler=scheduler, on_result=on_result,
                    tick=store.maybe_flush)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        table = store.consolidate()
        wall = time.perf_counter() - started
        throughput = session_throughput(stats, suffixes) if stats.arrivals else {}
        metadata["sessions"].append({
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "wall_s": wall,
            "encounters": len(stats.arrivals), "backend": stats.backend,
            "workers": stats.workers, "interrupted": interrupted,
            "encounter_steps_per_s": throughput.get("encounter_steps_per_s"),
            "total_steps_per_s": throughput.get("total_steps_per_s"),
        })
        write_json_atomic(provenance, metadata)
        if interrupted:
            kept = table.num_rows if table is not None else 0
            say(f"interrupted: {kept} finished encounter(s) kept in {path}; resume "
                "(--resume) continues the campaign", True)
    frame = to_pandas(table) if table is not None else None
    if frame is not None:
        frame.attrs["nmac_horizontal_m"] = nmac.horizontal_m
    errors = []
    if frame is not None:
        bad = frame[frame["status"] != "ok"]
        errors = [{"encounter": int(r.encounter), "seed": int(r.seed), "error": r.error}
                  for r in bad.itertuples()]
    off = _unequipped_suffix(runs)
    aggregates = (aggregate(frame, n_bootstrap=n_bootstrap, equipped=suffixes[0],
                            unequipped=off or suffixes[-1])
                  if frame is not None else {})
    aggregates.update({
        "wall_s": wall, "new_encounters": len(stats.arrivals),
        "encounter_steps_per_s": throughput.get("encounter_steps_per_s"),
        "total_steps_per_s": throughput.get("total_steps_per_s"),
        "startup_s": throughput.get("startup_s"),
        "backend": stats.backend, "workers": stats.workers,
        "seed": seed, "results": str(path),
    })
    if errors:
        shown = ", ".join(f"seed {e['seed']} (encounter {e['encounter']}: {e['error']})"
                          for e in errors[:5])
        more = f" and {len(errors) - 5} more" if len(errors) > 5 else ""
        say(f"{len(errors)} encounter(s) failed: {shown}{more}", progress)
    return CampaignResult(table=frame, aggregates=aggregates, path=path,
                          metadata_path=provenance, wall_s=wall,
                          new_encounters=len(stats.arrivals), errors=errors,
                          stats=throughput)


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
    with progress_bar(int(n), label, progress) as advance:
        stats = execute(
            fly_task, campaign_jobs(EncounterDistribution(), int(seed), range(int(n)),
                                    parse_threshold(DEFAULT_NMAC),
                                    parse_threshold(DEFAULT_WELL_CLEAR), runs=(("_on", None),)),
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
    results["encounter_steps_per_s"] = results["cases"]["equipped"]["encounter_steps_per_s"]
    results["total_steps_per_s"] = results["cases"]["paired"]["total_steps_per_s"]
    steps = results["cases"]["equipped"]["steps_on"]
    results["mean_steps_per_encounter"] = steps / n if n else None
    rate = results["encounter_steps_per_s"]
    results["encounters_per_hour"] = (rate / (steps / n) * 3600) if rate and steps else None
    return results
