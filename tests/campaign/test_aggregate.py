"""Aggregates and the bootstrap on synthetic results tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from evade.campaign.aggregate import aggregate, aggregate_by, ratio_with_interval


def _table(both, only_on, only_off, none, *, errors=0, seed=0, **extra):
    """A results table with the given counts of (NMAC on, NMAC off) pairs."""
    on = [True] * both + [True] * only_on + [False] * only_off + [False] * none
    off = [True] * both + [False] * only_on + [True] * only_off + [False] * none
    n = len(on)
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    frame = pd.DataFrame({
        "encounter": np.arange(n), "seed": np.arange(n) + 1000, "status": "ok", "error": None,
        "nmac_on": np.array(on)[order], "nmac_off": np.array(off)[order],
        "lowc_on": True, "lowc_off": True,
        "collision_on": False, "collision_off": np.array(off)[order],
        "evasion_activations_on": (np.arange(n) % 2), "evasion_activations_off": 0,
        "max_deviation_m_on": np.linspace(0.0, 10.0, n), "rms_deviation_m_on": 1.0,
        "rejoined_on": True, "rejoin_time_s_on": 3.0,
        "min_separation_m_on": 20.0, "min_separation_m_off": 3.0,
        "solve_ms_median_on": 0.02, "solve_ms_p95_on": 0.2, "solve_ms_max_on": 2.0,
        "steps_on": 700, "steps_off": 300,
    })
    for key, value in extra.items():
        frame[key] = value
    if errors:
        bad = pd.DataFrame({"encounter": np.arange(n, n + errors),
                            "seed": np.arange(errors) + 99, "status": "error",
                            "error": "RuntimeError: boom"})
        frame = pd.concat([frame, bad], ignore_index=True)
    return frame


def test_known_risk_ratio_and_interval():
    # P(NMAC | off) = 400 / 1000, P(NMAC | on) = 100 / 1000 (20 of them induced)
    agg = aggregate(_table(both=80, only_on=20, only_off=320, none=580))
    assert agg["n"] == 1000
    assert agg["nmac_equipped"] == 100 and agg["nmac_unequipped"] == 400
    assert agg["risk_ratio"] == pytest.approx(0.25)
    lo, hi = agg["risk_ratio_ci"]
    assert lo < 0.25 < hi
    assert 0.17 < lo and hi < 0.34  # about +-0.05 at this size
    assert agg["induced_share"] == pytest.approx(0.2)
    assert agg["nmac_induced"] == 20 and agg["nmac_resolved"] == 320
    assert agg["lowc_ratio"] == pytest.approx(1.0) and agg["lowc_ratio_ci"] == [1.0, 1.0]
    assert agg["collisions"] == 0 and agg["collisions_unequipped"] == 400
    assert agg["collision_rate_unequipped"] == pytest.approx(0.4)
    assert agg["alert_rate"] == pytest.approx(0.5)
    assert agg["deviation_mean_m"] == pytest.approx(5.0)
    assert agg["deviation_p95_m"] == pytest.approx(9.5)
    assert agg["steps_on"] == 700_000 and agg["steps_off"] == 300_000
    assert agg["encounter_steps_per_s"] is None


def test_bootstrap_is_reproducible_and_seeded():
    table = _table(both=10, only_on=5, only_off=30, none=155)
    a = aggregate(table)["risk_ratio_ci"]
    b = aggregate(table)["risk_ratio_ci"]
    c = aggregate(table, seed=1)["risk_ratio_ci"]
    assert a == b
    assert a != c


def test_multinomial_bootstrap_matches_resampling_encounters():
    """Counts of the four pair categories: the same as resampling rows."""
    table = _table(both=12, only_on=6, only_off=40, none=142)
    on, off = table["nmac_on"].to_numpy(), table["nmac_off"].to_numpy()
    rng = np.random.default_rng(3)
    index = rng.integers(0, len(on), size=(4000, len(on)))
    naive = np.quantile(on[index].sum(1) / off[index].sum(1), [0.025, 0.975])
    lo, hi = ratio_with_interval(on, off, n_bootstrap=4000)["ci"]
    assert lo == pytest.approx(naive[0], abs=0.04)
    assert hi == pytest.approx(naive[1], abs=0.05)


def test_zero_counts():
    none = ratio_with_interval([False] * 50, [False] * 50)
    assert none["ratio"] is None and none["ci"] is None and "not estimable" in none["note"]
    assert none["induced_share"] is None
    only_on = ratio_with_interval([True, False, False], [False, False, False])
    assert only_on["ratio"] is None and "infinite" in only_on["note"]
    assert only_on["induced_share"] == 1.0
    only_off = ratio_with_interval([False] * 100, [True] * 10 + [False] * 90)
    assert only_off["ratio"] == 0.0
    assert only_off["ci"] == [0.0, 0.0]
    assert "rule-of-three" in only_off["note"]
    empty = ratio_with_interval([], [])
    assert empty["ratio"] is None and empty["n"] == 0


def test_rare_unequipped_events_give_infinite_upper_bounds():
    # a resample can hold no unequipped NMAC: the ratio is then infinite, not an error
    r = ratio_with_interval([True] * 1 + [False] * 99, [True] * 1 + [False] * 99,
                            n_bootstrap=2000)
    assert r["ratio"] == 1.0
    assert r["ci"][0] <= 1.0 <= r["ci"][1]


def test_errors_are_counted_not_used():
    agg = aggregate(_table(both=5, only_on=0, only_off=5, none=10, errors=2))
    assert agg["n"] == 20 and agg["n_total"] == 22 and agg["errors"] == 2
    assert agg["error_seeds"] == [99, 100]
    assert agg["risk_ratio"] == pytest.approx(0.5)


def test_throughput_from_wall_time():
    agg = aggregate(_table(both=1, only_on=0, only_off=1, none=8), wall_s=2.0)
    assert agg["encounter_steps_per_s"] == pytest.approx(10 * 700 / 2.0)
    assert agg["total_steps_per_s"] == pytest.approx(10 * 1000 / 2.0)


def test_aggregate_by_value_and_by_bins():
    slow = _table(both=10, only_on=0, only_off=10, none=80, bogey0_speed=5.0)
    fast = _table(both=30, only_on=10, only_off=0, none=60, bogey0_speed=25.0)
    table = pd.concat([slow, fast], ignore_index=True)
    by = aggregate_by(table, "bogey0_speed")
    assert list(by["bogey0_speed"]) == [5.0, 25.0]
    assert list(by["risk_ratio"]) == pytest.approx([0.5, 40 / 30])
    assert (by["risk_ratio_lo"] <= by["risk_ratio"]).all()
    assert (by["risk_ratio"] <= by["risk_ratio_hi"]).all()
    assert list(by["n"]) == [100, 100]
    binned = aggregate_by(table, "bogey0_speed", bins=[0, 10, 20, 30])
    assert list(binned["n"]) == [100, 100]  # the empty 10-20 bin is left out
    assert list(binned["bin_mid"]) == [5.0, 25.0]
    with pytest.raises(Exception, match="no column"):
        aggregate_by(table, "no_such_column")


def test_by_sensor_profile_splits_a_mixed_campaign_and_only_then():
    laser = _table(both=30, only_on=5, only_off=65, none=100, seed=1, sensor_profile="laser")
    vision = _table(both=2, only_on=1, only_off=97, none=100, seed=2, sensor_profile="vision")
    vision["seed"] += 10_000
    mixed = pd.concat([laser, vision], ignore_index=True)
    agg = aggregate(mixed)
    split = agg["by_sensor_profile"]
    assert sorted(split) == ["laser", "vision"]
    assert split["laser"]["n"] == 200 and split["vision"]["n"] == 200
    assert split["laser"]["risk_ratio"] == pytest.approx(35 / 95)
    assert split["vision"]["risk_ratio"] == pytest.approx(3 / 99)
    assert agg["risk_ratio"] == pytest.approx(38 / 194)  # the pooled one, between them
    for name, part in (("laser", laser), ("vision", vision)):
        alone = aggregate(part)
        assert split[name]["risk_ratio_ci"] == alone["risk_ratio_ci"]
        assert split[name]["deviation_median_m"] == alone["deviation_median_m"]
        assert split[name]["rejoin_rate"] == alone["rejoin_rate"]
        assert "by_sensor_profile" not in alone  # one sensor: nothing to split


def _judged(frame, *, achieved_m, oracle_m, achieved_margin, oracle_margin):
    frame = frame.copy()
    frame["oracle_escapes_collision"] = True
    frame["oracle_escapes_volume"] = True
    frame["min_separation_m_on"] = achieved_m
    frame["oracle_min_separation_m"] = oracle_m
    frame["nmac_margin_on"] = achieved_margin
    frame["oracle_volume_margin"] = oracle_margin
    return frame


def test_volume_efficiency_credits_a_vertical_escape_that_the_separation_form_does_not():
    # every flight keeps the sNMAC cylinder clear by climbing 9.4 m over an intruder
    # passing 2.5 m to the side (margin 9.4 / 4.572 = 2.06); the oracle clears it by far
    frame = _judged(_table(0, 0, 10, 10), achieved_m=9.76, oracle_m=67.7,
                    achieved_margin=2.06, oracle_margin=4.0)
    agg = aggregate(frame)
    assert agg["efficiency_median"] == pytest.approx(9.76 / 15.24)  # below 1 though clear
    assert agg["volume_efficiency_median"] == 1.0
    assert agg["volume_efficiency_p10"] == 1.0


def test_volume_efficiency_equals_the_separation_form_at_co_altitude():
    # intruders at the host's height: margin = rho / R, so both forms agree
    rng = np.random.default_rng(3)
    achieved = rng.uniform(2.0, 20.0, 20)
    oracle = achieved + rng.uniform(0.0, 10.0, 20)
    frame = _judged(_table(5, 0, 5, 10), achieved_m=achieved, oracle_m=oracle,
                    achieved_margin=achieved / 15.24, oracle_margin=oracle / 15.24)
    agg = aggregate(frame)
    assert agg["volume_efficiency_median"] == pytest.approx(agg["efficiency_median"])
    assert agg["volume_efficiency_p10"] == pytest.approx(agg["efficiency_p10"])
    assert agg["volume_efficiency_median"] < 1.0


def test_volume_efficiency_is_none_for_results_without_the_margin_column():
    frame = _judged(_table(0, 0, 10, 10), achieved_m=9.76, oracle_m=67.7,
                    achieved_margin=2.06, oracle_margin=4.0).drop(columns="nmac_margin_on")
    agg = aggregate(frame)
    assert agg["efficiency_median"] is not None and agg["volume_efficiency_median"] is None
