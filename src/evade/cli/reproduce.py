"""``evade reproduce``: every built-in encounter, the paper's figures and one table.

Each encounter's row is on disk as soon as it is flown (evade.reproduce, "Nothing is
lost"); Ctrl-C exits 130 with one line saying what was kept and where, and
``--resume`` flies the rest into the same folder.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ..errors import ConfigError
from .app import app
from .common import EXIT_INTERRUPTED, CliError, dumps, fmt, note_first_compile, reported


@app.command()
@reported
def reproduce(
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="Output folder for the figures and the table.", file_okay=False)
    ] = Path("out/reproduce"),
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue the run in --out: keep the encounters already flown "
                         "there (--out/encounters/) and fly the rest.")] = False,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="Replace the results already in --out.")] = False,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the table rows as JSON on stdout.")] = False,
):
    """Fly every built-in encounter; write the Fig. 3-7 figures and table.md / table.csv.

    Each encounter's table row is written to --out/encounters/NAME.json as soon as it
    is flown, with the table so far in table.partial.json (listing the encounters
    still missing) and table.partial.md; each figure as soon as its encounters are
    flown; table.md and table.csv once all are. Ctrl-C (exit 130) keeps all of it. A
    folder that already holds results is refused unless --resume (fly only what is
    missing) or --overwrite (start afresh) is given.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from ..reproduce import ReproduceInterrupted, check_output
    from ..reproduce import reproduce as run_all

    if resume and overwrite:
        raise ConfigError("--resume", "cannot be combined with --overwrite")
    if out.exists() and not out.is_dir():
        raise CliError(f"--out: {out} exists and is not a folder")
    check_output(out, resume, overwrite)  # before the progress bar: one line
    console = Console(stderr=True)
    note_first_compile()
    with Progress("[progress.description]{task.description}", BarColumn(),
                  MofNCompleteColumn(), TimeRemainingColumn(), console=console) as bar:
        task = bar.add_task("flying", total=None)

        def progress(done, total, name):
            bar.update(task, completed=done, total=total, description=f"flying {name}")

        try:
            rows = run_all(out, progress=progress, resume=resume, overwrite=overwrite,
                           note=lambda line: bar.console.print(escape(line)))
        except ReproduceInterrupted as stop:
            hint = (f"; \"evade reproduce -o {out} --resume\" flies the rest" if stop.kept
                    else "")
            raise CliError(f"interrupted: {stop}{hint}", EXIT_INTERRUPTED) from None
    table = Table(title="evade reproduce", header_style="bold cyan")
    for column in ("scenario", "min sep [m]", "collision", "max dev [m]", "rejoin [s]",
                   "solve median / p95 [ms]"):
        table.add_column(escape(column))  # a unit in [..] is not a style tag
    for row in rows:
        table.add_row(row["scenario"], fmt(row["min_separation_m"]),
                      "[bold red]YES[/]" if row["collision"] else "no",
                      fmt(row["max_deviation_m"]), fmt(row["rejoin_time_s"]),
                      f"{fmt(row['solve_ms_median'], '', 3)} / {fmt(row['solve_ms_p95'], '', 3)}")
    console.print(table)
    console.print(f"[dim]wrote figures, table.md and table.csv to[/] {out}/")
    if as_json:
        sys.stdout.write(dumps(rows) + "\n")
