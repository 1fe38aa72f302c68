"""``evade reproduce`` interrupted: nothing flown is lost, and ``--resume`` flies the rest.

The bug: ``timeout -s INT 8 evade reproduce -o DIR`` exited 130 after 22 of 28
encounters and left DIR empty. Now each encounter's row is on disk as soon as it
is flown (``DIR/encounters/NAME.json``, with the partial table
``table.partial.json`` / ``.md`` naming the missing ones), each figure as soon as
its encounters are; the one error line says what was kept and where. A folder
holding results is refused unless ``--resume`` or ``--overwrite`` (as ``evade
campaign``).

In-process tests fly three cheap built-ins (``builtin_names`` patched) and raise
KeyboardInterrupt at the third flight; one test sends a real SIGINT to the real
executable.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import evade.reproduce as rep
from evade.cli import main
from evade.reproduce import COLUMNS, PINNED_COLUMNS, table_row

NAMES = ["head-on", "approach-2", "approach-5"]  # Fig. 3, and Fig. 5 cut in the middle


@pytest.fixture
def flights(monkeypatch):
    """Three built-ins; ``flights.stop_at`` = k raises KeyboardInterrupt at flight k;
    ``flights.flown`` lists the flights, ``flights.rows`` their table rows."""
    real = rep.simulate

    class Flights:
        stop_at = None
        flown: list = []
        rows: dict = {}

    def simulate(scenario, record_plans=False):
        if Flights.stop_at is not None and len(Flights.flown) + 1 == Flights.stop_at:
            Flights.stop_at = None
            raise KeyboardInterrupt
        result = real(scenario, record_plans=record_plans)
        Flights.flown.append(scenario.name)
        Flights.rows.setdefault(scenario.name, table_row(scenario.name, result))
        return result

    Flights.flown, Flights.rows = [], {}
    monkeypatch.setattr(rep, "builtin_names", lambda: list(NAMES))
    monkeypatch.setattr(rep, "simulate", simulate)
    return Flights


def _invoke(capsys, *args) -> tuple[int, list[str]]:
    with pytest.raises(SystemExit) as info:
        main(["reproduce", *args])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return info.value.code, [line for line in err.splitlines() if line.startswith("error:")]


def _no_temporary_files(out: Path) -> None:
    assert not [p for p in out.rglob("*") if p.name.startswith(".") and ".tmp" in p.name]


def _interrupted_run(capsys, flights, out: Path) -> str:
    flights.stop_at = 3
    code, errors = _invoke(capsys, "-o", str(out))
    assert code == 130 and len(errors) == 1, errors
    return errors[0]


def test_ctrl_c_keeps_every_encounter_flown_and_says_where(capsys, flights, tmp_path):
    out = tmp_path / "rep"
    line = _interrupted_run(capsys, flights, out)
    assert line.startswith("error: interrupted: kept 2 of 3 encounters")
    for needle in (str(out / "encounters"), str(out / "table.partial.json"), "1 missing",
                   "1 of 2 figures", f"evade reproduce -o {out} --resume"):
        assert needle in line, (needle, line)
    for name in ("head-on", "approach-2"):  # the rows as flown, to the last bit
        assert json.loads((out / "encounters" / f"{name}.json").read_text()) == \
            flights.rows[name]
    partial = json.loads((out / "table.partial.json").read_text())
    assert partial["partial"] is True and partial["missing"] == ["approach-5"]
    assert partial["rows"] == [flights.rows["head-on"], flights.rows["approach-2"]]
    assert "Partial table" in (out / "table.partial.md").read_text()
    assert (out / "fig3_head_on.png").stat().st_size > 0  # its one encounter is flown
    assert not (out / "fig5_approach_speeds.png").exists()  # approach-5 is missing
    assert not (out / "table.md").exists() and not (out / "table.csv").exists()
    _no_temporary_files(out)


def test_a_rerun_is_refused_then_resume_flies_only_the_rest(capsys, flights, tmp_path):
    out = tmp_path / "rep"
    _interrupted_run(capsys, flights, out)
    kept = {p.name: p.read_bytes() for p in (out / "encounters").iterdir()}

    code, errors = _invoke(capsys, "-o", str(out))  # neither --resume nor --overwrite
    assert code == 2 and len(errors) == 1 and "--resume" in errors[0] \
        and "--overwrite" in errors[0], errors
    code, errors = _invoke(capsys, "-o", str(out), "--resume", "--overwrite")
    assert code == 2 and len(errors) == 1, errors

    flights.flown.clear()
    code, errors = _invoke(capsys, "-o", str(out), "--resume")
    assert code == 0 and errors == []
    # approach-5 flown; approach-2 (kept) re-flown only to draw the Fig. 5 figure
    assert flights.flown == ["approach-5", "approach-2"]
    assert {p.name: p.read_bytes() for p in (out / "encounters").iterdir()
            if p.name in kept} == kept  # kept rows are not replaced
    rows = [json.loads((out / "encounters" / f"{n}.json").read_text()) for n in NAMES]
    assert (out / "table.md").read_text() == rep._markdown(rows)
    with open(out / "table.csv", newline="") as handle:
        assert list(csv.DictReader(handle)) == [
            {k: "" if row[k] is None else str(row[k]) for k in COLUMNS} for row in rows]
    assert not any((out / name).exists() for name in rep.PARTIAL_TABLES)
    assert (out / "fig5_approach_speeds.png").stat().st_size > 0
    _no_temporary_files(out)


def test_overwrite_starts_afresh_with_the_same_numbers(capsys, flights, tmp_path):
    out = tmp_path / "rep"
    _interrupted_run(capsys, flights, out)
    assert _invoke(capsys, "-o", str(out), "--resume")[0] == 0
    resumed = (out / "table.csv").read_text()

    flights.flown.clear()
    flights.rows.clear()
    code, errors = _invoke(capsys, "-o", str(out), "--overwrite")
    assert code == 0 and errors == [] and flights.flown == NAMES
    fresh = [json.loads((out / "encounters" / f"{n}.json").read_text()) for n in NAMES]
    assert fresh == [flights.rows[n] for n in NAMES]

    def pinned(text):
        return [{k: row[k] for k in ("scenario", *PINNED_COLUMNS)}
                for row in csv.DictReader(text.splitlines())]

    assert pinned((out / "table.csv").read_text()) == pinned(resumed)


def test_the_complete_table_files_are_written_as_before(tmp_path, flights):
    """table.csv byte for byte as the former writer (csv.DictWriter on the file)."""
    out = tmp_path / "rep"
    rows = rep.reproduce(out, figures=False)
    before = tmp_path / "before.csv"
    with open(before, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    assert (out / "table.csv").read_bytes() == before.read_bytes()
    assert (out / "table.md").read_text() == rep._markdown(rows)


def _evade() -> list[str]:
    script = Path(sys.executable).with_name("evade")
    return [str(script)] if script.exists() else [sys.executable, "-m", "evade"]


def test_a_real_sigint_keeps_what_was_flown(tmp_path):
    """The bug's own reproducer, with SIGINT sent once two encounters are on disk."""
    out = tmp_path / "rep"
    process = subprocess.Popen([*_evade(), "reproduce", "-o", str(out)], cwd=tmp_path,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "NO_COLOR": "1", "COLUMNS": "200"})
    try:
        deadline = time.monotonic() + 240
        while len(list((out / "encounters").glob("*.json"))) < 2:
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in err, err
    kept = sorted(p.stem for p in (out / "encounters").glob("*.json"))
    assert len(kept) >= 2 and f"kept {len(kept)} of 28 encounters" in errors[0], errors
    partial = json.loads((out / "table.partial.json").read_text())
    assert partial["partial"] is True and partial["flown"] == len(kept)
    assert len(partial["missing"]) == 28 - len(kept)
    _no_temporary_files(out)
