"""The costate gradient method against an independent IPOPT solution of the same problem.

Encounter states: mid-evasion states of a closed-loop run of the built-in
head-on scenario (host state measured at that step, the course reference ahead
of it, the bogey's truth position extrapolated at its constant velocity, the
cost of the mode the supervisor was in), and synthetic encounters (head-on with
an offset, a 90 degree crossing, two bogeys, the sigma_min variant of eq. 8).

For each state the gradient method (generous settings) is compared with IPOPT
started from the gradient solution and from a cold start. Both must optimise the
same problem (IPOPT's objective equals ``problem.cost_of`` at its solution), and
the gradient method must come within 1 % of IPOPT's best cost.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from evade.cost import build_cost  # noqa: E402
from evade.course import straight_route  # noqa: E402
from evade.optim.kernels import SolverSettings  # noqa: E402
from evade.optim.reference import (  # noqa: E402
    ReferenceResult,
    ipopt_reference_available,
    solve_reference,
)
from evade.optim.solver import GradientSolver, OptimalControlProblem, default_settings  # noqa: E402
from evade.profiles import resolve  # noqa: E402
from evade.sim import builtin_scenario, simulate  # noqa: E402
from evade.supervisor import EVASION_WEIGHTS, NORMAL_WEIGHTS  # noqa: E402
from evade.vehicles.planning import RotorcraftPlanningModel  # noqa: E402


def paper(name):
    """Built-in scenario ``name`` with the paper's profile: these tests pin its behaviour."""
    return builtin_scenario(name).with_changes(profile="paper")

if not ipopt_reference_available():  # pragma: no cover - casadi without the IPOPT plugin
    pytest.skip("CasADi has no IPOPT plugin", allow_module_level=True)

DT = 0.04
MODEL = RotorcraftPlanningModel(dt=DT)
N = 100
RELATIVE_GAP = 0.01  # the gradient method within 1 % of IPOPT's best
ABSOLUTE_SLACK = 1e-6  # for costs near zero


def generous_settings() -> SolverSettings:
    changes = dict(max_iterations=5000, tolerance=1e-7, time_budget=0.0)
    if "cost_tolerance" in SolverSettings._fields:
        changes["cost_tolerance"] = 0.0  # stop on the projected gradient only
    return default_settings(**changes)


def course_along(route, position, horizon, cruise_speed=3.0):
    """``(x_ref, u_ref)`` of the course ahead of ``position`` (the MPC's reference)."""
    position = np.ascontiguousarray(position, dtype=float)
    try:
        from evade.course import make_course, reference_along
    except ImportError:  # the earlier interface of evade.course
        from evade.course import course_reference

        x_ref = np.zeros((horizon + 1, MODEL.n_states))
        u_ref = np.zeros((horizon, MODEL.n_inputs))
        course_reference(np.asarray(route, float), cruise_speed, position, DT,
                         MODEL.position_index, MODEL.velocity_index, MODEL.heading_index,
                         x_ref, u_ref)
        return x_ref, u_ref
    return reference_along(make_course(MODEL, route, cruise_speed), MODEL, position, DT, horizon)


def constant_velocity(positions, velocities, horizon):
    """Predicted positions (B, N+1, 3): ``p + v i dt``, ``i = 0 .. N``."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    velocities = np.asarray(velocities, dtype=float).reshape(-1, 3)
    times = DT * np.arange(horizon + 1)
    return positions[:, None, :] + velocities[:, None, :] * times[None, :, None]


# --- encounter states ---------------------------------------------------------


@pytest.fixture(scope="module")
def head_on_run():
    return simulate(paper("head-on"), record_plans=True)


def _plant_of(result):
    from evade.vehicles.plant import MatchedPlant, R50Plant

    spec = result.scenario.plant
    if spec.kind == "matched":
        return MatchedPlant(planning=MODEL)
    return R50Plant(planning=MODEL, substeps=spec.substeps)


def _mode_weights(result, k):
    """The cost weights the supervisor's mode at step ``k`` selects (as build_loop does)."""
    scenario = result.scenario
    planner = scenario.planner
    radius = planner.proximity_radius if planner.proximity == "within" else 0.0
    if result.mode[k] == 0:
        return NORMAL_WEIGHTS.replace(proximity_radius=radius,
                                      **scenario.normal_weights.overrides())
    weights = EVASION_WEIGHTS.replace(proximity_radius=radius,
                                      **scenario.evasion_weights.overrides())
    if result.critical[k]:
        weights = weights.replace(
            proximity_gain=weights.proximity_gain * resolve(scenario)["critical_gain_factor"])
    return weights


def closed_loop_state(result, k):
    """``(problem, x0)`` rebuilt at step ``k`` of a closed-loop run."""
    x0 = _plant_of(result).output(result.plant_state[k])
    x_ref, u_ref = course_along(result.route, x0[list(MODEL.position_index)], N,
                                result.scenario.host.cruise_speed)
    velocity = (result.bogey_position[k + 1] - result.bogey_position[k]) / DT
    obstacles = constant_velocity(result.bogey_position[k], velocity, N)
    problem = OptimalControlProblem.build(MODEL, build_cost(MODEL, _mode_weights(result, k)),
                                          x_ref, u_ref, obstacles, result.tracked[k])
    return problem, x0


def closed_loop_steps(result):
    """Steps of the evasion: just after entry, halfway to, at and after the closest approach."""
    evading = np.flatnonzero((result.mode == 1) & result.tracked[:, 0])
    assert evading.size > 20, "the head-on run should evade a tracked bogey"
    closest = int(np.argmin(result.separation[:len(result.mode), 0]))
    assert evading[0] < closest < evading[-1]
    entry = int(evading[0]) + 2
    after = int(evading[min(np.searchsorted(evading, closest + 25), evading.size - 1)])
    return {"entry": entry, "approach": (entry + closest) // 2, "closest": closest,
            "after": after}


def synthetic_state(weights, bogeys, offset_start=(0.0, 0.0)):
    """Host in trim at 3 m/s east from (0, 0, 10) plus ``offset_start``; bogeys ``(p, v)``."""
    start = np.array([offset_start[0], offset_start[1], 10.0])
    route = straight_route([0.0, 0.0, 10.0], 0.0, 600.0)
    x0, _ = MODEL.trim(start, [3.0, 0.0, 0.0])
    x_ref, u_ref = course_along(route, start, N)
    obstacles = constant_velocity([p for p, _ in bogeys], [v for _, v in bogeys], N)
    problem = OptimalControlProblem.build(MODEL, build_cost(MODEL, weights), x_ref, u_ref,
                                          obstacles)
    return problem, x0


SYNTHETIC = {
    # bogey 10 m/s head-on, 3 m to the host's left, 45 m ahead
    "head-on offset": (EVASION_WEIGHTS, [((45.0, 3.0, 10.0), (-10.0, 0.0, 0.0))]),
    # 90 degree crossing from the host's left at 10 m/s, 1 m above
    "crossing 90 deg": (EVASION_WEIGHTS, [((12.0, 30.0, 11.0), (0.0, -10.0, 0.0))]),
    # two bogeys: head-on with an offset and one overtaking from behind-right
    "two bogeys": (EVASION_WEIGHTS, [((45.0, 3.0, 10.0), (-10.0, 0.0, 0.0)),
                                     ((-20.0, -8.0, 10.5), (8.0, 1.0, 0.0))]),
    # proximity penalty only within sigma_min = 20 m, host already 2 m off course
    "head-on, within sigma_min": (EVASION_WEIGHTS.replace(proximity_radius=20.0),
                                  [((40.0, -4.0, 10.0), (-10.0, 0.0, 0.0))], (0.0, 2.0)),
}


@pytest.fixture(scope="module")
def encounter_states(head_on_run):
    states = {}
    for label, k in closed_loop_steps(head_on_run).items():
        states[f"closed loop {label} (step {k})"] = closed_loop_state(head_on_run, k)
    for name, spec in SYNTHETIC.items():
        states[name] = synthetic_state(*spec)
    return states


@pytest.fixture(scope="module")
def comparisons(encounter_states):
    """Gradient method and IPOPT (warm and cold) on every state; numbers printed with -s."""
    rows = {}
    for name, (problem, x0) in encounter_states.items():
        solver = GradientSolver(MODEL, N, generous_settings())
        gradient = solver.solve(problem, x0, problem.u_ref)  # start: hold the trim input
        warm = solve_reference(problem, x0, gradient.u)
        cold = solve_reference(problem, x0)
        rows[name] = (problem, x0, gradient, warm, cold)
    print("\nstate | J_grad | J_ipopt warm | J_ipopt cold | gap | grad it/ms | ipopt it/ms")
    for name, (_, _, gradient, warm, cold) in rows.items():
        best = min(warm.cost, cold.cost)
        print(f"{name} | {gradient.cost:.6f} | {warm.cost:.6f} | {cold.cost:.6f} | "
              f"{gradient.cost / best - 1:+.2e} | {gradient.iterations}/"
              f"{gradient.solve_time * 1e3:.1f} | {warm.iterations}/{warm.solve_time * 1e3:.0f}"
              f", {cold.iterations}/{cold.solve_time * 1e3:.0f}")
    return rows


def test_at_least_five_states_with_closed_loop_ones(encounter_states, head_on_run):
    assert len(encounter_states) >= 5
    closed = [name for name in encounter_states if name.startswith("closed loop")]
    assert len(closed) >= 3
    for name in closed:
        problem, x0 = encounter_states[name]
        assert problem.valid.all() and problem.cost.proximity_gain > 0  # EVASION, tracked
        assert np.all(np.isfinite(x0))
    # mid-evasion states are off the course, as an evasion should be
    x0 = encounter_states[next(n for n in closed if "closest" in n)][1]
    assert abs(x0[1] - head_on_run.route[0, 1]) > 2.0


def test_ipopt_optimises_the_same_problem(comparisons):
    for name, (problem, x0, _, warm, cold) in comparisons.items():
        for result in (warm, cold):
            assert isinstance(result, ReferenceResult)
            assert result.success, f"{name}: {result.status}"
            assert result.cost == pytest.approx(result.cost_check, rel=1e-6, abs=1e-9), name
            assert result.cost_check == pytest.approx(problem.cost_of(x0, result.u), rel=1e-15)
            assert result.max_defect < 1e-8
            np.testing.assert_allclose(result.x, problem.rollout(x0, result.u), rtol=0,
                                       atol=1e-12)
            assert result.u.shape == (N, MODEL.n_inputs)
            assert result.x.shape == (N + 1, MODEL.n_states)
            assert result.iterations > 0 and result.solve_time > 0


def test_gradient_method_within_one_percent_of_ipopt(comparisons):
    for name, (_, _, gradient, warm, cold) in comparisons.items():
        best = min(warm.cost, cold.cost)
        assert gradient.cost <= (1 + RELATIVE_GAP) * best + ABSOLUTE_SLACK, (
            f"{name}: gradient {gradient.cost:.6f} vs IPOPT {best:.6f}")


def test_gradient_solution_is_a_local_optimum_for_ipopt(comparisons):
    """Started at the gradient solution, IPOPT finds essentially no further decrease."""
    for name, (problem, _, gradient, warm, _) in comparisons.items():
        if problem.cost.proximity_radius > 0:
            continue  # eq. (8) within sigma_min is discontinuous: see the test below
        assert warm.cost >= gradient.cost * (1 - 1e-6) - ABSOLUTE_SLACK, name


def test_sigma_min_variant_is_solved_by_both(comparisons):
    problem, x0, gradient, warm, cold = comparisons["head-on, within sigma_min"]
    assert problem.cost.proximity_radius == 20.0
    distances = np.linalg.norm(gradient.x[:, :3] - problem.obstacles[0], axis=1)
    assert distances.min() < 20.0  # the penalty is switched on somewhere along the plan
    assert gradient.cost <= (1 + RELATIVE_GAP) * min(warm.cost, cold.cost)


def test_reference_rejects_bad_arguments(encounter_states):
    problem, x0 = encounter_states["head-on offset"]
    with pytest.raises(ValueError):
        solve_reference(problem, x0[:-1])
    with pytest.raises(ValueError):
        solve_reference(problem, x0, np.zeros((N - 1, MODEL.n_inputs)))


def test_reference_respects_input_bounds(encounter_states):
    problem, x0 = encounter_states["crossing 90 deg"]
    result = solve_reference(problem, x0, np.full((N, MODEL.n_inputs), 50.0))
    a = np.hypot(result.u[:, 0], result.u[:, 1])
    assert np.all(a <= MODEL.params.max_accel * (1 + 1e-12))
    assert np.all(result.u[:, 2:] >= MODEL.u_min[2:] - 1e-12)
    assert np.all(result.u[:, 2:] <= MODEL.u_max[2:] + 1e-12)


def test_availability_and_the_missing_casadi_message(monkeypatch, encounter_states):
    import sys

    assert ipopt_reference_available()
    problem, x0 = encounter_states["head-on offset"]
    monkeypatch.setitem(sys.modules, "casadi", None)  # import casadi now fails
    assert not ipopt_reference_available()
    with pytest.raises(ImportError, match=r"install evade\[reference\]"):
        solve_reference(problem, x0)
