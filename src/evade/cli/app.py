"""The typer application every command module registers on."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="evade",
    help="MPC evasive maneuvering of a rotorcraft UAV (Shim & Sastry): fly see-and-avoid "
         "encounters, plot them, benchmark the planner.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
    context_settings={"help_option_names": ["-h", "--help"]},
)
