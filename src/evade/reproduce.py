"""``evade reproduce``: the paper's encounters and the extensions, figures and one table.

Flies every built-in scenario, writes one figure per paper figure (Fig. 3-7,
with the 50 m laser and the 100 m vision profile) and per extension (several
bogeys, terrain and buildings, cooperative UAVs), and a table (Markdown and CSV)
with, per scenario, the minimum separation, collision, maximum deviation, time
to rejoin the course and solve times.

Nothing is lost
---------------
Each encounter's table row is written to ``DIR/encounters/<name>.json`` as soon as it
is flown, with the table so far, marked partial, in ``DIR/table.partial.json`` (which
lists the encounters still missing) and ``DIR/table.partial.md``; each figure as soon
as its encounters are flown. Only a complete run writes ``table.md`` and ``table.csv``
(and removes the partial table). Every file is written through a temporary file and a
rename, so an interrupt or a ``kill -9`` leaves no half-written file.

A folder that already holds results is never replaced silently (as with ``evade
campaign``): ``resume=True`` (``--resume``) keeps the encounters in
``DIR/encounters/`` and flies the rest, ``overwrite=True`` (``--overwrite``) discards
them first. A figure whose encounters were all flown in an earlier session and which
is missing is drawn after re-flying them (the figures need the tracks, which are not
stored); their kept rows stay as they are.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import uuid
from pathlib import Path

from .campaign.store import write_text_atomic
from .errors import ConfigError
from .sim.library import builtin_names, builtin_scenario
from .sim.simulator import simulate

FAMILIES = (
    ("fig3_head_on", "Fig. 3: head-on, bogey 10 m/s", ["head-on"]),
    ("fig4_short_horizon", "Fig. 4: head-on with N = 20", ["short-horizon"]),
    ("fig5_approach_speeds", "Fig. 5: head-on approach speeds 2, 5, 15, 30 m/s",
     ["approach-2", "approach-5", "approach-15", "approach-30"]),
    ("fig6_incident_angles", "Fig. 6: incident angles 45, 90, 135, 180 deg, bogey 10 m/s",
     ["angle-45", "angle-90", "angle-135", "angle-180"]),
    ("fig7_two_uav", "Fig. 7: two UAVs head-on, both evading (horizontal only)",
     ["two-uav", "two-uav-centralized"]),
    ("ext_three_bogeys", "Extension: three bogeys from different directions and altitudes",
     ["three-bogeys"]),
    ("ext_terrain_buildings", "Extension: terrain and buildings", ["terrain-buildings"]),
    ("ext_converging_4", "Extension: four UAVs converging on one point",
     ["converging-4", "converging-4-centralized"]),
)
COLUMNS = ("scenario", "description", "min_separation_m", "collision", "max_deviation_m",
           "rejoin_time_s", "solve_ms_median", "solve_ms_p95", "realtime_factor")
ENCOUNTERS = "encounters"
"""Subfolder of the output with one ``<name>.json`` per encounter flown (its table row)."""
TABLES = ("table.csv", "table.md")
PARTIAL_TABLES = ("table.partial.json", "table.partial.md")


PINNED_COLUMNS = ("min_separation_m", "collision", "max_deviation_m", "rejoin_time_s")
"""The table's columns that do not depend on the machine's speed (solve times do); the
last bits of their arithmetic do depend on the CPU, so tests/test_reproduce.py pins them
per CPU seen."""


def table_row(name: str, result) -> dict:
    """The table row (:data:`COLUMNS`) of built-in ``name`` flown as ``result``: the worst
    host's minimum separation [m], any collision, the largest deviation [m], the latest
    rejoin time [s] (None: some host never rejoined) and host 0's solve times [ms]."""
    m = result.metrics
    hosts = result.hosts or [result]
    worst = min(hosts, key=lambda r: r.metrics.min_separation_m).metrics
    return {
        "scenario": name, "description": result.scenario.description,
        "min_separation_m": round(worst.min_separation_m, 2),
        "collision": any(r.metrics.collision for r in hosts),
        "max_deviation_m": round(max(r.metrics.max_deviation_m for r in hosts), 2),
        "rejoin_time_s": (None if any(not r.metrics.rejoined for r in hosts) else
                          round(max(r.metrics.rejoin_time_s for r in hosts), 2)),
        "solve_ms_median": round(m.solve_ms_median, 4),
        "solve_ms_p95": round(m.solve_ms_p95, 4),
        "realtime_factor": round(m.realtime_factor, 1),
    }


def _markdown(rows) -> str:
    header = "| " + " | ".join(COLUMNS[:1] + COLUMNS[2:]) + " |"
    lines = [header, "|" + "---|" * (len(COLUMNS) - 1)]
    for row in rows:
        cells = []
        for key in COLUMNS[:1] + COLUMNS[2:]:
            value = row[key]
            if value is None or (isinstance(value, float) and math.isnan(value)):
                value = "never"
            elif isinstance(value, bool):
                value = "**YES**" if value else "no"
            cells.append(str(value))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def paper_scenario(name: str):
    """Built-in scenario ``name`` as the paper flies it: the ``paper`` profile, and the
    solver's wall-clock budget off so the table does not depend on the machine's load."""
    return builtin_scenario(name).with_changes(profile="paper",
                                               **{"planner.time_budget_ms": 0.0})


def figure_groups() -> list[tuple[str, str, list[str]]]:
    """Every figure ``reproduce`` writes: ``(file name, title, built-ins drawn)``."""
    names = set(builtin_names())
    groups = []
    for stem, title, members in FAMILIES:
        for suffix, label in (("", "50 m laser"), ("-vision", "100 m vision")):
            chosen = [m + suffix for m in members if m + suffix in names]
            if chosen:
                groups.append((f"{stem}{suffix.replace('-', '_')}.png", f"{title} — {label}",
                               chosen))
    return groups


class ReproduceInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`reproduce`, after what was flown is on disk: ``kept`` and
    ``missing`` list the encounters, ``figures_missing`` the figures not written."""

    def __init__(self, out: Path, kept: list[str], missing: list[str],
                 figures_missing: list[str], table_written: bool = False):
        self.out, self.kept, self.missing = Path(out), kept, missing
        self.figures_missing = figures_missing
        self.table_written = table_written
        total = len(kept) + len(missing)
        figures = len(figure_groups())
        if not kept:
            text = f"no encounter flown yet, nothing kept in {self.out}"
        else:
            text = (f"kept {len(kept)} of {total} encounters ({self.out / ENCOUNTERS}/), "
                    + (f"the table ({self.out / TABLES[1]})" if table_written else
                       f"the partial table ({self.out / PARTIAL_TABLES[0]}, listing the "
                       f"{len(missing)} missing)")
                    + f" and {figures - len(figures_missing)} of {figures} figures "
                      f"({self.out}/)")
        super().__init__(text)


def _write_row(out: Path, name: str, row: dict) -> None:
    write_text_atomic(out / ENCOUNTERS / f"{name}.json", json.dumps(row, indent=1) + "\n")


def _csv(rows) -> str:
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def _write_partial(out: Path, rows: dict, names: list[str]) -> None:
    """The table so far, marked partial (:data:`PARTIAL_TABLES`)."""
    flown = [rows[n] for n in names if n in rows]
    missing = [n for n in names if n not in rows]
    record = {"partial": True, "flown": len(flown), "total": len(names), "missing": missing,
              "note": "an interrupted evade reproduce: table.md and table.csv are written "
                      "once every encounter is flown (--resume flies the missing ones)",
              "rows": flown}
    write_text_atomic(out / PARTIAL_TABLES[0], json.dumps(record, indent=1) + "\n")
    write_text_atomic(out / PARTIAL_TABLES[1],
                f"**Partial table**: {len(flown)} of {len(names)} encounters flown; missing: "
                f"{', '.join(missing) or 'none'}.\n\n" + _markdown(flown))


def held_results(out_dir) -> list[Path]:
    """The files of an earlier ``reproduce`` in ``out_dir`` (rows, tables, partial tables)."""
    out = Path(out_dir)
    files = [out / ENCOUNTERS / f"{name}.json" for name in builtin_names()]
    files += [out / name for name in TABLES + PARTIAL_TABLES]
    return [path for path in files if path.is_file()]


def check_output(out_dir, resume: bool = False, overwrite: bool = False) -> list[Path]:
    """The earlier results in ``out_dir`` (:func:`held_results`); a :class:`ConfigError`
    when there are some and neither ``resume`` nor ``overwrite`` says what to do."""
    if resume and overwrite:
        raise ConfigError("resume", "cannot be combined with overwrite")
    held = held_results(out_dir)
    if held and not (resume or overwrite):
        raise ConfigError("out", f"{out_dir} already holds reproduce results: --resume "
                                 "(resume=True) keeps the encounters flown and flies the rest, "
                                 "--overwrite (overwrite=True) replaces them")
    return held


def _read_row(path: Path, name: str) -> dict:
    try:
        row = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise ConfigError("resume", f"{path}: unreadable ({error}); use --overwrite") from None
    if not isinstance(row, dict) or sorted(row) != sorted(COLUMNS) or row["scenario"] != name:
        raise ConfigError("resume", f"{path}: not the table row of {name}; use --overwrite")
    return row


def reproduce(out_dir, progress=None, figures: bool = True, *, resume: bool = False,
              overwrite: bool = False, note=None) -> list[dict]:
    """Fly every built-in scenario into ``out_dir``; return the table rows.

    ``progress`` is an optional callable ``(done, total, name)``, ``note`` one taking a
    status line. ``resume``: keep the encounters already in ``out_dir`` and fly the
    rest; ``overwrite``: discard them first; neither: refuse a folder holding results
    (module doc). Ctrl-C raises :class:`ReproduceInterrupted` once everything flown is
    on disk.
    """
    from .campaign.store import OutputLock

    out = Path(out_dir)
    names = builtin_names()
    check_output(out, resume, overwrite)
    with OutputLock(out):
        held = check_output(out, resume, overwrite)  # again, now that the folder is ours
        if held and overwrite:
            for path in held + [out / group[0] for group in figure_groups()]:
                path.unlink(missing_ok=True)
        (out / ENCOUNTERS).mkdir(exist_ok=True)
        rows = {}
        if resume:
            for name in names:
                path = out / ENCOUNTERS / f"{name}.json"
                if path.is_file():
                    rows[name] = _read_row(path, name)
            if note and rows:
                note(f"resume: {len(rows)} of {len(names)} encounters already flown in "
                     f"{out}, {len(names) - len(rows)} to go")
        # a figure is (re)drawn unless it is on disk and drawn from kept encounters only
        pending = [group for group in figure_groups() if figures and not (
            (out / group[0]).is_file() and all(m in rows for m in group[2]))]
        results = {}
        complete = False
        try:
            for name in names:
                if name in rows:
                    continue
                if progress:
                    progress(len(rows), len(names), name)
                result = simulate(paper_scenario(name), record_plans=False)
                results[name] = result
                rows[name] = table_row(name, result)
                _write_row(out, name, rows[name])
                _write_partial(out, rows, names)
                pending = _draw_ready(out, pending, results)
            if progress:
                progress(len(names), len(names), "figures")
            table = [rows[name] for name in names]
            write_text_atomic(out / TABLES[0], _csv(table), newline="")
            write_text_atomic(out / TABLES[1], _markdown(table))
            for partial in PARTIAL_TABLES:
                (out / partial).unlink(missing_ok=True)
            complete = True
            if pending:  # figures of encounters kept from an earlier session
                for group in list(pending):
                    for member in group[2]:
                        if member not in results:
                            results[member] = simulate(paper_scenario(member),
                                                       record_plans=False)
                    pending = _draw_ready(out, pending, results)
        except KeyboardInterrupt:
            for name, row in rows.items():  # an interrupt between a row and its file
                if not (out / ENCOUNTERS / f"{name}.json").is_file():
                    _write_row(out, name, row)
            if rows and not complete:
                _write_partial(out, rows, names)
            raise ReproduceInterrupted(out, [n for n in names if n in rows],
                                       [n for n in names if n not in rows],
                                       [group[0] for group in pending], complete) from None
    return [rows[name] for name in names]


def _draw_ready(out: Path, pending: list, results: dict) -> list:
    """Draw every ``pending`` figure whose encounters are all in ``results``; return the
    rest. Each is written to a temporary file and renamed."""
    from .plots.paper import plot_family

    left = []
    for file, title, members in pending:
        if not all(m in results for m in members):
            left.append((file, title, members))
            continue
        temporary = out / f".{Path(file).stem}.{uuid.uuid4().hex[:8]}.tmp.png"
        try:
            plot_family([results[m] for m in members], members, title, temporary)
            os.replace(temporary, out / file)
        finally:
            temporary.unlink(missing_ok=True)
    return left


def pin_table(path) -> dict:
    """Fly every built-in as the table does and write its :data:`PINNED_COLUMNS` to
    ``path`` (JSON): a reference of tests/test_reproduce.py (one per CPU)."""
    pinned = {}
    for name in builtin_names():
        row = table_row(name, simulate(paper_scenario(name), record_plans=False))
        pinned[name] = {k: row[k] for k in PINNED_COLUMNS}
    Path(path).write_text(json.dumps(pinned, indent=1, sort_keys=True) + "\n")
    return pinned


if __name__ == "__main__":  # python -m evade.reproduce --pin FILE
    import sys

    if len(sys.argv) != 3 or sys.argv[1] != "--pin":
        sys.exit("usage: python -m evade.reproduce --pin FILE")
    pin_table(sys.argv[2])
