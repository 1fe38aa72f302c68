"""``evade replay FILE.daa|DIR``: fly recorded encounters with the ownship replaced.

A file is flown with avoidance on and off from the same start
(:mod:`evade.campaign.replay`); ``--out`` gets ``replay.json`` and
``replay.png`` (:func:`evade.plots.replay.plot_replay`). A directory is a
campaign over its ``.daa`` / ``.xyz`` files: ``--out`` gets
``encounters.parquet``, ``encounters.campaign.json``, ``aggregates.json``, the
campaign figures and one ``replay-<file>.png`` per file.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from ..errors import ConfigError
from .app import app
from .common import (
    CliError,
    check_executor_options,
    check_seed,
    dumps,
    fmt,
    note_first_compile,
    options_named,
    reported,
    safe_name,
)


def _side_rows(summary: dict):
    rows = (("min separation (m)", "min_separation_m"), ("NMAC", "nmac"),
            ("loss of well clear", "loss_of_well_clear"),
            ("protected volume entered", "volume_entered"),
            ("max deviation (m)", "max_deviation_m"),
            ("evasion activations", "evasion_activations"))
    for label, key in rows:
        yield label, fmt(summary["on"][key]), fmt(summary["off"][key])


def _file_table(summary: dict):
    from rich.table import Table

    table = Table(title=f"evade replay: {Path(summary['file']).name}", title_style="bold",
                  header_style="bold cyan")
    table.add_column("metric")
    table.add_column("on", justify="right")
    table.add_column("off", justify="right")
    for label, on, off in _side_rows(summary):
        table.add_row(label, on, off)
    recorded = fmt(summary["recorded_min_separation_m"])
    table.add_row("recorded min separation (m)", recorded, recorded)
    return table


@app.command()
@reported
def replay(
    source: Annotated[Path, typer.Argument(
        help="A DAIDALUS .daa / .xyz traffic file, or a folder of them (a campaign).",
        show_default=False)],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Output folder (default: out/replay-NAME/).", file_okay=False,
        show_default=False)] = None,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the result as one JSON object on stdout (table to stderr).")
    ] = False,
    vehicle: Annotated[str | None, typer.Option(
        "--vehicle", help="Vehicle profile (r50, light-helicopter, fixed-wing); default: "
        "picked from the ownship's recorded speeds.", show_default=False)] = None,
    sensor: Annotated[str | None, typer.Option(
        "--sensor", help="Sensor profile (laser, vision, adsb); default: the vehicle's.",
        show_default=False)] = None,
    sensor_range: Annotated[float | None, typer.Option(
        "--sensor-range", help="Sensor range [m]; default: the sensor profile's.",
        show_default=False)] = None,
    profile: Annotated[str | None, typer.Option(
        "--profile", help="Behaviour profile: daa (default), daa-local or paper.",
        show_default=False)] = None,
    strategy: Annotated[str, typer.Option(
        "--strategy", help="Avoidance strategy of the equipped flight.")] = "mpc",
    nmac: Annotated[str | None, typer.Option(
        "--nmac", help="NMAC cylinder: snmac, nmac or H,V [m]; default by scale.",
        show_default=False)] = None,
    well_clear: Annotated[str | None, typer.Option(
        "--well-clear", help="Well-clear cylinder: f3442, do365 or H,V [m]; default by scale.",
        show_default=False)] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed (sensor noise, detections).")] = 0,
    workers: Annotated[int | None, typer.Option(
        "--workers", help="DIR: worker processes (default: every core).",
        show_default=False)] = None,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="DIR: replace existing results in --out.")] = False,
    figures: Annotated[bool, typer.Option(
        "--figures/--no-figures", help="Write the figures.")] = True,
    progress: Annotated[bool, typer.Option("--progress/--no-progress")] = True,
):
    """Fly a recorded encounter (or a folder of them) with our vehicle as the ownship.

    The intruders fly their recorded tracks; the ownship is replaced by the vehicle,
    whose course is the recorded ownship track flown at its recorded times. Each file
    is flown with avoidance on and off from the same start.
    """
    from rich.console import Console

    from ..profiles import get_profile
    from ..strategies import get_strategy
    from ..volumes import protected_volume

    if profile is not None:
        try:
            get_profile(profile)
        except ConfigError as error:
            raise ConfigError("--profile", error.reason) from None
    try:
        get_strategy(strategy)
    except ConfigError as error:
        raise ConfigError("--strategy", error.reason) from None
    check_seed(seed)
    check_executor_options(workers)
    nmac_v = None if nmac is None else protected_volume(nmac, "--nmac")
    wc_v = None if well_clear is None else protected_volume(well_clear, "--well-clear")
    if not source.exists():
        raise ConfigError(str(source), "no such file or folder")
    options = dict(vehicle=vehicle, sensor=sensor, sensor_range=sensor_range,
                   strategy=strategy, profile=profile, nmac=nmac_v, well_clear=wc_v)
    folder = out if out is not None else Path("out") / f"replay-{safe_name(source.stem)}"
    if folder.exists() and not folder.is_dir():
        raise CliError(f"--out: {folder} exists and is not a folder")
    console = Console(stderr=True)
    note_first_compile()
    with options_named(OPTION_OF_ARGUMENT):  # the library names its arguments
        if source.is_dir():
            report = _replay_directory(source, folder, options, seed=seed, workers=workers,
                                       overwrite=overwrite, figures=figures,
                                       progress=progress, console=console)
        else:
            report = _replay_file(source, folder, options, seed=seed, figures=figures,
                                  console=console)
    if as_json:
        sys.stdout.write(dumps(report) + "\n")
        sys.stdout.flush()


OPTION_OF_ARGUMENT = {"sensor_range": "--sensor-range", "vehicle": "--vehicle",
                      "sensor": "--sensor"}
"""The command-line option of each :func:`evade.campaign.replay.prepare_replay` argument."""


def _replay_file(path: Path, folder: Path, options: dict, *, seed: int, figures: bool,
                 console) -> dict:
    from ..campaign.replay import fly_replay, prepare_replay
    from ..campaign.store import write_json_atomic

    encounter = prepare_replay(path, seed=seed, **options)
    console.print(f"[dim]{encounter.notice}[/]")
    result = fly_replay(encounter)
    report = result.summary()
    folder.mkdir(parents=True, exist_ok=True)
    files = {"report": str(folder / "replay.json")}
    if figures:
        from ..plots.replay import plot_replay

        files["figure"] = str(folder / "replay.png")
        plot_replay(result, files["figure"])
    report["files"] = files
    write_json_atomic(Path(files["report"]), report)
    console.print(_file_table(report))
    console.print(f"[dim]wrote[/] {', '.join(Path(p).name for p in files.values())} "
                  f"[dim]to[/] {folder}/")
    return report


def _replay_directory(directory: Path, folder: Path, options: dict, *, seed: int,
                      workers: int | None, overwrite: bool, figures: bool, progress: bool,
                      console) -> dict:
    from ..campaign.replay import fly_replay, replay_directory
    from ..campaign.runner import RESULTS_NAME
    from ..campaign.store import OutputLock, write_json_atomic
    from .campaign import aggregate_table

    folder.mkdir(parents=True, exist_ok=True)
    with OutputLock(folder):
        result, source = replay_directory(directory, out_path=folder / RESULTS_NAME,
                                          seed=seed, workers=workers, overwrite=overwrite,
                                          progress=progress, **options)
        for encounter in source.encounters:
            console.print(f"[dim]{encounter.notice}[/]")
        agg = dict(result.aggregates)
        agg["nmac_threshold"] = source.nmac.to_dict()
        agg["lowc_threshold"] = source.well_clear.to_dict()
        files = {"results": str(result.path), "metadata": str(result.metadata_path),
                 "aggregates": str(folder / "aggregates.json")}
        if figures and result.table is not None:
            from ..campaign.figures import save_campaign_figures
            from ..plots.replay import plot_replay

            files.update(save_campaign_figures(result.table, folder, nmac=source.nmac))
            for index, encounter in enumerate(source.encounters):  # re-flown: same seeds
                scenario = source.scenario(seed, index)
                flown = fly_replay(replace(encounter, scenario=scenario))
                name = f"replay-{safe_name(encounter.path.stem)}.png"
                plot_replay(flown, folder / name)
                files[f"figure_{encounter.path.stem}"] = str(folder / name)
        agg["files"] = files
        agg["replay"] = source.record()["replay"]
        write_json_atomic(folder / "aggregates.json", agg)
    console.print(aggregate_table(f"evade replay: {directory.name}, {len(source)} files",
                                  agg, fmt))
    console.print(f"[dim]wrote[/] {len(files)} files [dim]to[/] {folder}/")
    return agg
