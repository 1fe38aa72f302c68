"""Rich tables of the command line keep units written in square brackets.

rich reads ``[m]`` or ``[ms]`` as a style tag and prints nothing for it, so the tables
escape their titles, headers and cells.
"""

from __future__ import annotations

import io

from rich.console import Console

from evade.cli.bench import _table
from evade.cli.compare import compare_table


def _render(table) -> str:
    console = Console(file=io.StringIO(), width=240, color_system=None)
    console.print(table)
    return console.file.getvalue()


def test_compare_table_headers_keep_their_units():
    text = _render(compare_table("evade compare", []))
    assert "deviation median / p95 [m]" in text
    assert "effort [m²/s³]" in text


def test_bench_tables_keep_brackets_in_title_headers_and_cells():
    text = _render(_table("solve time [ms]", ["value [s]"], [("[b]old", "[x]")]))
    for fragment in ("solve time [ms]", "value [s]", "[b]old", "[x]"):
        assert fragment in text, fragment
