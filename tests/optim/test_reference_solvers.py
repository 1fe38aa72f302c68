"""The second-order solver, and the gradient method with its diagonal preconditioner,
against IPOPT on the eight encounter states the gradient method is checked on
(``test_reference.py``: four closed-loop states of the head-on run, four synthetic
encounters).

For each state and configuration the solver runs to a tight stationarity tolerance from
the trim input (as the gradient method's test does) and IPOPT solves from that solution
and from a cold start. Ours must come within 0.1 % of IPOPT's best cost, and IPOPT
started at our solution must find no further decrease (our plan is a local optimum of
the same problem).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from test_reference import (  # noqa: E402
    MODEL,
    SYNTHETIC,
    N,
    closed_loop_state,
    closed_loop_steps,
    synthetic_state,
)

from evade.optim import DDPSolver, GradientSolver, default_settings  # noqa: E402
from evade.optim.reference import ipopt_reference_available, solve_reference  # noqa: E402
from evade.sim import builtin_scenario, simulate  # noqa: E402

if not ipopt_reference_available():  # pragma: no cover - casadi without the IPOPT plugin
    pytest.skip("CasADi has no IPOPT plugin", allow_module_level=True)

RELATIVE_GAP = 1e-3  # within 0.1 % of IPOPT's best
ABSOLUTE_SLACK = 1e-6  # for costs near zero
# configuration -> (solver, preconditioner, scaled projected-gradient tolerance); the
# gradient method's at the benchmark's 1e-6 (below it rounding stops some solves first)
CONFIGS = {"ddp": (DDPSolver, "none", 1e-7), "gradient_diagonal": (GradientSolver, "diagonal",
                                                                   1e-6)}


@pytest.fixture(scope="module")
def states():
    run = simulate(builtin_scenario("head-on"), record_plans=True)
    found = {f"closed loop {label} (step {k})": closed_loop_state(run, k)
             for label, k in closed_loop_steps(run).items()}
    for name, spec in SYNTHETIC.items():
        found[name] = synthetic_state(*spec)
    return found


@pytest.fixture(scope="module", params=list(CONFIGS))
def config(request):
    return request.param


@pytest.fixture(scope="module")
def comparisons(states, config):
    rows = {}
    solver, preconditioner, tolerance = CONFIGS[config]
    settings = default_settings(max_iterations=5000, tolerance=tolerance, cost_tolerance=0.0,
                                time_budget=0.0, preconditioner=preconditioner)
    for name, (problem, x0) in states.items():
        ours = solver(MODEL, N, settings).solve(problem, x0, problem.u_ref)
        warm = solve_reference(problem, x0, ours.u)
        cold = solve_reference(problem, x0)
        rows[name] = (problem, x0, ours, warm, cold)
    print(f"\n{config}: state | J | J_ipopt warm | J_ipopt cold | gap | it/ms | status")
    for name, (_, _, ours, warm, cold) in rows.items():
        best = min(warm.cost, cold.cost)
        print(f"{name} | {ours.cost:.8f} | {warm.cost:.8f} | {cold.cost:.8f} | "
              f"{ours.cost / best - 1:+.2e} | {ours.iterations}/{ours.solve_time * 1e3:.2f} | "
              f"{ours.status_name}")
    return rows


def test_eight_states(states):
    assert len(states) == 8


def test_converges_on_every_state(comparisons, config):
    for name, (problem, x0, ours, _, _) in comparisons.items():
        assert ours.cost == pytest.approx(problem.cost_of(x0, ours.u), rel=1e-13)
        if problem.cost.proximity_radius > 0:
            # eq. (8) within sigma_min jumps at sigma_min: no stationary point need exist,
            # and the solver must say so rather than claim convergence
            assert ours.status_name in ("converged", "line_search"), name
            continue
        assert ours.status_name == "converged", f"{name}: {ours.message}"
        assert ours.projected_gradient_norm <= CONFIGS[config][2]


def test_within_a_tenth_of_a_percent_of_ipopt(comparisons):
    for name, (_, _, ours, warm, cold) in comparisons.items():
        assert warm.success and cold.success, name
        best = min(warm.cost, cold.cost)
        assert ours.cost <= (1 + RELATIVE_GAP) * best + ABSOLUTE_SLACK, (
            f"{name}: ours {ours.cost:.8f} vs IPOPT {best:.8f}")


def test_solution_is_a_local_optimum_for_ipopt(comparisons):
    for name, (problem, _, ours, warm, _) in comparisons.items():
        if problem.cost.proximity_radius > 0:
            continue  # eq. (8) within sigma_min is discontinuous at sigma_min
        assert warm.cost >= ours.cost * (1 - 1e-7) - ABSOLUTE_SLACK, name
        assert np.max(np.abs(warm.u - ours.u)) < 1e-2, name
