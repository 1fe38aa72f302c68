"""Honest stop statuses of both solvers, and the checks of the Python front doors.

* non-finite ``x0``, warm start, predictions or cost give ``nonfinite`` through the
  compiled kernels, with finite admissible inputs returned;
* "converged" only when the scaled projected gradient of the *returned* inputs is at or
  below the tolerance (a property test over random states and warm starts);
* the predicted-decrease stop has its own status and never ends a solve before its
  first iteration, whatever step the previous solve left behind;
* a deadline returns the best iterate with ``time_budget``;
* wrong arguments raise ConfigError naming them before any compiled code runs.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies

from evade.cost import build_cost
from evade.course import make_course, reference_along, straight_route
from evade.errors import ConfigError
from evade.optim import (
    STATUS_CONVERGED,
    STATUS_MESSAGES,
    STATUS_NAMES,
    STATUS_NONFINITE,
    STATUS_SMALL_DECREASE,
    STATUS_TABLE,
    STATUS_TIME_BUDGET,
    DDPSolver,
    GradientSolver,
    OptimalControlProblem,
    PlanResult,
    default_settings,
    input_scale,
    make_ddp_workspace,
    solve_ddp,
    solve_projected_gradient,
    solve_trajectory,
)
from evade.optim.kernels import make_workspace, projected_gradient_norm
from evade.supervisor import EVASION_WEIGHTS
from evade.vehicles.planning import RotorcraftPlanningModel

MODEL = RotorcraftPlanningModel(dt=0.04)
SCALE = input_scale(MODEL)
N = 60
SOLVERS = ("gradient", "ddp")
KERNELS = {"gradient": (solve_projected_gradient, make_workspace),
           "ddp": (solve_ddp, make_ddp_workspace)}


def encounter(horizon=N, offset=(0.0, 0.0), bogey=((30.0, 1.5, 10.3), (-10.0, 0.0, 0.0))):
    start = np.array([0.0, 0.0, 10.0])
    x0, _ = MODEL.trim(start + [*offset, 0.0], [3.0, 0.0, 0.0])
    course = make_course(MODEL, straight_route(start, 0.0, 2000.0), 3.0)
    x_ref, u_ref = reference_along(course, MODEL, x0[:3], MODEL.dt, horizon)
    t = MODEL.dt * np.arange(horizon + 1)
    obstacles = (np.asarray(bogey[0]) + np.outer(t, bogey[1]))[None]
    problem = OptimalControlProblem.build(MODEL, build_cost(MODEL, EVASION_WEIGHTS), x_ref,
                                          u_ref, obstacles)
    return problem, x0


def admissible(U):
    U = np.atleast_2d(U)
    return bool(np.all(np.isfinite(U)) and np.all(
        np.hypot(U[:, 0], U[:, 1]) <= MODEL.params.max_accel * (1 + 1e-12))
        and np.all(U[:, 2:] >= MODEL.u_min[2:] - 1e-12)
        and np.all(U[:, 2:] <= MODEL.u_max[2:] + 1e-12))


def stationarity(problem, x0, U):
    G = problem.gradient_of(x0, U)
    return projected_gradient_norm(MODEL.params, np.ascontiguousarray(U), G, SCALE,
                                   np.empty(4))


def run_kernel(solver, problem, x0, U, obstacles=None, **changes):
    """Call the compiled solver directly, as the closed loop does (no front-door checks)."""
    kernel, make = KERNELS[solver]
    work = make(MODEL.n_states, MODEL.n_inputs, problem.horizon, SCALE)
    U = np.array(U, dtype=float)
    obstacles = problem.obstacles if obstacles is None else obstacles
    result = kernel(MODEL.params, problem.cost, default_settings(**changes), np.asarray(
        x0, dtype=float), problem.x_ref, problem.u_ref, obstacles, problem.valid, U, work)
    return result, U, work


def test_one_table_of_statuses():
    codes = [code for code, _, _ in STATUS_TABLE]
    assert codes == sorted(set(codes)) == list(range(6))
    assert STATUS_NAMES[STATUS_NONFINITE] == "nonfinite"
    assert STATUS_NAMES[STATUS_CONVERGED] == "converged"
    assert set(STATUS_MESSAGES) == set(STATUS_NAMES) == set(codes)
    for code in codes:
        assert PlanResult.__doc__.count(f"{code} ``{STATUS_NAMES[code]}``") == 1


# --- non-finite input -----------------------------------------------------------


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nonfinite_initial_state(solver, bad):
    problem, x0 = encounter()
    x0 = x0.copy()
    x0[4] = bad
    warm = problem.u_ref.copy()
    (value, iterations, status, pg_norm, _), U, work = run_kernel(solver, problem, x0, warm)
    assert status == STATUS_NONFINITE and iterations == 0
    assert np.isnan(value) and pg_norm == np.inf
    np.testing.assert_array_equal(U, warm)  # the (finite, admissible) warm start
    assert np.all(np.isnan(work.X))  # no states pretend to be a plan


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nonfinite_warm_start(solver, bad):
    problem, x0 = encounter()
    warm = problem.u_ref.copy()
    warm[5, 1] = bad
    warm[17, 3] = bad
    warm[30, 0] = 40.0  # finite but out of bounds: projected
    (value, iterations, status, pg_norm, _), U, _ = run_kernel(solver, problem, x0, warm)
    assert status == STATUS_NONFINITE and iterations == 0
    assert admissible(U)
    expected = np.where(np.isfinite(warm), warm, problem.u_ref)
    expected = np.array([MODEL.project(u) for u in expected])
    np.testing.assert_array_equal(U, expected)  # bad entries replaced by the reference
    assert value == pytest.approx(problem.cost_of(x0, U), rel=1e-14)


@pytest.mark.parametrize("solver", SOLVERS)
def test_nonfinite_prediction_through_the_kernel(solver):
    problem, x0 = encounter()
    obstacles = problem.obstacles.copy()
    obstacles[0, 40, 1] = np.nan  # a corrupted prediction of a tracked bogey
    warm = problem.u_ref.copy()
    (value, iterations, status, _, _), U, _ = run_kernel(solver, problem, x0, warm, obstacles)
    assert status == STATUS_NONFINITE and status != STATUS_CONVERGED
    assert np.isnan(value) and iterations == 0
    assert admissible(U)


@pytest.mark.parametrize("solver", SOLVERS)
def test_an_untracked_bogey_may_hold_anything(solver):
    problem, x0 = encounter()
    obstacles = np.concatenate([problem.obstacles, np.full((1, N + 1, 3), np.nan)])
    valid = np.array([True, False])
    kernel, make = KERNELS[solver]
    work = make(9, 4, N, SCALE)
    U = problem.u_ref.copy()
    _, _, status, _, _ = kernel(MODEL.params, problem.cost, default_settings(time_budget=0.0),
                                x0, problem.x_ref, problem.u_ref, obstacles, valid, U, work)
    assert status != STATUS_NONFINITE


# --- stationarity is what "converged" means ----------------------------------------


@pytest.mark.parametrize("solver", SOLVERS)
def test_the_carried_step_cannot_end_a_solve_unchecked(solver):
    """The last solve's step (gradient method) is tiny: the decrease it predicts is far
    below cost_tolerance, which used to stop the solve at 0 iterations as "converged"."""
    problem, x0 = encounter()
    kept = (GradientSolver if solver == "gradient" else DDPSolver)(MODEL, N, default_settings(
        tolerance=1e-3, cost_tolerance=0.1, time_budget=0.0, max_iterations=60))
    if solver == "gradient":
        kept.work.step[0] = 1e-8
        G = problem.gradient_of(x0, problem.u_ref)
        predicted = 1e-8 * np.sum((SCALE * G) ** 2)  # |g^T d| of the carried step
        assert predicted < 0.1 * problem.cost_of(x0, problem.u_ref)
    result = kept.solve(problem, x0, problem.u_ref)
    assert result.iterations >= 1
    assert stationarity(problem, x0, problem.u_ref) > 1e-3  # the start was not stationary
    if result.status == STATUS_CONVERGED:
        assert result.projected_gradient_norm <= 1e-3
    assert result.projected_gradient_norm == pytest.approx(stationarity(problem, x0, result.u),
                                                           rel=1e-9, abs=1e-15)


def test_predicted_decrease_stop_has_its_own_status():
    problem, x0 = encounter()
    for solver in SOLVERS:
        result = solve_trajectory(problem, x0, problem.u_ref, default_settings(
            tolerance=1e-12, cost_tolerance=1e-2, time_budget=0.0, max_iterations=500), solver)
        assert result.status == STATUS_SMALL_DECREASE, solver
        assert result.status_name == "small_decrease" and not result.success
        assert result.iterations >= 1
        assert result.projected_gradient_norm > 1e-12


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(solver=strategies.sampled_from(SOLVERS),
       seed=strategies.integers(0, 2**31 - 1),
       offset=strategies.tuples(strategies.floats(-3.0, 3.0), strategies.floats(-3.0, 3.0)),
       tolerance=strategies.sampled_from([1e-2, 1e-3, 1e-5]),
       cost_tolerance=strategies.sampled_from([0.0, 1e-5, 1e-3]),
       max_iterations=strategies.integers(0, 80))
def test_converged_means_stationary(solver, seed, offset, tolerance, cost_tolerance,
                                    max_iterations):
    rng = np.random.default_rng(seed)
    problem, x0 = encounter(40, offset, ((rng.uniform(15, 35), rng.uniform(-3, 3), 10.0),
                                         (-10.0, rng.uniform(-1, 1), 0.0)))
    warm = rng.normal(scale=2.0, size=(40, 4)) * np.array([3.0, 3.0, 1.0, 0.5])
    result = solve_trajectory(problem, x0, warm, default_settings(
        tolerance=tolerance, cost_tolerance=cost_tolerance, time_budget=0.0,
        max_iterations=max_iterations), solver)
    measured = stationarity(problem, x0, result.u)
    assert result.status in STATUS_NAMES
    assert admissible(result.u)
    assert result.projected_gradient_norm == pytest.approx(measured, rel=1e-9, abs=1e-14)
    if result.status == STATUS_CONVERGED:
        assert measured <= tolerance
    assert result.cost == pytest.approx(problem.cost_of(x0, result.u), rel=1e-12)
    assert result.cost <= problem.cost_of(x0, warm) * (1 + 1e-12)
    assert result.iterations <= max_iterations


# --- deadline ---------------------------------------------------------------------


@pytest.mark.parametrize("solver", SOLVERS)
def test_deadline_returns_the_best_iterate(solver):
    problem, x0 = encounter(200)
    warm = np.zeros((200, 4))
    solve_trajectory(problem, x0, warm, default_settings(max_iterations=2), solver)  # compile
    result = solve_trajectory(problem, x0, warm, default_settings(
        max_iterations=1_000_000, tolerance=1e-15, cost_tolerance=0.0, time_budget=3e-4),
        solver)
    assert result.status == STATUS_TIME_BUDGET and result.status_name == "time_budget"
    assert result.message == STATUS_MESSAGES[STATUS_TIME_BUDGET]
    assert result.solve_time >= 3e-4
    assert admissible(result.u)
    assert result.cost <= problem.cost_of(x0, warm)
    assert result.cost == pytest.approx(problem.cost_of(x0, result.u), rel=1e-12)
    assert result.projected_gradient_norm == pytest.approx(
        stationarity(problem, x0, result.u), rel=1e-9, abs=1e-14)


# --- the front doors -------------------------------------------------------------


def test_front_doors_reject_bad_arguments_with_a_named_config_error():
    problem, x0 = encounter()
    good = problem.u_ref

    def field_of(call):
        with pytest.raises(ConfigError) as error:
            call()
        return error.value.field

    assert field_of(lambda: problem.rollout(x0, good[:-1])) == "U"
    assert field_of(lambda: problem.rollout(x0, good.T)) == "U"
    assert field_of(lambda: problem.rollout(x0, np.full((N, 4), np.nan))) == "U"
    assert field_of(lambda: problem.rollout(x0, "inputs")) == "U"
    assert field_of(lambda: problem.rollout(x0, good.astype(complex))) == "U"
    assert field_of(lambda: problem.rollout(x0[:-1], good)) == "x0"
    assert field_of(lambda: problem.rollout([float("nan")] * 9, good)) == "x0"
    assert field_of(lambda: problem.cost_of(x0, [[1.0, 2.0], [3.0]])) == "U"
    assert field_of(lambda: problem.cost_of(x0, good[:10])) == "U"
    assert field_of(lambda: problem.gradient_of(x0, good.astype(object))) == "U"
    assert field_of(lambda: problem.gradient_of(None, good)) == "x0"
    assert field_of(lambda: solve_trajectory(problem, x0, solver="newton")) == "solver"
    assert field_of(lambda: solve_trajectory("problem", x0)) == "problem"
    assert field_of(lambda: solve_trajectory(problem, x0, good[:5])) == "u0"
    assert field_of(lambda: solve_trajectory(problem, x0, np.full((N, 4), np.inf))) == "u0"
    assert field_of(lambda: solve_trajectory(problem, x0, settings={"tolerance": 1})) == \
        "settings"
    assert field_of(lambda: default_settings(max_iterations=2.5)) == "max_iterations"
    assert field_of(lambda: default_settings(tolerance="small")) == "tolerance"
    assert field_of(lambda: default_settings(time_budget=float("nan"))) == "time_budget"
    assert field_of(lambda: GradientSolver(MODEL, 2.5)) == "horizon"
    assert field_of(lambda: DDPSolver("rotorcraft", 10)) == "model"
    assert field_of(lambda: GradientSolver(MODEL, 30).solve(problem, x0)) == "horizon"
    bad_settings = default_settings()._replace(max_iterations="many")
    assert field_of(lambda: solve_trajectory(problem, x0, settings=bad_settings)) == \
        "max_iterations"


def test_build_checks_types_shapes_and_values():
    problem, x0 = encounter()
    cost, x_ref, u_ref, obstacles = problem.cost, problem.x_ref, problem.u_ref, \
        problem.obstacles

    def field_of(**changes):
        arguments = dict(model=MODEL, cost=cost, x_ref=x_ref, u_ref=u_ref,
                         obstacles=obstacles, valid=None)
        arguments.update(changes)
        with pytest.raises(ConfigError) as error:
            OptimalControlProblem.build(**arguments)
        return error.value.field

    assert field_of(model="rotorcraft") == "model"
    assert field_of(cost=EVASION_WEIGHTS) == "cost"
    assert field_of(cost=cost._replace(state_weight=cost.state_weight[:4])) == "cost"
    assert field_of(cost=cost._replace(speed_limit="fast")) == "cost"
    assert field_of(cost=cost._replace(position_index=(0, 1, 20))) == "cost"
    assert field_of(x_ref=x_ref[:, :5]) == "x_ref"
    assert field_of(x_ref=x_ref[:1]) == "x_ref"
    assert field_of(x_ref=np.where(x_ref > 5, np.inf, x_ref)) == "x_ref"
    assert field_of(u_ref=u_ref[:-1]) == "u_ref"
    assert field_of(u_ref=u_ref.astype(str)) == "u_ref"
    assert field_of(obstacles=obstacles[:, :-1]) == "obstacles"
    assert field_of(obstacles=np.full_like(obstacles, np.nan)) == "obstacles"
    assert field_of(valid=[True, False]) == "valid"
    assert field_of(valid=np.array([0.5])) == "valid"
    # an untracked bogey's predictions may be anything: they are masked
    masked = OptimalControlProblem.build(MODEL, cost, x_ref, u_ref,
                                         np.full_like(obstacles, np.nan), [False])
    assert np.all(masked.obstacles == 0.0)
    # integer and boolean arrays are real numbers
    assert OptimalControlProblem.build(MODEL, cost, x_ref.round().astype(int)).horizon == N


def test_a_problem_made_without_build_is_checked_too():
    problem, x0 = encounter()
    forged = OptimalControlProblem(MODEL, problem.cost, problem.x_ref, problem.u_ref[:10],
                                   problem.obstacles, problem.valid)
    with pytest.raises(ConfigError):
        solve_trajectory(forged, x0)
    other = RotorcraftPlanningModel(dt=0.05)
    with pytest.raises(ConfigError) as error:
        GradientSolver(other, N).solve(problem, x0)
    assert error.value.field == "problem"
    # the kernels loop over the cost's sizes (compile-time constants, evade.cost.state_count):
    # a cost of other sizes must not reach them
    short = problem.cost._replace(state_weight=problem.cost.state_weight[:4],
                                  terminal_weight=problem.cost.terminal_weight[:4])
    forged = OptimalControlProblem(MODEL, short, problem.x_ref, problem.u_ref,
                                   problem.obstacles, problem.valid)
    for solver in (GradientSolver(MODEL, N), DDPSolver(MODEL, N)):
        with pytest.raises(ConfigError) as error:
            solver.solve(forged, x0)
        assert error.value.field == "cost"
