"""``evade run`` and ``evade scenarios``: fly one encounter, list the built-in ones."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from ..errors import ConfigError
from .app import app
from .common import (
    EXIT_BAD_INPUT,
    CliError,
    check_seed,
    checked_profile,
    dumps,
    fmt,
    metrics_table,
    named_by_set,
    note_first_compile,
    reported,
    resolve_scenario,
    safe_name,
    set_changes,
)


@app.command()
@reported
def run(
    scenario: Annotated[str, typer.Argument(
        help="Built-in scenario name (see `evade scenarios`) or path to a .toml file.",
        show_default=False)],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Output folder (default: out/NAME/, NAME the scenario's name).",
        file_okay=False, show_default=False)] = None,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the metrics as one JSON object on stdout (table to stderr).")
    ] = False,
    no_figure: Annotated[bool, typer.Option(
        "--no-figure", help="Skip encounter.png (no matplotlib import).")] = False,
    profile: Annotated[str | None, typer.Option(
        "--profile", help="Behaviour profile: daa (default of scenario files), daa-local or paper.",
        show_default=False)] = None,
    assignments: Annotated[list[str] | None, typer.Option(
        "--set", help="KEY=VALUE: change a dotted scenario key (list indices allowed), e.g. "
                      "bogeys.0.speed=20, sensor.profile=laser or planner.horizon=50; "
                      "repeat for several keys. Applied after --profile and --seed.",
        show_default=False)] = None,
    seed: Annotated[int | None, typer.Option(
        "--seed", help="Override the scenario's random seed (sensor noise, detection).",
        show_default=False)] = None,
    plans: Annotated[bool, typer.Option(
        "--plans/--no-plans", help="Record every MPC plan (drawn faintly in the figure; "
        "memory grows with the horizon and the duration).")
    ] = False,
    encounter: Annotated[int | None, typer.Option(
        "--encounter", help="With a campaign's .parquet results: re-fly the encounter with "
        "this seed.", show_default=False)] = None,
    oracle: Annotated[bool, typer.Option(
        "--oracle/--no-oracle", help="Also fly the encounter unequipped and judge the flight "
        "against the escape oracle (the best a perfectly informed escape achieves; with "
        "several bogeys, each known once in sensor range)."
    )] = True,
    avoidance: Annotated[bool, typer.Option(
        "--avoidance/--no-avoidance", help="With --encounter: the equipped run, or the "
        "unequipped baseline.")] = True,
    daa: Annotated[Path | None, typer.Option(
        "--daa", help="Also write the flown encounter as a DAIDALUS .daa file (geodetic "
        "about the scenario's origin; ownship first).", dir_okay=False,
        show_default=False)] = None,
):
    """Fly one encounter; write encounter.png, timeseries.parquet and metrics.json.

    SCENARIO may also be a campaign's results (.parquet or its folder) with
    --encounter SEED, which re-flies that encounter alone, with the identical result.
    """
    from ..sim import simulate

    if encounter is not None:
        if not Path(scenario).exists():
            raise CliError(f"--encounter: {scenario} is not a campaign's results (give its "
                           "encounters.parquet or its folder)", EXIT_BAD_INPUT)
        # a model campaign's row re-creates its intruder's track file if it was removed
        from ..campaign.model_source import scenario_for_model_encounter

        spec = scenario_for_model_encounter(scenario, encounter, avoidance=avoidance)
    elif scenario.endswith(".parquet"):
        raise CliError("--encounter: a campaign results file needs --encounter SEED",
                       EXIT_BAD_INPUT)
    else:
        spec = resolve_scenario(scenario)
    if seed is not None:
        check_seed(seed)
        spec = spec.with_changes(seed=seed)
    if profile is not None:
        spec = spec.with_changes(profile=checked_profile(profile))
    changes = set_changes(assignments, "a run")
    if changes:
        with named_by_set():
            spec = spec.with_changes(**changes)
    folder = out if out is not None else Path("out") / safe_name(spec.name)
    if folder.exists() and not folder.is_dir():
        raise CliError(f"--out: {folder} exists and is not a folder")
    if daa is not None and (daa.suffix.lower() != ".daa" or daa.is_dir()):
        raise ConfigError("--daa", f"{daa}: give a file name ending in .daa")

    note_first_compile()
    result = simulate(spec, record_plans=plans)

    # write as soon as the run ends, cheapest and most important first
    folder.mkdir(parents=True, exist_ok=True)
    files = {"metrics": str(folder / "metrics.json"),
             "timeseries": str(folder / "timeseries.parquet")}
    if not no_figure:
        files["figure"] = str(folder / "encounter.png")
    if daa is not None:
        from ..campaign.replay import export_daa

        daa.parent.mkdir(parents=True, exist_ok=True)  # like --out, the folder named
        files["daa"] = str(export_daa(result, daa))
    from ..optim.solver import resolve_solver

    method, preconditioner = resolve_solver(spec.planner.solver, spec.planner.preconditioner,
                                            spec.planner.horizon)
    report = {"scenario": spec.name, **result.metrics.to_dict(),
              "solver": {"setting": spec.planner.solver, "method": method,
                         "preconditioner": preconditioner, "horizon": spec.planner.horizon},
              "output_dir": str(folder), "files": files}
    from ..campaign.daa_metrics import volume_report

    report["volume"] = volume_report(result, spec.volume)
    if oracle and spec.avoidance and spec.bogeys and not spec.hosts:
        from ..campaign.daa_metrics import oracle_verdict

        unequipped = simulate(spec.with_changes(avoidance=False), record_plans=False)
        report["oracle"] = oracle_verdict(result, unequipped, spec.volume)
    Path(files["metrics"]).write_text(
        dumps({**report, "config": spec.model_dump(mode="json")}, indent=2) + "\n")

    import pyarrow.parquet as pq

    pq.write_table(result.to_table(), files["timeseries"])
    if not no_figure:
        from ..plots import plot_encounter

        plot_encounter(result, files["figure"])

    console = Console(stderr=as_json)
    console.print(metrics_table(spec.name, {k: v for k, v in report.items() if k != "oracle"}))
    if "oracle" in report:
        console.print(oracle_line(report["oracle"], spec.volume))
    inside = [Path(p) for p in files.values() if Path(p).parent == folder]
    elsewhere = [p for p in files.values() if Path(p).parent != folder]
    console.print(f"[dim]wrote[/] {', '.join(p.name for p in inside)} [dim]to[/] {folder}/"
                  + "".join(f" [dim]and[/] {p}" for p in elsewhere))
    if as_json:
        sys.stdout.write(dumps(report) + "\n")
        sys.stdout.flush()


def oracle_line(verdict: dict, volume) -> str:
    """One line: the flight's verdict against the escape oracle (rich markup)."""
    if verdict["verdict"] == "not judged":
        return ("[dim]oracle: not judged (no intruder came within sensor range, or the host "
                "is not a rotorcraft)[/]")
    colour = {"clear": "green"}.get(verdict["verdict"],
                                    "yellow" if "unavoidable" in verdict["verdict"] else "red")
    escapes = "escapes" if verdict["oracle_escapes_volume"] else "cannot escape"
    efficiency, in_margin = verdict["efficiency"], verdict.get("volume_efficiency")
    return (f"oracle: a perfectly informed escape from detection reaches "
            f"{verdict['oracle_min_separation_m']:.2f} m ({escapes} the {volume} volume, "
            f"margin {verdict['oracle_volume_margin']:.2f}); "
            f"flown {verdict['achieved_min_separation_m']:.2f} m, margin "
            f"{verdict['achieved_volume_margin']:.2f} -> [{colour}]{verdict['verdict']}[/]"
            + ("" if efficiency is None else f", efficiency {efficiency:.2f}")
            + ("" if in_margin is None else f" (in volume margin {in_margin:.2f})"))


@app.command()
@reported
def scenarios(
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON list instead.")] = False,
):
    """List the built-in scenarios (the paper's encounters, Fig. 3-6)."""
    from ..sim import builtin_names, builtin_scenario

    entries = []
    for name in builtin_names():
        s = builtin_scenario(name)
        b = s.bogeys[0] if s.bogeys else None
        entries.append({
            "name": name, "description": s.description,
            "bogey_speed_m_s": b.speed if b else None,
            "incident_angle_deg": b.incident_angle_deg if b else None,
            "horizon": s.planner.horizon, "sensor": s.sensor.profile,
            "duration_s": s.duration_s,
        })
    if as_json:
        sys.stdout.write(dumps(entries) + "\n")
        return
    table = Table(title="built-in scenarios", title_style="bold", header_style="bold cyan")
    table.add_column("name", style="bold", no_wrap=True)
    table.add_column("description")
    table.add_column("bogey", justify="right")
    table.add_column("angle", justify="right")
    table.add_column("N", justify="right")
    table.add_column("duration", justify="right")
    for e in entries:
        table.add_row(e["name"], e["description"], fmt(e["bogey_speed_m_s"], "m/s", 0),
                      fmt(e["incident_angle_deg"], "°", 0), str(e["horizon"]),
                      fmt(e["duration_s"], "s", 1))
    Console().print(table)
