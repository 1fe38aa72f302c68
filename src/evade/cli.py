"""The ``evade`` command line: fly scenarios, list them, run the benchmark.

Every command reports bad input (a scenario file that does not validate, a
missing file, an unknown scenario name, a TOML syntax error, a bad option) as
ONE line on stderr, ``error: <field>: <reason>``, and exits with code 2; never
a traceback. A collision is a result, not an error: ``evade run`` exits 0 and
reports it. Ctrl-C exits 130.

Set ``EVADE_DEBUG=1`` to get the traceback of an unexpected (internal) error.
"""

from __future__ import annotations

import functools
import inspect
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from .errors import ConfigError

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

app = typer.Typer(
    name="evade",
    help="MPC evasive maneuvering of a rotorcraft UAV (Shim & Sastry): fly see-and-avoid "
         "encounters, plot them, benchmark the planner.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]},
)


class CliError(Exception):
    """A failure to report as one line (``code`` is the exit status)."""

    def __init__(self, message: str, code: int = EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


def _one_line(text: str) -> str:
    return re.sub(r"\s+", " ", str(text)).strip()


def _fail(message: str, code: int) -> typer.Exit:
    return typer.Exit(_report(message, code))


def _reported(command):
    """Turn every failure of ``command`` into one stderr line and an exit code."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except (typer.Exit, typer.Abort):
            raise
        except CliError as error:
            raise _fail(str(error), error.code) from None
        except ConfigError as error:
            raise _fail(str(error), EXIT_BAD_INPUT) from None
        except KeyboardInterrupt:
            raise _fail("interrupted", EXIT_INTERRUPTED) from None
        except OSError as error:
            where = f"{error.filename}: " if error.filename else ""
            raise _fail(f"{where}{error.strerror or error}", EXIT_BAD_INPUT) from None
        except Exception as error:
            if os.environ.get("EVADE_DEBUG"):
                raise
            raise _fail(f"internal error ({type(error).__name__}: {error}); "
                        "set EVADE_DEBUG=1 for a traceback", EXIT_INTERNAL) from None

    return wrapper


def _jsonable(value):
    """``value`` with NaN/inf as None and numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item) and not isinstance(value, str):
        try:
            value = value.item()
        except (TypeError, ValueError):
            return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def _dumps(value, indent: int | None = None) -> str:
    return json.dumps(_jsonable(value), indent=indent, allow_nan=False)


def _resolve_scenario(spec: str):
    """A built-in name or the path to a TOML file."""
    from .sim import builtin_names, builtin_scenario, load_scenario

    if spec in builtin_names():
        return builtin_scenario(spec)
    path = Path(spec)
    if path.suffix.lower() == ".toml" or path.exists() or os.sep in spec or "/" in spec:
        if path.is_dir():
            raise ConfigError(str(path), "is a directory, not a scenario file")
        return load_scenario(path)
    return builtin_scenario(spec)  # raises ConfigError naming the unknown scenario


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "scenario"


def _fmt(value, unit: str = "", digits: int = 2) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "n/a" if math.isnan(value) else "inf"
        text = f"{value:.{digits}f}"
    else:
        text = str(value)
    return f"{text} {unit}".strip()


def _metrics_table(name: str, metrics: dict) -> Table:
    m = metrics
    table = Table(title=f"evade run: {name}", title_style="bold", show_header=True,
                  header_style="bold cyan")
    table.add_column("metric")
    table.add_column("value", justify="right")
    collision = bool(m.get("collision"))
    table.add_row("collision", "[bold red]YES[/]" if collision else "[green]no[/]")
    if m.get("unavoidable_predicted"):
        table.add_row("unavoidable", "[bold red]predicted[/] at "
                      f"{_fmt(m.get('unavoidable_predicted_at_s'), 's')} (best plan < collision "
                      "radius)")
    table.add_row("min separation", _fmt(m.get("min_separation_m"), "m"))
    table.add_row("  at time", _fmt(m.get("time_of_min_separation_s"), "s"))
    table.add_row("  horizontal / vertical",
                  f"{_fmt(m.get('horizontal_separation_at_min_m'))} / "
                  f"{_fmt(m.get('vertical_separation_at_min_m'))} m")
    table.add_row("max deviation from route", _fmt(m.get("max_deviation_m"), "m"))
    table.add_row("rms deviation", _fmt(m.get("rms_deviation_m"), "m"))
    rejoin = (f"yes, {_fmt(m.get('rejoin_time_s'), 's', 1)} after closest approach"
              if m.get("rejoined") else "no")
    table.add_row("rejoined route", rejoin)
    table.add_row("EVASION", f"{m.get('evasion_activations')}×, "
                             f"{_fmt(m.get('evasion_time_s'), 's', 1)}")
    table.add_row("tie-breaks", str(m.get("tie_breaks")))
    table.add_row("control effort", _fmt(m.get("control_effort"), "m²/s³", 1))
    table.add_row("solve time median / p95 / max",
                  f"{_fmt(m.get('solve_ms_median'))} / {_fmt(m.get('solve_ms_p95'))} / "
                  f"{_fmt(m.get('solve_ms_max'))} ms")
    table.add_row("iterations mean / max",
                  f"{_fmt(m.get('iterations_mean'), '', 1)} / {m.get('iterations_max')}")
    table.add_row("real-time factor", _fmt(m.get("realtime_factor"), "×", 1))
    table.add_row("flown", f"{_fmt(m.get('duration_s'), 's', 2)} "
                           f"({m.get('steps')} steps, {m.get('end_reason')})")
    return table


@app.command()
@_reported
def run(
    scenario: Annotated[str, typer.Argument(
        help="Built-in scenario name (see `evade scenarios`) or path to a .toml file.",
        show_default=False)],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Output folder (default: out/<scenario name>/).",
        file_okay=False, show_default=False)] = None,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the metrics as one JSON object on stdout (table to stderr).")
    ] = False,
    no_figure: Annotated[bool, typer.Option(
        "--no-figure", help="Skip encounter.png (no matplotlib import).")] = False,
    seed: Annotated[int | None, typer.Option(
        "--seed", help="Override the scenario's random seed (sensor noise, detection).",
        show_default=False)] = None,
    plans: Annotated[bool, typer.Option(
        "--plans/--no-plans", help="Record the MPC's planned trajectories (drawn faintly).")
    ] = True,
    encounter: Annotated[int | None, typer.Option(
        "--encounter", help="With a campaign's .parquet results: re-fly the encounter with "
        "this seed.", show_default=False)] = None,
    avoidance: Annotated[bool, typer.Option(
        "--avoidance/--no-avoidance", help="With --encounter: the equipped run, or the "
        "unequipped baseline.")] = True,
):
    """Fly one encounter; write encounter.png, timeseries.parquet and metrics.json.

    SCENARIO may also be a campaign's results (.parquet or its folder) with
    --encounter SEED, which re-flies that encounter alone, with the identical result.
    """
    from .sim import simulate

    if encounter is not None:
        from .campaign.runner import scenario_for_encounter

        spec = scenario_for_encounter(scenario, encounter, avoidance=avoidance)
    elif scenario.endswith(".parquet"):
        raise CliError("--encounter: a campaign results file needs --encounter SEED",
                       EXIT_BAD_INPUT)
    else:
        spec = _resolve_scenario(scenario)
    if seed is not None:
        spec = spec.with_changes(seed=seed)
    folder = out if out is not None else Path("out") / _safe_name(spec.name)
    if folder.exists() and not folder.is_dir():
        raise CliError(f"--out: {folder} exists and is not a folder")

    result = simulate(spec, record_plans=plans)

    # write as soon as the run ends, cheapest and most important first
    folder.mkdir(parents=True, exist_ok=True)
    files = {"metrics": str(folder / "metrics.json"),
             "timeseries": str(folder / "timeseries.parquet")}
    if not no_figure:
        files["figure"] = str(folder / "encounter.png")
    report = {"scenario": spec.name, **result.metrics.to_dict(),
              "output_dir": str(folder), "files": files}
    Path(files["metrics"]).write_text(
        _dumps({**report, "config": spec.model_dump(mode="json")}, indent=2) + "\n")

    import pyarrow.parquet as pq

    pq.write_table(result.to_table(), files["timeseries"])
    if not no_figure:
        from .plots import plot_encounter

        plot_encounter(result, files["figure"])

    console = Console(stderr=as_json)
    console.print(_metrics_table(spec.name, report))
    console.print(f"[dim]wrote[/] {', '.join(Path(p).name for p in files.values())} "
                  f"[dim]to[/] {folder}/")
    if as_json:
        sys.stdout.write(_dumps(report) + "\n")
        sys.stdout.flush()


@app.command()
@_reported
def scenarios(
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON list instead.")] = False,
):
    """List the built-in scenarios (the paper's encounters, Fig. 3-6)."""
    from .sim import builtin_names, builtin_scenario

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
        sys.stdout.write(_dumps(entries) + "\n")
        return
    table = Table(title="built-in scenarios", title_style="bold", header_style="bold cyan")
    table.add_column("name", style="bold", no_wrap=True)
    table.add_column("description")
    table.add_column("bogey", justify="right")
    table.add_column("angle", justify="right")
    table.add_column("N", justify="right")
    table.add_column("duration", justify="right")
    for e in entries:
        table.add_row(e["name"], e["description"], _fmt(e["bogey_speed_m_s"], "m/s", 0),
                      _fmt(e["incident_angle_deg"], "°", 0), str(e["horizon"]),
                      _fmt(e["duration_s"], "s", 1))
    Console().print(table)


def _flatten(value, prefix: str = "") -> list[tuple[str, str]]:
    if isinstance(value, dict):
        rows = []
        for key, item in value.items():
            rows += _flatten(item, f"{prefix}.{key}" if prefix else str(key))
        return rows
    if isinstance(value, (list, tuple)):
        text = _dumps(value)
        return [(prefix, text if len(text) <= 80 else text[:77] + "...")]
    return [(prefix, _fmt(value, digits=3))]


def _bench_tables(results) -> list[Table]:
    """A table per case side by side when ``results`` has ``cases``, else key / value."""
    tables = []
    cases = results.get("cases") if isinstance(results, dict) else None
    if isinstance(cases, dict) and cases and all(isinstance(c, dict) for c in cases.values()):
        table = Table(title="evade bench", title_style="bold", header_style="bold cyan")
        table.add_column("metric")
        for label in cases:
            table.add_column(str(label), justify="right")
        keys = list(dict.fromkeys(k for case in cases.values() for k in case))
        for key in keys:
            table.add_row(key, *(_flatten(case.get(key))[0][1] if key in case else "-"
                                 for case in cases.values()))
        tables.append(table)
        headline = {k: v for k, v in results.items() if k != "cases"}
        rest = {k: v for k, v in headline.items()
                if not any(k in case and case[k] == v for case in cases.values())}
        if rest:
            extra = Table(show_header=False, box=None)
            for key, value in _flatten(rest):
                extra.add_row(key, value)
            tables.append(extra)
        return tables
    table = Table(title="evade bench", title_style="bold", header_style="bold cyan")
    table.add_column("key")
    table.add_column("value", justify="right")
    rows = _flatten(results) if isinstance(results, dict) else [("result", str(results))]
    for key, value in rows:
        table.add_row(key, value)
    return [table]


@app.command()
@_reported
def bench(
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the results as one JSON object on stdout.")] = False,
    quick: Annotated[bool, typer.Option(
        "--quick", help="A shorter benchmark (fewer reference solves).")] = False,
):
    """Benchmark the planner: solve times, real-time factor, comparison with IPOPT."""
    try:
        from . import bench as bench_module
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
        sys.stdout.write(_dumps(results) + "\n")
        return
    console = Console()
    for table in _bench_tables(results):
        console.print(table)


@app.command()
@_reported
def reproduce(
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="Output folder for the figures and the table.", file_okay=False)
    ] = Path("out/reproduce"),
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the table rows as JSON on stdout.")] = False,
):
    """Fly every built-in encounter; write the Fig. 3-7 figures and table.md / table.csv."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from .reproduce import reproduce as run_all

    console = Console(stderr=True)
    with Progress("[progress.description]{task.description}", BarColumn(),
                  MofNCompleteColumn(), TimeRemainingColumn(), console=console) as bar:
        task = bar.add_task("flying", total=None)

        def progress(done, total, name):
            bar.update(task, completed=done, total=total, description=f"flying {name}")

        rows = run_all(out, progress=progress)
    table = Table(title="evade reproduce", header_style="bold cyan")
    for column in ("scenario", "min sep [m]", "collision", "max dev [m]", "rejoin [s]",
                   "solve median / p95 [ms]"):
        table.add_column(column)
    for row in rows:
        table.add_row(row["scenario"], _fmt(row["min_separation_m"]),
                      "[bold red]YES[/]" if row["collision"] else "no",
                      _fmt(row["max_deviation_m"]), _fmt(row["rejoin_time_s"]),
                      f"{_fmt(row['solve_ms_median'], '', 3)} / {_fmt(row['solve_ms_p95'], '', 3)}")
    console.print(table)
    console.print(f"[dim]wrote figures, table.md and table.csv to[/] {out}/")
    if as_json:
        sys.stdout.write(_dumps(rows) + "\n")


def _register_extensions() -> None:
    """Commands of the campaign subpackage (sweeps, campaigns; Dask imported on use)."""
    from .campaign.cli import register

    register(app)


_register_extensions()


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``evade`` script; exits with the command's status.

    Runs the app in non-standalone mode so that usage errors (unknown option,
    missing argument, bad option value) are reported as one line too.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        args = ["--help"]
    command = typer.main.get_command(app)
    try:
        code = command.main(args=args, prog_name="evade", standalone_mode=False)
    except KeyboardInterrupt:
        code = _report("interrupted", EXIT_INTERRUPTED)
    except (typer.Abort, EOFError):
        code = _report("interrupted", EXIT_INTERRUPTED)
    except Exception as error:
        # click's UsageError / BadParameter (typer vendors click; matched by interface)
        if callable(getattr(error, "format_message", None)) and isinstance(
                getattr(error, "exit_code", None), int):
            ctx = getattr(error, "ctx", None)
            hint = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
            code = _report(f"{error.format_message()}{hint}", EXIT_BAD_INPUT)
        elif type(error).__name__ == "Abort":
            code = _report("interrupted", EXIT_INTERRUPTED)
        else:
            if os.environ.get("EVADE_DEBUG"):
                raise
            code = _report(f"internal error ({type(error).__name__}: {error}); "
                           "set EVADE_DEBUG=1 for a traceback", EXIT_INTERNAL)
    sys.exit(code if isinstance(code, int) else EXIT_OK)


def _report(message: str, code: int) -> int:
    sys.stderr.write(f"error: {_one_line(message)}\n")
    sys.stderr.flush()
    return code


if __name__ == "__main__":  # pragma: no cover
    main()
