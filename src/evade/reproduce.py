"""``evade reproduce``: the paper's encounters and the extensions, figures and one table.

Flies every built-in scenario, writes one figure per paper figure (Fig. 3-7,
with the 50 m laser and the 100 m vision profile) and per extension (several
bogeys, terrain and buildings, cooperative UAVs), and a table (Markdown and CSV)
with, per scenario, the minimum separation, collision, maximum deviation, time
to rejoin the course and solve times.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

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


def reproduce(out_dir, progress=None, figures: bool = True) -> list[dict]:
    """Fly every built-in scenario into ``out_dir``; return the table rows.

    ``progress`` is an optional callable ``(done, total, name)``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = builtin_names()
    results, rows = {}, []
    for i, name in enumerate(names):
        if progress:
            progress(i, len(names), name)
        result = simulate(paper_scenario(name), record_plans=False)
        results[name] = result
        rows.append(table_row(name, result))
    if progress:
        progress(len(names), len(names), "figures")
    with open(out / "table.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    (out / "table.md").write_text(_markdown(rows))
    if figures:
        from .plots.paper import plot_family

        for stem, title, members in FAMILIES:
            for suffix, label in (("", "50 m laser"), ("-vision", "100 m vision")):
                chosen = [m + suffix for m in members if m + suffix in results]
                if not chosen:
                    continue
                plot_family([results[m] for m in chosen], chosen, f"{title} — {label}",
                            out / f"{stem}{suffix.replace('-', '_')}.png")
    return rows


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
