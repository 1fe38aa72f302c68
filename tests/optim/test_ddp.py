"""The second-order solver (control-limited iLQR / DDP): its model kernels against finite
differences and their dense fallbacks, its optimum against the gradient method, a user's
model without the optional kernels against IPOPT, and the per-step input QP on the
acceleration disk.

The optimum against IPOPT on the eight encounter states of ``test_reference.py`` is in
``test_reference_solvers.py``; the stop statuses of both solvers are in ``test_status.py``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest
from user_models import DiskIntegrator

from evade._jit import kernel
from evade.cost import CostWeights, build_cost
from evade.course import make_course, reference_along, straight_route
from evade.errors import ConfigError
from evade.optim import (
    DDPSolver,
    GradientSolver,
    OptimalControlProblem,
    default_settings,
    input_scale,
    solve_trajectory,
)
from evade.optim.ddp import (
    dynamics_curvature,
    dynamics_expansion,
    input_qp,
    input_tangent,
    make_ddp_workspace,
)
from evade.optim.kernels import projected_gradient_norm
from evade.supervisor import EVASION_WEIGHTS, NORMAL_WEIGHTS
from evade.vehicles.base import register_planning_model
from evade.vehicles.planning import (
    RotorcraftPlanningModel,
    rotorcraft_jacobians,
    rotorcraft_project,
    rotorcraft_step,
)

MODEL = RotorcraftPlanningModel(dt=0.04)
A_MAX = MODEL.params.max_accel
SCALE = input_scale(MODEL)
TIGHT = dict(max_iterations=2000, tolerance=1e-7, cost_tolerance=0.0, time_budget=0.0)


def encounter(horizon=100, bogeys=(((40.0, 1.5, 10.3), (-10.0, 0.0, 0.0)),), weights=None,
              model=MODEL):
    """Host in trim at 3 m/s east from (0, 0, 10), constant-velocity bogeys ``(p, v)``."""
    start = np.array([0.0, 0.0, 10.0])
    x0, _ = model.trim(start, [3.0, 0.0, 0.0])
    course = make_course(model, straight_route(start, 0.0, 2000.0), 3.0)
    x_ref, u_ref = reference_along(course, model, start, model.dt, horizon)
    t = model.dt * np.arange(horizon + 1)
    obstacles = np.array([np.asarray(p) + np.outer(t, v) for p, v in bogeys]).reshape(
        len(bogeys), horizon + 1, 3)
    cost = build_cost(model, EVASION_WEIGHTS if weights is None else weights)
    return OptimalControlProblem.build(model, cost, x_ref, u_ref, obstacles), x0


def stationarity(problem, x0, U):
    """The scaled projected-gradient norm at ``U``, recomputed from ``gradient_of``."""
    G = problem.gradient_of(x0, U)
    return projected_gradient_norm(problem.model.params, np.ascontiguousarray(U), G,
                                   input_scale(problem.model), np.empty(problem.model.n_inputs))


# --- the optional model kernels -------------------------------------------------


def random_point(rng, speed):
    direction = rng.uniform(-np.pi, np.pi)
    x = np.array([*rng.uniform(-20, 20, 2), rng.uniform(5, 15), speed * np.cos(direction),
                  speed * np.sin(direction), rng.uniform(-2, 2), *rng.uniform(-3, 3, 2),
                  rng.uniform(-3, 3)])
    return x, rng.uniform(-2.0, 2.0, 4)


@pytest.mark.parametrize("speed", [0.0, 1e-3, 3.0, 14.0])
def test_sparse_expansion_equals_products_of_the_jacobians(speed):
    rng = np.random.default_rng(int(100 * speed) + 3)
    for _ in range(5):
        x, u = random_point(rng, speed)
        vx = rng.normal(size=9)
        V = rng.normal(size=(9, 9))
        V = V + V.T
        A, B = MODEL.jacobians(x, u)  # themselves checked against finite differences
        gx, gu, Hxx, Huu, Hux = dynamics_expansion(MODEL, x, u, vx, V)
        np.testing.assert_allclose(gx, A.T @ vx, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(gu, B.T @ vx, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(Hxx, A.T @ V @ A, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(Huu, B.T @ V @ B, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(Hux, B.T @ V @ A, rtol=1e-12, atol=1e-12)


def hessian_fd(f, z, h):
    """Central second differences of the scalar ``f`` at ``z``."""
    n = z.size
    H = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            e, g = np.zeros(n), np.zeros(n)
            e[i], g[j] = h, h
            H[i, j] = (f(z + e + g) - f(z + e - g) - f(z - e + g) + f(z - e - g)) / (4 * h * h)
    return H


@pytest.mark.parametrize("speed", [0.5, 3.0, 14.0])
def test_curvature_is_the_hessian_of_the_costate_weighted_step(speed):
    """dynamics_curvature = d2(vx^T f)/d(x, u)2 by finite differences: only the drag's
    horizontal-velocity block is non-zero."""
    rng = np.random.default_rng(int(10 * speed) + 5)
    for _ in range(3):
        x, u = random_point(rng, speed)
        vx = rng.normal(scale=50.0, size=9)
        Hxx, Huu, Hux = dynamics_curvature(MODEL, x, u, vx)
        fd = hessian_fd(lambda z, vx=vx: vx @ MODEL.step(z[:9], z[9:]),
                        np.concatenate([x, u]), 1e-3)
        size = np.abs(fd).max()
        assert size > 1e-3  # the drag term is there to be checked
        np.testing.assert_allclose(Hxx, fd[:9, :9], rtol=1e-4, atol=1e-4 * size)
        np.testing.assert_allclose(Huu, fd[9:, 9:], atol=1e-4 * size)
        np.testing.assert_allclose(Hux, fd[9:, :9], atol=1e-4 * size)
        mask = np.zeros((9, 9), dtype=bool)
        mask[3:5, 3:5] = True
        assert np.all(Hxx[~mask] == 0.0) and np.all(Huu == 0.0) and np.all(Hux == 0.0)


def test_curvature_is_left_out_at_rest_and_without_the_kernel():
    rng = np.random.default_rng(2)
    x, u = random_point(rng, 0.0)
    assert not np.any(dynamics_curvature(MODEL, x, u, rng.normal(size=9))[0])
    x, u = random_point(rng, 5.0)
    assert np.any(dynamics_curvature(MODEL, x, u, rng.normal(size=9))[0])
    for term in dynamics_curvature(BARE, x, u, rng.normal(size=9)):  # registers none
        assert not np.any(term)


def test_curvature_threshold_must_be_non_negative():
    with pytest.raises(ConfigError) as error:
        default_settings(curvature_below=-0.1)
    assert error.value.field == "curvature_below"
    assert default_settings().curvature_below == 0.5


@pytest.mark.parametrize("speed", [3.0, 14.0])
def test_expansion_is_the_second_order_change_of_a_quadratic_through_the_step(speed):
    """Finite differences of q(f(x, u)) with q(y) = vx^T y + y^T V y / 2: the expansion
    plus the curvature term weighted by q's gradient at f(x, u) (full DDP) is its exact
    second-order change (the drag's curvature matters most at speed)."""
    rng = np.random.default_rng(7)
    x, u = random_point(rng, speed)
    vx = rng.normal(size=9)
    V = rng.normal(size=(9, 9))
    V = V + V.T

    def q(z, w):
        y = MODEL.step(z, w)
        return vx @ y + 0.5 * y @ V @ y

    weight = vx + V @ MODEL.step(x, u)
    gx, gu, Hxx, Huu, Hux = dynamics_expansion(MODEL, x, u, weight, V)
    Hxx = Hxx + dynamics_curvature(MODEL, x, u, weight)[0]
    h = 1e-4
    for i in range(9):
        e = np.zeros(9)
        e[i] = h
        assert gx[i] == pytest.approx((q(x + e, u) - q(x - e, u)) / (2 * h), rel=1e-6, abs=1e-6)
    fd = hessian_fd(lambda z: q(z, u), x, 1e-3)
    np.testing.assert_allclose(Hxx, fd, rtol=1e-4, atol=1e-5 * np.abs(fd).max())
    h = 0.1  # f is affine in u, so q is quadratic in u: central differences are exact
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        assert gu[j] == pytest.approx((q(x, u + e) - q(x, u - e)) / (2 * h), rel=1e-9, abs=1e-9)
        for i in range(4):
            f = np.zeros(4)
            f[i] = h
            fd = (q(x, u + e + f) - q(x, u + e - f) - q(x, u - e + f) + q(x, u - e - f)) / (
                4 * h * h)
            assert Huu[i, j] == pytest.approx(fd, rel=1e-9, abs=1e-10)


def test_tangent_interior_rim_and_bounds():
    low, high = MODEL.u_min, MODEL.u_max
    inside = np.array([1.0, -0.5, 0.3, 0.1])
    active, P, C = input_tangent(MODEL, inside, np.array([1.0, 2.0, 3.0, 4.0]))
    assert not active
    np.testing.assert_array_equal(P, np.eye(4))
    np.testing.assert_array_equal(C, np.zeros((4, 4)))
    angle = 0.7
    rim = np.array([A_MAX * np.cos(angle), A_MAX * np.sin(angle), high[2], low[3]])
    n = rim[:2] / A_MAX
    # gradient pulling inward on the disk and inward on both boxes: nothing is active
    active, P, C = input_tangent(MODEL, rim, np.array([*(2.0 * n), 1.0, -1.0]))
    assert not active and np.allclose(P, np.eye(4))
    # -g pushes out of the disk and out of both bounds: only the rim tangent stays free
    g = np.array([*(-3.0 * n + 0.5 * np.array([-n[1], n[0]])), -1.0, 1.0])
    active, P, C = input_tangent(MODEL, rim, g)
    assert active
    t = np.array([-n[1], n[0]])
    np.testing.assert_allclose(P[:2, :2], np.outer(t, t), atol=1e-15)
    assert P[2, 2] == 0.0 and P[3, 3] == 0.0
    np.testing.assert_allclose(P @ P, P, atol=1e-15)  # an orthogonal projector
    mu = -(g[:2] @ n)
    np.testing.assert_allclose(C[:2, :2], mu / A_MAX * np.outer(t, t), rtol=1e-12)


@pytest.mark.parametrize("angle", [0.3, 2.0, -2.5])
def test_tangent_curvature_is_the_second_derivative_along_the_rim(angle):
    """t^T C t equals d^2/ds^2 of g . project(u + s t) at s = 0 (the radial retraction)."""
    u = np.array([A_MAX * np.cos(angle), A_MAX * np.sin(angle), 0.0, 0.0])
    n = u[:2] / A_MAX
    t = np.array([-n[1], n[0], 0.0, 0.0])
    g = np.array([*(-2.5 * n), 0.0, 0.0])
    _, _, C = input_tangent(MODEL, u, g)
    h = 1e-3

    def along(s):
        return g @ MODEL.project(u + s * t)

    numeric = (along(h) - 2 * along(0.0) + along(-h)) / (h * h)
    assert t @ C @ t == pytest.approx(numeric, rel=1e-5)


# A user's model without the optional kernels: the rotorcraft's step, Jacobians and
# projection registered alone, so the solver uses the dense expansion and the numerical
# tangent of the projection.


class _BareRotorcraftParams(NamedTuple):
    dt: float
    alpha_accel: float
    alpha_climb: float
    drag: float
    max_accel: float
    max_climb: float
    max_descent: float
    max_yaw_rate: float


register_planning_model(_BareRotorcraftParams, step=rotorcraft_step,
                        jacobians=rotorcraft_jacobians, project=rotorcraft_project)


class BareRotorcraft(RotorcraftPlanningModel):
    @property
    def params(self):
        return _BareRotorcraftParams(*super().params)


BARE = BareRotorcraft(dt=0.04)


def test_fallback_expansion_and_tangent_match_the_registered_kernels():
    rng = np.random.default_rng(11)
    for _ in range(5):
        x, u = random_point(rng, 4.0)
        vx = rng.normal(size=9)
        V = rng.normal(size=(9, 9))
        V = V + V.T
        for fast, dense in zip(dynamics_expansion(MODEL, x, u, vx, V),
                               dynamics_expansion(BARE, x, u, vx, V), strict=True):
            np.testing.assert_allclose(dense, fast, rtol=1e-12, atol=1e-12)
    angle = 1.1
    rim = np.array([A_MAX * np.cos(angle), A_MAX * np.sin(angle), MODEL.u_max[2], 0.2])
    n = rim[:2] / A_MAX
    g = np.array([*(-3.0 * n + np.array([-n[1], n[0]])), -2.0, 0.5])
    exact = input_tangent(MODEL, rim, g)
    numerical = input_tangent(BARE, rim, g)
    assert exact[0] and numerical[0]
    np.testing.assert_allclose(numerical[1], exact[1], atol=1e-5)  # the same projector
    np.testing.assert_array_equal(numerical[2], np.zeros((4, 4)))  # curvature left out


def test_ddp_on_a_user_model_without_the_optional_kernels_reaches_ipopts_optimum():
    casadi = pytest.importorskip("casadi")
    from evade.optim.reference import ipopt_reference_available, solve_reference

    if not ipopt_reference_available():  # pragma: no cover - casadi without IPOPT
        pytest.skip(f"casadi {casadi.__version__} has no IPOPT")
    model = DiskIntegrator()
    N = 40
    x_ref = np.zeros((N + 1, 6))
    x_ref[:, 0] = np.arange(N + 1) * 0.15
    x_ref[:, 2] = 10.0
    x_ref[:, 3] = 3.0
    obstacles = np.zeros((1, N + 1, 3))
    obstacles[0, :, 0] = 4.0 - np.arange(N + 1) * 0.3
    obstacles[0, :, 1] = 0.4
    obstacles[0, :, 2] = 10.2
    cost = build_cost(model, CostWeights(input=(0.05, 0.05, 0.05), proximity_gain=200.0))
    problem = OptimalControlProblem.build(model, cost, x_ref, obstacles=obstacles)
    x0 = np.array([0.0, 0.0, 10.0, 3.0, 0.0, 0.0])
    ddp = solve_trajectory(problem, x0, settings=default_settings(**TIGHT), solver="ddp")
    ipopt = solve_reference(problem, x0)
    assert ddp.status_name == "converged" and ipopt.success
    assert ipopt.cost_mismatch < 1e-8  # IPOPT solved the same problem
    horizontal = np.hypot(ddp.u[:, 0], ddp.u[:, 1])
    assert horizontal.max() >= 1.5 - 1e-9  # the disk is active at the optimum
    assert horizontal.max() <= 1.5 + 1e-12
    assert np.abs(ddp.u[:, 2]).max() == pytest.approx(1.0)  # and so is the vertical bound
    assert ddp.cost == pytest.approx(ipopt.cost, rel=1e-8)
    np.testing.assert_allclose(ddp.u, ipopt.u, atol=1e-5)


# --- the per-step input QP ------------------------------------------------------


@kernel
def _qp(params, u_bar, Qu, H, work, warm):
    """``(shift, constrained, iterations)`` of :func:`input_qp`."""
    return input_qp(params, u_bar, Qu, H, work.P, work.C, work.M, work.HP, work.L,
                    work.input_scale, work.delta, work.qp_u, work.qp_g, work.qp_s,
                    work.qp_trial, work.qp_step, work.qp_w, work.qp_z, warm)


def brute_force_qp(u_bar, Qu, H, samples=200000, seed=0):
    """min over admissible inputs sampled densely near the rim and the bounds."""
    rng = np.random.default_rng(seed)
    radius = A_MAX * np.sqrt(rng.uniform(0.0, 1.0, samples))
    radius[: samples // 2] = A_MAX  # half of them on the rim
    angle = rng.uniform(-np.pi, np.pi, samples)
    low, high = MODEL.u_min, MODEL.u_max
    U = np.column_stack([radius * np.cos(angle), radius * np.sin(angle),
                         rng.uniform(low[2], high[2], samples),
                         rng.uniform(low[3], high[3], samples)])
    D = U - u_bar
    values = D @ Qu + 0.5 * np.einsum("ij,jk,ik->i", D, H, D)
    return float(values.min())


@pytest.mark.parametrize("seed", range(6))
def test_input_qp_solves_the_disk_and_box_constrained_problem(seed):
    rng = np.random.default_rng(seed)
    work = make_ddp_workspace(9, 4, 1, SCALE)
    A = rng.normal(size=(4, 4)) / SCALE
    H = A @ A.T + np.diag(0.2 / SCALE**2)
    u_bar = MODEL.project(rng.uniform(-1, 1, 4) * np.array([A_MAX, A_MAX, 2.0, 1.0]))
    Qu = rng.normal(size=4) * 3.0 / SCALE  # strong enough to push onto the bounds
    shift, _, _ = _qp(MODEL.params, u_bar, Qu, H.copy(), work, np.zeros(4))
    assert shift == 0.0
    d = work.delta.copy()
    u = u_bar + d
    np.testing.assert_allclose(MODEL.project(u), u, atol=1e-12)  # admissible
    value = d @ Qu + 0.5 * d @ H @ d
    assert value <= brute_force_qp(u_bar, Qu, H, seed=seed) + 1e-9
    # first-order optimality: the projected gradient of the QP vanishes at the solution
    g = Qu + H @ d
    assert np.max(np.abs(MODEL.project(u - SCALE**2 * g) - u) / SCALE) < 1e-6


@pytest.mark.parametrize("seed", range(40))
def test_input_qp_stops_at_a_solution_known_up_to_rounding(seed):
    """On the rim with the gradient pushing outward, the QP's solution is d = 0 up to
    rounding, as at every saturated step of a converged plan. Its line search once
    halved rounding-sized Newton steps 25-30 times, 20 iterations over (about a third
    of these cases reached the iteration cap); it must stop within a few iterations."""
    rng = np.random.default_rng(seed)
    work = make_ddp_workspace(9, 4, 1, SCALE)
    A = rng.normal(size=(4, 4)) / SCALE
    H = A @ A.T + np.diag(0.2 / SCALE**2)
    angle = rng.uniform(-np.pi, np.pi)
    normal = np.array([np.cos(angle), np.sin(angle)])
    u_bar = np.array([A_MAX * normal[0], A_MAX * normal[1], 0.3, 0.1])
    Qu = np.zeros(4)
    Qu[:2] = -rng.uniform(0.5, 5.0) * normal / SCALE[:2]
    Qu += rng.normal(size=4) * 1e-12
    warm = rng.normal(size=4) * 1e-10
    shift, constrained, iterations = _qp(MODEL.params, u_bar, Qu, H.copy(), work, warm)
    assert shift == 0.0 and constrained
    assert iterations <= 8
    np.testing.assert_allclose(work.delta / SCALE, 0.0, atol=1e-9)
    u = u_bar + work.delta
    np.testing.assert_allclose(MODEL.project(u), u, atol=1e-12)


# --- the solver -----------------------------------------------------------------


CASES = {
    "head-on": ((((40.0, 1.5, 10.3), (-10.0, 0.0, 0.0)),), EVASION_WEIGHTS, 100),
    "crossing and overtaking": ((((15.0, 25.0, 11.5), (0.0, -9.0, 0.0)),
                                 ((-15.0, -3.0, 11.0), (7.0, 0.5, 0.0))), EVASION_WEIGHTS, 100),
    "normal mode, bogey far": ((((80.0, 20.0, 10.0), (-5.0, 0.0, 0.0)),), NORMAL_WEIGHTS, 50),
    "long horizon": ((((60.0, -2.0, 9.5), (-9.0, 0.5, 0.0)),), EVASION_WEIGHTS, 400),
}


@pytest.mark.parametrize("name", list(CASES))
def test_ddp_converges_to_a_local_optimum_the_gradient_method_cannot_improve(name):
    bogeys, weights, N = CASES[name]
    problem, x0 = encounter(N, bogeys, weights)
    ddp = DDPSolver(MODEL, N, default_settings(**TIGHT)).solve(problem, x0, problem.u_ref)
    assert ddp.status_name == "converged" and ddp.solver == "ddp"
    assert ddp.projected_gradient_norm <= 1e-7
    assert stationarity(problem, x0, ddp.u) == pytest.approx(ddp.projected_gradient_norm,
                                                             rel=1e-6, abs=1e-12)
    assert ddp.cost == pytest.approx(problem.cost_of(x0, ddp.u), rel=1e-13)
    np.testing.assert_allclose(ddp.x, problem.rollout(x0, ddp.u), rtol=0, atol=1e-12)
    assert ddp.iterations <= 40  # second order: a few tens of iterations at most, any N
    polished = GradientSolver(MODEL, N, default_settings(
        **dict(TIGHT, max_iterations=20000))).solve(problem, x0, ddp.u)
    assert polished.cost >= ddp.cost * (1 - 1e-10)


@pytest.mark.parametrize("name", ["head-on", "crossing and overtaking", "normal mode, bogey far"])
def test_ddp_and_gradient_method_reach_the_same_optimum_from_a_cold_start(name):
    """Encounters whose evasion side is clear: both solvers find the same local minimum."""
    bogeys, weights, N = CASES[name]
    problem, x0 = encounter(N, bogeys, weights)
    ddp = DDPSolver(MODEL, N, default_settings(**TIGHT)).solve(problem, x0, problem.u_ref)
    gradient = GradientSolver(MODEL, N, default_settings(
        **dict(TIGHT, max_iterations=300000))).solve(problem, x0, problem.u_ref)
    assert ddp.cost == pytest.approx(gradient.cost, rel=1e-7)
    assert ddp.iterations <= gradient.iterations


def test_ddp_iterations_do_not_grow_with_the_horizon():
    """The same encounter, inside every horizon (the gradient method's grow as N^1.9)."""
    counts = []
    for N in (100, 200, 400, 800):
        problem, x0 = encounter(N, (((40.0, 1.5, 10.3), (-10.0, 0.0, 0.0)),))
        result = solve_trajectory(problem, x0, problem.u_ref, default_settings(
            **dict(TIGHT, tolerance=1e-6)), "ddp")
        assert result.status_name == "converged"
        counts.append(result.iterations)
    assert max(counts) <= 1.5 * min(counts) + 4, counts


def test_warm_start_shift_and_kept_inputs():
    problem, x0 = encounter(100)
    solver = DDPSolver(MODEL, 100, default_settings(**TIGHT))
    first = solver.solve(problem, x0, problem.u_ref)
    np.testing.assert_array_equal(solver.u, first.u)
    solver.shift()
    np.testing.assert_array_equal(solver.u[:-1], first.u[1:])
    warm = solver.solve(problem, first.x[1])
    cold = DDPSolver(MODEL, 100, default_settings(**TIGHT)).solve(problem, first.x[1],
                                                                 problem.u_ref)
    assert warm.status_name == "converged"
    assert warm.iterations < cold.iterations
    assert warm.cost == pytest.approx(cold.cost, rel=1e-7)


def test_a_trial_rollout_stops_once_it_exceeds_its_bound():
    """ddp_forward with zero gains rolls out ``U`` itself: the same V as the problem's own
    rollout below the bound, bit for bit, and ``inf`` (a rejected trial) once the running
    cost is past it; a NaN met before that stays NaN."""
    from evade.optim.ddp import ddp_forward
    from evade.optim.kernels import rollout_cost

    problem, x0 = encounter(horizon=40)
    U = np.ascontiguousarray(problem.u_ref)
    work = make_ddp_workspace(9, 4, 40, SCALE)  # zero feedforward and feedback
    X = np.empty((41, 9))  # the nominal trajectory the gains act on
    args = (problem.x_ref, problem.u_ref, problem.obstacles, problem.valid)
    value = rollout_cost(MODEL.params, problem.cost, x0, U, *args, X)
    assert value == problem.cost_of(x0, U)
    assert ddp_forward(MODEL.params, problem.cost, x0, X, U, 1.0, *args, work,
                       np.inf) == value
    assert ddp_forward(MODEL.params, problem.cost, x0, X, U, 1.0, *args, work,
                       value) == value  # at the bound is not past it
    assert ddp_forward(MODEL.params, problem.cost, x0, X, U, 1.0, *args, work,
                       0.999 * value) == np.inf
    work.U_trial[:] = 0.0
    assert ddp_forward(MODEL.params, problem.cost, x0, X, U, 1.0, *args, work,
                       1e-9) == np.inf  # past it at the first step: stops there
    assert np.all(work.U_trial[0] == U[0]) and np.all(work.U_trial[1:] == 0.0)
    bad = problem.obstacles.copy()
    bad[0, 5, 0] = np.nan
    assert np.isnan(ddp_forward(MODEL.params, problem.cost, x0, X, U, 1.0, problem.x_ref,
                                problem.u_ref, bad, problem.valid, work, value))
