"""Replays of recorded encounters (evade.campaign.replay), the manoeuvring campaign
distribution and the .daa export of flown encounters."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evade.campaign.distribution import (
    DISTRIBUTIONS,
    MANOEUVRING,
    EncounterDistribution,
    encounter_motion_kind,
    encounter_parameters,
    sample_encounter,
)
from evade.campaign.replay import (
    DEFAULT_ORIGIN,
    export_daa,
    prepare_replay,
    recorded_separation,
    replay_directory,
    replay_file,
)
from evade.errors import ConfigError
from evade.traffic.daa import read_traffic_file, write_daa
from evade.traffic.tracks import GeodeticOrigin, Track

ORIGIN = GeodeticOrigin(lat_deg=47.0, lon_deg=8.0, alt_m=0.0)
OWN_SPEED = 3.0  # m/s east, the R-50 class
INTRUDER_SPEED = 4.0  # m/s north
CPA_S = 14.0
HEIGHT = 20.0


def crossing(path, miss_m: float = 0.0, step: float = 0.5, duration: float = 22.0,
             curved: bool = False):
    """A small-UAV crossing written as a geodetic .daa file: the ownship east at 3 m/s, an
    intruder north at 4 m/s, ``miss_m`` apart (intruder ahead) at t = CPA_S."""
    t = np.arange(0.0, duration + 0.5 * step, step)
    own = np.stack([OWN_SPEED * (t - CPA_S), np.zeros_like(t), np.full_like(t, HEIGHT)], 1)
    own_v = np.tile([OWN_SPEED, 0.0, 0.0], (t.size, 1))
    if curved:  # a gentle weave: the cubic interpolant is no longer exact
        own[:, 1] = 4.0 * np.sin(2 * np.pi * t / 20.0)
        own_v[:, 1] = 4.0 * 2 * np.pi / 20.0 * np.cos(2 * np.pi * t / 20.0)
    intruder = np.stack([np.full_like(t, miss_m), INTRUDER_SPEED * (t - CPA_S),
                         np.full_like(t, HEIGHT)], 1)
    intruder_v = np.tile([0.0, INTRUDER_SPEED, 0.0], (t.size, 1))
    return write_daa(path, [Track("own", t, own, own_v), Track("bogey", t, intruder,
                                                                intruder_v)], ORIGIN)


def test_prepare_picks_the_small_uav_class_and_measures_the_recorded_cpa(tmp_path):
    encounter = prepare_replay(crossing(tmp_path / "c.daa", miss_m=6.0, curved=True))
    assert encounter.vehicle == "r50" and encounter.wanted_vehicle == "r50"
    assert encounter.nmac.name == "snmac"
    assert "r50" in encounter.notice
    rec = encounter.recorded
    # the weave moves the ownship 3.8 m off y = 0 at t = CPA_S: at most hypot(6, 3.8) apart
    assert 0.0 < rec["recorded_min_separation_m"] <= np.hypot(6.0, 3.81)
    assert rec["recorded_nmac"] is True


def test_replay_reproduces_the_recorded_cpa_unequipped_and_avoids_it_equipped(tmp_path):
    path = crossing(tmp_path / "crossing.daa", miss_m=0.0, curved=True)
    result = replay_file(path)
    summary = result.summary()
    rec = summary["recorded_min_separation_m"]
    interpolated = summary["recorded_interpolated_min_separation_m"]
    interpolation_error = abs(rec - interpolated)
    off, on = summary["off"], summary["on"]
    # unequipped: the vehicle flies the recorded track; the file's own closest approach back
    assert off["min_separation_m"] == pytest.approx(rec, abs=interpolation_error + 0.05)
    assert off["nmac"] is True and off["evasion_activations"] == 0
    assert off["max_deviation_m"] < 0.05
    # equipped: out of the sNMAC cylinder (continuous time), sideways or above/below it
    assert on["nmac"] is False
    assert (on["horizontal_separation_at_min_m"] >= 15.24
            or on["vertical_separation_at_min_m"] >= 4.57)
    assert on["min_separation_m"] > 2.0 * 4.57
    for side in (on, off):
        for key in ("min_separation_m", "nmac", "loss_of_well_clear", "max_deviation_m",
                    "recorded_min_separation_m"):
            assert key in side
    json.dumps(summary)  # JSON-ready


def test_recorded_separation_of_straight_lines_is_closed_form(tmp_path):
    path = crossing(tmp_path / "s.daa", miss_m=8.0)
    record = read_traffic_file(path, origin=ORIGIN)
    out = recorded_separation(record, 0.0, 22.0, dt=0.04)
    # relative motion (4 m/s north, -3 m/s east) from (8, 0) at CPA_S: miss 8 * 4 / 5
    assert out["recorded_min_separation_m"] == pytest.approx(8.0 * 4.0 / 5.0, abs=1e-6)
    assert out["recorded_interpolated_min_separation_m"] == pytest.approx(6.4, abs=1e-6)


def test_directory_campaign_keys(tmp_path):
    folder = tmp_path / "files"
    folder.mkdir()
    crossing(folder / "a.daa", miss_m=0.0, duration=18.0)
    crossing(folder / "b.daa", miss_m=30.0, duration=18.0)
    result, source = replay_directory(folder, out_path=tmp_path / "out" / "enc.parquet",
                                      workers=1, progress=False, n_bootstrap=200)
    agg = result.aggregates
    assert agg["n"] == 2
    for key in ("nmac_equipped", "nmac_unequipped", "risk_ratio", "risk_ratio_ci"):
        assert key in agg
    assert agg["nmac_unequipped"] == 1  # a.daa only
    table = result.table
    assert sorted(table["file"]) == ["a.daa", "b.daa"]
    assert set(table["motion_kind"]) == {"recorded"}
    assert table["recorded_min_separation_m"].min() == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("text, defect", [
    ("NAME lat lon alt trk gs vs time\n[none] [deg] [deg] [ft] [deg] [knot] [fpm] [s]\n"
     "own 47.0 8.0 100 90 10 0 0\nown 47.0 8.001 100 90 10 0 1\n", "only the ownship"),
    ("NAME lat lon alt trk gs vs time\n[none] [deg] [deg] [ft] [deg] [knot] [fpm] [s]\n"
     "own 47.0 8.0 100 90 10 0 0\nbogey 47.0 8.0x 100 90 10 0 0\n", "a bad number"),
    ("NAME lat lon alt trk gs vs time\n[none] [deg] [deg] [ft] [deg] [knot] [fpm] [s]\n"
     "own 47.0 8.0 100 90 10 0 0\nbogey 47.0 8.01 100 90 10 0 5\n"
     "own 47.0 8.0 100 90 10 0 4\n", "never recorded together"),
])
def test_bad_files_are_one_line_config_errors(tmp_path, text, defect):
    path = tmp_path / "bad.daa"
    path.write_text(text)
    with pytest.raises(ConfigError) as error:
        prepare_replay(path)
    assert "\n" not in str(error.value)


def test_export_daa_round_trips_to_a_micrometre(tmp_path):
    from evade.sim import builtin_scenario, simulate

    result = simulate(builtin_scenario("head-on").with_changes(duration_s=2.0))
    path = export_daa(result, tmp_path / "flown.daa")
    back = read_traffic_file(path, origin=DEFAULT_ORIGIN)
    own = back.tracks[0]
    assert own.name == "ownship"
    np.testing.assert_allclose(own.time, result.time, atol=1e-9)
    np.testing.assert_allclose(own.position, result.host_position, rtol=0, atol=1e-6)
    bogey = back.tracks[1]
    np.testing.assert_allclose(bogey.position, np.asarray(result.bogey_position)[:, 0],
                               rtol=0, atol=1e-6)


# ----------------------------------------------------------------------------- manoeuvring


def test_default_distribution_is_unchanged_by_the_manoeuvre_fields():
    default = DISTRIBUTIONS["default"]
    assert default.manoeuvre_share == 0.0
    for seed in range(20):
        scenario = sample_encounter(default, seed)
        assert all(not b.motion for b in scenario.bogeys)
        assert encounter_motion_kind(scenario) == "straight"


def test_manoeuvring_distribution_keeps_the_geometry_and_adds_documented_manoeuvres():
    kinds = []
    for seed in range(60):
        plain, moving = sample_encounter(None, seed), sample_encounter(MANOEUVRING, seed)
        for a, b in zip(plain.bogeys, moving.bogeys, strict=True):
            assert (a.speed, a.incident_angle_deg, a.start_range_m) == (
                b.speed, b.incident_angle_deg, b.start_range_m)
            for m in b.motion:
                assert m.kind in ("turn", "climb")
                assert 2.0 - 1e-9 <= m.duration_s <= 10.0 + 1e-9
                if m.kind == "turn":
                    assert 5.0 - 1e-9 <= abs(m.turn_rate_deg_s) <= 20.0 + 1e-9
                else:
                    assert 0.5 - 1e-9 <= abs(m.vertical_speed_mps) <= 2.5 + 1e-9
        kinds.append(encounter_parameters(moving)["motion_kind"])
        assert sample_encounter(MANOEUVRING, seed) == moving  # reproducible by seed
    share = np.mean([k != "straight" for k in kinds])
    assert 0.35 < share < 0.95  # P(any of 1-3 bogeys manoeuvres) ~ 0.63
    assert {"turn", "climb", "turn+climb"} <= set(kinds)


def test_manoeuvring_rows_refly_by_seed(tmp_path):
    from evade.campaign.runner import run_campaign, scenario_for_encounter
    from evade.sim import simulate

    quick = MANOEUVRING.model_copy(update={"manoeuvre_share": 1.0, "t_cpa": (8.0, 9.0),
                                           "after_cpa": 2.0,
                                           "bogey_count_probabilities": (1.0,)})
    quick = EncounterDistribution(**quick.model_dump())
    result = run_campaign(quick, 2, 3, out_path=tmp_path / "enc.parquet", workers=1,
                          progress=False, n_bootstrap=100)
    table = result.table
    row = table.iloc[0]
    scenario = scenario_for_encounter(tmp_path / "enc.parquet", int(row["seed"]))
    assert scenario.bogeys[0].motion
    again = simulate(scenario).metrics
    assert again.min_separation_m == pytest.approx(float(row["min_separation_m_on"]),
                                                   rel=1e-9, abs=1e-9)
    from evade.campaign.aggregate import motion_kinds

    assert set(motion_kinds(table)) <= {"turn", "climb", "turn+climb"}


def test_manned_example_replay_picks_the_helicopter_and_leaves_the_nmac_cylinder():
    """The packaged crossing (60 m/s ownship, 50 m/s intruder, recorded miss 100 m: an NMAC
    at 500 ft / 100 ft) is flown by the light helicopter with ADS-B and avoided."""
    from evade.traffic.example import EXAMPLE_PATH

    summary = replay_file(EXAMPLE_PATH).summary()
    assert summary["vehicle"] == "light-helicopter" and summary["sensor"] == "adsb"
    assert summary["recorded_min_separation_m"] == pytest.approx(100.0, abs=1e-6)
    assert summary["off"]["nmac"] is True
    assert summary["off"]["min_separation_m"] == pytest.approx(100.0, abs=0.05)
    assert summary["on"]["nmac"] is False
