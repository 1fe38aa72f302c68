"""``evade campaign --model`` and ``evade compare --model``: outputs, re-flying and errors."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest
from test_cli_campaign import _one_line_error  # the same check as the campaign tests
from typer.testing import CliRunner

from evade.cli import app

runner = CliRunner()


def test_campaign_model_prints_the_campaign_keys_plus_model(tmp_path):
    out = tmp_path / "model"
    result = runner.invoke(app, ["campaign", "--model", "paraglider", "--n", "4", "--seed",
                                 "1", "--json", "--out", str(out), "--workers", "1",
                                 "--no-progress"])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    plain = runner.invoke(app, ["campaign", "--n", "1", "--seed", "1", "--json", "--out",
                                str(tmp_path / "plain"), "--workers", "1", "--no-progress",
                                "--no-figures"])
    assert plain.exit_code == 0, plain.stderr
    plain_keys = set(json.loads(plain.stdout))
    assert set(data) == plain_keys | {"model"}
    assert data["model"] == "paraglider" and data["n"] == 4 and data["errors"] == 0
    assert "paraglider encounter model" in result.stderr
    for name in ("model_tracks", "model_separation", "separation_histogram", "risk_ratio"):
        assert (out / f"{name}.png").stat().st_size > 1000
    table = pq.read_table(out / "encounters.parquet").to_pandas()
    assert set(table["model"]) == {"paraglider"}
    for column in ("model_t_ca_s", "model_hmd_m", "model_vmd_m", "model_layer", "seed"):
        assert table[column].notna().all()

    # a row re-flies exactly by its seed (the unequipped and the equipped flight)
    from evade.campaign.runner import scenario_for_encounter
    from evade.sim import simulate

    row = table.iloc[2]
    for avoidance, suffix in ((False, "_off"), (True, "_on")):
        metrics = simulate(scenario_for_encounter(out, int(row["seed"]),
                                                  avoidance=avoidance)).metrics
        assert metrics.min_separation_m == row[f"min_separation_m{suffix}"]
        assert metrics.max_deviation_m == row[f"max_deviation_m{suffix}"]


@pytest.mark.parametrize("args, field", [
    (["--model", "helicopter"], "--model"),
    (["--model", "paraglider", "--distribution", "harsh"], "--model"),
    (["--model", "paraglider", "--profile", "acrobatic"], "profile"),
])
def test_campaign_model_bad_input_is_one_line(tmp_path, args, field):
    result = runner.invoke(app, ["campaign", "--n", "2", "--out", str(tmp_path / "x"),
                                 "--workers", "1", "--no-progress", *args])
    _one_line_error(result, field)


def test_compare_model_flies_every_strategy(tmp_path):
    out = tmp_path / "compare"
    result = runner.invoke(app, ["compare", "--model", "balloon", "--n", "2", "--seed", "1",
                                 "--strategies", "mpc,potential-field", "--out", str(out),
                                 "--workers", "1", "--json", "--no-progress"])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["model"] == "balloon" and data["n"] == 2
    assert [row["name"] for row in data["strategies"]] == ["mpc", "potential-field", "none"]
    for name in ("model_tracks", "model_separation", "risk_ratio_by_speed",
                 "separation_vs_deviation"):
        assert (out / f"{name}.png").stat().st_size > 1000
    table = pq.read_table(out / "encounters.parquet").to_pandas()
    assert set(table["model"]) == {"balloon"}
    assert table["min_separation_m_potential_field"].notna().all()


def test_compare_model_bad_input_is_one_line(tmp_path):
    result = runner.invoke(app, ["compare", "--model", "zeppelin", "--n", "2", "--out",
                                 str(tmp_path / "x"), "--workers", "1", "--no-progress"])
    _one_line_error(result, "--model")
    result = runner.invoke(app, ["compare", "--model", "vfr", "--scenario", "head-on", "--n",
                                 "2", "--out", str(tmp_path / "y"), "--workers", "1",
                                 "--no-progress"])
    _one_line_error(result, "--model")


def test_compare_scenario_refuses_a_distribution_it_would_ignore(tmp_path):
    out = tmp_path / "z"
    result = runner.invoke(app, ["compare", "--scenario", "head-on", "--distribution", "harsh",
                                 "--n", "2", "--out", str(out), "--workers", "1",
                                 "--no-progress"])
    _one_line_error(result, "--distribution: cannot be combined with --scenario")
    assert not out.exists()
