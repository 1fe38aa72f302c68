"""Terrain and stationary-obstacle terms of the cost: gradients, values, IPOPT agreement."""

import numpy as np
import pytest

from evade.cost import CostWeights, build_cost, evaluate_stage
from evade.optim import GradientSolver, OptimalControlProblem, default_settings
from evade.sim.simulator import building_clearance, ground_height
from evade.vehicles.planning import RotorcraftPlanningModel

HILLS = np.array([[10.0, 2.0, 8.0, 6.0], [-5.0, -4.0, 3.0, 9.0]])
BUILDINGS = np.array([
    [0.0, 20.0, 3.0, 0.0, 4.0, 2.5, 15.0],  # box
    [1.0, 5.0, -9.0, 2.0, 3.0, 3.0, 10.0],  # cylinder raised 2 m
])


def _cost():
    model = RotorcraftPlanningModel()
    weights = CostWeights(altitude_floor=3.0, obstacle_gain=300.0)
    return model, build_cost(model, weights, hills=HILLS, buildings=BUILDINGS)


@pytest.mark.parametrize("position", [
    (10.5, 2.5, 6.0),      # below the floor over the hill top
    (16.0, 3.5, 8.0),      # beside the box, below the floor on the hill's flank
    (24.5, 6.0, 17.0),     # above and off the corner of the box
    (9.0, -9.5, 1.0),      # below the raised cylinder, off its axis
    (-5.0, -4.0, 2.0),     # over the second hill
])
def test_environment_gradient_matches_finite_differences(position):
    model, cost = _cost()
    x = np.zeros(9)
    x[:3] = position
    x[3:5] = (1.5, -0.5)
    u, x_ref, u_ref = np.zeros(4), np.zeros(9), np.zeros(4)
    empty = np.zeros((0, 1, 3))
    _, lx, _ = evaluate_stage(cost, x, u, x_ref, u_ref, empty, np.zeros(0, bool), 0)
    eps = 1e-6
    for i in range(3):
        xp, xm = x.copy(), x.copy()
        xp[i] += eps
        xm[i] -= eps
        numeric = (evaluate_stage(cost, xp, u, x_ref, u_ref, empty, np.zeros(0, bool), 0)[0]
                   - evaluate_stage(cost, xm, u, x_ref, u_ref, empty, np.zeros(0, bool), 0)[0]
                   ) / (2 * eps)
        assert lx[i] == pytest.approx(numeric, rel=1e-5, abs=1e-6)


def test_terrain_floor_and_building_penalty_values():
    model, cost = _cost()
    x = np.zeros(9)
    x[:3] = (10.0, 2.0, 5.0)  # over the hill top: ground 8 + 3 m floor, so 6 m below it
    base = CostWeights(altitude_floor=3.0, obstacle_gain=0.0)
    bare = build_cost(model, base, hills=HILLS)
    value, _, _ = evaluate_stage(bare, x, np.zeros(4), x, np.zeros(4), np.zeros((0, 1, 3)),
                                 np.zeros(0, bool), 0)
    ground = float(ground_height(HILLS, 10.0, 2.0))
    assert value == pytest.approx(0.5 * base.admissible_weight * (3.0 + ground - 5.0) ** 2)
    # numpy twins of the compiled geometry
    inside = building_clearance(BUILDINGS, np.array([20.0, 3.0, 5.0]))
    beside = building_clearance(BUILDINGS, np.array([27.0, 3.0, 5.0]))
    assert inside == 0.0 and beside == pytest.approx(3.0)


def test_gradient_method_matches_ipopt_with_terrain_and_buildings():
    pytest.importorskip("casadi")
    from evade.optim.reference import solve_reference

    model, _ = _cost()
    weights = CostWeights(position=(0.2, 0.2, 0.5), input=(0.05, 0.05, 0.1, 0.05),
                          obstacle_gain=300.0)
    cost = build_cost(model, weights, hills=HILLS, buildings=BUILDINGS)
    N = 60
    x0, u0 = model.trim([0.0, 3.0, 8.0], [3.0, 0.0, 0.0])
    t = np.arange(N + 1) * model.dt
    x_ref = np.tile(x0, (N + 1, 1))
    x_ref[:, 0] = 3.0 * t
    problem = OptimalControlProblem.build(model, cost, x_ref, np.tile(u0, (N, 1)))
    solver = GradientSolver(model, N, default_settings(max_iterations=5000, tolerance=1e-8,
                                                       cost_tolerance=0.0, time_budget=0.0))
    ours = solver.solve(problem, x0, np.tile(u0, (N, 1)))
    reference = solve_reference(problem, x0, u0=ours.u)
    assert reference.cost_check == pytest.approx(reference.cost, rel=1e-6)
    assert ours.cost <= 1.01 * reference.cost + 1e-6
