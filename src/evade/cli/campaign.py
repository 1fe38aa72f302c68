"""``evade campaign`` and ``evade sweep``: Monte Carlo campaigns and parameter grids.

Output of ``evade campaign --out DIR``::

    DIR/encounters.parquet         one row per encounter (evade.campaign.runner)
    DIR/encounters.campaign.json   seed, distribution, thresholds, sessions
    DIR/aggregates.json            the aggregates (evade.campaign.aggregate)
    DIR/separation_histogram.png, risk_ratio.png, cpa_geometry.png
    DIR/tracks/                    with --model: the intruder track files (if not inline)
    DIR/model_tracks.png, model_separation.png   with --model
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from ..errors import ConfigError, close_key_hint, unknown_name
from .app import app
from .common import (
    CliError,
    check_encounter_count,
    check_executor_options,
    check_seed,
    checked_profile,
    drop_other_summaries,
    dumps,
    fmt,
    given_on_command_line,
    named_by_set,
    note_first_compile,
    reported,
    resolve_scenario,
    safe_name,
    set_changes,
)

SENSORS = ("laser", "vision")


def named_distribution(name: str, sensor: str | None = None):
    """The encounter distribution ``name`` (``--distribution``), every encounter with
    ``sensor`` when given (``--sensor``)."""
    from ..campaign.distribution import DISTRIBUTIONS

    if name not in DISTRIBUTIONS:
        raise ConfigError("--distribution", unknown_name("distribution", name, DISTRIBUTIONS))
    distribution = DISTRIBUTIONS[name]
    if sensor is not None:
        distribution = distribution.model_copy(update={"sensor": sensor.lower(),
                                                       "sensors": ()})
    return distribution


def aggregate_table(title: str, agg: dict, fmt):
    """The campaign's aggregates (``agg``, :func:`evade.campaign.aggregate.aggregate`) as a
    rich table titled ``title``, numbers formatted by ``fmt`` (:func:`.common.fmt`)."""
    from rich.table import Table

    table = Table(title=title, title_style="bold", header_style="bold cyan")
    table.add_column("aggregate")
    table.add_column("value", justify="right")

    def ci(values):
        if not values:
            return ""
        return f" [{fmt(values[0], digits=3)}, {fmt(values[1], digits=3)}]"

    def ratio(value, interval, note):
        text = (fmt(value, digits=3) + ci(interval)) if value is not None else "n/a"
        return f"{text}" + (f"  [dim]({note})[/]" if note else "")

    n = agg.get("n", 0)
    table.add_row("encounters (ok / errors)", f"{n} / {agg.get('errors', 0)}")
    table.add_row("collisions on / off",
                  f"{agg.get('collisions')} / {agg.get('collisions_unequipped')}")
    table.add_row("collision rate on / off",
                  f"{fmt(agg.get('collision_rate'), digits=4)} / "
                  f"{fmt(agg.get('collision_rate_unequipped'), digits=4)}")
    threshold = agg.get("nmac_threshold", {})
    label = threshold.get("name", "nmac")
    table.add_row(f"NMAC ({label}) on / off",
                  f"{agg.get('nmac_equipped')} / {agg.get('nmac_unequipped')}")
    table.add_row("risk ratio [95% CI]", ratio(agg.get("risk_ratio"), agg.get("risk_ratio_ci"),
                                               agg.get("risk_ratio_note")))
    table.add_row("induced share", fmt(agg.get("induced_share"), digits=3))
    wc = agg.get("lowc_threshold", {}).get("name", "lowc")
    table.add_row(f"LoWC ({wc}) on / off",
                  f"{agg.get('lowc_equipped')} / {agg.get('lowc_unequipped')}")
    table.add_row("LoWC ratio [95% CI]", ratio(agg.get("lowc_ratio"), agg.get("lowc_ratio_ci"),
                                               agg.get("lowc_ratio_note")))
    for name, entry in (agg.get("by_threshold") or {}).items():
        table.add_row(f"  {name} ratio (on / off)",
                      f"{ratio(entry.get('ratio'), entry.get('ci'), '')} "
                      f"({entry.get('equipped')} / {entry.get('unequipped')})")
    table.add_row("alert rate", fmt(agg.get("alert_rate"), digits=3))
    table.add_row("deviation mean / p95",
                  f"{fmt(agg.get('deviation_mean_m'))} / {fmt(agg.get('deviation_p95_m'))} m")
    table.add_row("rejoined / median rejoin time",
                  f"{fmt(agg.get('rejoin_rate'), digits=3)} / "
                  f"{fmt(agg.get('rejoin_time_median_s'), 's', 1)}")
    table.add_row("min separation median on / off",
                  f"{fmt(agg.get('min_separation_median_on_m'))} / "
                  f"{fmt(agg.get('min_separation_median_off_m'))} m")
    table.add_row("solve time median / p95 / max",
                  f"{fmt(agg.get('solve_ms_median'), digits=3)} / "
                  f"{fmt(agg.get('solve_ms_p95'), digits=3)} / "
                  f"{fmt(agg.get('solve_ms_max'), digits=3)} ms")
    table.add_row("encounter-steps/s (on; on+off)",
                  f"{fmt(agg.get('encounter_steps_per_s'), digits=0)}; "
                  f"{fmt(agg.get('total_steps_per_s'), digits=0)}")
    table.add_row("wall time (this run)",
                  f"{fmt(agg.get('wall_s'), 's', 1)}, {agg.get('new_encounters')} encounters, "
                  f"{agg.get('backend')} x{agg.get('workers')}")
    return table


@app.command()
@reported
def campaign(
    ctx: typer.Context,
    n: Annotated[int, typer.Option("--n", "-n", help="Number of encounters.")] = 1000,
    seed: Annotated[int, typer.Option("--seed", help="Campaign seed.")] = 1,
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="Output folder.", file_okay=False)] = Path("results/campaign"),
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Local worker processes (default: every core; 1: in this "
                          "process).", show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Dask scheduler address (tcp://host:8786): run on that "
                            "cluster.", show_default=False)] = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue the campaign in --out (keep finished encounters).")
    ] = False,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="Replace existing results in --out.")] = False,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the aggregates as one JSON object on stdout.")] = False,
    nmac: Annotated[str, typer.Option(
        "--nmac", help="NMAC cylinder: snmac, nmac, or H,V in metres.")] = "snmac",
    well_clear: Annotated[str, typer.Option(
        "--well-clear", help="Well-clear cylinder: f3442, do365, or H,V in metres.")
    ] = "f3442",
    sensor: Annotated[str | None, typer.Option(
        "--sensor", help="Sensor profile of every encounter: laser (50 m) or vision (100 m) "
                         "(default: the distribution's).", show_default=False)] = None,
    distribution_name: Annotated[str, typer.Option(
        "--distribution",
        help="Encounter distribution: default, harsh or manoeuvring (README).")
    ] = "default",
    model: Annotated[str | None, typer.Option(
        "--model", help="Draw the intruders from an MIT Lincoln Laboratory encounter model "
                        "instead: paraglider, paramotor, glider, balloon, skydiving or vfr "
                        "(docs/encounter_models.md; not with --distribution).",
        show_default=False)] = None,
    profile: Annotated[str, typer.Option(
        "--profile", help="Behaviour profile of the equipped flight: daa, daa-local or paper.")
    ] = "daa",
    strategy: Annotated[str, typer.Option(
        "--strategy", help="Avoidance strategy of the equipped flight (evade compare flies "
                           "several).")] = "mpc",
    assignments: Annotated[list[str] | None, typer.Option(
        "--set", help="KEY=VALUE: a dotted scenario key changed in every encounter (both "
                      "flights), e.g. planner.volume_power=1, sensor.noise_std=0.1 or "
                      "'bogeys.*.speed=15' (list indices as in evade sweep); "
                      "repeat for several keys.", show_default=False)] = None,
    figures: Annotated[bool, typer.Option(
        "--figures/--no-figures", help="Write the campaign figures.")] = True,
    progress: Annotated[bool, typer.Option(
        "--progress/--no-progress", help="Show the progress bar (stderr).")] = True,
):
    """Fly randomised encounters twice (avoidance on / off); risk ratio, LoWC ratio."""
    from rich.console import Console

    from ..campaign.daa_metrics import parse_threshold
    from ..campaign.runner import RESULTS_NAME, run_campaign
    from ..campaign.store import OutputLock, write_json_atomic

    check_encounter_count(n)
    check_seed(seed)
    check_executor_options(workers, scheduler)
    if sensor is not None and sensor.lower() not in SENSORS:
        hint = close_key_hint(sensor.lower(), SENSORS, list_known=False)
        raise ConfigError("--sensor", f"unknown profile {sensor!r}{hint} (laser or vision)")
    from ..profiles import get_profile
    from ..strategies import get_strategy

    try:
        get_profile(profile)
        get_strategy(strategy)
    except ConfigError as error:
        raise ConfigError(f"--{error.field}", error.reason) from None
    if resume and overwrite:
        raise ConfigError("--resume", "cannot be combined with --overwrite")
    nmac_t = parse_threshold(nmac, "--nmac")
    wc_t = parse_threshold(well_clear, "--well-clear")
    if out.exists() and not out.is_dir():
        raise CliError(f"--out: {out} exists and is not a folder")
    source = None
    if model is not None:
        source = model_source_option(ctx, model, profile, sensor, out)
    distribution = named_distribution(distribution_name, sensor)
    changes = set_changes(assignments, "a campaign")
    if changes:
        source = changed_source(source, distribution, profile, changes, seed)
    note_first_compile()
    with OutputLock(out):  # held across the results, the aggregates and the figures
        if overwrite:
            drop_other_summaries(out, keep="aggregates.json")
        result = run_campaign(distribution, n, seed, out_path=out / RESULTS_NAME,
                              workers=workers, scheduler=scheduler, resume=resume,
                              overwrite=overwrite, progress=progress, nmac=nmac_t,
                              well_clear=wc_t, profile=profile, source=source,
                              runs=(("_on", strategy), ("_off", "none")))
        agg = dict(result.aggregates)
        if model is not None:
            agg["model"] = model
        if changes:
            agg["changes"] = changes
        agg["nmac_threshold"] = nmac_t.to_dict()
        agg["lowc_threshold"] = wc_t.to_dict()
        files = {"results": str(result.path), "metadata": str(result.metadata_path),
                 "aggregates": str(out / "aggregates.json")}
        if figures and result.table is not None:
            from ..campaign.figures import save_campaign_figures

            column = "model_intruder_speed_m_s" if model is not None else "bogey0_speed"
            files.update(save_campaign_figures(result.table, out, nmac=nmac_t, column=column))
            if model is not None:
                from ..campaign.figures import save_model_figures

                files.update(save_model_figures(result.table, out, nmac=nmac_t))
        agg["files"] = files
        write_json_atomic(out / "aggregates.json", agg)
    console = Console(stderr=as_json)
    title = f"evade campaign: seed {seed}, {n} encounters"
    if model is not None:
        title += f", {model} encounter model"
    if changes:
        title += ", " + ", ".join(f"{key}={value}" for key, value in changes.items())
    console.print(aggregate_table(title, agg, fmt))
    if result.errors:
        shown = ", ".join(str(e["seed"]) for e in result.errors[:10])
        console.print(f"[bold red]{len(result.errors)} encounter(s) failed[/] (seeds "
                      f"{shown}{' ...' if len(result.errors) > 10 else ''}); "
                      "see the error column")
    console.print(f"[dim]wrote[/] {', '.join(Path(p).name for p in files.values())} "
                  f"[dim]to[/] {out}/")
    if as_json:
        sys.stdout.write(dumps(agg) + "\n")
        sys.stdout.flush()

def changed_source(source, distribution, profile: str, changes: dict, seed: int):
    """The campaign's encounter source with ``changes`` applied to every encounter,
    checked on the first encounter so that a bad key or value, or a physically impossible
    set-up, stops the command before any flight.

    Raises
    ------
    ConfigError
        Field ``--set KEY``: an unknown or fixed key, or a value the scenario refuses.
    """
    from ..campaign.runner import ChangedSource, DistributionSource
    from ..sim.simulator import check_flyable

    base = source if source is not None else DistributionSource(distribution, profile)
    with named_by_set():
        changed = ChangedSource(base, changes)
        check_flyable(changed.scenario(seed, 0))
    return changed


def model_source_option(ctx, model: str, profile: str, sensor: str | None, out: Path):
    """The encounter source of ``--model`` (track files, if any, in ``out/tracks``).

    Parameters
    ----------
    ctx : typer.Context
        The command's context (``--model`` refuses an explicit ``--distribution``).
    model : str
        Encounter model name.
    profile : str
        Behaviour profile of the equipped flight.
    sensor : str or None
        ``--sensor`` (laser, vision), None for the model campaign's default.
    out : Path
        Output folder.

    Returns
    -------
    evade.campaign.model_source.ModelSource

    Raises
    ------
    ConfigError
        ``--model`` with ``--distribution``, or an unknown model (field ``--model``).
    """
    from ..campaign.model_source import DEFAULT_HOST, ModelSource

    if given_on_command_line(ctx, "distribution_name"):
        raise ConfigError("--model", "cannot be combined with --distribution (the model is "
                                     "the distribution)")
    host = DEFAULT_HOST if sensor is None else DEFAULT_HOST.model_copy(
        update={"sensor": sensor.lower()})
    try:
        return ModelSource(model, profile, host=host, track_dir=out / "tracks")
    except ConfigError as error:
        raise ConfigError(f"--{error.field}", error.reason) from None


@app.command()
@reported
def sweep(
    scenario: Annotated[str, typer.Argument(
        help="Base scenario: built-in name or .toml file.", show_default=False)],
    assignments: Annotated[list[str] | None, typer.Option(
        "--set", help="KEY=V1,V2,... over a dotted scenario key (list indices allowed, "
                      "e.g. bogeys.0.speed=2,5,10); repeat for a Cartesian grid.",
        show_default=False)] = None,
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Output folder (default: out/sweep-SCENARIO/).",
        file_okay=False, show_default=False)] = None,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the rows as JSON on stdout.")] = False,
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Local worker processes (default: every core).",
        show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Dask scheduler address.", show_default=False)] = None,
    pair: Annotated[bool, typer.Option(
        "--pair", help="Fly every point with and without avoidance (_on/_off).")
    ] = False,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="Replace a sweep already in --out.")] = False,
    keep_time_budget: Annotated[bool, typer.Option(
        "--keep-time-budget", help="Keep the scenario's solver time budget (default: "
                                   "0, iteration-bounded, load-independent).")] = False,
    nmac: Annotated[str, typer.Option("--nmac", help="snmac, nmac or H,V.")] = "snmac",
    well_clear: Annotated[str, typer.Option(
        "--well-clear", help="f3442, do365 or H,V.")] = "f3442",
    profile: Annotated[str | None, typer.Option(
        "--profile", help="Behaviour profile of every run: daa, daa-local or paper (default: the "
                          "scenario's; --set profile=paper,daa sweeps both).",
        show_default=False)] = None,
    progress: Annotated[bool, typer.Option("--progress/--no-progress")] = True,
):
    """Fly a Cartesian grid over scenario parameters; one row per run (Parquet)."""
    from rich.console import Console
    from rich.table import Table

    from ..campaign.daa_metrics import parse_threshold
    from ..campaign.sweep import SWEEP_NAME, parse_assignment, run_sweep

    if not assignments:
        raise ConfigError("--set", "give at least one KEY=V1,V2,... to sweep")
    check_executor_options(workers, scheduler)
    grid = {}
    for text in assignments:
        key, values = parse_assignment(text)
        if key in grid:
            raise ConfigError("--set", f"{key} given twice")
        seen = set()
        for value in values:  # a repeated value would fly the same point twice
            if repr(value) in seen:
                raise ConfigError("--set", f"{key}: the value {value!r} is given twice")
            seen.add(repr(value))
        grid[key] = values
    base_scenario = resolve_scenario(scenario)
    if profile is not None:
        base_scenario = base_scenario.with_changes(profile=checked_profile(profile))
    name = safe_name(base_scenario.name)
    folder = out if out is not None else Path("out") / f"sweep-{name}"
    if folder.exists() and not folder.is_dir():
        raise CliError(f"--out: {folder} exists and is not a folder")
    if (folder / SWEEP_NAME).exists() and not overwrite:
        raise ConfigError("--out", f"{folder} already holds a sweep ({SWEEP_NAME}); pass "
                                   "--overwrite to replace it, or choose another folder")
    nmac_t = parse_threshold(nmac, "--nmac")
    wc_t = parse_threshold(well_clear, "--well-clear")
    note_first_compile()
    with named_by_set(grid):  # a grid point the scenario refuses names its key
        frame = run_sweep(base_scenario, grid, out_path=folder / SWEEP_NAME, workers=workers,
                          scheduler=scheduler, progress=progress, pair=pair,
                          keep_time_budget=keep_time_budget, nmac=nmac_t, well_clear=wc_t)
    suffix = "_on" if pair else ""
    shown = ["run", *grid, "status", f"min_separation_m{suffix}", f"collision{suffix}",
             f"nmac{suffix}", f"max_deviation_m{suffix}", f"evasion_activations{suffix}",
             f"rejoin_time_s{suffix}"]
    if pair:
        shown += ["min_separation_m_off", "collision_off", "nmac_off"]
    console = Console(stderr=as_json)
    table = Table(title=f"evade sweep: {base_scenario.name}, {len(frame)} runs",
                  title_style="bold", header_style="bold cyan")
    for column in shown:
        table.add_column(column, justify="right")
    records = frame.to_dict(orient="records")
    for record in records:
        table.add_row(*(fmt(_plain(record.get(c))) for c in shown))
    console.print(table)
    console.print(f"[dim]wrote[/] {SWEEP_NAME} [dim]to[/] {folder}/")
    if as_json:
        rows = [{k: _plain(v) for k, v in r.items() if k != "scenario_json"}
                for r in records]
        sys.stdout.write(dumps({"runs": len(rows), "grid": grid,
                                      "file": str(folder / SWEEP_NAME),
                                      "throughput": frame.attrs.get("throughput"),
                                      "rows": rows}) + "\n")
        sys.stdout.flush()


def _plain(value):
    """numpy / pandas scalars as Python values; NaN and pandas NA as None."""
    if value is None:
        return None
    if hasattr(value, "item") and not isinstance(value, str):
        try:
            value = value.item()
        except (TypeError, ValueError):
            pass
    try:
        import pandas as pd

        if value is pd.NA or (isinstance(value, float) and value != value):
            return None
    except ImportError:  # pragma: no cover
        pass
    return value
