"""The ``evade`` command line: outputs of a run, listing, bench wiring, one-line errors.

Two real simulations in this file: the head-on encounter through a real
subprocess (proves no traceback or stray output reaches the streams) and a
short user TOML scenario through the in-process runner.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import types
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import evade
from evade.cli import app, main
from evade.errors import ConfigError
from evade.sim import load_scenario

REQUIRED_KEYS = {"min_separation_m", "collision", "time_of_min_separation_s",
                 "max_deviation_m", "solve_ms_median", "solve_ms_p95", "realtime_factor",
                 "scenario", "output_dir"}

runner = CliRunner()


def _evade_command() -> list[str]:
    script = Path(sys.executable).with_name("evade")
    return [str(script)] if script.exists() else [sys.executable, "-m", "evade"]


def _run_process(args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([*_evade_command(), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def _assert_one_line_error(stderr: str, field: str):
    assert "Traceback" not in stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error: "), stderr
    assert field in lines[0], stderr


# --- a real run, as a user runs it -------------------------------------------------

@pytest.fixture(scope="module")
def headon(tmp_path_factory):
    out = tmp_path_factory.mktemp("headon") / "result"
    proc = _run_process(["run", "head-on", "--profile", "paper", "--json", "--out", str(out)],
                        cwd=tmp_path_factory.mktemp("cwd"))
    return proc, out


def test_run_headon_json_on_stdout(headon):
    proc, out = headon
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    report = json.loads(proc.stdout)  # stdout is pure JSON: exactly one object
    assert isinstance(report, dict)
    assert REQUIRED_KEYS <= set(report)
    assert report["scenario"] == "head-on"
    assert report["collision"] is False
    assert report["min_separation_m"] >= 10.0
    assert Path(report["output_dir"]) == out
    # the human-readable table went to stderr
    assert "min separation" in proc.stderr
    # the protected volume, in continuous time
    volume = report["volume"]
    assert (volume["name"], volume["horizontal_m"], volume["vertical_m"]) == ("snmac", 15.24,
                                                                             4.572)
    assert volume["entered"] == (volume["min_margin"] < 1.0)
    assert volume["min_margin"] > 0.0 and 0.0 <= volume["min_margin_time_s"] <= 30.0
    assert "snmac volume" in proc.stderr and "least margin" in proc.stderr


def test_run_judges_a_single_encounter_against_the_escape_oracle(headon):
    proc, _ = headon
    verdict = json.loads(proc.stdout)["oracle"]
    # the paper's planner on the head-on: clear of a collision, but is it clear of the sNMAC?
    assert verdict["verdict"] in {"clear", "avoidable volume loss", "unavoidable volume loss"}
    assert verdict["volume_loss"] == (verdict["verdict"] != "clear")
    assert verdict["oracle_escapes_collision"] is True
    # a 10 m/s bogey seen at 50 m: a perfectly informed escape clears the sNMAC cylinder
    assert verdict["oracle_escapes_volume"] is True
    assert verdict["oracle_min_separation_m"] > 15.24 or verdict["oracle_volume_margin"] > 0
    assert verdict["efficiency"] > 0.0
    assert "oracle:" in proc.stderr


def test_run_headon_writes_outputs(headon):
    proc, out = headon
    assert proc.returncode == 0, proc.stderr
    png = (out / "encounter.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    table = pq.read_table(out / "timeseries.parquet")
    assert {"time_s", "mode", "bogey0_separation_m"} <= set(table.column_names)
    assert table.num_rows > 100
    assert set(table.column("mode").to_pylist()) <= {"NORMAL", "EVASION"}
    assert "EVASION" in table.column("mode").to_pylist()
    saved = json.loads((out / "metrics.json").read_text())
    reported = json.loads(proc.stdout)
    assert saved["min_separation_m"] == reported["min_separation_m"]
    assert saved["config"]["name"] == "head-on"


def test_bad_input_in_a_real_process_has_no_traceback(tmp_path):
    bad = tmp_path / "nan.toml"
    bad.write_text("[host]\ncruise_speed = nan\n")
    proc = _run_process(["run", str(bad)], cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    _assert_one_line_error(proc.stderr, "host.cruise_speed")


def test_usage_error_in_a_real_process_is_one_line(tmp_path):
    proc = _run_process(["run", "head-on", "--no-such-option"], cwd=tmp_path)
    assert proc.returncode == 2
    _assert_one_line_error(proc.stderr, "--no-such-option")


def test_python_dash_m_help(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "evade", "--help"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for command in ("run", "scenarios", "bench"):
        assert command in proc.stdout


@pytest.mark.parametrize(("command", "shown"), [
    (["replay", "--help"], ("Sensor range [m]", "out/replay-NAME/")),
    (["mavlink", "--help"], ("[ms]", "[s] is stale", "out/mavlink/SCENARIO/")),
    (["run", "--help"], ("out/NAME/",)),
])
def test_help_keeps_units_and_placeholders(command, shown):
    """Units in square brackets and the output-folder placeholders reach the help text
    (a markup mode that reads ``[m]`` as a style tag, or ``<name>`` as HTML, drops them)."""
    result = runner.invoke(app, command)
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    for fragment in shown:
        assert fragment in text, fragment


# --- a user scenario ------------------------------------------------------------

def test_user_toml_scenario_collision_is_a_result(tmp_path):
    """A bogey the sensor never sees in time: the run reports a collision and exits 0."""
    path = tmp_path / "blind.toml"
    path.write_text(
        'name = "blind"\n'
        "duration_s = 4.0\n"
        "[sensor]\nmax_range = 1.0\n"
        "[[bogeys]]\nspeed = 30.0\nstart_range_m = 60.0\n"
    )
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(path), "--json", "--out", str(out),
                                 "--no-figure", "--no-plans", "--seed", "3"])
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["scenario"] == "blind"
    assert report["collision"] is True
    assert report["min_separation_m"] < 5.0
    assert (out / "metrics.json").exists() and (out / "timeseries.parquet").exists()
    assert not (out / "encounter.png").exists()
    assert json.loads((out / "metrics.json").read_text())["config"]["seed"] == 3


def test_run_reports_the_method_auto_chose(tmp_path):
    """``solver = "auto"`` is resolved by the horizon; the run says which method flew."""
    path = tmp_path / "auto.toml"
    path.write_text('name = "auto"\nduration_s = 3.0\n[planner]\nsolver = "auto"\n'
                    "[[bogeys]]\nspeed = 8.0\n")
    result = runner.invoke(app, ["run", str(path), "--json", "--out", str(tmp_path / "out"),
                                 "--no-figure", "--no-plans", "--no-oracle"])
    assert result.exit_code == 0, result.stderr
    solver = json.loads(result.stdout)["solver"]
    assert solver == {"setting": "auto", "method": "gradient", "preconditioner": "diagonal",
                      "horizon": 100}
    assert "gradient, diagonal (auto, N = 100)" in result.stderr
    path.write_text(path.read_text().replace('solver = "auto"',
                                             'solver = "auto"\npreconditioner = "diagonal"'))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "bad")])
    assert result.exit_code == 2
    assert "planner.preconditioner" in result.stderr and "Traceback" not in result.stderr


def test_run_set_changes_the_flown_scenario(tmp_path):
    """``--set`` applies after ``--profile`` and is what flies (and what metrics.json records)."""
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", "head-on", "--profile", "paper", "--json", "--out",
                                 str(out), "--no-figure", "--no-oracle",
                                 "--set", "bogeys.0.speed=7.5", "--set", "planner.horizon=40",
                                 "--set", "duration_s=2.0"])
    assert result.exit_code == 0, result.stderr
    config = json.loads((out / "metrics.json").read_text())["config"]
    assert config["profile"] == "paper"
    assert config["bogeys"][0]["speed"] == 7.5
    assert config["planner"]["horizon"] == 40
    assert json.loads(result.stdout)["solver"]["horizon"] == 40
    assert pq.read_table(out / "timeseries.parquet").column("time_s").to_pylist()[-1] <= 2.0 + 1e-9


def test_run_judges_two_bogeys_against_the_sequential_oracle(tmp_path):
    """With two bogeys, ``evade run`` prints the oracle of :func:`sequential_escape_oracle`."""
    path = tmp_path / "two.toml"
    path.write_text(
        'name = "two"\n'
        "duration_s = 8.0\n"
        "[[bogeys]]\nspeed = 8.0\nstart_range_m = 45.0\n"
        "[[bogeys]]\nspeed = 6.0\nstart_range_m = 60.0\nincident_angle_deg = 90.0\n"
    )
    result = runner.invoke(app, ["run", str(path), "--json", "--out", str(tmp_path / "out"),
                                 "--no-figure", "--no-plans"])
    assert result.exit_code == 0, result.stderr
    verdict = json.loads(result.stdout)["oracle"]
    assert verdict["verdict"] != "not judged"
    assert verdict["oracle_escapes_collision"] is True
    assert "oracle:" in result.stderr


# --- listing -------------------------------------------------------------------

def test_scenarios_lists_headon():
    result = runner.invoke(app, ["scenarios"])
    assert result.exit_code == 0, result.stderr
    assert "head-on" in result.stdout
    assert "Fig. 3" in result.stdout


def test_scenarios_json():
    result = runner.invoke(app, ["scenarios", "--json"])
    assert result.exit_code == 0, result.stderr
    entries = json.loads(result.stdout)
    names = {e["name"] for e in entries}
    assert {"head-on", "short-horizon", "approach-30", "angle-90"} <= names
    assert all(e["description"] for e in entries)


# --- bad input -----------------------------------------------------------------

BAD_FILES = {
    "unknown-key": ('name = "x"\nbogus = 1\n', "bogus"),
    "missing-speed": ("[[bogeys]]\nincident_angle_deg = 10.0\n", "bogeys.0.speed"),
    "negative-bogey-speed": ("[[bogeys]]\nspeed = -3.0\n", "bogeys.0.speed"),
    "negative-cruise": ("[host]\ncruise_speed = -1.0\n", "host.cruise_speed"),
    "nan": ("[host]\ncruise_speed = nan\n", "host.cruise_speed"),
    "sigma-order": ("[supervisor]\nsafety_radius = 60.0\n", "supervisor.safety_radius"),
    "start-inside-offset": ("[[bogeys]]\nspeed = 3.0\noffset_m = 50.0\nstart_range_m = 20.0\n",
                            "bogeys.0.start_range_m"),
    "toml-syntax": ('name = "unterminated\n[host\n', "syntax.toml"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scenario_file_is_one_line(tmp_path, case):
    text, field = BAD_FILES[case]
    path = tmp_path / ("syntax.toml" if case == "toml-syntax" else f"{case}.toml")
    path.write_text(text)
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert result.stdout == ""
    _assert_one_line_error(result.stderr, field)
    assert not (tmp_path / "out").exists()


def test_toml_syntax_error_says_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[host\n")
    result = runner.invoke(app, ["run", str(path)])
    assert result.exit_code == 2
    _assert_one_line_error(result.stderr, "not valid TOML")


@pytest.mark.parametrize(("args", "field"), [
    (["run", "no-such-scenario"], "scenario: unknown scenario 'no-such-scenario'"),
    (["run", "headon"], "scenario: unknown scenario 'headon' (did you mean head-on?); see"),
    (["run", "missing.toml"], "missing.toml: file not found"),
    (["run", "head-on", "--seed", "-1"], "--seed: must be an integer from 0 to "),
    (["run", "head-on", "--seed", str(2**63)], "--seed: must be an integer from 0 to "),
    (["run", "head-on", "--set", "planner.horizon=0"], "--set planner.horizon"),
    (["run", "head-on", "--set", "bogeys.3.speed=5"], "--set bogeys.3.speed: index 3"),
    (["run", "head-on", "--set", "nosuch.key=1"], "--set nosuch.key: unknown scenario field"),
    (["run", "head-on", "--set", "sensor.range=80"],
     "--set sensor.range: unknown scenario field (did you mean max_range?)"),
    (["run", "head-on", "--set", "bogeys.0.speed=2,5"], "one value per key in a run"),
    (["run", "head-on", "--set", "sensor.profile=radar"], "--set sensor.profile"),
    (["run", "head-on", "--set", "planner.horizon"],
     "--set: expected KEY=VALUE, not 'planner.horizon'"),  # one value: not the sweep's V1,V2
    (["run", "head-on", "--encounter", "5"],
     "--encounter: head-on is not a campaign's results (give its encounters.parquet"),
])
def test_bad_arguments_are_one_line(tmp_path, monkeypatch, args, field):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    _assert_one_line_error(result.stderr, field)


def test_main_reports_usage_errors_in_one_line(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["run"])
    assert exit_info.value.code == 2
    _assert_one_line_error(capsys.readouterr().err, "scenario")


def test_main_without_arguments_shows_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([])
    assert exit_info.value.code == 0
    assert "scenarios" in capsys.readouterr().out


def test_keyboard_interrupt_exits_130(monkeypatch, tmp_path):
    import evade.sim

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(evade.sim, "simulate", interrupted)
    result = runner.invoke(app, ["run", "head-on", "--out", str(tmp_path / "out")])
    assert result.exit_code == 130
    _assert_one_line_error(result.stderr, "interrupted")


def test_load_scenario_raises_config_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[[bogeys]]\nspeed = -1.0\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert isinstance(info.value, ValueError)
    assert info.value.field == "bogeys.0.speed"
    with pytest.raises(ConfigError) as info:
        load_scenario(tmp_path / "absent.toml")
    assert info.value.field.endswith("absent.toml")


# --- bench wiring (the benchmark itself is not run here) ----------------------------

def test_bench_missing_module_is_one_line(monkeypatch):
    monkeypatch.delattr(evade, "bench", raising=False)
    monkeypatch.setitem(sys.modules, "evade.bench", None)
    result = runner.invoke(app, ["bench"])
    assert result.exit_code != 0
    _assert_one_line_error(result.stderr, "evade.bench")


def test_bench_calls_run_benchmark(monkeypatch):
    calls = []

    def run_benchmark(quick=False, progress=None):
        calls.append(quick)
        if progress:
            progress("benchmarking fake")
        case = {"scenario": "head-on", "solve_ms_median": 1.5, "speedup": math.inf}
        return {**case, "cases": {"1 bogey": case, "3 bogeys": dict(case, solve_ms_median=3.0)},
                "wall_time_s": 0.1}

    fake = types.ModuleType("evade.bench")
    fake.run_benchmark = run_benchmark
    monkeypatch.setitem(sys.modules, "evade.bench", fake)
    monkeypatch.setattr(evade, "bench", fake, raising=False)

    result = runner.invoke(app, ["bench", "--json", "--quick"])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert calls == [True]
    assert data["solve_ms_median"] == 1.5 and data["speedup"] is None  # inf is not JSON
    assert data["cases"]["3 bogeys"]["solve_ms_median"] == 3.0

    result = runner.invoke(app, ["bench"])
    assert result.exit_code == 0, result.stderr
    assert "3 bogeys" in result.stdout and "solve_ms_median" in result.stdout
