"""The planning model's costate products, and the dense fallback for models without them."""

import numpy as np
from user_models import DiskIntegrator

from evade.cost import CostWeights, build_cost
from evade.optim import OptimalControlProblem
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


def test_a_user_model_without_vjp_gets_correct_gradients():
    model = DiskIntegrator()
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
