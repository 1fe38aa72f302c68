"""Set-ups refused before any flight, and output folders kept honest (an audit's findings
of 2026-12-24): empty paths, out-of-range counts and seeds, physically impossible
``--set`` values and grid points, grids too large to hold, a sweep or a campaign folder
that would be silently replaced or misreported, and error locations inside unions."""

from __future__ import annotations

import json
import time

import pytest
from typer.testing import CliRunner

from evade.cli import app, empty_path_option, main

runner = CliRunner()


def _one_line_error(result, *needles):
    assert result.exit_code == 2, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: "), result.stderr
    for needle in needles:
        assert needle in lines[0], result.stderr
    return lines[0]


@pytest.mark.parametrize("args, name", [
    (["run", "head-on", "-o", ""], "-o"),
    (["campaign", "--out=", "--n", "2"], "--out"),
    (["run", "head-on", "--daa", " "], "--daa"),
    (["sweep", "head-on", "--out", "", "--set", "bogeys.0.speed=3"], "--out"),
])
def test_an_empty_path_is_refused(args, name):
    assert empty_path_option(args) == name


def test_non_empty_paths_and_values_after_double_dash_pass():
    assert empty_path_option(["run", "head-on", "-o", "out/x"]) is None
    assert empty_path_option(["run", "head-on", "--", "-o", ""]) is None
    assert empty_path_option(["campaign", "--set", "", "--n", "2"]) is None


def test_an_empty_out_writes_nothing_into_the_current_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        main(["run", "head-on", "--no-figure", "-o", ""])
    assert stop.value.code == 2
    assert capsys.readouterr().err.strip() == "error: -o: must not be empty (give a path)"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, needle", [
    (["campaign", "--n", "10000001"], "--n: must be an integer from 1 to 10,000,000"),
    (["campaign", "--n", "0"], "--n: must be an integer from 1 to 10,000,000"),
    (["campaign", "--seed", str(2**63)], "--seed: must be an integer from 0 to"),
    (["compare", "--n", "10000001"], "--n:"),
    (["compare", "--seed", "-1"], "--seed:"),
    (["bench-campaign", "--n", "99999999999"], "--n: must be an integer from 2 to"),
])
def test_counts_and_seeds_out_of_range_leave_no_folder(tmp_path, args, needle):
    out = tmp_path / "out"
    result = runner.invoke(app, [*args, "--out", str(out), "--no-progress"]
                           if args[0] != "bench-campaign" else [*args, "--no-progress"])
    _one_line_error(result, needle)
    assert not out.exists()  # no folder, and no lock file left in one


def test_an_impossible_set_is_refused_before_the_campaign(tmp_path):
    out = tmp_path / "c"
    started = time.perf_counter()
    result = runner.invoke(app, ["campaign", "--n", "5", "--workers", "1", "--no-progress",
                                 "--no-figures", "--set", "host.cruise_speed=14",
                                 "--out", str(out)])
    _one_line_error(result, "--set host.cruise_speed", "admissible speed")
    assert not out.exists()
    assert time.perf_counter() - started < 60.0  # refused, not flown five times


def test_a_host_below_the_ground_is_refused_by_compare(tmp_path):
    scenario = tmp_path / "below.toml"
    scenario.write_text('name = "below"\n[host]\naltitude = -5\n\n[[bogeys]]\nspeed = 5\n')
    out = tmp_path / "p"
    result = runner.invoke(app, ["compare", "--n", "3", "--workers", "1", "--no-progress",
                                 "--no-figures", "--scenario", str(scenario),
                                 "--out", str(out)])
    _one_line_error(result, "host.altitude", "above the ground")
    assert not out.exists()


def test_an_impossible_grid_point_is_refused_before_the_sweep(tmp_path):
    out = tmp_path / "s"
    result = runner.invoke(app, ["sweep", "head-on", "--workers", "1", "--no-progress",
                                 "--set", "host.cruise_speed=3,14", "--out", str(out)])
    _one_line_error(result, "--set host.cruise_speed", "14 m/s")
    assert not (out / "sweep.parquet").exists()


def test_a_grid_too_large_to_hold_is_refused_at_once(tmp_path):
    import resource

    values = ",".join(str(v) for v in range(1, 5001))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    started = time.perf_counter()
    result = runner.invoke(app, ["sweep", "head-on", "--no-progress", "--set",
                                 f"bogeys.0.speed={values}", "--set",
                                 f"sensor.noise_std={values}", "--out", str(tmp_path / "s")])
    line = _one_line_error(result, "25,000,000 points", "5000 x 5000", "more than 50,000")
    assert "--set sensor.noise_std" in line
    assert time.perf_counter() - started < 30.0
    grown_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kb < 500_000  # the 25 M points were never materialised (5.5 GB before)


def test_a_sweep_does_not_silently_replace_another(tmp_path):
    out = tmp_path / "s"
    first = runner.invoke(app, ["sweep", "head-on", "--workers", "1", "--no-progress",
                                "--set", "bogeys.0.speed=3", "--out", str(out)])
    assert first.exit_code == 0, first.stderr
    written = (out / "sweep.parquet").read_bytes()
    again = runner.invoke(app, ["sweep", "head-on", "--workers", "1", "--no-progress",
                                "--set", "bogeys.0.speed=4", "--out", str(out)])
    _one_line_error(again, "--out", "already holds a sweep", "--overwrite")
    assert (out / "sweep.parquet").read_bytes() == written
    replaced = runner.invoke(app, ["sweep", "head-on", "--workers", "1", "--no-progress",
                                   "--set", "bogeys.0.speed=4", "--out", str(out),
                                   "--overwrite", "--json"])
    assert replaced.exit_code == 0, replaced.stderr
    assert json.loads(replaced.stdout)["grid"] == {"bogeys.0.speed": [4]}


def test_a_resume_with_fewer_encounters_is_refused_and_more_extend(tmp_path):
    out = tmp_path / "c"
    base = ["campaign", "--seed", "1", "--workers", "1", "--no-progress", "--no-figures",
            "--out", str(out)]
    assert runner.invoke(app, [*base, "--n", "3"]).exit_code == 0
    fewer = runner.invoke(app, [*base, "--n", "2", "--resume"])
    _one_line_error(fewer, "2 is fewer than the 3 encounters", "n >= 3")
    more = runner.invoke(app, [*base, "--n", "4", "--resume", "--json"])
    assert more.exit_code == 0, more.stderr
    assert json.loads(more.stdout)["n"] == 4


def test_overwriting_a_comparison_with_a_campaign_drops_the_stale_summary(tmp_path):
    out = tmp_path / "x"
    compared = runner.invoke(app, ["compare", "--n", "2", "--workers", "1", "--no-progress",
                                   "--no-figures", "--strategies", "mpc", "--out", str(out)])
    assert compared.exit_code == 0, compared.stderr
    assert (out / "comparison.json").exists()
    flown = runner.invoke(app, ["campaign", "--n", "2", "--workers", "1", "--no-progress",
                                "--no-figures", "--overwrite", "--out", str(out)])
    assert flown.exit_code == 0, flown.stderr
    assert (out / "aggregates.json").exists()
    assert not (out / "comparison.json").exists()


def test_daa_into_a_new_folder_is_written_there_and_reported_there(tmp_path):
    daa = tmp_path / "exports" / "sub" / "head-on.daa"
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", "head-on", "--no-figure", "--daa", str(daa),
                                 "--out", str(out)], env={"COLUMNS": "1000"})
    assert result.exit_code == 0, result.stderr
    assert daa.stat().st_size > 0
    said = " ".join(result.stdout.split())
    assert f"to {out}/ and {daa}" in said, result.stdout
    assert not (out / "head-on.daa").exists()


@pytest.mark.parametrize("value, needle", [
    ("[0,-1]", "--set volume.0: Input should be greater than 0"),
    ("[1]", "--set volume.1: missing required field"),
])
def test_a_union_error_names_the_key_not_the_member_type(value, needle, tmp_path):
    result = runner.invoke(app, ["run", "head-on", "--no-figure", "--out",
                                 str(tmp_path / "r"), "--set", f"volume={value}"])
    line = _one_line_error(result, needle)
    assert "constrained" not in line and "tuple[" not in line


def test_the_distribution_help_names_every_distribution():
    for command in ("campaign", "compare"):
        result = runner.invoke(app, [command, "--help"], env={"COLUMNS": "200"})
        assert result.exit_code == 0
        assert "manoeuvring" in " ".join(result.stdout.split()), command
