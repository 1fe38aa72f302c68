"""``evade compare``: every avoidance strategy flown on identical encounters, one table."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from ..errors import ConfigError
from .app import app
from .common import (
    check_encounter_count,
    check_executor_options,
    check_seed,
    drop_other_summaries,
    dumps,
    fmt,
    given_on_command_line,
    note_first_compile,
    reported,
    resolve_scenario,
)


def compare_table(title: str, rows: list[dict]):
    """The comparison as a rich table, a row per strategy."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=title, title_style="bold", header_style="bold cyan")
    for column in ("strategy", "risk ratio [95% CI]", "NMAC", "collisions (induced)",
                   "alert rate", "deviation median / p95 [m]", "rejoin rate",
                   "effort [m²/s³]", "µs / step"):
        # escaped: rich reads a unit in square brackets ([m]) as a style tag
        table.add_column(escape(column), justify="left" if column == "strategy" else "right")
    for row in rows:
        ci = row.get("risk_ratio_ci")
        ratio = (f"{fmt(row.get('risk_ratio'), digits=3)}"
                 + (f" [{fmt(ci[0], digits=3)}, {fmt(ci[1], digits=3)}]" if ci else ""))
        table.add_row(
            row["name"], ratio, f"{row.get('nmac')}",
            f"{row.get('collisions')} ({row.get('induced_collisions')})",
            fmt(row.get("alert_rate"), digits=3),
            f"{fmt(row.get('deviation_median_m'))} / {fmt(row.get('deviation_p95_m'))}",
            fmt(row.get("rejoin_rate"), digits=3), fmt(row.get("control_effort_mean"), digits=1),
            fmt(row.get("compute_us_per_step"), digits=1))
    return table


@app.command()
@reported
def compare(
    ctx: typer.Context,
    strategies: Annotated[str | None, typer.Option(
        "--strategies", help="Comma-separated strategies (default: every registered one); "
                             "'none', the unequipped baseline, is always flown.",
        show_default=False)] = None,
    n: Annotated[int, typer.Option("--n", "-n", help="Number of encounters.")] = 500,
    seed: Annotated[int, typer.Option("--seed", help="Campaign seed.")] = 3,
    scenario: Annotated[str | None, typer.Option(
        "--scenario", help="Fly this scenario (built-in name or .toml) with N seeds instead "
                           "of N randomised encounters.", show_default=False)] = None,
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="Output folder.", file_okay=False)] = Path("results/compare"),
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Local worker processes (default: every core; 1: in this "
                          "process).", show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Dask scheduler address (tcp://host:8786).",
        show_default=False)] = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue the comparison in --out.")] = False,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="Replace existing results in --out.")] = False,
    nmac: Annotated[str, typer.Option(
        "--nmac", help="Protected volume of the risk ratio: snmac, nmac, or H,V in metres.")
    ] = "snmac",
    profile: Annotated[str, typer.Option(
        "--profile", help="Behaviour profile of the MPC (and the other strategies' shared "
                          "settings): daa, daa-local or paper.")] = "daa",
    distribution_name: Annotated[str, typer.Option(
        "--distribution",
        help="Encounter distribution: default, harsh or manoeuvring (not with --scenario).")
    ] = "default",
    model: Annotated[str | None, typer.Option(
        "--model", help="Draw the intruders from an MIT Lincoln Laboratory encounter model "
                        "instead: paraglider, paramotor, glider, balloon, skydiving or vfr "
                        "(docs/encounter_models.md; not with --scenario or --distribution).",
        show_default=False)] = None,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the comparison as one JSON object on stdout.")] = False,
    figures: Annotated[bool, typer.Option(
        "--figures/--no-figures", help="Write the comparison figures.")] = True,
    progress: Annotated[bool, typer.Option(
        "--progress/--no-progress", help="Show the progress bar (stderr).")] = True,
):
    """Fly identical encounters under every strategy; risk ratio, deviation, compute."""
    from rich.console import Console

    from ..campaign.compare import compare_runs, default_strategies, run_compare
    from ..campaign.daa_metrics import parse_threshold
    from ..campaign.runner import RESULTS_NAME
    from ..campaign.store import OutputLock, write_json_atomic

    check_encounter_count(n)
    check_seed(seed)
    check_executor_options(workers, scheduler)
    if resume and overwrite:
        raise ConfigError("--resume", "cannot be combined with --overwrite")
    names = ([s.strip() for s in strategies.split(",") if s.strip()]
             if strategies is not None else default_strategies())
    try:
        compare_runs(names)
    except ConfigError as error:
        raise ConfigError("--strategies", error.reason) from None
    threshold = parse_threshold(nmac, "--nmac")
    from ..profiles import get_profile
    from .campaign import named_distribution

    try:
        get_profile(profile)
    except ConfigError as error:
        raise ConfigError("--profile", error.reason) from None
    distribution = named_distribution(distribution_name)
    if scenario is not None and given_on_command_line(ctx, "distribution_name"):
        raise ConfigError("--distribution", "cannot be combined with --scenario (the "
                                            "scenario is flown with N seeds)")
    source = None
    if model is not None:
        if scenario is not None:
            raise ConfigError("--model", "cannot be combined with --scenario")
        from .campaign import model_source_option

        source = model_source_option(ctx, model, profile, None, out)
    base = resolve_scenario(scenario) if scenario is not None else None
    if base is not None:
        from ..sim.simulator import check_flyable

        check_flyable(base)  # an impossible set-up is refused before any flight
    note_first_compile()
    with OutputLock(out):
        if overwrite:
            drop_other_summaries(out, keep="comparison.json")
        result = run_compare(names, n, seed, scenario=base, distribution=distribution,
                             out_path=out / RESULTS_NAME, workers=workers,
                             scheduler=scheduler, resume=resume, overwrite=overwrite,
                             progress=progress, nmac=threshold, profile=profile,
                             source=source)
        flown = [row["name"] for row in result.strategies]
        files = {"results": str(result.path), "metadata": str(result.metadata_path),
                 "comparison": str(out / "comparison.json")}
        if figures and result.table is not None:
            from ..campaign.figures import save_compare_figures, save_model_compare_figures

            save = save_model_compare_figures if model is not None else save_compare_figures
            files.update(save(result.table, flown, out, nmac=threshold))
        report = {"n": len(result.table) if result.table is not None else 0, "seed": seed,
                  "scenario": base.name if base is not None else None, "model": model,
                  "protected_volume": threshold.to_dict(), "strategies": result.strategies,
                  "errors": result.campaign.errors, "wall_s": result.campaign.wall_s,
                  "files": files}
        write_json_atomic(out / "comparison.json", report)
    console = Console(stderr=as_json)
    what = (f"scenario {base.name}" if base is not None else
            f"{model} encounter-model encounters" if model is not None else
            "randomised encounters")
    console.print(compare_table(f"evade compare: {report['n']} {what}, seed {seed}, risk "
                                f"ratio on {threshold.name}", result.strategies))
    if result.campaign.errors:
        console.print(f"[bold red]{len(result.campaign.errors)} encounter(s) failed[/]; see "
                      "the error column")
    console.print(f"[dim]wrote[/] {', '.join(Path(p).name for p in files.values())} "
                  f"[dim]to[/] {out}/")
    if as_json:
        sys.stdout.write(dumps(report) + "\n")
        sys.stdout.flush()
