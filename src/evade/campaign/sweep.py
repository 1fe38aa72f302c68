"""Parameter sweeps: a Cartesian grid over any scenario parameters, one row per run.

Keys are dotted paths into the scenario (as in its TOML file), with numeric
indices into lists and ``*`` for every element of a list::

    run_sweep(builtin_scenario("head-on"), {
        "bogeys.0.speed": [2, 5, 10, 15, 30],        # bogey speed [m/s]
        "bogeys.0.incident_angle_deg": [0, 90],       # incident angle [deg]
        "sensor.max_range": [50, 100],                # detection range [m]
        "planner.horizon": [20, 100],                 # horizon N
        "bogeys.0.offset_m": [0, 5],                  # offset at closest approach [m]
        "host.cruise_speed": [3, 5],                  # cruise speed [m/s]
    })

(:func:`apply_changes` is ``Scenario.with_changes``: it edits
``scenario.model_dump()`` and re-validates the whole scenario.) Every combination is
validated before anything flies, the physical checks of a flight included
(:func:`evade.sim.simulator.check_flyable`); the first invalid one is reported as a
:class:`~evade.errors.ConfigError` naming the key. A grid has at most
:data:`MAX_SWEEP_RUNS` points.

Runs use the campaign machinery of :mod:`evade.campaign.runner` (every local
core by default, or ``scheduler=`` a Dask cluster; a run that raises becomes
an ``"error"`` row). Like campaign encounters, sweep runs fly with
``planner.time_budget_ms = 0`` unless the grid sets it or
``keep_time_budget=True``: then a row does not depend on how loaded the machine
was. ``pair=True`` flies every point with and without avoidance (``_on`` /
``_off`` columns, as a campaign); otherwise metrics have no suffix and the
scenario's own ``avoidance`` is flown.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..errors import ConfigError
from ..sim.scenario import Scenario
from ..sim.simulator import check_flyable
from .daa_metrics import DEFAULT_NMAC, DEFAULT_WELL_CLEAR, parse_threshold
from .distribution import encounter_parameters
from .executor import Job, check_scheduler, connected, execute, progress_bar, say
from .runner import (
    PAIRED_RUNS,
    _parameter_kinds,
    fly_task,
    result_schema,
    session_throughput,
    warm_up,
)
from .store import OutputLock, ResultStore, to_pandas

SWEEP_NAME = "sweep.parquet"
MAX_SWEEP_RUNS = 50_000
"""Most grid points of one sweep. Every point is validated (about 1.5 ms) and held (about
15 kB) before the first flies, so the grid's size bounds the sweep's memory (under 1 GB
at this bound) as well as its time."""


def apply_changes(base: Scenario, changes: Mapping[str, object]) -> Scenario:
    """A validated copy of ``base`` with dotted-key ``changes`` (through lists too;
    :meth:`evade.sim.Scenario.with_changes`)."""
    return base.with_changes(**changes)


def grid_points(grid: Mapping[str, Sequence]) -> list[dict]:
    """The Cartesian product of ``grid`` (key order kept, last key varying fastest)."""
    if not grid:
        return [{}]
    keys = list(grid)
    count = 1
    for key in keys:
        values = grid[key]
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or \
                len(values) == 0:
            raise ConfigError(key, "needs a non-empty list of values")
        count *= len(values)
    if count > MAX_SWEEP_RUNS:
        sizes = " x ".join(str(len(grid[key])) for key in keys)
        raise ConfigError(keys[-1], f"the grid has {count:,} points ({sizes}), more than "
                                    f"{MAX_SWEEP_RUNS:,}; sweep fewer values or split it")
    return [dict(zip(keys, combo, strict=True)) for combo in
            itertools.product(*(list(grid[k]) for k in keys))]


def _kind(values) -> str:
    kinds = set()
    for v in values:
        if isinstance(v, bool):
            kinds.add("bool")
        elif isinstance(v, int):
            kinds.add("int")
        elif isinstance(v, float):
            kinds.add("float")
        else:
            kinds.add("str")
    if kinds <= {"int"}:
        return "int"
    if kinds <= {"int", "float"}:
        return "float"
    if kinds == {"bool"}:
        return "bool"
    return "str"


def _column_value(value, kind):
    if value is None:
        return None
    if kind == "str":
        return value if isinstance(value, str) else json.dumps(value)
    if kind == "float":
        return float(value)
    return value


def run_sweep(base_scenario: Scenario, grid: Mapping[str, Sequence], *, out_path=None,
              workers: int | None = None, scheduler=None, progress: bool = True,
              pair: bool = False, keep_time_budget: bool = False, nmac=DEFAULT_NMAC,
              well_clear=DEFAULT_WELL_CLEAR):
    """Fly ``base_scenario`` at every point of ``grid``; return one row per run (pandas).

    Columns: ``run``, one column per grid key (named by the key), ``status``,
    ``error``, the flattened scenario parameters, ``scenario_json`` and the
    metrics (suffix ``_on`` / ``_off`` with ``pair=True``). ``out_path``: also
    write the table as Parquet (incrementally, as a campaign). The returned
    DataFrame carries ``attrs["throughput"]``.
    """
    check_scheduler(scheduler)
    nmac = parse_threshold(nmac, "nmac")
    well_clear = parse_threshold(well_clear, "well_clear")
    points = grid_points(grid)
    scenarios = []
    for point in points:
        changes = dict(point)
        if not keep_time_budget and "planner.time_budget_ms" not in changes:
            changes["planner.time_budget_ms"] = 0.0
        scenario = apply_changes(base_scenario, changes)
        check_flyable(scenario)
        scenarios.append(scenario)
    max_bogeys = max([len(s.bogeys) for s in scenarios] + [1])
    kinds = {key: _kind(grid[key]) for key in grid}
    runs = PAIRED_RUNS if pair else (("", None),)
    reserved = {"run", "status", "error", "scenario_name", "scenario_json"}
    if set(grid) & reserved:
        raise ConfigError(sorted(set(grid) & reserved)[0], "clashes with a result column")
    # a grid key that is also a parameter column (duration_s) is kept once, as the grid's
    parameter_kinds = {k: v for k, v in _parameter_kinds(max_bogeys).items() if k not in grid}
    leading = {"run": "int", **{key: kinds[key] for key in grid}, "status": "str",
               "error": "str", "scenario_name": "str", **parameter_kinds,
               "scenario_json": "str"}
    schema = result_schema(leading, nmac, well_clear,
                           suffixes=tuple(s for s, _ in runs))
    store = None
    lock = contextlib.nullcontext()
    if out_path is not None:
        path = Path(out_path)
        if path.is_dir() or path.suffix.lower() != ".parquet":
            path = path / SWEEP_NAME
        lock = OutputLock(path.parent)
        store = ResultStore(path, schema, key="run")
    with connected(scheduler) as client, lock:
        return _run_sweep_locked(base_scenario, points, scenarios, kinds, runs, max_bogeys,
                                 parameter_kinds, schema, store, workers, client, progress,
                                 nmac, well_clear)


def _run_sweep_locked(base_scenario, points, scenarios, kinds, runs, max_bogeys,
                      parameter_kinds, schema, store, workers, scheduler, progress, nmac,
                      well_clear):
    if store is not None:
        store.clear()  # a sweep replaces its own previous results (never another's files)
    rows: list[dict] = []

    def jobs():
        for index, (point, scenario) in enumerate(zip(points, scenarios, strict=True)):
            scenario_json = scenario.model_dump_json()
            flown = tuple(runs)
            row = {"run": index,
                   **{k: _column_value(v, kinds[k]) for k, v in point.items()},
                   "scenario_name": scenario.name,
                   **{k: v for k, v in encounter_parameters(scenario, max_bogeys).items()
                      if k in parameter_kinds},
                   "scenario_json": scenario_json}
            task = {"scenario_json": scenario_json, "runs": flown, "nmac": nmac,
                    "well_clear": well_clear}
            yield Job(index, task, row)

    count = len(points)
    if workers is None and scheduler is None:
        import os

        workers = os.cpu_count() or 1
    if workers is not None and scheduler is None:
        workers = max(1, min(int(workers), count))
    started = time.perf_counter()
    warm_up()
    errors = 0
    try:
        with progress_bar(count, f"sweep {base_scenario.name}", progress) as advance:
            def on_result(job, result):
                nonlocal errors
                row = {**job.row, **result}
                errors += result.get("status") != "ok"
                rows.append(row)
                if store is not None:
                    store.add(row)
                advance(1, errors)

            stats = execute(fly_task, jobs(), workers=workers, scheduler=scheduler,
                            on_result=on_result,
                            tick=store.maybe_flush if store is not None else (lambda: None))
    finally:
        if store is not None:
            store.consolidate()
    import pandas as pd
    import pyarrow as pa

    table = pa.Table.from_pylist(sorted(rows, key=lambda r: r["run"]), schema=schema)
    frame = to_pandas(table)
    throughput = session_throughput(stats, suffixes=tuple(s for s, _ in runs))
    throughput["wall_s"] = time.perf_counter() - started
    frame.attrs["throughput"] = throughput
    frame.attrs["path"] = str(store.path) if store is not None else None
    if errors:
        bad = frame[frame["status"] != "ok"]
        say(f"{errors} run(s) failed: " + ", ".join(
            f"run {r.run} ({r.error})" for r in bad.head(5).itertuples()), progress)
    assert isinstance(frame, pd.DataFrame)
    return frame


def parse_assignment(text: str) -> tuple[str, list]:
    """``"bogeys.0.speed=2,5,10"`` -> ``("bogeys.0.speed", [2, 5, 10])``.

    Values are ints, floats, ``true``/``false``, ``null``/``none`` or strings;
    a value in brackets is JSON (``host.wind=[1,0,0];[0,1,0]`` uses ``;``
    between list values).
    """
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError("--set", f"expected KEY=V1,V2,... not {text!r}")
    raw = values.strip()
    if not raw:
        raise ConfigError("--set", f"{key}: no values")
    tokens = raw.split(";") if raw.startswith("[") else raw.split(",")
    return key, [_parse_value(token.strip(), key) for token in tokens]


def _parse_value(token: str, key: str):
    if token == "":
        raise ConfigError("--set", f"{key}: empty value")
    lower = token.lower()
    if lower in ("true", "false"):
        return lower == "true"
    if lower in ("null", "none"):
        return None
    if token.startswith("["):
        try:
            return json.loads(token)
        except json.JSONDecodeError:
            raise ConfigError("--set", f"{key}: not valid JSON: {token}") from None
    try:
        return int(token)
    except ValueError:
        pass
    try:
        return float(token)
    except ValueError:
        return token
