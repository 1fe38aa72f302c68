"""Finite-difference checks of the costate gradient, the cost kernels and the planning
model, the projection of eq. (6), and the behaviour of :class:`GradientSolver`.

Every derivative is compared with central differences of the compiled function
it differentiates (``problem.cost_of``, ``evaluate_stage``, ``model.step``), at
points strictly inside the input bounds (so the projection inside ``cost_of`` is
inactive) and away from the kinks of the penalties.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from evade.cost import CostWeights, build_cost, evaluate_stage, evaluate_terminal
from evade.course import straight_route
from evade.optim.kernels import STATUS_MESSAGES, SolverSettings
from evade.optim.solver import (
    GradientSolver,
    OptimalControlProblem,
    default_settings,
    solve_trajectory,
)
from evade.supervisor import EVASION_WEIGHTS, NORMAL_WEIGHTS
from evade.vehicles.planning import RotorcraftPlanningModel

MODEL = RotorcraftPlanningModel(dt=0.04)
N_STATES, N_INPUTS = MODEL.n_states, MODEL.n_inputs
PI, VI, HI = MODEL.position_index, MODEL.velocity_index, MODEL.heading_index
A_MAX = MODEL.params.max_accel

# Weights with every admissible-state penalty of S(x) active along the test
# trajectories: speed above 2.5 m/s, climb above 0.2 m/s, descent below -0.1 m/s
# and the altitude floor at 10.5 m, with the host starting at 10 m.
PENALISED = EVASION_WEIGHTS.replace(speed_limit=2.5, climb_limit=0.2, descent_limit=0.1,
                                    altitude_floor=10.5)


def settings(**changes) -> SolverSettings:
    """``default_settings`` that also work before/after the ``cost_tolerance`` field exists."""
    if "cost_tolerance" not in SolverSettings._fields:
        changes.pop("cost_tolerance", None)
    return default_settings(**changes)


def random_inputs(rng, horizon, fraction=0.8):
    """Inputs (N, m) strictly inside the admissible set (disk radius < fraction a_max)."""
    radius = fraction * A_MAX * np.sqrt(rng.uniform(0.0, 1.0, horizon))
    angle = rng.uniform(-np.pi, np.pi, horizon)
    low, high = MODEL.u_min, MODEL.u_max
    return np.column_stack([
        radius * np.cos(angle), radius * np.sin(angle),
        rng.uniform(fraction * low[2], fraction * high[2], horizon),
        rng.uniform(0.3 * low[3], 0.3 * high[3], horizon),  # keep heading errors < pi
    ])


def make_problem(weights: CostWeights, bogeys=(), horizon=40, heading=0.3, speed=3.0):
    """A problem along a straight course from (0, 0, 10) with constant-velocity bogeys.

    ``bogeys``: ``(position (3,), velocity (3,))`` pairs, positions at step 0.
    Returns ``(problem, x0)``; the host starts in trim at cruise on the course.
    """
    start = np.array([0.0, 0.0, 10.0])
    direction = np.array([np.cos(heading), np.sin(heading), 0.0])
    x_ref, u_ref = course_along(straight_route(start, heading, 600.0), start, horizon)
    times = MODEL.dt * np.arange(horizon + 1)
    obstacles = np.array([np.asarray(p, float) + np.outer(times, np.asarray(v, float))
                          for p, v in bogeys]).reshape(len(bogeys), horizon + 1, 3)
    problem = OptimalControlProblem.build(MODEL, build_cost(MODEL, weights), x_ref, u_ref,
                                          obstacles)
    x0, _ = MODEL.trim(start, speed * direction)
    return problem, x0


def course_along(route, position, horizon, cruise_speed=3.0):
    """``(x_ref, u_ref)`` of the course ahead of ``position`` (the MPC's reference)."""
    try:
        from evade.course import make_course, reference_along
    except ImportError:  # the earlier interface of evade.course
        from evade.course import course_reference

        x_ref = np.zeros((horizon + 1, N_STATES))
        u_ref = np.zeros((horizon, N_INPUTS))
        course_reference(np.asarray(route, float), cruise_speed, np.asarray(position, float),
                         MODEL.dt, PI, VI, HI, x_ref, u_ref)
        return x_ref, u_ref
    course = make_course(MODEL, route, cruise_speed)
    return reference_along(course, MODEL, np.asarray(position, float), MODEL.dt, horizon)


def fd_gradient(function, point, h):
    """Central differences of the scalar ``function`` at ``point`` (any shape)."""
    point = np.asarray(point, dtype=float)
    gradient = np.zeros_like(point)
    flat = gradient.reshape(-1)
    for i in range(point.size):
        plus = point.copy().reshape(-1)
        minus = point.copy().reshape(-1)
        plus[i] += h
        minus[i] -= h
        flat[i] = (function(plus.reshape(point.shape))
                   - function(minus.reshape(point.shape))) / (2.0 * h)
    return gradient


def assert_gradient_close(analytic, numeric, rtol=1e-5, value=0.0, h=1.0):
    """Entry-wise agreement relative to the gradient's own scale.

    ``value`` and ``h`` add the rounding error of a central difference of a
    function of magnitude ``|value|`` with step ``h`` (about eps |value| / h).
    """
    scale = max(float(np.max(np.abs(numeric))), 1e-8)
    rounding = 10.0 * np.finfo(float).eps * abs(value) / h
    np.testing.assert_allclose(analytic, numeric, rtol=rtol, atol=rtol * scale + rounding)


def min_boundary_gap(problem, x0, U):
    """Smallest |distance - sigma_min| [m] along the rollout, over valid bogeys."""
    X = problem.rollout(x0, U)
    gaps = [np.abs(np.linalg.norm(X[:, list(PI)] - problem.obstacles[l], axis=1)
                   - problem.cost.proximity_radius)
            for l in range(problem.obstacles.shape[0]) if problem.valid[l]]
    return float(np.min(gaps)) if gaps else np.inf


HEAD_ON = ((25.0, 8.0, 10.5), (-10.0, -3.0, 0.0))
CROSSING = ((8.0, -15.0, 9.0), (0.0, 8.0, 0.5))
ABOVE = ((5.0, 3.0, 14.0), (1.0, 0.0, -0.5))

GRADIENT_CASES = {
    "no bogeys, normal weights": (NORMAL_WEIGHTS, (), 40),
    "no bogeys, penalties active": (PENALISED, (), 40),
    "one bogey, always on": (PENALISED, (HEAD_ON,), 40),
    "three bogeys, always on": (PENALISED, (HEAD_ON, CROSSING, ABOVE), 40),
    "three bogeys, within sigma_min": (PENALISED.replace(proximity_radius=12.0),
                                       (HEAD_ON, CROSSING, ABOVE), 40),
    "one bogey, anisotropic G, N = 100": (
        PENALISED.replace(proximity_shape=(1.0, 2.0, 4.0), proximity_epsilon=0.5),
        (HEAD_ON,), 100),
}


@pytest.mark.parametrize("name", list(GRADIENT_CASES))
def test_costate_gradient_matches_finite_differences(name):
    weights, bogeys, horizon = GRADIENT_CASES[name]
    problem, x0 = make_problem(weights, bogeys, horizon)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    for _ in range(2):
        U = random_inputs(rng, horizon)
        if problem.cost.proximity_radius > 0:
            assert min_boundary_gap(problem, x0, U) > 1e-3, "too close to sigma_min"
        analytic = problem.gradient_of(x0, U)
        numeric = fd_gradient(lambda V: problem.cost_of(x0, V), U, 1e-6)
        assert np.all(np.isfinite(analytic))
        assert_gradient_close(analytic, numeric, value=problem.cost_of(x0, U), h=1e-6)


def test_penalties_and_proximity_are_active_in_the_gradient_cases():
    """The gradient checks above exercise every term, not just the tracking."""
    weights, bogeys, horizon = GRADIENT_CASES["three bogeys, within sigma_min"]
    problem, x0 = make_problem(weights, bogeys, horizon)
    U = random_inputs(np.random.default_rng(5), horizon)
    X = problem.rollout(x0, U)
    speed = np.hypot(X[:, VI[0]], X[:, VI[1]])
    assert np.any(speed > weights.speed_limit)
    assert np.any(X[:, VI[2]] > weights.climb_limit)
    assert np.any(X[:, VI[2]] < -weights.descent_limit)
    assert np.any(X[:, PI[2]] < weights.altitude_floor)
    distances = np.linalg.norm(X[None, :, list(PI)] - problem.obstacles, axis=2)
    assert np.any(distances < weights.proximity_radius)
    assert np.any(distances > weights.proximity_radius)
    # and each does change the cost
    plain = make_problem(weights.replace(proximity_gain=0.0, admissible_weight=0.0),
                         bogeys, horizon)[0]
    assert problem.cost_of(x0, U) > plain.cost_of(x0, U) + 1.0


def random_state(rng, speed):
    direction = rng.uniform(-np.pi, np.pi)
    return np.array([
        *rng.uniform(-20.0, 20.0, 2), rng.uniform(5.0, 15.0),
        speed * np.cos(direction), speed * np.sin(direction), rng.uniform(-2.0, 2.0),
        *rng.uniform(-3.0, 3.0, 2), rng.uniform(-3.0, 3.0),
    ])


STAGE_CASES = {
    "normal": NORMAL_WEIGHTS,
    "evasion, always on": EVASION_WEIGHTS,
    "penalised, always on": PENALISED,
    "penalised, within sigma_min": PENALISED.replace(proximity_radius=15.0),
    "anisotropic G": EVASION_WEIGHTS.replace(proximity_shape=(0.5, 1.0, 3.0),
                                             proximity_epsilon=2.0),
}


@pytest.mark.parametrize("name", list(STAGE_CASES))
@pytest.mark.parametrize("speed", [0.5, 3.0, 14.0])
def test_stage_and_terminal_gradients_match_finite_differences(name, speed):
    cost = build_cost(MODEL, STAGE_CASES[name])
    rng = np.random.default_rng(int(speed * 10) + len(name))
    horizon = 5
    valid = np.array([True, True, False])
    for _ in range(5):
        x = random_state(rng, speed)
        u = random_inputs(rng, 1)[0]
        x_ref = random_state(rng, 3.0)
        x_ref[HI] = x[HI] + rng.uniform(-1.0, 1.0)
        u_ref = rng.normal(size=N_INPUTS)
        # three bogeys around the host, one invalid (NaN, must be skipped)
        obstacles = x[list(PI)] + rng.uniform(-12.0, 12.0, (3, horizon + 1, 3))
        obstacles[2] = np.nan
        k = int(rng.integers(0, horizon))
        if cost.proximity_radius > 0:
            gaps = np.abs(np.linalg.norm(x[list(PI)] - obstacles[:2, k], axis=1)
                          - cost.proximity_radius)
            if np.min(gaps) < 1e-3:
                continue

        def stage_x(z, u=u, x_ref=x_ref, u_ref=u_ref, obstacles=obstacles, k=k):
            return evaluate_stage(cost, z, u, x_ref, u_ref, obstacles, valid, k)[0]

        def stage_u(v, x=x, x_ref=x_ref, u_ref=u_ref, obstacles=obstacles, k=k):
            return evaluate_stage(cost, x, v, x_ref, u_ref, obstacles, valid, k)[0]

        def terminal(z, x_ref=x_ref, obstacles=obstacles):
            return evaluate_terminal(cost, z, x_ref, obstacles, valid, horizon)[0]

        value, lx, lu = evaluate_stage(cost, x, u, x_ref, u_ref, obstacles, valid, k)
        assert np.isfinite(value)
        assert_gradient_close(lx, fd_gradient(stage_x, x, 1e-6), value=value, h=1e-6)
        # L is quadratic in u: central differences are exact for any step
        assert_gradient_close(lu, fd_gradient(stage_u, u, 1e-2), value=value, h=1e-2)
        f_value, fx = evaluate_terminal(cost, x, x_ref, obstacles, valid, horizon)
        assert np.isfinite(f_value)
        assert_gradient_close(fx, fd_gradient(terminal, x, 1e-6), value=f_value, h=1e-6)


def test_heading_error_is_wrapped_in_cost_and_gradient():
    cost = build_cost(MODEL, NORMAL_WEIGHTS.replace(input=(0.0, 0.0, 0.0, 0.0)))
    x = np.zeros(N_STATES)
    x_ref = np.zeros(N_STATES)
    x[HI] = -np.pi + 0.05
    x_ref[HI] = np.pi - 0.05  # raw difference -2 pi + 0.1, wrapped +0.1
    obstacles = np.zeros((0, 2, 3))
    valid = np.zeros(0, dtype=bool)
    value, lx, _ = evaluate_stage(cost, x, np.zeros(N_INPUTS), x_ref, np.zeros(N_INPUTS),
                                  obstacles, valid, 0)
    w = NORMAL_WEIGHTS.heading
    admissible = evaluate_stage(cost, np.zeros(N_STATES), np.zeros(N_INPUTS),
                                np.zeros(N_STATES), np.zeros(N_INPUTS), obstacles, valid, 0)[0]
    assert value - admissible == pytest.approx(0.5 * w * 0.1**2, rel=1e-9)
    assert lx[HI] == pytest.approx(w * 0.1, rel=1e-9)
    numeric = fd_gradient(lambda z: evaluate_stage(cost, z, np.zeros(N_INPUTS), x_ref,
                                                   np.zeros(N_INPUTS), obstacles, valid, 0)[0],
                          x, 1e-6)
    assert_gradient_close(lx, numeric)


@pytest.mark.parametrize("speed", [0.0, 1e-3, 0.3, 3.0, 15.0, 40.0])
def test_planning_jacobians_match_finite_differences(speed):
    rng = np.random.default_rng(int(speed * 1000) + 1)
    for _ in range(5):
        x = random_state(rng, speed)
        u = random_inputs(rng, 1)[0]
        A, B = MODEL.jacobians(x, u)
        h = 1e-7
        A_fd = np.column_stack([(MODEL.step(x + h * e, u) - MODEL.step(x - h * e, u)) / (2 * h)
                                for e in np.eye(N_STATES)])
        B_fd = np.column_stack([(MODEL.step(x, u + h * e) - MODEL.step(x, u - h * e)) / (2 * h)
                                for e in np.eye(N_INPUTS)])
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-8)


def test_planning_step_is_the_documented_model():
    p = MODEL.params
    x = np.array([1.0, 2.0, 10.0, 3.0, -4.0, 0.5, 0.2, -0.1, 0.3])
    u = np.array([1.0, -2.0, 1.5, 0.4])
    out = MODEL.step(x, u)
    speed = 5.0
    expected = np.array([
        1.0 + p.dt * 3.0, 2.0 - p.dt * 4.0, 10.0 + p.dt * 0.5,
        3.0 + p.dt * (0.2 - p.drag * speed * 3.0), -4.0 + p.dt * (-0.1 + p.drag * speed * 4.0),
        0.5 + p.alpha_climb * (1.5 - 0.5), 0.2 + p.alpha_accel * (1.0 - 0.2),
        -0.1 + p.alpha_accel * (-2.0 + 0.1), 0.3 + p.dt * 0.4,
    ])
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=1e-14)


def in_bounds(u, slack=1e-12):
    u = np.atleast_2d(u)
    low, high = MODEL.u_min, MODEL.u_max
    return bool(np.all(np.hypot(u[:, 0], u[:, 1]) <= A_MAX * (1 + slack))
                and np.all(u[:, 2:] >= low[2:] - slack) and np.all(u[:, 2:] <= high[2:] + slack))


def test_projection_properties():
    rng = np.random.default_rng(11)
    low, high = MODEL.u_min, MODEL.u_max
    for _ in range(500):
        u = rng.normal(scale=3.0, size=N_INPUTS) * np.array([A_MAX, A_MAX, 3.0, 1.5])
        p = MODEL.project(u)
        assert in_bounds(p)
        assert np.all(p >= low - 1e-12) and np.all(p <= high + 1e-12)
        np.testing.assert_allclose(MODEL.project(p), p, rtol=0, atol=1e-14)  # idempotent
        norm = np.hypot(u[0], u[1])
        if norm > A_MAX:
            # radial projection onto the disk: same direction, radius a_max
            assert np.hypot(p[0], p[1]) == pytest.approx(A_MAX, rel=1e-12)
            np.testing.assert_allclose(p[:2], u[:2] * A_MAX / norm, rtol=1e-12)
        else:
            np.testing.assert_array_equal(p[:2], u[:2])
        np.testing.assert_array_equal(p[2:], np.clip(u[2:], low[2:], high[2:]))
    inside = random_inputs(rng, 50)
    for u in inside:
        np.testing.assert_array_equal(MODEL.project(u), u)
    # a point in the box corners but outside the disk is pulled onto the disk
    corner = MODEL.project(np.array([A_MAX, A_MAX, 0.0, 0.0]))
    assert np.hypot(corner[0], corner[1]) == pytest.approx(A_MAX, rel=1e-12)


def test_cost_of_saturates_inputs_like_the_projection():
    problem, x0 = make_problem(EVASION_WEIGHTS, (HEAD_ON,), 30)
    U = np.random.default_rng(2).normal(scale=10.0, size=(30, N_INPUTS))
    projected = np.array([MODEL.project(u) for u in U])
    assert problem.cost_of(x0, U) == problem.cost_of(x0, projected)


# --- GradientSolver behaviour -------------------------------------------------

SOLVER_CASES = {
    "normal, no bogey": (NORMAL_WEIGHTS, (), 100),
    "evasion, head-on": (EVASION_WEIGHTS, (((35.0, 2.0, 10.0), (-10.0, 0.0, 0.0)),), 100),
    "penalised, three bogeys": (PENALISED, (HEAD_ON, CROSSING, ABOVE), 60),
}


@pytest.mark.parametrize("name", list(SOLVER_CASES))
@pytest.mark.parametrize("max_iterations", [0, 1, 5, 60, 400])
def test_solver_stays_in_bounds_and_never_increases_the_cost(name, max_iterations):
    weights, bogeys, horizon = SOLVER_CASES[name]
    problem, x0 = make_problem(weights, bogeys, horizon)
    rng = np.random.default_rng(max_iterations)
    starts = [np.zeros((horizon, N_INPUTS)), random_inputs(rng, horizon),
              rng.normal(scale=8.0, size=(horizon, N_INPUTS))]  # the last far out of bounds
    for u0 in starts:
        initial = problem.cost_of(x0, u0)
        result = solve_trajectory(problem, x0, u0, settings(
            max_iterations=max_iterations, tolerance=1e-9, time_budget=0.0))
        assert in_bounds(result.u)
        assert result.cost <= initial + 1e-12 * abs(initial)
        # the reported cost and states belong to the reported inputs
        assert result.cost == pytest.approx(problem.cost_of(x0, result.u), rel=1e-12)
        np.testing.assert_allclose(result.x, problem.rollout(x0, result.u), rtol=1e-12,
                                   atol=1e-12)
        assert result.iterations <= max_iterations
        if max_iterations == 0:
            assert result.iterations == 0
            assert result.cost == pytest.approx(initial, rel=1e-15)


def test_solver_decreases_the_cost_substantially():
    problem, x0 = make_problem(*SOLVER_CASES["evasion, head-on"])
    u0 = np.zeros((100, N_INPUTS))
    result = solve_trajectory(problem, x0, u0, settings(max_iterations=500, tolerance=1e-6,
                                                        time_budget=0.0))
    assert result.cost < 0.9 * problem.cost_of(x0, u0)


def test_status_and_iteration_fields():
    problem, x0 = make_problem(*SOLVER_CASES["evasion, head-on"])
    u0 = np.zeros((100, N_INPUTS))
    converged = solve_trajectory(problem, x0, u0, settings(
        max_iterations=5000, tolerance=1e-4, cost_tolerance=0.0, time_budget=0.0))
    assert converged.status == 0 and converged.success
    assert converged.message == STATUS_MESSAGES[0]
    assert 0 < converged.iterations < 5000
    assert 0.0 <= converged.projected_gradient_norm <= 1e-4
    assert converged.solve_time > 0.0

    limited = solve_trajectory(problem, x0, u0, settings(
        max_iterations=3, tolerance=1e-12, cost_tolerance=0.0, time_budget=0.0))
    assert limited.status == 1 and not limited.success
    assert limited.message == STATUS_MESSAGES[1]
    assert limited.iterations == 3
    assert limited.projected_gradient_norm > 1e-12
    assert limited.cost > converged.cost

    for result in (converged, limited):
        assert result.u.shape == (100, N_INPUTS)
        assert result.x.shape == (101, N_STATES)
        assert isinstance(result.iterations, int) and isinstance(result.status, int)
        assert result.status in STATUS_MESSAGES


def test_time_budget_stops_the_solver():
    problem, x0 = make_problem(*SOLVER_CASES["penalised, three bogeys"])
    u0 = np.zeros((60, N_INPUTS))
    solve_trajectory(problem, x0, u0, settings(max_iterations=2))  # compile outside the clock
    budget = 2e-4
    result = solve_trajectory(problem, x0, u0, settings(
        max_iterations=1_000_000, tolerance=1e-15, cost_tolerance=0.0, time_budget=budget))
    assert result.status == 2
    assert result.message == STATUS_MESSAGES[2]
    assert result.iterations < 1_000_000
    assert budget <= result.solve_time < budget + 0.05
    assert in_bounds(result.u)
    assert result.cost <= problem.cost_of(x0, u0)


def test_warm_start_shift_and_kept_inputs():
    problem, x0 = make_problem(*SOLVER_CASES["evasion, head-on"])
    solver = GradientSolver(MODEL, 100, settings(max_iterations=200, tolerance=1e-6,
                                                 time_budget=0.0))
    first = solver.solve(problem, x0, np.zeros((100, N_INPUTS)))
    np.testing.assert_array_equal(solver.u, first.u)
    solver.shift()
    np.testing.assert_array_equal(solver.u[:-1], first.u[1:])
    np.testing.assert_array_equal(solver.u[-1], first.u[-1])

    # without u0 the next solve starts from the kept (shifted) inputs
    shifted = solver.u.copy()
    x1 = first.x[1]
    probe = GradientSolver(MODEL, 100, settings(max_iterations=0, tolerance=1e-12,
                                                time_budget=0.0))
    probe.u[:] = shifted
    zero_iteration = probe.solve(problem, x1)
    assert zero_iteration.cost == pytest.approx(problem.cost_of(x1, shifted), rel=1e-14)

    # the shifted warm start is a better start than zeros one period later
    warm = solver.solve(problem, x1)
    cold = GradientSolver(MODEL, 100, solver.settings).solve(problem, x1,
                                                             np.zeros((100, N_INPUTS)))
    assert problem.cost_of(x1, shifted) < problem.cost_of(x1, np.zeros((100, N_INPUTS)))
    assert warm.iterations <= cold.iterations
    assert warm.cost <= cold.cost * (1 + 1e-3)


def test_solver_rejects_a_problem_of_another_horizon():
    problem, x0 = make_problem(NORMAL_WEIGHTS, (), 30)
    with pytest.raises(ValueError):
        GradientSolver(MODEL, 40).solve(problem, x0)
