"""``solver="auto"``: one of the two methods by the horizon, never a third one.

* below ``AUTO_DDP_FROM`` steps it is the gradient method with the diagonal
  preconditioner, from it on ddp, in the API (``resolve_solver``, ``make_solver``) and
  in the closed loop (``planner.solver``);
* its solves are those of the method it picks, to the bit;
* it refuses a preconditioner of its own, with a one-line error naming the field.
"""

from __future__ import annotations

import numpy as np
import pytest

from evade.errors import ConfigError
from evade.optim.kernels import PRECONDITIONER_DIAGONAL, PRECONDITIONER_NONE
from evade.optim.solver import (
    AUTO_DDP_FROM,
    DDPSolver,
    GradientSolver,
    default_settings,
    make_solver,
    resolve_solver,
    solve_trajectory,
)
from evade.vehicles.planning import RotorcraftPlanningModel

MODEL = RotorcraftPlanningModel(dt=0.04)


def test_resolution_switches_at_the_documented_horizon():
    assert resolve_solver("auto", "none", AUTO_DDP_FROM - 1) == ("gradient", "diagonal")
    assert resolve_solver("auto", "none", AUTO_DDP_FROM) == ("ddp", "none")
    assert resolve_solver("auto", "none", 100) == ("gradient", "diagonal")
    assert resolve_solver("auto", "none", 400) == ("ddp", "none")
    # the named methods pass through, with their preconditioner
    assert resolve_solver("gradient", "diagonal", 400) == ("gradient", "diagonal")
    assert resolve_solver("ddp", "none", 25) == ("ddp", "none")


def test_bad_names_are_named_config_errors():
    with pytest.raises(ConfigError) as error:
        resolve_solver("newton", "none", 100)
    assert error.value.field == "solver"
    with pytest.raises(ConfigError) as error:
        resolve_solver("auto", "diagonal", 100)
    assert error.value.field == "preconditioner"
    with pytest.raises(ConfigError) as error:
        make_solver(MODEL, 2.5, None, "auto")
    assert error.value.field == "horizon"


@pytest.mark.parametrize("horizon", [AUTO_DDP_FROM - 1, AUTO_DDP_FROM])
def test_make_solver_builds_the_method_it_resolves_to(horizon):
    settings = default_settings(tolerance=1e-6, cost_tolerance=0.0, time_budget=0.0)
    solver = make_solver(MODEL, horizon, settings, "auto")
    if horizon < AUTO_DDP_FROM:
        assert type(solver) is GradientSolver
        assert solver.settings.preconditioner == PRECONDITIONER_DIAGONAL
    else:
        assert type(solver) is DDPSolver
    # everything else in the settings is the caller's
    assert solver.settings._replace(preconditioner=PRECONDITIONER_NONE) == settings


@pytest.mark.parametrize("horizon", [60, AUTO_DDP_FROM])
def test_auto_solves_are_those_of_the_method_it_picks(horizon):
    from test_status import encounter

    problem, x0 = encounter(horizon)
    settings = default_settings(tolerance=1e-6, cost_tolerance=0.0, time_budget=0.0,
                                max_iterations=5000)
    auto = solve_trajectory(problem, x0, problem.u_ref, settings, solver="auto")
    name, preconditioner = resolve_solver("auto", "none", horizon)
    picked = solve_trajectory(problem, x0, problem.u_ref,
                              settings._replace(preconditioner=PRECONDITIONER_DIAGONAL
                                                if preconditioner == "diagonal"
                                                else PRECONDITIONER_NONE), solver=name)
    assert auto.solver == name  # the result names the method that ran
    assert auto.status_name == "converged"
    assert np.array_equal(auto.u, picked.u)
    assert auto.cost == picked.cost and auto.iterations == picked.iterations


def test_scenario_key_is_checked_in_one_line():
    from evade.sim import builtin_scenario

    scenario = builtin_scenario("head-on").with_changes(**{"planner.solver": "auto"})
    assert scenario.planner.solver == "auto"
    with pytest.raises(ConfigError) as error:
        scenario.with_changes(**{"planner.preconditioner": "diagonal"})
    message = str(error.value)
    assert "preconditioner" in message and "auto" in message and "\n" not in message


def test_closed_loop_flies_the_picked_method_to_the_bit():
    """At N = 100 the closed loop under auto is the diagonal-preconditioned gradient
    method's, step for step; at a long horizon it builds the ddp workspace."""
    from evade.sim import builtin_scenario, simulate
    from evade.sim.simulator import build_loop
    from evade.strategies.mpc import SOLVER_DDP, SOLVER_GRADIENT

    scenario = builtin_scenario("head-on").with_changes(duration_s=12.0)
    auto = simulate(scenario.with_changes(**{"planner.solver": "auto"}))
    picked = simulate(scenario.with_changes(**{"planner.preconditioner": "diagonal"}))
    for series in ("iterations", "solver_status", "mode"):
        assert np.array_equal(getattr(auto, series), getattr(picked, series)), series
    assert np.array_equal(auto.host_position, picked.host_position)
    loop = build_loop(scenario.with_changes(**{"planner.solver": "auto"}))
    assert loop.strategies[0].solver_kind == SOLVER_GRADIENT
    assert loop.strategies[0].solver.preconditioner == PRECONDITIONER_DIAGONAL
    long = build_loop(scenario.with_changes(**{"planner.solver": "auto",
                                               "planner.horizon": AUTO_DDP_FROM}))
    assert long.strategies[0].solver_kind == SOLVER_DDP
    assert long.hosts[0].memory.ddp.X.shape[0] == AUTO_DDP_FROM + 1
