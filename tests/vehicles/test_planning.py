"""The planning model's costate products, and the dense fallback for models without them."""

from typing import NamedTuple

import numpy as np
from numba import njit

from evade.cost import CostWeights, build_cost
from evade.optim import OptimalControlProblem
from evade.vehicles.base import VehicleModel, register_planning_model
from evade.vehicles.planning import RotorcraftPlanningModel


def test_vjp_equals_transposed_jacobians():
    model = RotorcraftPlanningModel()
    rng = np.random.default_rng(3)
    for speed in (0.0, 1e-3, 3.0, 14.0):
        x = rng.normal(size=9)
        x[3:5] = speed * np.array([0.6, -0.8])
        u = rng.normal(size=4)
        lam = rng.normal(size=9)
        A, B = model.jacobians(x, u)
        gx, gu = model.vjp(x, u, lam)
        np.testing.assert_allclose(gx, A.T @ lam, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(gu, B.T @ lam, rtol=1e-13, atol=1e-13)


class _DoubleIntegratorParams(NamedTuple):
    dt: float
    limit: float


@njit(cache=True)
def _di_step(p, x, u, out):
    for a in range(3):
        out[a] = x[a] + p.dt * x[3 + a]
        out[3 + a] = x[3 + a] + p.dt * u[a]


@njit(cache=True)
def _di_jacobians(p, x, u, A, B):
    A[:, :] = 0.0
    B[:, :] = 0.0
    for i in range(6):
        A[i, i] = 1.0
    for a in range(3):
        A[a, 3 + a] = p.dt
        B[3 + a, a] = p.dt


@njit(cache=True)
def _di_project(p, u):
    for a in range(3):
        u[a] = min(max(u[a], -p.limit), p.limit)


register_planning_model(_DoubleIntegratorParams, step=_di_step, jacobians=_di_jacobians,
                        project=_di_project)


class DoubleIntegrator(VehicleModel):
    """A user model with no vjp kernel: the solver forms A^T lam from the Jacobians."""

    state_names = ("x", "y", "z", "vx", "vy", "vz")
    input_names = ("ax", "ay", "az")
    position_index = (0, 1, 2)
    velocity_index = (3, 4, 5)
    heading_index = None
    params = _DoubleIntegratorParams(dt=0.05, limit=3.0)
    u_min = np.full(3, -3.0)
    u_max = np.full(3, 3.0)


def test_a_user_model_without_vjp_gets_correct_gradients():
    model = DoubleIntegrator()
    N = 30
    x_ref = np.zeros((N + 1, 6))
    x_ref[:, 0] = np.arange(N + 1) * 0.1
    x_ref[:, 2] = 10.0
    obstacles = np.zeros((1, N + 1, 3))
    obstacles[0, :, 0] = 3.0 - np.arange(N + 1) * 0.2
    obstacles[0, :, 1] = 0.3
    obstacles[0, :, 2] = 10.0
    cost = build_cost(model, CostWeights(input=(0.1, 0.1, 0.1), proximity_gain=50.0))
    problem = OptimalControlProblem.build(model, cost, x_ref, obstacles=obstacles)
    x0 = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    U = np.random.default_rng(0).uniform(-1, 1, size=(N, 3))
    gradient = problem.gradient_of(x0, U)
    eps = 1e-6
    numeric = np.zeros_like(U)
    for k in range(N):
        for j in range(3):
            up, um = U.copy(), U.copy()
            up[k, j] += eps
            um[k, j] -= eps
            numeric[k, j] = (problem.cost_of(x0, up) - problem.cost_of(x0, um)) / (2 * eps)
    np.testing.assert_allclose(gradient, numeric, rtol=1e-5, atol=1e-6 * np.abs(numeric).max())
