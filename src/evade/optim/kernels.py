"""The compiled pieces of the indirect (costate) gradient method.

Each piece is its own kernel, tested alone:

* :func:`rollout_cost`      forward rollout of eq. (1) and the cost V of eq. (4);
* :func:`costate_gradient`  backward costate recursion and dH/du;
* :func:`solve_projected_gradient`  the iteration: direction, projection onto
  the input bounds (eq. 6), non-monotone Armijo line search, spectral
  (Barzilai-Borwein) step, stopping rules.

Shapes: ``U`` (N, m) inputs, ``X`` (N+1, n) states, ``x_ref`` (N+1, n),
``u_ref`` (N, m), ``obstacles`` (B, N+1, 3) predicted bogey positions [m],
``valid`` (B,) which of them are tracked.

The costate recursion for ``H_k = L_k(x_k, u_k) + lambda_{k+1}^T f(x_k, u_k)``::

    lambda_N = dF/dx_N
    dV/du_k  = dL_k/du_k + B_k^T lambda_{k+1}
    lambda_k = dL_k/dx_k + A_k^T lambda_{k+1},     A_k = df/dx, B_k = df/du
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import kernel
from ..clock import monotonic_ns
from ..cost import stage_cost, stage_gradient, terminal_cost, terminal_gradient, weight_arrays
from ..vehicles.base import model_project, model_step, model_vjp

STATUS_CONVERGED = 0
STATUS_MAX_ITERATIONS = 1
STATUS_TIME_BUDGET = 2
STATUS_LINE_SEARCH = 3
STATUS_MESSAGES = {
    STATUS_CONVERGED: "projected gradient or predicted decrease below tolerance",
    STATUS_MAX_ITERATIONS: "iteration limit reached",
    STATUS_TIME_BUDGET: "wall-clock budget reached",
    STATUS_LINE_SEARCH: "line search found no further decrease",
}
_HISTORY = 16  # length of the cost history of the non-monotone line search


class SolverSettings(NamedTuple):
    """Stopping rules and line-search constants (compiled-side record)."""

    max_iterations: int
    tolerance: float  # on the scaled projected-gradient infinity norm
    cost_tolerance: float  # relative first-order decrease |g^T d| / |V| below which to stop
    time_budget: float  # s; <= 0 means no budget
    armijo: float  # sufficient-decrease constant
    memory: int  # non-monotone memory (1 = monotone), at most 16
    step_min: float
    step_max: float


class Workspace(NamedTuple):
    """Preallocated arrays of one solver instance (shapes for horizon N)."""

    X: np.ndarray  # (N+1, n) states of the current iterate
    X_trial: np.ndarray  # (N+1, n)
    U_trial: np.ndarray  # (N, m)
    U_best: np.ndarray  # (N, m) best iterate of the non-monotone search
    X_best: np.ndarray  # (N+1, n)
    direction: np.ndarray  # (N, m)
    gradient: np.ndarray  # (N, m) dV/dU
    gradient_new: np.ndarray  # (N, m)
    costate: np.ndarray  # (n,)
    costate_next: np.ndarray  # (n,)
    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n, m)
    lx: np.ndarray  # (n,)
    lu: np.ndarray  # (m,)
    u_tmp: np.ndarray  # (m,)
    input_scale: np.ndarray  # (m,) typical input magnitude [input units]
    history: np.ndarray  # (16,)
    step: np.ndarray  # (1,) spectral step carried between solves


def make_workspace(n_states: int, n_inputs: int, horizon: int, input_scale) -> Workspace:
    """Allocate a :class:`Workspace` for ``horizon`` steps."""
    N, n, m = horizon, n_states, n_inputs
    return Workspace(
        X=np.zeros((N + 1, n)), X_trial=np.zeros((N + 1, n)), U_trial=np.zeros((N, m)),
        U_best=np.zeros((N, m)), X_best=np.zeros((N + 1, n)),
        direction=np.zeros((N, m)), gradient=np.zeros((N, m)), gradient_new=np.zeros((N, m)),
        costate=np.zeros(n), costate_next=np.zeros(n), A=np.zeros((n, n)), B=np.zeros((n, m)),
        lx=np.zeros(n), lu=np.zeros(m), u_tmp=np.zeros(m),
        input_scale=np.ascontiguousarray(input_scale, dtype=np.float64),
        history=np.zeros(_HISTORY), step=np.ones(1),
    )


@kernel
def rollout_cost(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X):
    """Roll eq. (1) forward from ``x0`` under ``U`` into ``X``; return V of eq. (4)."""
    N = U.shape[0]
    q, r, qf = weight_arrays(cost)
    X[0, :] = x0
    value = 0.0
    for k in range(N):
        value += stage_cost(cost, q, r, X, U, x_ref, u_ref, obstacles, valid, k)
        model_step(model, X[k], U[k], X[k + 1])
    value += terminal_cost(cost, qf, X, x_ref, obstacles, valid, N)
    return value


@kernel
def costate_gradient(model, cost, X, U, x_ref, u_ref, obstacles, valid, work, gradient):
    """Backward costate recursion; write dV/dU (N, m) into ``gradient``."""
    N = U.shape[0]
    n = X.shape[1]
    m = U.shape[1]
    lam = work.costate
    lam_next = work.costate_next
    A = work.A
    B = work.B
    lx = work.lx
    lu = work.lu
    q, r, qf = weight_arrays(cost)
    terminal_gradient(cost, qf, X, x_ref, obstacles, valid, N, lam_next)
    for k in range(N - 1, -1, -1):
        stage_gradient(cost, q, r, X, U, x_ref, u_ref, obstacles, valid, k, lx, lu)
        # lam = A^T lam_next + dL/dx,  dV/du_k = B^T lam_next + dL/du
        model_vjp(model, X[k], U[k], lam_next, lam, work.u_tmp, A, B)
        for j in range(m):
            gradient[k, j] = lu[j] + work.u_tmp[j]
        for c in range(n):
            lam_next[c] = lam[c] + lx[c]


@kernel
def project_inputs(model, U):
    """Saturate every row of ``U`` (N, m) in place (eq. 6)."""
    for k in range(U.shape[0]):
        model_project(model, U[k])


@kernel
def shift_inputs(U):
    """Warm start: shift ``U`` one step earlier, repeating the last input."""
    N = U.shape[0]
    for k in range(N - 1):
        U[k, :] = U[k + 1, :]


@kernel
def solve_projected_gradient(model, cost, settings, x0, x_ref, u_ref, obstacles, valid, U, work):
    """Minimise V(U) of eq. (4) over admissible inputs, starting from ``U``.

    ``U`` (N, m) is the initial guess on entry and the best solution found on
    exit; it is always within the input bounds. Returns ``(cost, iterations,
    status, projected_gradient_norm, elapsed_s)``.
    """
    start = monotonic_ns()
    N = U.shape[0]
    m = U.shape[1]
    scale = work.input_scale
    X = work.X
    G = work.gradient
    D = work.direction
    u_tmp = work.u_tmp
    project_inputs(model, U)
    value = rollout_cost(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X)
    costate_gradient(model, cost, X, U, x_ref, u_ref, obstacles, valid, work, G)
    memory = max(1, min(settings.memory, _HISTORY))
    history = work.history
    for h in range(memory):
        history[h] = value
    step = min(max(work.step[0], settings.step_min), settings.step_max)
    best = value
    best_is_current = True  # otherwise work.U_best / X_best hold the best iterate
    status = STATUS_MAX_ITERATIONS
    pg_norm = np.inf
    iterations = 0
    while True:
        # Stationarity measure and spectral projected-gradient direction, in
        # inputs scaled by their typical magnitude.
        pg_norm = 0.0
        slope = 0.0
        for k in range(N):
            for j in range(m):
                u_tmp[j] = U[k, j] - scale[j] * scale[j] * G[k, j]
            model_project(model, u_tmp)
            for j in range(m):
                pg_norm = max(pg_norm, abs(u_tmp[j] - U[k, j]) / scale[j])
            for j in range(m):
                u_tmp[j] = U[k, j] - step * scale[j] * scale[j] * G[k, j]
            model_project(model, u_tmp)
            for j in range(m):
                D[k, j] = u_tmp[j] - U[k, j]
                slope += G[k, j] * D[k, j]
        if pg_norm <= settings.tolerance or -slope <= settings.cost_tolerance * abs(value):
            status = STATUS_CONVERGED
            break
        if iterations >= settings.max_iterations:
            status = STATUS_MAX_ITERATIONS
            break
        if settings.time_budget > 0.0 and (monotonic_ns() - start) * 1e-9 >= settings.time_budget:
            status = STATUS_TIME_BUDGET
            break
        reference = history[0]
        for h in range(1, memory):
            reference = max(reference, history[h])
        alpha = 1.0
        accepted = False
        trial = 0.0
        while alpha > 1e-12:
            for k in range(N):
                for j in range(m):
                    work.U_trial[k, j] = U[k, j] + alpha * D[k, j]
            trial = rollout_cost(model, cost, x0, work.U_trial, x_ref, u_ref, obstacles,
                                 valid, work.X_trial)
            if trial <= reference + settings.armijo * alpha * slope:
                accepted = True
                break
            # safeguarded quadratic interpolation of the step
            denominator = 2.0 * (trial - value - alpha * slope)
            new_alpha = -slope * alpha * alpha / denominator if denominator > 0.0 else 0.5 * alpha
            alpha = min(max(new_alpha, 0.1 * alpha), 0.5 * alpha)
        if not accepted or slope >= 0.0:
            status = STATUS_LINE_SEARCH
            break
        iterations += 1
        costate_gradient(model, cost, work.X_trial, work.U_trial, x_ref, u_ref, obstacles,
                         valid, work, work.gradient_new)
        ss = 0.0
        sy = 0.0
        for k in range(N):
            for j in range(m):
                s = work.U_trial[k, j] - U[k, j]
                y = work.gradient_new[k, j] - G[k, j]
                ss += (s / scale[j]) ** 2
                sy += s * y
        step = settings.step_max if sy <= 0.0 else min(max(ss / sy, settings.step_min),
                                                       settings.step_max)
        if trial > best and best_is_current:
            work.U_best[:, :] = U
            work.X_best[:, :] = X
            best_is_current = False
        U[:, :] = work.U_trial
        X[:, :] = work.X_trial
        G[:, :] = work.gradient_new
        value = trial
        if value <= best:
            best = value
            best_is_current = True
        history[iterations % memory] = value
    if not best_is_current:
        U[:, :] = work.U_best
        X[:, :] = work.X_best
        value = best
    work.step[0] = step
    elapsed = (monotonic_ns() - start) * 1e-9
    return value, iterations, status, pg_norm, elapsed
