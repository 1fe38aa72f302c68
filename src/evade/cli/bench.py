"""``evade bench`` and ``evade bench-campaign``: the planner and the campaign benchmarks."""

from __future__ import annotations

import inspect
import sys
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ..errors import ConfigError
from .app import app
from .common import (
    EXIT_INTERNAL,
    CliError,
    check_encounter_count,
    check_executor_options,
    check_seed,
    dumps,
    fmt,
    note_first_compile,
    reported,
)


def flatten(value, prefix: str = "") -> list[tuple[str, str]]:
    """``(dotted key, text)`` rows of a nested dict; lists as (shortened) JSON."""
    if isinstance(value, dict):
        rows = []
        for key, item in value.items():
            rows += flatten(item, f"{prefix}.{key}" if prefix else str(key))
        return rows
    if isinstance(value, (list, tuple)):
        text = dumps(value)
        return [(prefix, text if len(text) <= 80 else text[:77] + "...")]
    return [(prefix, fmt(value, digits=3))]


def _compact(value) -> str:
    """One cell for a small nested value: ``a 1.23, b 4.56`` (nested dicts in brackets)."""
    if isinstance(value, dict):
        return ", ".join(f"{k} {_compact(v)}" if not isinstance(v, dict)
                         else f"{k} [{_compact(v)}]" for k, v in value.items())
    return flatten(value)[0][1]


def _table(title: str, columns, rows, first: str = "metric") -> Table:
    """A table of plain text: titles, headers and cells are escaped, since rich reads a
    unit in square brackets ([ms]) as a style tag and drops it."""
    table = Table(title=escape(title), title_style="bold", header_style="bold cyan")
    table.add_column(escape(first))
    for column in columns:
        table.add_column(escape(str(column)), justify="right")
    for row in rows:
        table.add_row(*(escape(cell) if isinstance(cell, str) else cell for cell in row))
    return table


def _cases_tables(cases: dict, title: str) -> list[Table]:
    """The cases side by side (nested per-solver values flattened into rows), then each
    case's ``by_solver`` as a table of its own: metric x (case, solver)."""
    keys = list(dict.fromkeys(k for case in cases.values() for k in case if k != "by_solver"))
    rows = []
    for key in keys:
        values = [case.get(key, "-") for case in cases.values()]
        if any(isinstance(v, dict) for v in values):
            subkeys = list(dict.fromkeys(k for v in values if isinstance(v, dict) for k in v))
            for sub in subkeys:
                rows.append((f"{key}.{sub}", *(flatten(v.get(sub))[0][1]
                                                if isinstance(v, dict) and sub in v else "-"
                                                for v in values)))
        else:
            rows.append((key, *(flatten(v)[0][1] if v != "-" else "-" for v in values)))
    tables = [_table(title, list(cases), rows)]
    by_solver = {label: case["by_solver"] for label, case in cases.items()
                 if isinstance(case.get("by_solver"), dict)}
    if by_solver:
        columns = [(label, solver) for label, solvers in by_solver.items() for solver in solvers]
        metrics = list(dict.fromkeys(k for solvers in by_solver.values()
                                     for row in solvers.values() for k in row))
        rows = [(metric, *(flatten(by_solver[label][solver].get(metric))[0][1]
                           for label, solver in columns)) for metric in metrics]
        tables.append(_table("closed loop, by solver", [f"{label} {solver}" for label, solver
                                                        in columns], rows))
    return tables


def _equal_accuracy_table(speedups: dict) -> Table:
    rows = []
    for horizon, entry in speedups.items():
        for name, summary in entry.items():
            if isinstance(summary, dict):
                rows.append((f"{horizon} {name}", *(fmt(summary.get(k), digits=3) for k in (
                    "speedup_median", "speedup_min", "converged", "time_ms_median",
                    "cost_gap_pct_median", "cost_gap_pct_max"))))
        ipopt = (f"cold {fmt(entry.get('ipopt_cold_ms_median'), digits=3)}, "
                 f"warm {fmt(entry.get('ipopt_warm_ms_median'), digits=3)}")
        rows.append((f"{horizon} ipopt", "", "", "", ipopt, "", ""))
    return _table("speed-up over IPOPT at equal accuracy", (
        "speedup median", "speedup min", "converged", "time ms median", "cost gap % median",
        "cost gap % max"), rows, first="N solver start")


def _scaling_tables(scaling: dict) -> list[Table]:
    """Converged time per solve [ms] over N (rows) and B (columns), per solver and start
    (IPOPT on its sampled cells), then the fitted exponents."""
    rows = scaling.get("rows") or []
    ipopt = scaling.get("ipopt") or []
    horizons = sorted({r["N"] for r in rows + ipopt})
    bogeys = sorted({r["B"] for r in rows + ipopt})
    tables = []
    groups = [(solver, start) for solver in dict.fromkeys(r["solver"] for r in rows)
              for start in ("cold", "warm")]
    for solver, start in groups + [("ipopt", "cold"), ("ipopt", "warm")]:
        cells = {(r["N"], r["B"]): r for r in (ipopt if solver == "ipopt" else rows)
                 if r.get("start") == start and r.get("solver", "ipopt") == solver}
        if not cells:
            continue
        body = []
        for N in horizons:
            line = []
            for B in bogeys:
                cell = cells.get((N, B))
                if cell is None:
                    line.append("")
                else:
                    text = fmt(cell["time_ms"], digits=3)
                    line.append(text if cell.get("converged") else f"{text} ({cell['status']})")
            body.append((str(N), *line))
        tables.append(_table(f"scaling: {solver} {start}, converged time per solve [ms]",
                             [f"B={B}" for B in bogeys], body, first="N"))
    exponents = scaling.get("exponents") or {}
    body = []
    for solver, starts in exponents.items():
        for start, keys in starts.items():
            for key, fits in keys.items():
                for fit, values in fits.items():
                    body.append((f"{solver} {start} {key}", fit, _compact(values)))
    if body:
        tables.append(_table("scaling: fitted growth exponents (log-log)", ("fit", "value"),
                             body, first="solver start quantity"))
    return tables


def _targets_table(targets: dict) -> Table:
    rows = []
    for name, entry in targets.items():
        met = entry.get("met")
        verdict = _compact(met) if isinstance(met, dict) else fmt(met)
        rows.append((name, entry.get("target", ""), _compact(entry.get("measured")), verdict))
    return _table("targets (issue 9)", ("target", "measured", "met"), rows, first="name")


def _period_kind_table(by_period: dict) -> Table:
    """The planner's time split by kind of period (``profile.planner_by_period``)."""
    columns = (("share_of_periods", "share", 3), ("us_per_period", "us/period", 1),
               ("solve_us_per_period", "solve", 1), ("outside_solve_us_per_period", "other", 1),
               ("iterations_mean", "iters", 2), ("us_per_step", "us/step", 2))
    rows = [(kind, *(fmt(entry.get(key), digits=digits) for key, _, digits in columns))
            for kind, entry in by_period.items() if isinstance(entry, dict)]
    return _table("the planner by kind of period", [label for _, label, _ in columns], rows,
                  first="period")


def bench_tables(results) -> list[Table]:
    """Readable tables of a benchmark result: the cases side by side, the per-solver
    closed loop, the equal-accuracy speed-ups, the scaling grid and its exponents, the
    targets, the per-block profile, then every remaining key; a key / value table for
    anything else."""
    if not isinstance(results, dict):
        return [_table("evade bench", ["value"], [("result", str(results))], first="key")]
    tables = []
    sections = {"cases", "speedup_equal_accuracy", "scaling", "targets", "block_us_per_step",
                "profile"}
    cases = results.get("cases")
    shown_cases = isinstance(cases, dict) and cases and all(
        isinstance(c, dict) for c in cases.values())
    if shown_cases:
        tables += _cases_tables(cases, "evade bench")
    if isinstance(results.get("speedup_equal_accuracy"), dict):
        tables.append(_equal_accuracy_table(results["speedup_equal_accuracy"]))
    if isinstance(results.get("scaling"), dict):
        tables += _scaling_tables(results["scaling"])
    if isinstance(results.get("targets"), dict):
        tables.append(_targets_table(results["targets"]))
    if isinstance(results.get("block_us_per_step"), dict):
        tables.append(_table("where the time goes: us per encounter-step", ["us"], [
            (block, fmt(us, digits=3)) for block, us in results["block_us_per_step"].items()],
            first="block"))
    profile = results.get("profile")
    by_period = profile.get("planner_by_period") if isinstance(profile, dict) else None
    if isinstance(by_period, dict):
        tables.append(_period_kind_table(by_period))
        profile = {k: v for k, v in profile.items() if k != "planner_by_period"}
    rest = {k: v for k, v in results.items() if k not in sections}
    if shown_cases:
        rest = {k: v for k, v in rest.items()
                if not any(k in case and case[k] == v for case in cases.values())}
    if isinstance(profile, dict):
        rest["profile"] = profile
    if rest:
        title = None if tables else "evade bench"
        extra = Table(title=title, show_header=not tables, box=None)
        extra.add_column("key")
        extra.add_column("value", justify="right")
        for key, value in flatten(rest):
            extra.add_row(escape(str(key)), escape(str(value)))
        tables.append(extra)
    return tables


@app.command()
@reported
def bench(
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the results as one JSON object on stdout.")] = False,
    quick: Annotated[bool, typer.Option(
        "--quick", help="A shorter benchmark (fewer reference solves).")] = False,
):
    """Benchmark the planner: solve times, real-time factor, comparison with IPOPT."""
    try:
        from .. import bench as bench_module
    except ModuleNotFoundError as error:
        if error.name in ("evade.bench", f"{__package__}.bench"):
            raise CliError("benchmark unavailable: the evade.bench module is not installed",
                           EXIT_INTERNAL) from None
        raise CliError(f"benchmark unavailable: {error}", EXIT_INTERNAL) from None
    runner = getattr(bench_module, "run_benchmark", None)
    if not callable(runner):
        raise CliError("benchmark unavailable: evade.bench has no run_benchmark()",
                       EXIT_INTERNAL)
    status = Console(stderr=True)
    kwargs = {"quick": quick}
    note_first_compile()
    try:
        if "progress" in inspect.signature(runner).parameters:
            kwargs["progress"] = lambda message: status.print(f"[dim]{message}[/]")
    except (TypeError, ValueError):
        pass
    try:
        results = runner(**kwargs)
    except ConfigError as error:
        # nothing the user typed: a failure inside the benchmark itself
        raise CliError(f"benchmark failed: {error}", EXIT_INTERNAL) from None
    if as_json:
        sys.stdout.write(dumps(results) + "\n")
        return
    console = Console()
    for table in bench_tables(results):
        console.print(table)


@app.command("bench-campaign")
@reported
def bench_campaign_command(
    n: Annotated[int, typer.Option("--n", "-n", help="Encounters per case.")] = 200,
    seed: Annotated[int, typer.Option("--seed", help="Campaign seed.")] = 2026,
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Local worker processes (default: every core).",
        show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Dask scheduler address.", show_default=False)] = None,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the results as one JSON object on stdout.")] = False,
    progress: Annotated[bool, typer.Option("--progress/--no-progress")] = True,
):
    """Campaign throughput: encounter-steps per second, and the time of each block.

    Flies the campaign with avoidance on and off. Reports the equipped
    encounter-steps per second, and where a step's time goes per block of
    Fig. 1 (block_us_per_step).
    """
    from ..bench import campaign_benchmark

    check_encounter_count(n, low=2)
    check_seed(seed)
    check_executor_options(workers, scheduler)
    note_first_compile()
    results = campaign_benchmark(n, seed, workers=workers, scheduler=scheduler,
                                 progress=progress)
    if as_json:
        sys.stdout.write(dumps(results) + "\n")
        return
    console = Console()
    for table in bench_tables(results):
        console.print(table)
