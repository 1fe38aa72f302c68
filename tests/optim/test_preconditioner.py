"""The gradient method's diagonal preconditioner (``preconditioner="diagonal"``).

* the metric is the condensed curvature of the quadratic terms of eq. (5), checked
  against finite differences of the rollout;
* coupled inputs (the acceleration disk) share one metric, so the projection of eq. (6)
  stays exact;
* with it the gradient method reaches the same optima as IPOPT on the eight encounter
  states of ``test_reference.py``, with honest statuses;
* a bad name is a ConfigError naming the setting, in the API and in the scenario.
"""

from __future__ import annotations

import numpy as np
import pytest

from evade.cost import build_cost
from evade.errors import ConfigError
from evade.optim.kernels import (
    PRECONDITIONER_DIAGONAL,
    STATUS_CONVERGED,
    diagonal_metric,
    rollout_cost,
)
from evade.optim.solver import (
    GradientSolver,
    default_settings,
    input_groups,
    input_scale,
    solve_trajectory,
)
from evade.supervisor import EVASION_WEIGHTS
from evade.vehicles.fixed_wing import FixedWingPlanningModel
from evade.vehicles.planning import RotorcraftPlanningModel

MODEL = RotorcraftPlanningModel(dt=0.04)
SCALE = input_scale(MODEL)


def _quadratic_problem(model, horizon, rng):
    """A trimmed host with an arbitrary input sequence, no proximity penalty."""
    from test_status import encounter

    problem, x0 = encounter(horizon)
    cost = build_cost(model, EVASION_WEIGHTS.replace(proximity_gain=0.0))
    U = np.ascontiguousarray(problem.u_ref + rng.normal(scale=0.3, size=problem.u_ref.shape))
    return problem, cost, x0, U


def _states(model, cost, problem, x0, U):
    X = np.empty((U.shape[0] + 1, model.n_states))
    rollout_cost(model.params, cost, x0, U, problem.x_ref, problem.u_ref, problem.obstacles,
                 problem.valid, X)
    return X


def _metric(model, cost, problem, x0, U, groups):
    X = _states(model, cost, problem, x0, U)
    metric = np.empty_like(U)
    diagonal_metric(model.params, cost, X, U, input_scale(model), groups, metric)
    return metric


def test_metric_is_the_condensed_curvature_of_the_quadratic_terms():
    """``S_j^2 / metric[k, j]`` is proportional to ``r_j + sum_i J_i^T Q J_i`` with ``J_i``
    the finite-difference sensitivity of state i to input (k, j)."""
    rng = np.random.default_rng(3)
    N = 12
    problem, cost, x0, U = _quadratic_problem(MODEL, N, rng)
    q, qf, r = (np.array(v) for v in (cost.state_weight, cost.terminal_weight,
                                      cost.input_weight))
    X = _states(MODEL, cost, problem, x0, U)
    curvature = np.empty_like(U)
    h = 1e-6
    for k in range(N):
        for j in range(MODEL.n_inputs):
            up, down = U.copy(), U.copy()
            up[k, j] += h
            down[k, j] -= h
            J = (_states(MODEL, cost, problem, x0, up)
                 - _states(MODEL, cost, problem, x0, down)) / (2 * h)
            curvature[k, j] = r[j] + np.sum(J[1:N] ** 2 * q) + np.sum(J[N] ** 2 * qf)
    assert np.ptp(X[:, 3]) > 0  # the drag linearisation changes along the horizon
    # each input its own group: no sharing
    metric = _metric(MODEL, cost, problem, x0, U, np.arange(MODEL.n_inputs))
    ratio = curvature * SCALE ** 2 / (SCALE ** 2 / metric)
    np.testing.assert_allclose(ratio / ratio.mean(), 1.0, rtol=1e-6)
    # the early inputs move more of the horizon: their metric (step size) is smaller
    assert metric[-1, 0] > metric[0, 0]


def test_coupled_inputs_share_the_metric():
    rng = np.random.default_rng(4)
    problem, cost, x0, U = _quadratic_problem(MODEL, 30, rng)
    groups = input_groups(MODEL)
    assert list(groups) == [0, 0, 1, 2]
    metric = _metric(MODEL, cost, problem, x0, U, groups)
    np.testing.assert_array_equal(metric[:, 0], metric[:, 1])
    assert not np.allclose(metric[:, 2] / SCALE[2] ** 2, metric[:, 0] / SCALE[0] ** 2)
    assert metric[-1, 0] > 1.3 * metric[0, 0]  # more so along a longer horizon
    # one group for all: one scalar per step in the scaled inputs
    single = _metric(MODEL, cost, problem, x0, U, np.zeros(4, dtype=np.int64))
    scaled = single / SCALE ** 2
    np.testing.assert_allclose(scaled, scaled[:, :1] * np.ones((1, 4)), rtol=1e-15)
    # the geometric mean of the scaled curvature is 1
    assert np.exp(np.mean(np.log(SCALE ** 2 / metric))) == pytest.approx(1.0, rel=1e-12)


def test_models_declare_their_coupled_inputs():
    assert list(input_groups(FixedWingPlanningModel(dt=0.04))) == [0, 1, 2]

    class Undeclared(RotorcraftPlanningModel):
        input_groups = None

    assert list(input_groups(Undeclared(dt=0.04))) == [0, 0, 0, 0]  # the safe default


def test_preconditioned_solves_stop_honestly_and_no_worse_than_the_start():
    from test_status import encounter, stationarity

    rng = np.random.default_rng(5)
    for seed in range(6):
        problem, x0 = encounter(60, (rng.uniform(-2, 2), rng.uniform(-2, 2)))
        warm = rng.normal(scale=1.0, size=(60, 4))
        result = solve_trajectory(problem, x0, warm, default_settings(
            tolerance=1e-5, cost_tolerance=0.0, time_budget=0.0, max_iterations=3000,
            preconditioner="diagonal"))
        assert result.status == STATUS_CONVERGED, (seed, result.message)
        assert stationarity(problem, x0, result.u) <= 1e-5
        assert result.cost == pytest.approx(problem.cost_of(x0, result.u), rel=1e-12)
        assert result.cost <= problem.cost_of(x0, warm)


def test_bad_preconditioner_is_a_named_config_error():
    for bad in ("newton", 7, True, None):
        with pytest.raises(ConfigError) as error:
            default_settings(preconditioner=bad)
        assert error.value.field == "preconditioner"
    assert default_settings(preconditioner="diagonal").preconditioner == PRECONDITIONER_DIAGONAL
    assert default_settings().preconditioner == 0


def test_scenario_key_reaches_the_solver_and_is_checked():
    from evade.sim import builtin_scenario

    scenario = builtin_scenario("head-on")
    assert scenario.planner.preconditioner == "none"
    changed = scenario.with_changes(**{"planner.preconditioner": "diagonal"})
    assert changed.planner.preconditioner == "diagonal"
    # `--set planner.preconditioner=none` parses "none" to null: that is "none" too
    assert changed.with_changes(**{"planner.preconditioner": None}).planner.preconditioner \
        == "none"
    with pytest.raises(ConfigError) as error:
        scenario.with_changes(**{"planner.preconditioner": "exact"})
    assert "preconditioner" in str(error.value)
    with pytest.raises(ConfigError) as error:
        scenario.with_changes(**{"planner.preconditioner": "diagonal", "planner.solver": "ddp"})
    assert "preconditioner" in str(error.value) and "gradient solver only" in str(error.value)
    assert "\n" not in str(error.value)


def test_closed_loop_flies_with_the_preconditioner():
    from evade.sim import builtin_scenario, simulate

    scenario = builtin_scenario("head-on").with_changes(
        **{"planner.preconditioner": "diagonal", "duration_s": 12.0})
    run = simulate(scenario)
    plain = simulate(scenario.with_changes(**{"planner.preconditioner": "none"}))
    assert run.metrics.min_separation_m > 5.0
    # the metric changes the iterates, so the flights differ, but not by much
    assert not np.array_equal(run.iterations, plain.iterations)
    assert run.metrics.min_separation_m == pytest.approx(plain.metrics.min_separation_m,
                                                         rel=0.2)


def test_solver_object_uses_the_model_groups():
    solver = GradientSolver(MODEL, 20, default_settings(preconditioner="diagonal"))
    assert list(solver.work.input_group) == [0, 0, 1, 2]
    assert solver.work.metric.shape == (20, 4)


def test_a_stationary_start_skips_the_metric():
    """A warm start that already passes the stationarity test (most NORMAL periods of a
    closed loop) returns at once, without computing the metric."""
    from test_status import encounter

    problem, x0 = encounter(40)
    settings = default_settings(tolerance=1e-6, cost_tolerance=0.0, time_budget=0.0,
                                max_iterations=5000, preconditioner="diagonal")
    solver = GradientSolver(MODEL, 40, settings)
    first = solver.solve(problem, x0, problem.u_ref)
    assert first.status == STATUS_CONVERGED and first.iterations > 0
    solver.work.metric[:] = -1.0  # a marker: left alone unless the metric is computed
    again = solver.solve(problem, x0, first.u)
    assert again.status == STATUS_CONVERGED and again.iterations == 0
    assert np.all(solver.work.metric == -1.0)
    solver.solve(problem, x0, problem.u_ref)  # not stationary: the metric is computed
    assert np.all(solver.work.metric > 0.0)
