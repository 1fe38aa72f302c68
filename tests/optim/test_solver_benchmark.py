"""The solver benchmark's problems and its bookkeeping (not its timings: no timed asserts)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evade.optim import benchmark
from evade.vehicles.planning import RotorcraftPlanningModel

MODEL = RotorcraftPlanningModel(dt=0.04)


@pytest.mark.parametrize("bogeys", [1, 4])
def test_benchmark_problems_put_the_bogeys_on_collision_courses(bogeys):
    problem, x0 = benchmark.evasion_problem(MODEL, 100, bogeys, seed=3)
    assert problem.obstacles.shape == (bogeys, 101, 3)
    assert problem.cost.proximity_gain > 0  # EVASION weights
    unavoided = problem.rollout(x0, problem.u_ref)  # trim along the course
    distance = np.linalg.norm(unavoided[None, :, :3] - problem.obstacles, axis=2)
    closest = distance.argmin(axis=1) * MODEL.dt
    assert np.all(distance.min(axis=1) <= np.hypot(2.0, 1.0) + 0.05)
    assert np.all((closest >= 1.9) & (closest <= 3.6))


def test_fit_recovers_a_power_law():
    N = np.array([25, 50, 100, 200])
    assert benchmark._fit(N, 3.0 * N**1.25) == pytest.approx(1.25)
    assert benchmark._fit([100], [1.0]) is None


def test_a_small_grid_runs_and_reports_converged_solves():
    rows, ipopt_rows = benchmark.scaling_table(MODEL, (25, 50), (1, 2), repeats=1, ipopt=False)
    assert ipopt_rows == []
    configurations = len(benchmark.SOLVER_NAMES)
    assert set(benchmark.SOLVER_NAMES) == {"gradient", "ddp", "gradient_diagonal", "auto"}
    assert len(rows) == 2 * 2 * configurations * 2  # N x B x configuration x start
    for row in rows:
        assert row["converged"], row
        assert row["projected_gradient_norm"] <= benchmark.TOLERANCE
        assert row["time_ms"] > 0 and row["iterations"] >= 0
    for N in (25, 50):
        for B in (1, 2):
            costs = [r["cost"] for r in rows if r["N"] == N and r["B"] == B
                     and r["start"] == "warm"]
            assert len(costs) == configurations
            # the same warm problem, solved by each configuration to the same optimum
            assert costs == pytest.approx([costs[0]] * configurations, rel=1e-6)
    exponents = benchmark._exponents(rows, (25, 50), (1, 2))
    assert set(exponents) == {"time_ms", "iterations", "per_iteration_us"}
    json.dumps(exponents)  # JSON-ready
