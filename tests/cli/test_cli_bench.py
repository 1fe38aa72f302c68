"""``evade bench`` tables: nested results print as readable tables (no benchmark run)."""

from __future__ import annotations

from rich.console import Console

from evade.cli.bench import bench_tables


def _render(results) -> str:
    console = Console(record=True, width=200)
    for table in bench_tables(results):
        console.print(table)
    return console.export_text()


def _result():
    by_solver = {s: {"solve_ms_evasion_p99": p, "cost_gap_pct": 0.01}
                 for s, p in (("gradient", 0.75), ("ddp", 0.25))}
    case = {"scenario": "head-on", "solve_ms_median": 0.5,
            "solve_ms_evasion_p99": {"gradient": 0.75, "ddp": 0.25}, "by_solver": by_solver}
    rows = [{"solver": s, "start": st, "N": N, "B": B, "time_ms": 0.1 * N, "converged": True,
             "status": "converged"} for s in ("gradient", "ddp") for st in ("cold", "warm")
            for N in (25, 100) for B in (1, 4)]
    ipopt = [{"start": "cold", "N": 100, "B": 1, "time_ms": 50.0, "converged": False,
              "status": "Maximum_Iterations_Exceeded"}]
    exponents = {"gradient": {"cold": {"time_ms": {"vs_N_per_B": {"1": 1.9, "4": 2.0}}}}}
    equal = {"N=100": {"gradient_cold": {"speedup_median": 42.0, "converged": "3/3"},
                       "ipopt_cold_ms_median": 50.0, "ipopt_warm_ms_median": 30.0}}
    targets = {"evasion_p99_ms_N100": {"target": "p99 <= 1 ms",
                                       "measured": {"gradient": {"1 bogey": 0.75}},
                                       "met": {"gradient": True, "ddp": False}}}
    return {**{k: v for k, v in case.items() if k != "by_solver"}, "by_solver": by_solver,
            "cases": {"1 bogey": case, "3 bogeys": dict(case, solve_ms_median=0.9)},
            "scaling": {"rows": rows, "ipopt": ipopt, "exponents": exponents},
            "speedup_equal_accuracy": equal, "targets": targets, "wall_time_s": 12.5}


def test_nested_results_print_as_tables():
    text = _render(_result())
    assert "solve_ms_evasion_p99.ddp" in text  # per-solver values as rows of the cases
    assert "closed loop, by solver" in text and "1 bogey ddp" in text
    assert "scaling: gradient cold" in text and "B=4" in text
    assert "converged time per solve [ms]" in text  # the unit is not read as a style tag
    assert "scaling: ipopt cold" in text and "Maximum_Iterations_Exceeded" in text
    assert "fitted growth exponents" in text and "1 1.900" in text
    assert "speed-up over IPOPT at equal accuracy" in text and "42.000" in text
    assert "targets (issue 9)" in text and "gradient yes, ddp no" in text
    assert "wall_time_s" in text and "12.500" in text
    assert "{" not in text  # no raw JSON dumped into a cell


def test_block_profile_prints_as_a_table():
    text = _render({"n": 2, "encounter_steps_per_s": 1234.5,
                    "cases": {"equipped": {"wall_s": 1.0}, "paired": {"wall_s": 2.0}},
                    "block_us_per_step": {"sense": 1.25, "planner": 400.0},
                    "profile": {"steps": 100, "identical_to_fly": True}})
    assert "where the time goes" in text and "400.000" in text
    assert "profile.identical_to_fly" in text and "encounter_steps_per_s" in text


def test_the_planner_by_kind_of_period_prints_as_its_own_table():
    kind = {"share_of_periods": 0.5, "us_per_period": 47.125, "solve_us_per_period": 40.0,
            "outside_solve_us_per_period": 7.125, "iterations_mean": 3.83, "us_per_step": 23.5}
    empty = {"share_of_periods": 0.0, "us_per_period": None, "solve_us_per_period": None,
             "outside_solve_us_per_period": None, "iterations_mean": None, "us_per_step": 0.0}
    text = _render({"n": 2, "block_us_per_step": {"planner": 23.5},
                    "profile": {"steps": 100, "planner_by_period": {
                        "normal": empty, "evasion": kind, "critical": empty}}})
    assert "the planner by kind of period" in text
    assert "evasion" in text and "47.1" in text and "3.83" in text and "n/a" in text
    assert "profile.planner_by_period" not in text  # not flattened a second time
    assert "profile.steps" in text
