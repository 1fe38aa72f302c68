"""Small campaigns on local processes: rows, failures by seed, resume, re-flying, sweeps."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest

from evade.campaign import runner
from evade.campaign.daa_metrics import TIMING_METRICS, encounter_metrics, metric_types
from evade.campaign.distribution import encounter_seed, make_distribution, sample_encounter
from evade.campaign.figures import save_campaign_figures
from evade.campaign.runner import RESULTS_NAME, run_campaign, scenario_for_encounter
from evade.campaign.store import ResultStore, load_results, metadata_path
from evade.campaign.sweep import apply_changes, grid_points, parse_assignment, run_sweep
from evade.errors import ConfigError
from evade.sim import builtin_scenario, simulate

# short encounters (closest approach at 5-6 s, 3 s after): ~8 s, ~200 steps each
SHORT = make_distribution(t_cpa=(5.0, 6.0), after_cpa=3.0, cruise_speeds=(3.0, 4.0),
                          altitudes=(10.0,))
SEED = 42


def comparable(frame: pd.DataFrame) -> list[str]:
    """Every column but the timing ones."""
    return [c for c in frame.columns
            if c.removesuffix("_on").removesuffix("_off") not in TIMING_METRICS]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign") / RESULTS_NAME
    result = run_campaign(SHORT, 6, SEED, out_path=out, workers=2, progress=False,
                          fault_injection={2: "raise"})
    return result


def test_one_row_per_encounter_with_both_runs(campaign):
    table = campaign.table
    assert list(table["encounter"]) == list(range(6))
    assert list(table["seed"]) == [encounter_seed(SEED, i) for i in range(6)]
    ok = table[table["status"] == "ok"]
    assert len(ok) == 5
    for name in metric_types():
        assert f"{name}_on" in table.columns and f"{name}_off" in table.columns
    assert ok["steps_on"].gt(0).all() and ok["steps_off"].gt(0).all()
    assert ok["evasion_activations_off"].eq(0).all()  # the baseline never evades
    assert ok["alerted_on"].any()
    for column in ("host_cruise_speed", "bogey0_speed", "bogey0_offset_m", "t_cpa_s",
                   "n_bogeys", "scenario_json"):
        assert ok[column].notna().all()
    # the stored scenario is the sampled one
    first = table.iloc[0]
    assert json.loads(first["scenario_json"]) == json.loads(
        sample_encounter(SHORT, int(first["seed"]), name="encounter-0").model_dump_json())


def test_a_failing_encounter_is_reported_by_its_seed(campaign):
    table = campaign.table
    bad = table[table["status"] == "error"]
    assert list(bad["encounter"]) == [2]
    assert int(bad["seed"].iloc[0]) == encounter_seed(SEED, 2)
    assert "injected failure" in bad["error"].iloc[0]
    assert campaign.errors == [{"encounter": 2, "seed": encounter_seed(SEED, 2),
                                "error": bad["error"].iloc[0]}]
    assert campaign.aggregates["errors"] == 1
    assert campaign.aggregates["error_seeds"] == [encounter_seed(SEED, 2)]
    assert campaign.aggregates["n"] == 5


def test_files_metadata_and_aggregates(campaign):
    path = campaign.path
    assert path.exists()
    assert not path.with_name(path.name + ".parts").exists()  # merged and removed
    meta = json.loads(campaign.metadata_path.read_text())
    assert meta["seed"] == SEED and meta["n"] == 6
    assert meta["distribution"]["t_cpa"] == [5.0, 6.0]
    assert meta["nmac"]["name"] == "snmac" and meta["well_clear"]["name"] == "f3442"
    agg = campaign.aggregates
    for key in ("n", "collisions", "nmac_equipped", "nmac_unequipped", "risk_ratio",
                "risk_ratio_ci", "encounter_steps_per_s", "total_steps_per_s",
                "lowc_ratio", "alert_rate", "deviation_mean_m", "deviation_p95_m"):
        assert key in agg
    assert agg["encounter_steps_per_s"] > 0
    assert agg["total_steps_per_s"] > agg["encounter_steps_per_s"]
    assert agg["backend"] == "processes" and agg["workers"] == 2
    again = load_results(path)
    pd.testing.assert_frame_equal(again, campaign.table)
    assert load_results(path.parent).shape == campaign.table.shape


def test_refly_one_encounter_reproduces_its_row(campaign):
    table = campaign.table
    row = table[table["status"] == "ok"].iloc[1]
    seed = int(row["seed"])
    for avoidance, suffix in ((True, "_on"), (False, "_off")):
        scenario = scenario_for_encounter(campaign.path, seed, avoidance=avoidance)
        assert scenario.avoidance is avoidance
        metrics = encounter_metrics(simulate(scenario))  # plain simulate: no gain cache
        for key, value in metrics.items():
            if key in TIMING_METRICS:
                continue
            stored = row[f"{key}{suffix}"]
            if isinstance(value, float) and math.isnan(value):
                assert pd.isna(stored), key
            else:
                assert stored == value, (key, stored, value)
    with pytest.raises(ConfigError) as error:
        scenario_for_encounter(campaign.path, 12345)
    assert error.value.field == "encounter"
    # the message names what SEED is, with one of the file's own seeds
    assert "not a row number" in str(error.value)
    assert any(str(int(s)) in str(error.value) for s in table["seed"])


def test_existing_results_are_never_replaced_silently(campaign):
    with pytest.raises(ConfigError) as error:
        run_campaign(SHORT, 6, SEED, out_path=campaign.path, workers=1, progress=False)
    assert error.value.field == "out"
    with pytest.raises(ConfigError) as error:
        run_campaign(SHORT, 6, SEED + 1, out_path=campaign.path, resume=True, workers=1,
                     progress=False)
    assert error.value.field == "resume"
    assert f"was run with seed {SEED}, not seed {SEED + 1};" in str(error.value)
    with pytest.raises(ConfigError) as error:
        run_campaign(make_distribution(sensor="vision"), 6, SEED, out_path=campaign.path,
                     resume=True, workers=1, progress=False)
    assert error.value.field == "resume"
    # named in a few words, not the whole stored distribution
    assert "a distribution of its own" in str(error.value) and len(str(error.value)) < 300


def test_a_resume_error_names_the_stored_setting_in_a_few_words():
    from evade.campaign.distribution import DISTRIBUTIONS
    from evade.campaign.runner import _described_setting

    stored = json.loads(DISTRIBUTIONS["harsh"].model_dump_json())
    assert _described_setting("distribution", stored) == "the 'harsh' distribution"
    assert _described_setting("changes", None) == "no --set changes"
    assert _described_setting("nmac", {"name": "snmac", "horizontal_m": 15.24,
                                       "vertical_m": 4.572}) == "nmac 'snmac'"
    assert _described_setting("profile", "paper") == "profile 'paper'"
    assert "see encounters.campaign.json" in _described_setting("runs", [["x" * 200]])


def test_resume_keeps_finished_encounters_and_retries_errors(campaign, tmp_path):
    out = tmp_path / RESULTS_NAME
    shutil.copy(campaign.path, out)
    shutil.copy(campaign.metadata_path, metadata_path(out))
    resumed = run_campaign(SHORT, 8, SEED, out_path=out, resume=True, workers=2,
                           progress=False)
    assert resumed.new_encounters == 3  # encounters 6 and 7, and the failed 2 again
    table = resumed.table
    assert list(table["encounter"]) == list(range(8))
    assert (table["status"] == "ok").all()
    kept = [0, 1, 3, 4, 5]
    before = campaign.table.set_index("encounter").loc[kept]
    after = table.set_index("encounter").loc[kept]
    # wall_s differs on every flight: equal values prove the rows were not re-flown
    pd.testing.assert_frame_equal(before, after)
    meta = json.loads(metadata_path(out).read_text())
    assert meta["n"] == 8 and len(meta["sessions"]) == 2


def test_a_worker_that_dies_is_reported_by_seed(tmp_path):
    result = run_campaign(SHORT, 4, 7, out_path=tmp_path / RESULTS_NAME, workers=2,
                          progress=False, fault_injection={1: "crash"})
    table = result.table
    assert list(table["encounter"]) == [0, 1, 2, 3]
    status = dict(zip(table["encounter"], table["status"], strict=True))
    assert status == {0: "ok", 1: "error", 2: "ok", 3: "ok"}
    message = table.loc[table["encounter"] == 1, "error"].iloc[0]
    assert "worker process died" in message
    assert [e["seed"] for e in result.errors] == [encounter_seed(7, 1)]


def test_interrupt_keeps_finished_encounters_and_resume_continues(tmp_path, monkeypatch):
    out = tmp_path / RESULTS_NAME
    real = runner.fly_task
    calls = {"n": 0}

    def interrupted(task):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(runner, "fly_task", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(SHORT, 5, 3, out_path=out, workers=1, progress=False)
    kept = load_results(out)
    assert list(kept["encounter"]) == [0, 1]
    assert not out.with_name(out.name + ".parts").exists()
    monkeypatch.setattr(runner, "fly_task", real)
    resumed = run_campaign(SHORT, 5, 3, out_path=out, workers=1, resume=True, progress=False)
    assert resumed.new_encounters == 3
    assert list(resumed.table["encounter"]) == [0, 1, 2, 3, 4]
    meta = json.loads(metadata_path(out).read_text())
    assert [s["interrupted"] for s in meta["sessions"]] == [True, False]


def test_parts_left_by_a_hard_kill_are_read(tmp_path):
    schema = pa.schema([("encounter", pa.int64()), ("status", pa.string()),
                        ("value", pa.float64())])
    store = ResultStore(tmp_path / "x.parquet", schema, key="encounter", flush_rows=2)
    for i, status in enumerate(["ok", "error", "ok"]):
        store.add({"encounter": i, "status": status, "value": float(i)})
    store.flush()  # no consolidate(): as if killed
    later = ResultStore(tmp_path / "x.parquet", schema, key="encounter")
    later.add({"encounter": 1, "status": "ok", "value": 10.0})  # a retry replaces the error
    later.flush()
    table = later.read()
    assert table["encounter"].to_pylist() == [0, 1, 2]
    assert table["status"].to_pylist() == ["ok", "ok", "ok"]
    assert table["value"].to_pylist() == [0.0, 10.0, 2.0]
    frame = load_results(tmp_path / "x.parquet")
    assert list(frame["value"]) == [0.0, 10.0, 2.0]
    later.consolidate()
    assert (tmp_path / "x.parquet").exists() and not (tmp_path / "x.parquet.parts").exists()


def test_campaign_figures(campaign, tmp_path):
    paths = save_campaign_figures(campaign.table, tmp_path)
    assert set(paths) == {"separation_histogram", "risk_ratio", "cpa_geometry"}
    for path in paths.values():
        with open(path, "rb") as handle:
            assert handle.read(8) == b"\x89PNG\r\n\x1a\n"


# --- sweeps --------------------------------------------------------------------------

def test_apply_changes_edits_lists_and_validates():
    base = builtin_scenario("three-bogeys")
    changed = apply_changes(base, {"bogeys.1.speed": 4.0, "planner.horizon": 20,
                                   "bogeys.*.vertical_offset_m": 1.5})
    assert changed.bogeys[1].speed == 4.0 and changed.bogeys[0].speed == base.bogeys[0].speed
    assert changed.planner.horizon == 20
    assert [b.vertical_offset_m for b in changed.bogeys] == [1.5, 1.5, 1.5]
    assert base.bogeys[1].speed != 4.0  # the base is untouched
    for key, field in (("bogeys.5.speed", "bogeys.5.speed"), ("bogeys.x.speed", "bogeys.x.speed"),
                       ("planner.nope", "planner.nope"), ("nope", "nope")):
        with pytest.raises(ConfigError) as error:
            apply_changes(base, {key: 1.0})
        assert error.value.field == field
    with pytest.raises(ConfigError) as error:
        apply_changes(base, {"bogeys.0.speed": -1.0})
    assert error.value.field.startswith("bogeys.0.speed")


def test_grid_points_and_assignments():
    points = grid_points({"a": [1, 2], "b": ["x", "y", "z"]})
    assert len(points) == 6 and points[0] == {"a": 1, "b": "x"} and points[-1] == {"a": 2,
                                                                                  "b": "z"}
    assert parse_assignment("bogeys.0.speed=2,5,10.5") == ("bogeys.0.speed", [2, 5, 10.5])
    assert parse_assignment("sensor.profile=laser,vision")[1] == ["laser", "vision"]
    assert parse_assignment("avoidance=true,false")[1] == [True, False]
    assert parse_assignment("plant.wind=[1,0,0];[0,1,0]")[1] == [[1, 0, 0], [0, 1, 0]]
    for bad in ("nothing", "=1", "key="):
        with pytest.raises(ConfigError):
            parse_assignment(bad)


def test_run_sweep_one_row_per_run(tmp_path):
    base = builtin_scenario("head-on").with_changes(duration_s=5.0)
    frame = run_sweep(base, {"bogeys.0.speed": [5, 15], "sensor.profile": ["laser", "vision"]},
                      out_path=tmp_path, workers=1, progress=False)
    assert len(frame) == 4
    assert list(frame["bogeys.0.speed"]) == [5, 5, 15, 15]
    assert list(frame["sensor.profile"]) == ["laser", "vision", "laser", "vision"]
    assert (frame["status"] == "ok").all()
    assert list(frame["bogey0_speed"]) == [5.0, 5.0, 15.0, 15.0]
    assert frame["min_separation_m"].notna().all()
    stored = load_results(tmp_path / "sweep.parquet")
    assert list(stored["run"]) == [0, 1, 2, 3]
    one = json.loads(frame["scenario_json"].iloc[3])
    assert one["planner"]["time_budget_ms"] == 0.0
    assert one["sensor"]["profile"] == "vision"
    assert np.isfinite(frame.attrs["throughput"]["wall_s"])


def test_evade_run_reflies_an_encounter_from_the_results_file(campaign, tmp_path):
    """`evade run RESULTS.parquet --encounter SEED` gives the row's metrics exactly."""
    from typer.testing import CliRunner

    from evade.cli import app

    row = campaign.table[campaign.table["status"] == "ok"].iloc[0]
    result = CliRunner().invoke(app, ["run", str(campaign.path), "--encounter",
                                      str(int(row["seed"])), "--json", "--no-figure",
                                      "--no-plans", "--out", str(tmp_path / "refly")])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["min_separation_m"] == row["min_separation_m_on"]
    assert report["time_of_min_separation_s"] == row["time_of_min_separation_s_on"]


def test_changed_source_changes_every_encounter_and_records_it(tmp_path):
    base = runner.DistributionSource(SHORT)
    changed = runner.ChangedSource(base, {"planner.volume_power": 1.0,
                                          "sensor.noise_std": 0.05})
    for index in range(3):
        drawn = base.scenario(SEED, index)
        flown = changed.scenario(SEED, index)
        assert flown.planner.volume_power == 1.0 and drawn.planner.volume_power is None
        assert flown.sensor.noise_std == 0.05
        assert flown.seed == drawn.seed  # the same encounter, changed
        assert changed.parameters(flown) == base.parameters(drawn) | {
            "sensor_noise_std": 0.05}
    assert changed.record()["changes"] == {"planner.volume_power": 1.0,
                                           "sensor.noise_std": 0.05}
    out = tmp_path / RESULTS_NAME
    result = run_campaign(SHORT, 2, SEED, out_path=out, workers=1, progress=False,
                          source=changed)
    for text in result.table["scenario_json"]:
        assert json.loads(text)["planner"]["volume_power"] == 1.0
    # resuming with other changes is refused; with the same ones it continues
    other = runner.ChangedSource(base, {"planner.volume_power": 2.0})
    with pytest.raises(ConfigError, match="resume"):
        run_campaign(SHORT, 3, SEED, out_path=out, workers=1, progress=False,
                     source=other, resume=True)
    again = run_campaign(SHORT, 3, SEED, out_path=out, workers=1, progress=False,
                         source=changed, resume=True)
    assert again.new_encounters == 1


def test_changed_source_follows_lists_within_every_encounters_bogeys():
    """``bogeys.*`` and an index every encounter has are applied; an index only some
    encounters have is refused before any flight (the distribution has 1 to 3 bogeys)."""
    base = runner.DistributionSource(make_distribution(bogey_count_probabilities=(0.0, 0.5,
                                                                                  0.5)))
    assert (base.min_bogeys, base.max_bogeys) == (2, 3)
    changed = runner.ChangedSource(base, {"bogeys.*.speed": 6.0, "bogeys.1.offset_m": 1.0,
                                          "bogeys.-2.vertical_offset_m": 0.5})
    for index in range(4):
        flown = changed.scenario(SEED, index)
        assert [b.speed for b in flown.bogeys] == [6.0] * len(flown.bogeys)
        assert flown.bogeys[1].offset_m == 1.0 and flown.bogeys[-2].vertical_offset_m == 0.5
    for key in ("bogeys.2.speed", "bogeys.-3.speed"):
        with pytest.raises(ConfigError) as error:
            runner.ChangedSource(base, {key: 6.0})
        assert error.value.field == key and "2 to 3" in error.value.reason


def test_changed_source_names_the_encounter_a_change_does_not_fit():
    """A source that does not state its fewest bogeys: the encounter without the bogey
    raises, naming its index."""

    class Unstated:
        def __init__(self):
            self.inner = runner.DistributionSource(SHORT)

        def scenario(self, seed, index):
            return self.inner.scenario(seed, index)

    source = Unstated()
    counts = [len(source.scenario(SEED, i).bogeys) for i in range(40)]
    single = counts.index(1)
    changed = runner.ChangedSource(source, {"bogeys.1.speed": 6.0})
    with pytest.raises(ConfigError) as error:
        changed.scenario(SEED, single)
    assert error.value.field == "bogeys.1.speed"
    assert error.value.reason.endswith(f"(encounter {single})")


@pytest.mark.parametrize("key", ["seed", "name", "profile"])
def test_changed_source_refuses_the_encounters_own_keys(key):
    with pytest.raises(ConfigError) as error:
        runner.ChangedSource(runner.DistributionSource(SHORT), {key: 1})
    assert error.value.field == key
