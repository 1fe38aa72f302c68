"""The table of ``evade reproduce`` is pinned: every built-in row, as the table prints it.

Each reference (``tests/data/reproduce_table*.json``) was written by flying
:func:`evade.reproduce.paper_scenario` for every built-in and keeping the table's
columns that do not depend on the machine's speed. Their last bits do depend on the
CPU, and the closed loop amplifies last-bit differences in the encounters that switch
modes. Not through numba's code generation (compiled for a generic CPU,
``NUMBA_CPU_NAME=generic``, the head-on row here is the same to the last bit);
presumably the maths and linear-algebra libraries, which pick code paths per CPU. On the AMD EPYC
machine of 2026-12-20, 19 of the 28 rows differed from the table written on the
earlier machine, by 0.01 to 0.15 (m or s), angle-45 by 0.9. So there is one reference
per CPU seen, and the table must equal one of them exactly. On a CPU with no
reference the rows must lie within :data:`CROSS_CPU_TOLERANCE` of one, and a warning
says how to add that CPU's reference. Regenerate a reference only for a deliberate
behaviour change (all of them then), and say so in the commit::

    python -m evade.reproduce --pin tests/data/reproduce_table.json
"""

import json
import warnings
from pathlib import Path

import pytest

from evade.reproduce import PINNED_COLUMNS, paper_scenario, table_row
from evade.sim import builtin_names, simulate

DATA = Path(__file__).parent / "data"
REFERENCES = {path.name: json.loads(path.read_text())
              for path in sorted(DATA.glob("reproduce_table*.json"))}
CROSS_CPU_TOLERANCE = 1.0  # m or s; the largest cross-CPU difference seen is 0.93 (angle-45)


def _row(name):
    row = table_row(name, simulate(paper_scenario(name), record_plans=False))
    return {k: row[k] for k in PINNED_COLUMNS}


def _close(row, reference):
    return all(row[k] == reference[k] if isinstance(row[k], bool) or reference[k] is None
               or row[k] is None else abs(row[k] - reference[k]) <= CROSS_CPU_TOLERANCE
               for k in PINNED_COLUMNS)


def test_every_reference_pins_every_built_in():
    assert REFERENCES
    for reference in REFERENCES.values():
        assert sorted(reference) == sorted(builtin_names())


@pytest.mark.parametrize("name", ["head-on"])
def test_head_on_row_bit_for_bit(name):
    """Issue 6: the paper profile unchanged, the reproduce table's head-on row exactly
    as one CPU's reference has it."""
    row = _row(name)
    assert any(row == reference[name] for reference in REFERENCES.values()), row


def test_the_whole_table_is_unchanged():
    table = {name: _row(name) for name in builtin_names()}
    if any(table == reference for reference in REFERENCES.values()):
        return
    near = [file for file, reference in REFERENCES.items()
            if all(_close(table[name], reference[name]) for name in table)]
    assert near, {name: (table[name], {file: reference[name]
                                       for file, reference in REFERENCES.items()})
                  for name in table
                  if all(table[name] != reference[name] for reference in REFERENCES.values())}
    warnings.warn(f"no reproduce reference for this CPU; the table lies within "
                  f"{CROSS_CPU_TOLERANCE} of {near[0]}. Add one: python -m evade.reproduce "
                  f"--pin tests/data/reproduce_table_<cpu>.json", stacklevel=1)
