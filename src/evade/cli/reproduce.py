"""``evade reproduce``: every built-in encounter, the paper's figures and one table."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .app import app
from .common import dumps, fmt, note_first_compile, reported


@app.command()
@reported
def reproduce(
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="Output folder for the figures and the table.", file_okay=False)
    ] = Path("out/reproduce"),
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the table rows as JSON on stdout.")] = False,
):
    """Fly every built-in encounter; write the Fig. 3-7 figures and table.md / table.csv."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from ..reproduce import reproduce as run_all

    console = Console(stderr=True)
    note_first_compile()
    with Progress("[progress.description]{task.description}", BarColumn(),
                  MofNCompleteColumn(), TimeRemainingColumn(), console=console) as bar:
        task = bar.add_task("flying", total=None)

        def progress(done, total, name):
            bar.update(task, completed=done, total=total, description=f"flying {name}")

        rows = run_all(out, progress=progress)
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
