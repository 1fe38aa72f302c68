"""The ``evade`` command line, one module per group of commands.

``app`` is the typer application (:mod:`.app`); each module registers its
commands on it: :mod:`.run` (run, scenarios), :mod:`.bench` (bench,
bench-campaign), :mod:`.reproduce`, :mod:`.campaign` (campaign, sweep).
:mod:`.common` holds what they share (the one-line error contract, formatting,
scenario lookup). Nothing below the command line imports this package.
"""

from __future__ import annotations

import os
import sys

import typer

from . import bench, campaign, compare, mavlink, replay, reproduce, run  # noqa: F401  (registration)
from .app import app
from .common import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    CliError,
    report,
)

__all__ = ["app", "main", "CliError"]


# options whose value is a path: an empty one would become "." (the current folder)
PATH_OPTIONS = ("--out", "-o", "--daa")


def empty_path_option(args: list[str]) -> str | None:
    """The first path option of ``args`` given an empty value (``-o ''``, ``--out=``),
    or None. typer turns an empty path into ``.``, which would write into the current
    folder: it is refused instead."""
    for i, arg in enumerate(args):
        if arg == "--":
            return None
        name, equals, value = arg.partition("=")
        if equals and name in PATH_OPTIONS and name.startswith("--") and not value.strip():
            return name
        if not equals and arg in PATH_OPTIONS and i + 1 < len(args) and \
                not args[i + 1].strip():
            return arg
    return None


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``evade`` script; exits with the command's status.

    Runs the app in non-standalone mode so that usage errors (unknown option,
    missing argument, bad option value) are reported as one line too.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        args = ["--help"]
    empty = empty_path_option(args)
    if empty is not None:
        sys.exit(report(f"{empty}: must not be empty (give a path)", EXIT_BAD_INPUT))
    command = typer.main.get_command(app)
    try:
        code = command.main(args=args, prog_name="evade", standalone_mode=False)
    except KeyboardInterrupt:
        code = report("interrupted", EXIT_INTERRUPTED)
    except (typer.Abort, EOFError):
        code = report("interrupted", EXIT_INTERRUPTED)
    except Exception as error:
        # click's UsageError / BadParameter (typer vendors click; matched by interface)
        if callable(getattr(error, "format_message", None)) and isinstance(
                getattr(error, "exit_code", None), int):
            ctx = getattr(error, "ctx", None)
            hint = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
            code = report(f"{error.format_message()}{hint}", EXIT_BAD_INPUT)
        elif type(error).__name__ == "Abort":
            code = report("interrupted", EXIT_INTERRUPTED)
        else:
            if os.environ.get("EVADE_DEBUG"):
                raise
            code = report(f"internal error ({type(error).__name__}: {error}); "
                           "set EVADE_DEBUG=1 for a traceback", EXIT_INTERNAL)
    sys.exit(code if isinstance(code, int) else EXIT_OK)
