"""Per-encounter DAA metrics on constructed arrays: minima, times, cylinder logic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evade.campaign.daa_metrics import (
    THRESHOLDS,
    TIMING_METRICS,
    Threshold,
    encounter_metrics,
    metric_types,
    parse_threshold,
    separation_metrics,
)
from evade.errors import ConfigError

SNMAC = THRESHOLDS["snmac"]


def _arrays(bogey_tracks, dt=0.5):
    """Host fixed at the origin; bogeys given as (S+1, 3) tracks."""
    tracks = np.stack([np.asarray(t, dtype=float) for t in bogey_tracks], axis=1)
    steps = tracks.shape[0]
    return np.arange(steps) * dt, np.zeros((steps, 3)), tracks


def test_named_thresholds_match_the_reference():
    assert THRESHOLDS["nmac"].horizontal_m == pytest.approx(152.4)
    assert THRESHOLDS["nmac"].vertical_m == pytest.approx(30.48)
    assert THRESHOLDS["snmac"].horizontal_m == pytest.approx(15.24)
    assert THRESHOLDS["snmac"].vertical_m == pytest.approx(4.572)
    assert THRESHOLDS["f3442"].horizontal_m == pytest.approx(609.6)
    assert THRESHOLDS["f3442"].vertical_m == pytest.approx(76.2)
    assert THRESHOLDS["do365"].horizontal_m == pytest.approx(0.66 * 1852)
    assert THRESHOLDS["do365"].vertical_m == pytest.approx(137.16)
    assert "tau" in THRESHOLDS["do365"].note


def test_parse_threshold_names_custom_and_errors():
    assert parse_threshold("sNMAC") is THRESHOLDS["snmac"]
    custom = parse_threshold("100, 20")
    assert (custom.horizontal_m, custom.vertical_m) == (100.0, 20.0)
    assert parse_threshold((50, 10)).vertical_m == 10.0
    assert parse_threshold(custom) is custom
    for bad in ("bogus", "1,2,3", "a,b", "-1,5", "0,5", "nan,1", 3):
        with pytest.raises(ConfigError) as error:
            parse_threshold(bad, "--nmac")
        assert error.value.field == "--nmac"


def test_minimum_separation_time_and_components():
    # bogey flies along x at height 3 m, 4 m to the side: CPA at x = 0 (sample 4)
    xs = np.linspace(-8, 8, 9)
    track = np.column_stack([xs, np.full(9, 4.0), np.full(9, 3.0)])
    time, host, bogeys = _arrays([track])
    m = separation_metrics(time, host, bogeys, 5.0 + 1e-9, {"snmac": SNMAC})
    assert m["min_separation_m"] == pytest.approx(5.0)
    assert m["time_of_min_separation_s"] == pytest.approx(2.0)
    assert m["horizontal_separation_at_min_m"] == pytest.approx(4.0)
    assert m["vertical_separation_at_min_m"] == pytest.approx(3.0)
    assert m["min_horizontal_separation_m"] == pytest.approx(4.0)
    assert m["min_vertical_separation_m"] == pytest.approx(3.0)
    assert m["closest_bogey"] == 0
    assert m["collision"] is True  # 5.0 < 5.0 + 1e-9
    assert separation_metrics(time, host, bogeys, 5.0)["collision"] is False  # strict <
    assert m["snmac"] is True  # 4 < 15.24 and 3 < 4.572 at the same instant


def test_horizontal_inside_but_vertical_outside_is_not_an_nmac():
    xs = np.linspace(-8, 8, 9)
    track = np.column_stack([xs, np.zeros(9), np.full(9, 6.0)])  # 6 m above: > 4.572
    time, host, bogeys = _arrays([track])
    m = separation_metrics(time, host, bogeys, 5.0, {"snmac": SNMAC})
    assert m["min_horizontal_separation_m"] == pytest.approx(0.0)
    assert m["snmac"] is False
    assert math.isnan(m["snmac_time_s"]) and m["snmac_duration_s"] == 0.0


def test_both_conditions_must_hold_at_the_same_instant():
    # first far sideways at the same height, later overhead but high: never both, also
    # between the samples (16 m away it has already climbed to 8 m)
    track = np.array([[200.0, 0, 0], [60.0, 0, 0], [20.0, 0, 0.5], [16.0, 0, 8.0],
                      [10.0, 0, 8.0], [0.0, 0, 8.0], [-10.0, 0, 8.0]])
    time, host, bogeys = _arrays([track])
    m = separation_metrics(time, host, bogeys, 5.0, {"snmac": SNMAC})
    assert m["min_horizontal_separation_m"] < SNMAC.horizontal_m  # horizontally inside ...
    assert m["min_vertical_separation_m"] < SNMAC.vertical_m  # ... vertically inside ...
    assert m["snmac"] is False  # ... but never at the same instant
    assert m["time_of_min_vertical_s"] == pytest.approx(0.0)
    assert m["horizontal_at_min_vertical_m"] == pytest.approx(200.0)
    assert m["vertical_at_min_horizontal_m"] == pytest.approx(8.0)
    # lower the later samples into the cylinder: an NMAC from the instant it is 15.24 m away
    track[3:, 2] = 4.0
    time, host, bogeys = _arrays([track])
    m = separation_metrics(time, host, bogeys, 5.0, {"snmac": SNMAC, "big": THRESHOLDS["nmac"]})
    assert m["snmac"] is True
    entry = 1.5 + 0.5 * (16.0 - SNMAC.horizontal_m) / 6.0  # x = 16 -> 10 m in the 4th period
    assert m["snmac_time_s"] == pytest.approx(entry)
    assert m["snmac_duration_s"] == pytest.approx(3.0 - entry)
    # 152.4 m is crossed in the first period, x = 200 -> 60 m
    assert m["big"] is True
    assert m["big_time_s"] == pytest.approx(0.5 * (200.0 - 152.4) / 140.0)


def test_boundaries_are_strict():
    t = Threshold("t", 10.0, 2.0)
    grazing = np.array([[10.0, -5.0, 0], [10.0, 5.0, 0]])  # touches the wall, never inside
    on_top = np.array([[0.0, -5.0, 2.0], [0.0, 5.0, 2.0]])  # along the lid
    for track in (grazing, on_top):
        time, host, bogeys = _arrays([track])
        assert separation_metrics(time, host, bogeys, 1.0, {"t": t})["t"] is False


def test_several_bogeys_the_minimum_is_over_all():
    far = np.column_stack([np.linspace(-50, 50, 11), np.full(11, 30.0), np.zeros(11)])
    near = np.column_stack([np.full(11, 2.0), np.linspace(-10, 10, 11), np.full(11, 1.0)])
    time, host, bogeys = _arrays([far, near], dt=1.0)
    m = separation_metrics(time, host, bogeys, 5.0, {"snmac": SNMAC})
    assert m["closest_bogey"] == 1
    assert m["min_separation_m"] == pytest.approx(math.hypot(2.0, 1.0))
    assert m["time_of_min_separation_s"] == pytest.approx(5.0)
    assert m["min_vertical_separation_m"] == pytest.approx(0.0)  # the far one, same height
    assert m["snmac"] is True and m["collision"] is True


def test_no_bogeys():
    time = np.arange(3) * 0.04
    m = separation_metrics(time, np.zeros((3, 3)), np.zeros((3, 0, 3)), 5.0, {"x": SNMAC})
    assert m["min_separation_m"] == math.inf and m["closest_bogey"] == -1
    assert m["collision"] is False and m["x"] is False


def test_encounter_metrics_of_a_real_run_agree_with_run_metrics():
    from evade.sim import builtin_scenario, simulate

    scenario = builtin_scenario("head-on").with_changes(
        duration_s=8.0, **{"planner.time_budget_ms": 0.0})
    result = simulate(scenario)
    m = encounter_metrics(result)
    run = result.metrics
    assert m["min_separation_m"] == run.min_separation_m
    assert m["time_of_min_separation_s"] == run.time_of_min_separation_s
    assert m["horizontal_separation_at_min_m"] == run.horizontal_separation_at_min_m
    assert m["collision"] == run.collision
    assert m["evasion_activations"] == run.evasion_activations
    assert m["alerted"] == (run.evasion_activations > 0)
    assert m["flown_s"] == run.duration_s and m["steps"] == run.steps
    assert m["lowc"] is True  # 609.6 m well clear: lost from the start
    types = metric_types()
    assert set(m) | {"wall_s"} == set(types)
    assert TIMING_METRICS <= set(types)
    for key, kind in types.items():
        if key in m and m[key] is not None:
            expected = {"float": (float, int), "int": int, "bool": bool, "str": str}[kind]
            assert isinstance(m[key], expected), key


def test_an_encounter_with_three_bogeys_is_judged_by_the_sequential_oracle():
    from evade.campaign.daa_metrics import oracle_verdict
    from evade.sim import simulate
    from evade.sim.library import builtin_scenario

    scenario = builtin_scenario("three-bogeys")
    equipped = simulate(scenario)
    unequipped = simulate(scenario.with_changes(avoidance=False))
    verdict = oracle_verdict(equipped, unequipped, "snmac")
    assert verdict["verdict"] != "not judged"
    assert verdict["oracle_min_separation_m"] is not None
    # here the escape it finds against all three beats flying on
    assert verdict["oracle_min_separation_m"] >= verdict["oracle_unmitigated_separation_m"]
    assert verdict["oracle_detection_time_s"] >= 0.0


def test_the_oracle_reacts_with_the_loops_own_latency():
    from evade.campaign.daa_metrics import oracle_metrics
    from evade.sim import simulate
    from evade.sim.library import builtin_scenario

    unequipped = simulate(builtin_scenario("head-on").with_changes(avoidance=False))
    own = oracle_metrics(unequipped, "snmac")
    assert own == oracle_metrics(unequipped, "snmac", reaction_delay_s=0.0)  # laser: no latency
    slower = oracle_metrics(unequipped, "snmac", reaction_delay_s=1.0)
    assert slower["oracle_min_separation_m"] < own["oracle_min_separation_m"]


def test_volume_efficiency_by_hand():
    from evade.campaign.daa_metrics import volume_efficiency

    assert volume_efficiency(2.07, 5.0) == 1.0  # clear of the volume: as good as needed
    assert volume_efficiency(0.8, 1.05) == pytest.approx(0.8)  # the oracle is capped at the rim
    assert volume_efficiency(0.6, 0.75) == pytest.approx(0.8)  # neither clears: a ratio
    assert np.isnan(volume_efficiency(0.5, 0.0))  # the oracle cannot separate at all
    # the oracle is a lower bound: a flight that beats it scores above 1, as in the separation form
    np.testing.assert_allclose(volume_efficiency([0.5, 3.0], [1.0, 0.5]), [0.5, 2.0])


def test_a_vertical_escape_clear_of_the_volume_has_volume_efficiency_one():
    from evade.campaign.daa_metrics import oracle_verdict, volume_report
    from evade.sim import simulate
    from evade.sim.library import builtin_scenario

    # the head-on with the 100 m vision sensor: the daa planner climbs over the intruder
    scenario = builtin_scenario("head-on").with_changes(
        **{"sensor.profile": "vision", "planner.time_budget_ms": 0.0})
    equipped = simulate(scenario)
    unequipped = simulate(scenario.with_changes(avoidance=False))
    verdict = oracle_verdict(equipped, unequipped, "snmac")
    report = volume_report(equipped, "snmac")
    assert verdict["verdict"] == "clear" and not report["entered"]
    assert verdict["achieved_volume_margin"] == report["min_margin"] > 1.0
    assert verdict["achieved_min_separation_m"] < SNMAC.horizontal_m  # passed inside R, above
    assert verdict["efficiency"] < 0.9  # the separation form under-credits it
    assert verdict["volume_efficiency"] == 1.0
    assert encounter_metrics(equipped)["nmac_margin"] == report["min_margin"]
