"""The benchmark's bookkeeping: the timed loop harness, the block profile, the targets.

No timed assertions (the machine is shared): the timings are only checked to exist,
be finite and add up; the harness is checked to fly exactly what ``fly`` flies.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from evade import bench
from evade.sim.library import builtin_scenario
from evade.sim.loop import fly
from evade.sim.simulator import build_loop

SHORT = builtin_scenario("head-on").with_changes(duration_s=3.0)


@pytest.mark.parametrize("name", ["head-on", "converging-4"])
def test_the_timed_harness_flies_exactly_what_fly_flies(name):
    scenario = builtin_scenario(name).with_changes(duration_s=2.0)
    plain = build_loop(scenario)
    steps, end = fly(*plain.kernel_args())
    timed = build_loop(scenario)
    clock = np.zeros(len(bench.BLOCKS))
    timed_steps, timed_end = bench.fly_timed(*timed.kernel_args(), clock)
    assert (timed_steps, timed_end) == (steps, end)
    for field in ("measured", "plant_state", "command", "planned_input", "mode", "iterations",
                  "plan_cost", "separation", "bogey_position", "detected", "tracked"):
        np.testing.assert_array_equal(getattr(timed.rec, field), getattr(plain.rec, field),
                                      err_msg=field)
    assert np.all(clock >= 0) and clock.sum() > 0
    centralized = bool(timed.settings.centralized)
    blocks = dict(zip(bench.BLOCKS, clock, strict=True))
    assert (blocks["broadcast"] > 0) == centralized  # the blocks that ran were timed
    assert (blocks["sense"] > 0) == (not centralized)


def test_block_profile_reports_every_block_per_step():
    profile = bench.block_profile([SHORT, SHORT.with_changes(seed=3)])
    per_step = profile["block_us_per_step"]
    assert set(bench.BLOCKS) | {"planner", "decide_other"} == set(per_step)
    assert all(math.isfinite(v) and v >= 0 for v in per_step.values())
    assert profile["identical_to_fly"] is True
    assert profile["steps"] == 2 * round(3.0 / SHORT.planner.dt)
    assert per_step["planner"] <= per_step["decide"] + 1e-9 or per_step["decide_other"] == 0
    assert profile["blocks_us_per_step_total"] == pytest.approx(
        sum(per_step[b] for b in bench.BLOCKS))
    assert set(profile["python_us_per_step"]) == {"build_loop", "results", "encounter_metrics"}


def test_campaign_benchmark_adds_the_profile_and_the_target(monkeypatch):
    import evade.campaign.runner as runner

    def fake_bench_campaign(n, seed, **kwargs):
        return {"n": n, "seed": seed, "encounter_steps_per_s": 150_000.0, "cases": {}}

    monkeypatch.setattr(runner, "bench_campaign", fake_bench_campaign)
    monkeypatch.setattr(bench, "profile_encounters", lambda n, seed: [SHORT] * n)
    results = bench.campaign_benchmark(4, 7, progress=False, profile_encounters_n=1)
    assert results["target_encounter_steps_per_s"] == bench.THROUGHPUT_TARGET
    assert results["target_met"] is True
    assert set(results["block_us_per_step"]) >= set(bench.BLOCKS)
    assert results["profile"]["encounters"] == 1


def test_profile_encounters_are_the_campaigns():
    from evade.campaign.distribution import EncounterDistribution
    from evade.campaign.runner import DistributionSource

    first = bench.profile_encounters(2, seed=11)
    source = DistributionSource(EncounterDistribution())
    assert [s.seed for s in first] == [source.scenario(11, i).seed for i in range(2)]


def _case(p99_gradient, p99_ddp, gap_gradient, gap_ddp):
    by_solver = {"gradient": {"cost_gap_pct": gap_gradient, "cost_gap_pct_max_per_solve": 1.0},
                 "ddp": {"cost_gap_pct": gap_ddp, "cost_gap_pct_max_per_solve": 1.0}}
    return {"horizon": 100, "by_solver": by_solver,
            "solve_ms_evasion_p99": {"gradient": p99_gradient, "ddp": p99_ddp}}


def test_targets_compare_the_measured_figures_with_item_4():
    speedups = {f"N={N}": {f"{s}_{start}": {"speedup_median": v}
                           for s, v in (("gradient", 20.0), ("ddp", 120.0 if N == 100 else 40.0))
                           for start in ("cold", "warm")} for N in (100, 400)}
    exponents = {"gradient": {"cold": {"time_ms": {"vs_N_per_B_from_N100": {"1": 2.1}}}},
                 "ddp": {"cold": {"time_ms": {"vs_N_per_B_from_N100": {"1": 1.1}}}}}
    results = {"cases": {"a": _case(0.5, 1.5, 0.05, 0.2), "b": _case(0.9, 0.2, 0.01, 0.0)},
               "speedup_equal_accuracy": speedups, "scaling": {"exponents": exponents}}
    targets = bench.benchmark_targets(results)
    assert targets["speedup_equal_accuracy_N100"]["met"] == {"gradient": False, "ddp": True}
    assert targets["speedup_equal_accuracy_N100"]["met_any"] is True
    assert targets["speedup_equal_accuracy_N400"]["met_any"] is False
    assert targets["time_growth_exponent"]["met"] == {"gradient": False, "ddp": True}
    assert targets["evasion_p99_ms_N100"]["met"] == {"gradient": True, "ddp": False}
    assert targets["closed_loop_cost_gap_pct"]["met"] == {"gradient": True, "ddp": False}
    assert targets["closed_loop_cost_gap_pct"]["met_all"] is False
    assert targets["one_configuration_meets_all"]["measured"] == []
    assert targets["one_configuration_meets_all"]["met_any"] is False
    for entry in targets.values():
        assert entry["target"]  # each states what it asks


def test_one_configuration_meeting_every_target_is_named():
    speedups = {f"N={N}": {f"{s}_{start}": {"speedup_median": v}
                           for s, v in (("gradient", 20.0), ("ddp", 120.0))
                           for start in ("cold", "warm")} for N in (100, 400)}
    exponents = {"gradient": {"cold": {"time_ms": {"vs_N_per_B_from_N100": {"1": 2.1}}}},
                 "ddp": {"cold": {"time_ms": {"vs_N_per_B_from_N100": {"1": 1.1}}}}}
    results = {"cases": {"a": _case(0.5, 0.9, 0.05, 0.05)},
               "speedup_equal_accuracy": speedups, "scaling": {"exponents": exponents}}
    targets = bench.benchmark_targets(results)
    assert targets["one_configuration_meets_all"]["measured"] == ["ddp"]
    assert targets["one_configuration_meets_all"]["met"] == {"gradient": False, "ddp": True}
    assert targets["one_configuration_meets_all"]["met_any"] is True
    # one target missed by a hair, and no configuration meets all
    results["cases"]["a"] = _case(0.5, 1.01, 0.05, 0.05)
    assert bench.benchmark_targets(results)["one_configuration_meets_all"]["met_any"] is False


def test_targets_without_the_solver_benchmark_are_not_measured():
    targets = bench.benchmark_targets({"cases": {"a": _case(0.5, 0.5, 0.0, 0.0)}})
    assert targets["speedup_equal_accuracy_N100"]["met"] == {"gradient": None, "ddp": None}
    assert targets["speedup_equal_accuracy_N100"]["met_any"] is None
    assert targets["time_growth_exponent"]["met_any"] is None


def test_the_planner_split_by_kind_of_period_adds_up_to_the_planner():
    # head-on enters EVASION and its critical periods within 9 s (the escape seeds run)
    profile = bench.block_profile([builtin_scenario("head-on").with_changes(duration_s=9.0)])
    by_period = profile["planner_by_period"]
    assert set(by_period) == set(bench.PERIOD_KINDS)
    assert sum(k["share_of_periods"] for k in by_period.values()) == pytest.approx(1.0)
    for kind in ("normal", "evasion", "critical"):
        assert by_period[kind]["share_of_periods"] > 0, kind
        entry = by_period[kind]
        assert entry["us_per_period"] == pytest.approx(
            entry["solve_us_per_period"] + entry["outside_solve_us_per_period"])
        assert entry["us_per_step"] == pytest.approx(
            entry["share_of_periods"] * entry["us_per_period"])
    # one host: the kinds add up to the planner's own figure
    assert sum(k["us_per_step"] for k in by_period.values()) == pytest.approx(
        profile["block_us_per_step"]["planner"], rel=1e-9)
    assert by_period["critical"]["outside_solve_us_per_period"] > 0  # the seeds took time


def test_a_kind_no_period_was_of_is_reported_empty():
    table = bench._period_kind_table({"normal": np.array([4.0, 4e-5, 3e-5, 2.0]),
                                      "evasion": np.zeros(4), "critical": np.zeros(4)})
    assert table["normal"]["share_of_periods"] == 1.0
    assert table["normal"]["us_per_period"] == pytest.approx(10.0)
    assert table["normal"]["outside_solve_us_per_period"] == pytest.approx(2.5)
    assert table["normal"]["iterations_mean"] == 0.5
    assert table["evasion"]["us_per_period"] is None and table["evasion"]["us_per_step"] == 0.0
