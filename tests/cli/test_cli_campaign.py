"""``evade campaign``, ``evade sweep``, ``evade bench-campaign``: outputs and one-line errors.

The commands belong to the main application (:mod:`evade.cli.campaign` and
:mod:`evade.cli.bench` register them on :data:`evade.cli.app`).
"""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from evade.cli import app as main_app

runner = CliRunner()


@pytest.fixture(scope="module")
def app():
    return main_app


def _one_line_error(result, field):
    assert result.exit_code == 2, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ") and field in lines[0], result.stderr


def test_commands_are_registered(app):
    names = {c.name or c.callback.__name__ for c in app.registered_commands}
    assert {"campaign", "sweep", "bench-campaign"} <= names


def test_campaign_json_files_and_figures(app, tmp_path):
    out = tmp_path / "campaign"
    result = runner.invoke(app, ["campaign", "--n", "3", "--seed", "5", "--out", str(out),
                                 "--workers", "1", "--json", "--no-progress"])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    for key in ("n", "collisions", "nmac_equipped", "nmac_unequipped", "risk_ratio",
                "risk_ratio_ci", "encounter_steps_per_s"):
        assert key in data
    assert data["n"] == 3
    assert data["nmac_threshold"]["name"] == "snmac"
    assert "risk ratio" in result.stderr  # the table goes to stderr with --json
    table = pq.read_table(out / "encounters.parquet")
    assert table.num_rows == 3
    assert json.loads((out / "aggregates.json").read_text())["n"] == 3
    for name in ("separation_histogram", "risk_ratio", "cpa_geometry"):
        assert (out / f"{name}.png").stat().st_size > 1000
    # the same folder again: refused without --resume, continued with it
    again = runner.invoke(app, ["campaign", "--n", "3", "--seed", "5", "--out", str(out),
                                "--workers", "1", "--no-progress"])
    _one_line_error(again, "out")
    resumed = runner.invoke(app, ["campaign", "--n", "4", "--seed", "5", "--out", str(out),
                                  "--workers", "1", "--resume", "--json", "--no-figures",
                                  "--no-progress", "--nmac", "nmac"])
    _one_line_error(resumed, "resume")  # another NMAC threshold: refused
    resumed = runner.invoke(app, ["campaign", "--n", "4", "--seed", "5", "--out", str(out),
                                  "--workers", "1", "--resume", "--json", "--no-figures",
                                  "--no-progress"])
    assert resumed.exit_code == 0, resumed.stderr
    data = json.loads(resumed.stdout)
    assert data["n"] == 4 and data["new_encounters"] == 1


@pytest.mark.parametrize("args, field", [
    (["--nmac", "bogus"], "--nmac"),
    (["--well-clear", "1,2,3"], "--well-clear"),
    (["--sensor", "sonar"], "--sensor"),
    (["--n", "0"], "--n"),
    (["--workers", "0"], "--workers"),
    (["--resume", "--overwrite"], "--resume"),
    (["--scheduler", " "], "--scheduler"),
    (["--distribution", "harch"],
     "--distribution: unknown distribution 'harch' (did you mean harsh?) (known: "),
])
def test_campaign_bad_input_is_one_line(app, tmp_path, args, field):
    result = runner.invoke(app, ["campaign", "--out", str(tmp_path / "c"), "--no-progress",
                                 *args])
    _one_line_error(result, field)


@pytest.mark.parametrize("command", [
    ["campaign", "--n", "2"], ["compare", "--n", "2"], ["bench-campaign", "--n", "2"],
    ["sweep", "head-on", "--set", "bogeys.0.speed=5,15"]])
def test_a_bad_scheduler_is_named_as_the_option_before_any_flight(app, tmp_path, command):
    out = tmp_path / "c"
    args = [*command, "--scheduler", "garbage", "--no-progress"]
    if command[0] != "bench-campaign":
        args += ["--out", str(out)]
    result = runner.invoke(app, args)
    _one_line_error(result, "--scheduler")
    assert result.stderr.startswith("error: --scheduler: not a Dask scheduler address")
    assert not out.exists()


@pytest.mark.parametrize("names, reason", [
    ("mpc,orcaa", "unknown strategy 'orcaa' (did you mean orca?) (known: "),
    ("mpc,zzz", "unknown strategy 'zzz' (known: "),
    (" , ", "name at least one strategy"),
])
def test_compare_names_a_bad_strategy_on_its_option(app, tmp_path, names, reason):
    out = tmp_path / "c"
    result = runner.invoke(app, ["compare", "--strategies", names, "--n", "2", "--out",
                                 str(out), "--no-progress"])
    _one_line_error(result, "--strategies")
    assert result.stderr.startswith(f"error: --strategies: {reason}"), result.stderr
    assert not out.exists()  # refused before anything is written


def test_sweep_rows_and_json(app, tmp_path):
    out = tmp_path / "sweep"
    result = runner.invoke(app, ["sweep", "head-on", "--set", "bogeys.0.speed=5,15",
                                 "--set", "duration_s=4", "--out", str(out), "--workers", "1",
                                 "--json", "--no-progress"])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["runs"] == 2
    assert [r["bogeys.0.speed"] for r in data["rows"]] == [5, 15]
    assert all(r["status"] == "ok" for r in data["rows"])
    assert "scenario_json" not in data["rows"][0]
    assert pq.read_table(out / "sweep.parquet").num_rows == 2


@pytest.mark.parametrize("args, field", [
    (["head-on", "--set", "bogeys.3.speed=1"], "error: --set bogeys.3.speed:"),
    (["head-on", "--set", "nonsense"], "--set"),
    (["head-on", "--set", "planner.nope=1,2"], "error: --set planner.nope:"),
    (["head-on", "--set", "bogeys.0.speed=-1"], "error: --set bogeys.0.speed:"),
    (["head-on", "--set", "run=1,2"], "error: --set run:"),
    (["head-on"], "--set"),
    (["no-such-scenario", "--set", "duration_s=1"], "scenario"),
    (["head-on", "--set", "planner.horizon=10,20,10"],
     "error: --set: planner.horizon: the value 10 is given twice"),
])
def test_sweep_bad_input_is_one_line(app, tmp_path, args, field):
    result = runner.invoke(app, ["sweep", *args, "--out", str(tmp_path / "s"),
                                 "--no-progress"])
    _one_line_error(result, field)


def test_bench_campaign_json(app):
    result = runner.invoke(app, ["bench-campaign", "--n", "2", "--workers", "1", "--json",
                                 "--no-progress"])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert set(data["cases"]) == {"equipped", "paired"}
    assert data["encounter_steps_per_s"] > 0
    assert data["cases"]["paired"]["steps_off"] > 0
    assert data["cases"]["equipped"]["steps_off"] == 0


@pytest.mark.parametrize("args, field", [
    (["--set", "planner.bogus=1"], "--set planner.bogus"),
    (["--set", "planner.horizon=1"], "--set planner.horizon"),
    (["--set", "planner.horizon=50,60"], "--set"),
    (["--set", "planner.horizon=50", "--set", "planner.horizon=60"], "--set"),
    (["--set", "seed=3"], "--set seed"),
    (["--set", "planner.horizon"], "--set"),
    (["--set", "bogeys.1.speed=5"], "--set bogeys.1.speed"),  # not every encounter has it
    (["--set", "bogeys.x.speed=5"], "--set bogeys.x.speed"),
    (["--set", "bogeys=[]"], "--set bogeys"),  # no traffic: nothing to measure
])
def test_campaign_set_bad_input_is_one_line(app, tmp_path, args, field):
    out = tmp_path / "c"
    result = runner.invoke(app, ["campaign", "--n", "2", "--out", str(out), "--workers", "1",
                                 "--no-progress", *args])
    _one_line_error(result, field)
    assert not out.exists()  # refused before any flight or file


def test_campaign_set_changes_the_flown_encounters(app, tmp_path):
    out = tmp_path / "c"
    result = runner.invoke(app, ["campaign", "--n", "2", "--seed", "3", "--out", str(out),
                                 "--workers", "1", "--json", "--no-progress", "--no-figures",
                                 "--set", "planner.volume_power=1",
                                 "--set", "sensor.detection_probability=1",
                                 "--set", "bogeys.*.vertical_offset_m=0.5"])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["changes"] == {"planner.volume_power": 1, "sensor.detection_probability": 1,
                               "bogeys.*.vertical_offset_m": 0.5}
    table = pq.read_table(out / "encounters.parquet").to_pydict()
    assert table["detection_probability"] == [1.0, 1.0]
    for text in table["scenario_json"]:
        flown = json.loads(text)
        assert flown["planner"]["volume_power"] == 1.0
        assert [b["vertical_offset_m"] for b in flown["bogeys"]] == [0.5] * len(flown["bogeys"])
