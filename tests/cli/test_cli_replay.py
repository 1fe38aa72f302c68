"""``evade replay FILE|DIR`` and ``evade run --daa``: keys, one-line errors, the round trip."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from evade.campaign.replay import DEFAULT_ORIGIN
from evade.cli import app
from evade.traffic.daa import read_traffic_file, write_daa
from evade.traffic.tracks import GeodeticOrigin, Track

runner = CliRunner()
ORIGIN = GeodeticOrigin(lat_deg=-33.9, lon_deg=151.2, alt_m=0.0)


def _crossing(path, miss_m: float, duration: float = 16.0):
    t = np.arange(0.0, duration + 0.25, 0.5)
    own = np.stack([3.0 * (t - 11.0), np.zeros_like(t), np.full_like(t, 15.0)], 1)
    intruder = np.stack([np.full_like(t, miss_m), -4.0 * (t - 11.0), np.full_like(t, 15.0)], 1)
    return write_daa(path, [Track("N1", t, own, np.tile([3.0, 0, 0], (t.size, 1))),
                            Track("N2", t, intruder, np.tile([0, -4.0, 0], (t.size, 1)))],
                     ORIGIN)


def _one_line_error(result, field: str):
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ") and field in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_replay_file_json_has_both_sides(tmp_path):
    path = _crossing(tmp_path / "x.daa", miss_m=0.0)
    out = tmp_path / "out"
    result = runner.invoke(app, ["replay", str(path), "--json", "--out", str(out)])
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    for side in ("on", "off"):
        for key in ("min_separation_m", "nmac", "loss_of_well_clear", "max_deviation_m",
                    "recorded_min_separation_m"):
            assert key in report[side]
    assert report["off"]["nmac"] is True and report["on"]["nmac"] is False
    assert "vehicle r50" in result.stderr  # says what it picked
    assert (out / "replay.json").exists() and (out / "replay.png").exists()


def test_replay_directory_json(tmp_path):
    folder = tmp_path / "files"
    folder.mkdir()
    _crossing(folder / "a.daa", 0.0)
    _crossing(folder / "b.daa", 40.0)
    result = runner.invoke(app, ["replay", str(folder), "--json", "--out",
                                 str(tmp_path / "out"), "--workers", "1", "--no-progress",
                                 "--no-figures"])
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["n"] == 2
    for key in ("nmac_equipped", "nmac_unequipped", "risk_ratio", "risk_ratio_ci"):
        assert key in report
    assert report["nmac_unequipped"] == 1
    assert (tmp_path / "out" / "encounters.parquet").exists()


HEADER = "NAME lat lon alt trk gs vs time\n[none] [deg] [deg] [ft] [deg] [knot] [fpm] [s]\n"


@pytest.mark.parametrize("name, text, field", [
    ("missing.daa", None, "missing.daa"),
    ("track.csv", "time,x,y,z\n0,0,0,0\n", "track.csv"),
    ("alone.daa", HEADER + "own 1.0 2.0 100 90 10 0 0\nown 1.0 2.001 100 90 10 0 1\n",
     "alone.daa"),
    ("number.daa", HEADER + "own 1.0 2.0 100 90 10 0 0\nbogey 1.0 2.0q 100 90 10 0 0\n",
     "number.daa"),
    ("columns.daa", HEADER + "own 1.0 2.0 100 90 10 0\n", "columns.daa"),
    ("units.daa", "NAME lat lon alt trk gs vs time\n[none] [deg] [deg] [furlong] [deg] "
     "[knot] [fpm] [s]\nown 1.0 2.0 100 90 10 0 0\n", "units.daa"),
    ("order.daa", HEADER + "own 1.0 2.0 100 90 10 0 5\nbogey 1.0 2.01 100 90 10 0 5\n"
     "own 1.0 2.0 100 90 10 0 4\nbogey 1.0 2.01 100 90 10 0 4\n", "order.daa"),
    ("apart.daa", HEADER + "own 1.0 2.0 100 90 10 0 0\nbogey 1.0 2.01 100 90 10 0 5\n"
     "own 1.0 2.0 100 90 10 0 4\n", "apart.daa"),
    ("nan.daa", HEADER + "own 1.0 2.0 nan 90 10 0 0\nbogey 1.0 2.01 100 90 10 0 0\n",
     "nan.daa"),
])
def test_bad_files_one_line_exit_2(tmp_path, name, text, field):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    result = runner.invoke(app, ["replay", str(path), "--out", str(tmp_path / "o")])
    _one_line_error(result, field)


def test_bad_options_one_line(tmp_path):
    path = _crossing(tmp_path / "x.daa", 0.0)
    # each error names the option the user typed
    _one_line_error(runner.invoke(app, ["replay", str(path), "--vehicle", "zeppelin"]),
                    "error: --vehicle: unknown vehicle profile 'zeppelin'")
    _one_line_error(runner.invoke(app, ["replay", str(path), "--sensor-range", "-5"]),
                    "error: --sensor-range: must be a finite range > 0 m")
    _one_line_error(runner.invoke(app, ["replay", str(path), "--sensor", "sonar"]),
                    "error: --sensor:")
    _one_line_error(runner.invoke(app, ["replay", str(path), "--profile", "nope"]),
                    "--profile")


def test_run_daa_round_trip(tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text('name = "short"\nduration_s = 2.0\n[[bogeys]]\nspeed = 5.0\n'
                        "start_range_m = 40.0\n")
    out = tmp_path / "out"
    daa = tmp_path / "flown.daa"
    result = runner.invoke(app, ["run", str(scenario), "--out", str(out), "--no-figure",
                                 "--daa", str(daa), "--json"])
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["files"]["daa"] == str(daa)
    back = read_traffic_file(daa, origin=DEFAULT_ORIGIN)
    series = pq.read_table(out / "timeseries.parquet").to_pandas()
    own = back.tracks[0]
    rows = len(series)  # one per control period; the export also has the final sample
    assert own.time.size == rows + 1
    np.testing.assert_allclose(own.time[:rows], series["time_s"], atol=1e-9)
    flown = series[["x_m", "y_m", "z_m"]].to_numpy()
    np.testing.assert_allclose(own.position[:rows], flown, rtol=0, atol=1e-6)
    _one_line_error(runner.invoke(app, ["run", str(scenario), "--daa", str(tmp_path / "x.txt"),
                                        "--out", str(out)]), "--daa")


@pytest.mark.parametrize("seed", ["-1", str(2**63)])
def test_a_seed_out_of_range_names_the_option(tmp_path, seed):
    from evade.traffic.example import EXAMPLE_PATH

    result = runner.invoke(app, ["replay", str(EXAMPLE_PATH), "--seed", seed, "--out",
                                 str(tmp_path / "r")])
    assert result.exit_code == 2
    assert result.stderr.startswith("error: --seed: must be an integer from 0 to "), \
        result.stderr
