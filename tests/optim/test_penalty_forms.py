"""The horizon loops come in one compiled copy per penalty form (:func:`evade.cost.is_shaped`):
the paper's G form and the volume-shaped one. Each copy must compute the cost the stage
kernels define, and the costate gradient of that cost, for its own form."""

from __future__ import annotations

import numpy as np
import pytest
from test_gradient import (  # tests/optim is on sys.path (pytest prepend mode)
    CROSSING,
    HEAD_ON,
    MODEL,
    PENALISED,
    assert_gradient_close,
    fd_gradient,
    make_problem,
    random_inputs,
)

from evade.cost import evaluate_stage, evaluate_terminal, is_shaped
from evade.optim.kernels import (
    costate_gradient,
    costate_gradient_kept_into,
    make_workspace,
    rollout_cost,
    rollout_cost_keeping,
)
from evade.optim.solver import OptimalControlProblem

# the daa profile's grown sNMAC cylinder, its inflation and its collision sphere
SHAPED = PENALISED.replace(volume_extent=(15.24 * 1.35, 4.572 * 1.35), volume_power=2.0,
                           inflation=0.25, sphere_weight=0.1, proximity_gain=600.0)
FORMS = {"G form": PENALISED, "volume-shaped": SHAPED}


def _problem(weights, horizon=60):
    """Two bogeys; with the shaped form, their predictions carry growing 1-sigma spreads."""
    problem, x0 = make_problem(weights, (HEAD_ON, CROSSING), horizon)
    obstacles = np.zeros(problem.obstacles.shape[:2] + (5,))
    obstacles[:, :, :3] = problem.obstacles
    obstacles[:, :, 3] = 0.5 + 0.05 * np.arange(horizon + 1)  # sigma_h [m]
    obstacles[:, :, 4] = 0.2 + 0.02 * np.arange(horizon + 1)  # sigma_z [m]
    problem = OptimalControlProblem.build(MODEL, problem.cost, problem.x_ref, problem.u_ref,
                                          obstacles)
    return problem, x0


def test_is_shaped_tells_the_forms_apart():
    assert not is_shaped(_problem(PENALISED)[0].cost)
    assert is_shaped(_problem(SHAPED)[0].cost)


@pytest.mark.parametrize("form", list(FORMS))
def test_the_rollout_cost_is_the_sum_of_the_stage_kernels(form):
    problem, x0 = _problem(FORMS[form])
    rng = np.random.default_rng(7)
    for _ in range(3):
        U = random_inputs(rng, problem.horizon)
        X = problem.rollout(x0, U)
        total = 0.0
        for k in range(problem.horizon):
            total += evaluate_stage(problem.cost, X[k], U[k], problem.x_ref[k],
                                    problem.u_ref[k], problem.obstacles, problem.valid, k)[0]
        total += evaluate_terminal(problem.cost, X[-1], problem.x_ref[-1], problem.obstacles,
                                   problem.valid, problem.horizon)[0]
        assert problem.cost_of(x0, U) == pytest.approx(total, rel=1e-12)


def test_the_two_forms_give_different_costs():
    # a copy compiled for the wrong form would give the other form's cost
    shaped, x0 = _problem(SHAPED)
    g_form = OptimalControlProblem.build(MODEL, _problem(PENALISED)[0].cost, shaped.x_ref,
                                         shaped.u_ref, shaped.obstacles)
    U = random_inputs(np.random.default_rng(3), shaped.horizon)
    assert abs(shaped.cost_of(x0, U) - g_form.cost_of(x0, U)) > 1e-3 * abs(g_form.cost_of(x0, U))


@pytest.mark.parametrize("form", list(FORMS))
def test_the_costate_gradient_of_each_form_matches_finite_differences(form):
    problem, x0 = _problem(FORMS[form])
    rng = np.random.default_rng(11)
    U = random_inputs(rng, problem.horizon)
    analytic = problem.gradient_of(x0, U)
    numeric = fd_gradient(lambda V: problem.cost_of(x0, V), U, 1e-6)
    assert np.all(np.isfinite(analytic))
    assert_gradient_close(analytic, numeric, value=problem.cost_of(x0, U), h=1e-6)


KEPT_CASES = {
    "G form": (PENALISED, (True, True)),
    "volume-shaped": (SHAPED, (True, True)),
    "volume-shaped, one bogey not tracked": (SHAPED, (False, True)),
    "volume-shaped, cut off at 25 m": (SHAPED.replace(proximity_radius=25.0), (True, True)),
}


@pytest.mark.parametrize("case", list(KEPT_CASES))
def test_the_kept_partials_give_the_same_cost_and_gradient_to_the_bit(case):
    # the solver's rollouts keep the shaped penalty's partials for the costate pass that
    # follows; that pair must compute exactly what the separate pair computes
    weights, tracked = KEPT_CASES[case]
    problem, x0 = _problem(weights)
    valid = np.array(tracked)
    params, cost = problem.model.params, problem.cost
    data = (problem.x_ref, problem.u_ref, problem.obstacles, valid)
    n, m, N = problem.model.n_states, problem.model.n_inputs, problem.horizon
    rng = np.random.default_rng(5)
    for _ in range(3):
        U = random_inputs(rng, N)
        work = make_workspace(n, m, N, np.ones(m))
        X = np.empty((N + 1, n))
        value = rollout_cost(params, cost, x0, U, *data, X)
        gradient = np.empty((N, m))
        costate_gradient(params, cost, X, U, *data, work, gradient)
        # stale values in the buffer must not leak into the gradient
        partials = np.full((problem.obstacles.shape[0], N + 1, 3), np.nan)
        X_kept = np.empty((N + 1, n))
        value_kept = rollout_cost_keeping(params, cost, x0, U, *data, X_kept, partials)
        gradient_kept = np.empty((N, m))
        costate_gradient_kept_into(params, cost, X_kept, U, *data, work.costate,
                                   work.costate_next, work.A, work.B, work.lx, work.lu,
                                   work.u_tmp, partials, gradient_kept)
        assert value_kept == value
        assert np.array_equal(X_kept, X)
        assert np.array_equal(gradient_kept, gradient)
        assert np.abs(gradient).max() > 0.0
