"""What every ``evade`` command shares: the error contract, formatting, scenario lookup.

The contract (README, "Bad input"):

* exit 0: the command did its work. A collision is a result, not an error.
* exit 2: the input cannot be used: a scenario file that does not validate or
  is physically impossible, a run beyond the memory budget, a missing,
  unreadable, oversized or non-regular file, an unknown scenario name, a TOML
  syntax error, a bad option, a file system error on the output, running out
  of memory. ONE line on stderr, ``error: <field or file>: <reason>``
  (at most :data:`MAX_MESSAGE_CHARS` characters), never a traceback.
* exit 130: interrupted (Ctrl-C).
* exit 1: an internal error, a bug of ``evade``: one line too, and
  ``EVADE_DEBUG=1`` shows its traceback.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import re
import sys
from pathlib import Path

import typer
from rich.table import Table

from ..errors import ConfigError

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

MAX_MESSAGE_CHARS = 1000
"""Longest error line written (a path or a value echoed in it is cut)."""

class CliError(Exception):
    """A failure to report as one line (``code`` is the exit status)."""

    def __init__(self, message: str, code: int = EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


def one_line(text: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``text`` with every run of whitespace (newlines too) as one space, cut to ``limit``
    characters (the cut marked with an ellipsis)."""
    text = re.sub(r"\s+", " ", str(text)).strip()
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _fail(message: str, code: int) -> typer.Exit:
    return typer.Exit(report(message, code))


def reported(command):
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
        except MemoryError:
            raise _fail("out of memory: the machine cannot hold this run; shorten "
                        "duration_s, raise planner.dt, fly fewer bogeys or hosts, or lower "
                        "$EVADE_MEMORY_BUDGET_MB", EXIT_BAD_INPUT) from None
        except OSError as error:
            where = f"{error.filename}: " if error.filename else ""
            raise _fail(f"{where}{error.strerror or error}", EXIT_BAD_INPUT) from None
        except Exception as error:
            if os.environ.get("EVADE_DEBUG"):
                raise
            raise _fail(f"internal error ({type(error).__name__}: {error}); "
                        "set EVADE_DEBUG=1 for a traceback", EXIT_INTERNAL) from None

    return wrapper


def jsonable(value):
    """``value`` with NaN/inf as None and numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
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


def dumps(value, indent: int | None = None) -> str:
    """``value`` as JSON (NaN and inf as null, numpy scalars as numbers)."""
    return json.dumps(jsonable(value), indent=indent, allow_nan=False)


def resolve_scenario(spec: str):
    """A built-in name or the path to a TOML file."""
    from ..sim import builtin_names, builtin_scenario, load_scenario

    if spec in builtin_names():
        return builtin_scenario(spec)
    path = Path(spec)
    if path.suffix.lower() == ".toml" or path.exists() or os.sep in spec or "/" in spec:
        if path.is_dir():
            raise ConfigError(str(path), "is a directory, not a scenario file")
        return load_scenario(path)
    return builtin_scenario(spec)  # raises ConfigError naming the unknown scenario


def set_changes(assignments: list[str] | None, where: str) -> dict:
    """``--set KEY=VALUE`` options as ``{dotted key: value}`` (one value per key).

    ``where`` names the command in the error ("a campaign", "a run").

    Raises
    ------
    ConfigError
        A malformed assignment, a key given twice, or more than one value (field ``--set``).
    """
    from ..campaign.sweep import parse_assignment

    changes: dict = {}
    for text in assignments or ():
        key, sep, _ = text.partition("=")
        if not sep or not key.strip():  # the sweep's message would ask for V1,V2,...
            raise ConfigError("--set", f"expected KEY=VALUE, not {text!r}")
        key, values = parse_assignment(text)
        if len(values) != 1:
            raise ConfigError("--set", f"{key}: one value per key in {where} (evade sweep "
                                       "flies a grid of values)")
        if key in changes:
            raise ConfigError("--set", f"{key} given twice")
        changes[key] = values[0]
    return changes


@contextlib.contextmanager
def named_by_set(keys=None):
    """Re-raise a :class:`ConfigError` about a scenario key as field ``--set KEY``
    (``keys``: only for errors under the top-level keys of these; None: any)."""
    try:
        yield
    except ConfigError as error:
        if keys is None or error.field.split(".")[0] in {key.split(".")[0] for key in keys}:
            raise ConfigError(f"--set {error.field}", error.reason) from None
        raise


@contextlib.contextmanager
def options_named(options: dict[str, str]):
    """Re-raise a :class:`ConfigError` about a library argument (a key of ``options``)
    under the command-line option the user typed (its value), with the same reason."""
    try:
        yield
    except ConfigError as error:
        if error.field in options:
            raise ConfigError(options[error.field], error.reason) from None
        raise


SUMMARY_FILES = ("aggregates.json", "comparison.json")
"""The summaries that ``evade campaign`` and ``evade compare`` write beside their results."""


def drop_other_summaries(out: Path, keep: str) -> None:
    """On ``--overwrite``: remove the summary that the other of ``evade campaign`` and
    ``evade compare`` left in ``out`` (its results are replaced, so it would be stale)."""
    for name in SUMMARY_FILES:
        if name != keep:
            (out / name).unlink(missing_ok=True)


def given_on_command_line(ctx, parameter: str) -> bool:
    """Whether the user typed the option behind ``parameter`` (not its default)."""
    # by name: typer may carry its own copy of click, with its own ParameterSource enum
    return getattr(ctx.get_parameter_source(parameter), "name", None) == "COMMANDLINE"


def check_executor_options(workers: int | None, scheduler: str | None = None) -> None:
    """Raise a :class:`ConfigError` naming the option unless ``--workers`` is None or
    >= 1 and ``--scheduler`` is None or a Dask scheduler address (checked before any
    flight, so no progress bar starts first)."""
    if workers is not None and workers < 1:
        raise ConfigError("--workers", "must be >= 1")
    from ..campaign.executor import check_scheduler

    with options_named({"scheduler": "--scheduler"}):
        check_scheduler(scheduler)


def check_seed(seed: int, field: str = "--seed") -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless 0 <= ``seed`` <=
    :data:`evade.sim.scenario.MAX_SEED` (the scenario schema's bound)."""
    from ..sim.scenario import check_seed as check_scenario_seed

    check_scenario_seed(seed, field)


def check_encounter_count(n: int, low: int = 1, field: str = "--n") -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless ``low`` <= ``n`` <= the
    campaigns' bound (:data:`evade.campaign.runner.MAX_ENCOUNTERS`)."""
    from ..campaign.runner import MAX_ENCOUNTERS

    if not low <= n <= MAX_ENCOUNTERS:
        raise ConfigError(field, f"must be an integer from {low} to {MAX_ENCOUNTERS:,}, "
                                 f"got {n}")


def checked_profile(profile: str) -> str:
    """``profile`` if it names a behaviour profile (evade.profiles), else a ConfigError
    naming ``--profile`` and the known ones."""
    from ..profiles import get_profile

    try:
        get_profile(profile)
    except ConfigError as error:
        raise ConfigError("--profile", error.reason) from None
    return profile


def safe_name(name: str) -> str:
    """``name`` with every character but letters, digits, ``._-`` replaced (a folder name)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "scenario"


def fmt(value, unit: str = "", digits: int = 2) -> str:
    """``value`` for a table: ``digits`` decimals for a float, yes/no for a bool, "n/a" for
    None or NaN, then ``unit``."""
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


def metrics_table(name: str, metrics: dict) -> Table:
    """The run metrics of ``evade run`` (``metrics.json``'s keys) as a rich table."""
    m = metrics
    table = Table(title=f"evade run: {name}", title_style="bold", show_header=True,
                  header_style="bold cyan")
    table.add_column("metric")
    table.add_column("value", justify="right")
    collision = bool(m.get("collision"))
    table.add_row("collision", "[bold red]YES[/]" if collision else "[green]no[/]")
    if m.get("unavoidable_predicted"):
        table.add_row("unavoidable", "[bold red]predicted[/] at "
                      f"{fmt(m.get('unavoidable_predicted_at_s'), 's')} (best plan < collision "
                      "radius)")
    table.add_row("min separation", fmt(m.get("min_separation_m"), "m"))
    table.add_row("  at time", fmt(m.get("time_of_min_separation_s"), "s"))
    table.add_row("  horizontal / vertical",
                  f"{fmt(m.get('horizontal_separation_at_min_m'))} / "
                  f"{fmt(m.get('vertical_separation_at_min_m'))} m")
    volume = m.get("volume")
    if isinstance(volume, dict) and math.isfinite(volume.get("min_margin") or math.inf):
        size = f"{volume['name']} volume ({volume['horizontal_m']:g} / {volume['vertical_m']:g} m)"
        if volume["entered"]:
            table.add_row(size, f"[bold red]entered[/] at {fmt(volume['entry_time_s'], 's')}, "
                                f"{fmt(volume['inside_s'], 's')} inside")
        else:
            table.add_row(size, "[green]clear[/]")
        table.add_row("  least margin (< 1 inside)",
                      f"{volume['min_margin']:.2f} at {fmt(volume['min_margin_time_s'], 's')}")
    table.add_row("max deviation from route", fmt(m.get("max_deviation_m"), "m"))
    table.add_row("rms deviation", fmt(m.get("rms_deviation_m"), "m"))
    rejoin = (f"yes, {fmt(m.get('rejoin_time_s'), 's', 1)} after closest approach"
              if m.get("rejoined") else "no")
    table.add_row("rejoined route", rejoin)
    table.add_row("EVASION", f"{m.get('evasion_activations')}×, "
                             f"{fmt(m.get('evasion_time_s'), 's', 1)}")
    table.add_row("tie-breaks", str(m.get("tie_breaks")))
    table.add_row("control effort", fmt(m.get("control_effort"), "m²/s³", 1))
    solver = m.get("solver")
    if isinstance(solver, dict):
        chosen = solver["method"] + (", diagonal" if solver["preconditioner"] == "diagonal"
                                     else "")
        if solver["setting"] == "auto":  # what auto chose at this horizon
            chosen += f" (auto, N = {solver['horizon']})"
        table.add_row("solver", chosen)
    table.add_row("solve time median / p95 / max",
                  f"{fmt(m.get('solve_ms_median'))} / {fmt(m.get('solve_ms_p95'))} / "
                  f"{fmt(m.get('solve_ms_max'))} ms")
    table.add_row("iterations mean / max",
                  f"{fmt(m.get('iterations_mean'), '', 1)} / {m.get('iterations_max')}")
    table.add_row("real-time factor", fmt(m.get("realtime_factor"), "×", 1))
    table.add_row("flown", f"{fmt(m.get('duration_s'), 's', 2)} "
                           f"({m.get('steps')} steps, {m.get('end_reason')})")
    return table


def note_first_compile(stream=None) -> None:
    """One line on a terminal's stderr when this build's kernels are not compiled yet, so
    that the first command after an install or an edit (minutes of compiling) does not
    look hung. Not on a pipe or a file: there stderr is the one-line error contract's."""
    import numba

    from .. import _jit

    stream = sys.stderr if stream is None else stream
    if not (getattr(stream, "isatty", None) and stream.isatty()) or _jit.kernels_cached():
        return
    stream.write("evade: compiling the numba kernels for this build (first use: several "
                 f"minutes; then cached in {numba.config.CACHE_DIR})\n")
    stream.flush()


def report(message: str, code: int) -> int:
    """Write ``error: <message>`` as one line to stderr; return ``code``."""
    sys.stderr.write(f"error: {one_line(message)}\n")
    sys.stderr.flush()
    return code


