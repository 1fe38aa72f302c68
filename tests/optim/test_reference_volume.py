"""IPOPT on the ``daa`` profile's cost: the penalty shaped to the protected volume and
grown by the predictions' uncertainty (``volume_extent``, ``volume_power``, ``inflation``).

The reference must pose the same problem as the compiled cost (IPOPT's objective equals
``problem.cost_of`` at its solution), both solvers must land on IPOPT's optimum, and a
problem rebuilt from a recorded closed-loop period (what ``evade bench`` re-solves) must be
the problem the loop solved: its cost at the recorded plan equals the recorded plan cost.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from test_reference import MODEL, N, constant_velocity, course_along  # noqa: E402

from evade.bench import _problem_at  # noqa: E402
from evade.cost import build_cost  # noqa: E402
from evade.course import make_course, straight_route  # noqa: E402
from evade.optim import DDPSolver, GradientSolver, default_settings  # noqa: E402
from evade.optim.reference import ipopt_reference_available, solve_reference  # noqa: E402
from evade.optim.solver import OptimalControlProblem  # noqa: E402
from evade.sim import builtin_scenario, simulate  # noqa: E402
from evade.sim.simulator import build_loop  # noqa: E402
from evade.supervisor import EVASION_WEIGHTS, MODE_EVASION  # noqa: E402

if not ipopt_reference_available():  # pragma: no cover - casadi without the IPOPT plugin
    pytest.skip("CasADi has no IPOPT plugin", allow_module_level=True)

SHAPED = dict(volume_extent=(20.6, 6.2), volume_power=2.0, inflation=1.0)


def shaped_problem(power=2.0, spread=True, sphere_weight=0.0):
    """A head-on bogey 45 m ahead, 2 m left and 1 m up at 10 m/s, with 1-sigma spreads
    growing from 0.3 m along the horizon (5-column obstacle rows); ``sphere_weight`` adds
    the collision sphere to the shaped penalty."""
    start = np.array([0.0, 0.0, 10.0])
    route = straight_route([0.0, 0.0, 10.0], 0.0, 600.0)
    x0, _ = MODEL.trim(start, [3.0, 0.0, 0.0])
    x_ref, u_ref = course_along(route, start, N)
    positions = constant_velocity([(45.0, 2.0, 11.0)], [(-10.0, 0.0, 0.0)], N)
    if spread:
        growth = 0.3 + 0.02 * np.arange(N + 1)
        sigmas = np.stack([growth, 0.5 * growth], axis=-1)[None]
        positions = np.concatenate([positions, sigmas], axis=-1)
    weights = EVASION_WEIGHTS.replace(**dict(SHAPED, volume_power=power,
                                             sphere_weight=sphere_weight))
    problem = OptimalControlProblem.build(MODEL, build_cost(MODEL, weights), x_ref, u_ref,
                                          positions)
    return problem, x0


@pytest.mark.parametrize("power, spread, sphere", [(2.0, True, 0.0), (1.0, True, 0.0),
                                                   (2.0, False, 0.0), (2.0, True, 0.1)])
def test_ipopt_poses_the_volume_shaped_problem(power, spread, sphere):
    problem, x0 = shaped_problem(power, spread, sphere)
    result = solve_reference(problem, x0)
    assert result.success, result.status
    # IPOPT's own objective at its solution is the compiled cost at the same inputs
    assert result.cost == pytest.approx(result.cost_check, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("sphere", [0.0, 0.1])
@pytest.mark.parametrize("solver", [GradientSolver, DDPSolver])
def test_both_solvers_reach_ipopts_optimum_on_the_shaped_cost(solver, sphere):
    problem, x0 = shaped_problem(sphere_weight=sphere)
    settings = default_settings(max_iterations=5000, tolerance=1e-7, cost_tolerance=0.0,
                                time_budget=0.0)
    ours = solver(MODEL, N, settings).solve(problem, x0, problem.u_ref)
    warm = solve_reference(problem, x0, ours.u)
    cold = solve_reference(problem, x0)
    best = min(warm.cost, cold.cost)
    assert ours.cost <= best * (1 + 1e-3) + 1e-6, (ours.cost, best)
    # IPOPT started at our plan finds essentially no further decrease: a local optimum
    assert warm.cost >= ours.cost * (1 - 1e-6) - 1e-6


def test_shaped_penalty_differs_from_the_paper_form():
    """The test above would not catch a reference that ignores the shaping if both forms
    gave the same cost; they do not."""
    shaped, x0 = shaped_problem()
    paper = OptimalControlProblem.build(MODEL, build_cost(MODEL, EVASION_WEIGHTS),
                                        shaped.x_ref, shaped.u_ref, shaped.obstacles)
    u = shaped.u_ref
    assert abs(shaped.cost_of(x0, u) - paper.cost_of(x0, u)) > 1e-3 * paper.cost_of(x0, u)


def test_a_recorded_period_rebuilds_the_problem_the_loop_solved():
    """``evade bench`` re-solves recorded periods; the rebuilt problem (with the recorded
    uncertainty columns) gives the recorded plan its recorded cost."""
    scenario = builtin_scenario("head-on")
    assert scenario.profile == "daa"
    run = simulate(scenario, record_plans=True)
    loop = build_loop(scenario)
    course = make_course(loop.model, run.route, scenario.host.cruise_speed)
    evading = np.flatnonzero((run.mode == MODE_EVASION) & run.tracked[:, 0])
    assert evading.size > 10
    assert run.predicted.shape[-1] == 5
    assert np.any(run.predicted[evading, :, :, 3] > 0)  # the spreads were recorded
    for k in evading[:: max(1, evading.size // 6)]:
        problem = _problem_at(run, int(k), loop.costs, loop.model, course)
        assert problem.cost_of(run.plan_start[k], run.plan_inputs[k]) == pytest.approx(
            run.plan_cost[k], rel=1e-9, abs=1e-9), int(k)
