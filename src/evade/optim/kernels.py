"""The compiled pieces of the indirect (costate) gradient method.

Each piece is its own kernel, tested alone:

* :func:`rollout_cost`      forward rollout of eq. (1) and the cost V of eq. (4);
* :func:`costate_gradient`  backward costate recursion and dH/du (its scratch
  arrays one by one: :func:`costate_gradient_into`);
* :func:`solve_projected_gradient`  the iteration: direction, projection onto
  the input bounds (eq. 6), non-monotone Armijo line search, spectral
  (Barzilai-Borwein) step, stopping rules;
* :func:`diagonal_metric`   the optional per-step diagonal preconditioner
  (``SolverSettings.preconditioner``).

Shapes: ``U`` (N, m) inputs, ``X`` (N+1, n) states, ``x_ref`` (N+1, n),
``u_ref`` (N, m), ``obstacles`` (B, N+1, 3) predicted bogey positions [m],
``valid`` (B,) which of them are tracked.

The costate recursion for ``H_k = L_k(x_k, u_k) + lambda_{k+1}^T f(x_k, u_k)``::

    lambda_N = dF/dx_N
    dV/du_k  = dL_k/du_k + B_k^T lambda_{k+1}
    lambda_k = dL_k/dx_k + A_k^T lambda_{k+1},     A_k = df/dx, B_k = df/du

Stop statuses, shared with the second-order solver (:mod:`evade.optim.ddp`), are
in one table, :data:`STATUS_TABLE` (code, name, message). Only the
stationarity test reports ``converged``: the scaled projected-gradient norm of
the *returned* inputs (:func:`projected_gradient_norm`) at or below the
tolerance. Non-finite data never reach a comparison unchecked: the warm start
is sanitised (:func:`sanitize_inputs`) and a non-finite ``x0``, cost or
gradient ends the solve with ``STATUS_NONFINITE``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..clock import monotonic_ns
from ..cost import (
    input_count,
    is_shaped,
    no_partials,
    stage_cost,
    stage_gradient,
    state_count,
    terminal_cost,
    terminal_gradient,
    weight_arrays,
)
from ..vehicles.base import model_expansion, model_project, model_step, model_vjp

STATUS_CONVERGED = 0
STATUS_MAX_ITERATIONS = 1
STATUS_TIME_BUDGET = 2
STATUS_LINE_SEARCH = 3
STATUS_SMALL_DECREASE = 4
STATUS_NONFINITE = 5
# The one table of stop statuses, shared by every solver: (code, name, message).
STATUS_TABLE = (
    (STATUS_CONVERGED, "converged",
     "stationary: scaled projected gradient at or below the tolerance"),
    (STATUS_MAX_ITERATIONS, "max_iterations", "iteration limit reached"),
    (STATUS_TIME_BUDGET, "time_budget", "wall-clock budget reached; best iterate returned"),
    (STATUS_LINE_SEARCH, "line_search", "line search found no further decrease"),
    (STATUS_SMALL_DECREASE, "small_decrease",
     "predicted relative decrease of the next step below the cost tolerance"),
    (STATUS_NONFINITE, "nonfinite",
     "non-finite state, input, cost or gradient; finite admissible inputs returned"),
)
STATUS_MESSAGES = {code: message for code, _, message in STATUS_TABLE}
STATUS_NAMES = {code: name for code, name, _ in STATUS_TABLE}
_HISTORY = 16  # length of the cost history of the non-monotone line search
PRECONDITIONER_NONE = 0
PRECONDITIONER_DIAGONAL = 1
PRECONDITIONERS = {"none": PRECONDITIONER_NONE, "diagonal": PRECONDITIONER_DIAGONAL}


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
    preconditioner: int = PRECONDITIONER_NONE  # gradient method: PRECONDITIONERS
    curvature_below: float = 0.5  # DDP: scaled projected-gradient norm below which the
    #   dynamics' second-order term is used (:mod:`evade.optim.ddp`)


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
    metric: np.ndarray  # (N, m) per-step input metric of the diagonal preconditioner
    input_group: np.ndarray  # (m,) int: inputs coupled by eq. (6) share a group


def make_workspace(n_states: int, n_inputs: int, horizon: int, input_scale,
                   input_groups=None) -> Workspace:
    """Allocate a :class:`Workspace` for ``horizon`` steps.

    ``input_groups`` (m,) ints: inputs whose admissible set of eq. (6) is coupled (the
    rotorcraft's acceleration disk) must share a group, so that the diagonal
    preconditioner scales them alike and the projection stays exact in its metric.
    ``None`` puts all inputs in one group (always safe).
    """
    N, n, m = horizon, n_states, n_inputs
    groups = np.zeros(m, dtype=np.int64) if input_groups is None else np.ascontiguousarray(
        input_groups, dtype=np.int64)
    if groups.shape != (m,):
        raise ValueError(f"input_groups must have {m} entries")
    return Workspace(
        X=np.zeros((N + 1, n)), X_trial=np.zeros((N + 1, n)), U_trial=np.zeros((N, m)),
        U_best=np.zeros((N, m)), X_best=np.zeros((N + 1, n)),
        direction=np.zeros((N, m)), gradient=np.zeros((N, m)), gradient_new=np.zeros((N, m)),
        costate=np.zeros(n), costate_next=np.zeros(n), A=np.zeros((n, n)), B=np.zeros((n, m)),
        lx=np.zeros(n), lu=np.zeros(m), u_tmp=np.zeros(m),
        input_scale=np.ascontiguousarray(input_scale, dtype=np.float64),
        history=np.zeros(_HISTORY), step=np.ones(1), metric=np.ones((N, m)),
        input_group=groups,
    )


@inline_kernel
def _rollout_pass(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound, shaped,
                  partials, keep):
    """:func:`rollout_cost`, stopping with ``inf`` once the running sum exceeds ``bound``
    (``shaped``: a literal, :func:`evade.cost.is_shaped`; ``keep``, a literal: write the
    shaped penalty's partials into ``partials``, :func:`rollout_cost_keeping`)."""
    N = U.shape[0]
    q, r, qf = weight_arrays(cost)
    X[0, :] = x0
    value = 0.0
    for k in range(N):
        value += stage_cost(cost, q, r, X, U, x_ref, u_ref, obstacles, valid, k, shaped,
                            partials, keep)
        if value > bound:
            return np.inf
        model_step(model, X[k], U[k], X[k + 1])
    value += terminal_cost(cost, qf, X, x_ref, obstacles, valid, N, shaped, partials, keep)
    return np.inf if value > bound else value


# one kernel per penalty form, each inlining its pass once (module :mod:`evade.cost`)
@kernel
def _rollout_shaped(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound):
    return _rollout_pass(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound, True,
                         no_partials(), False)


@kernel
def _rollout_shaped_keeping(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, partials):
    return _rollout_pass(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, np.inf, True,
                         partials, True)


@kernel
def _rollout_g_form(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound):
    return _rollout_pass(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound, False,
                         no_partials(), False)


@kernel
def _rollout(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound):
    """:func:`_rollout_pass` compiled once per penalty form (:mod:`evade.cost`)."""
    if is_shaped(cost):
        return _rollout_shaped(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound)
    return _rollout_g_form(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound)


@kernel
def rollout_cost(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X):
    """Roll eq. (1) forward from ``x0`` under ``U`` into ``X``; return V of eq. (4)."""
    return _rollout(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, np.inf)


@kernel
def rollout_cost_keeping(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, partials):
    """:func:`rollout_cost`, keeping the shaped penalty's partials in ``partials`` (I, N+1,
    3) for :func:`costate_gradient_kept_into` on this ``X`` and ``U``: the solver's
    rollouts, whose trajectory the costate pass visits next. With the paper's G form
    nothing is kept: its partials are a few products, with no power to save (not
    measured)."""
    if is_shaped(cost):
        return _rollout_shaped_keeping(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X,
                                       partials)
    return _rollout_g_form(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, np.inf)


@kernel
def rollout_cost_within(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound):
    """:func:`rollout_cost`, but ``inf`` as soon as the cost is known to exceed ``bound``
    (every term of eq. (5) is non-negative, so the running sum only grows); ``X`` is
    then complete only up to the step reached. Comparing candidates against the best so
    far, this picks the same one as full rollouts, with less work."""
    return _rollout(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, bound)


@kernel
def costate_gradient(model, cost, X, U, x_ref, u_ref, obstacles, valid, work, gradient):
    """Backward costate recursion; write dV/dU (N, m) into ``gradient`` (scratch from
    ``work``: :func:`costate_gradient_into` with its arrays)."""
    costate_gradient_into(model, cost, X, U, x_ref, u_ref, obstacles, valid, work.costate,
                          work.costate_next, work.A, work.B, work.lx, work.lu, work.u_tmp,
                          gradient)


@inline_kernel
def _costate_pass(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A, B, lx,
                  lu, u_tmp, gradient, shaped, partials, kept):
    """:func:`costate_gradient_into` for one penalty form (``shaped``, a literal; ``kept``,
    a literal: the shaped penalty's partials read from ``partials``)."""
    N = U.shape[0]
    n = state_count(cost)
    m = input_count(cost)
    q, r, qf = weight_arrays(cost)
    terminal_gradient(cost, qf, X, x_ref, obstacles, valid, N, lam_next, shaped, partials,
                      kept)
    for k in range(N - 1, -1, -1):
        stage_gradient(cost, q, r, X, U, x_ref, u_ref, obstacles, valid, k, lx, lu, shaped,
                       partials, kept)
        # lam = A^T lam_next + dL/dx,  dV/du_k = B^T lam_next + dL/du
        model_vjp(model, X[k], U[k], lam_next, lam, u_tmp, A, B)
        for j in range(m):
            gradient[k, j] = lu[j] + u_tmp[j]
        for c in range(n):
            lam_next[c] = lam[c] + lx[c]


@kernel
def _costate_shaped(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A, B,
                    lx, lu, u_tmp, gradient):
    _costate_pass(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A, B, lx,
                  lu, u_tmp, gradient, True, no_partials(), False)


@kernel
def _costate_shaped_kept(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A,
                         B, lx, lu, u_tmp, partials, gradient):
    _costate_pass(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A, B, lx,
                  lu, u_tmp, gradient, True, partials, True)


@kernel
def _costate_g_form(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A, B,
                    lx, lu, u_tmp, gradient):
    _costate_pass(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A, B, lx,
                  lu, u_tmp, gradient, False, no_partials(), False)


@kernel
def costate_gradient_into(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next,
                          A, B, lx, lu, u_tmp, gradient):
    """:func:`costate_gradient` with its scratch arrays passed one by one: the solvers'
    iterations call this form, since numba counts a reference to every array of a
    workspace record on each call that receives the record."""
    if is_shaped(cost):
        _costate_shaped(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A, B,
                        lx, lu, u_tmp, gradient)
    else:
        _costate_g_form(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A, B,
                        lx, lu, u_tmp, gradient)


@kernel
def costate_gradient_kept_into(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam,
                               lam_next, A, B, lx, lu, u_tmp, partials, gradient):
    """:func:`costate_gradient_into` on the ``X`` and ``U`` of the last
    :func:`rollout_cost_keeping`, reading the shaped penalty's partials it kept in
    ``partials`` instead of evaluating the penalty again (the same bits, less work)."""
    if is_shaped(cost):
        _costate_shaped_kept(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next,
                             A, B, lx, lu, u_tmp, partials, gradient)
    else:
        _costate_g_form(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam, lam_next, A, B,
                        lx, lu, u_tmp, gradient)


@kernel
def project_inputs(model, U):
    """Saturate every row of ``U`` (N, m) in place (eq. 6)."""
    for k in range(U.shape[0]):
        model_project(model, U[k])


@inline_kernel
def copy_into(dst, src):
    """``dst[...] = src`` for two C-contiguous arrays of the same size, element by element
    over their flat views (numba's slice assignment, which broadcasts, is about three
    times slower on the solver's (N, m) and (N + 1, n) arrays)."""
    if dst.size != src.size:
        raise ValueError("copy_into: the arrays differ in size")
    to = dst.reshape(-1)
    source = src.reshape(-1)
    for i in range(to.shape[0]):
        to[i] = source[i]


@kernel
def shift_inputs(U):
    """Warm start: shift ``U`` one step earlier, repeating the last input."""
    for k in range(U.shape[0] - 1):
        for j in range(U.shape[1]):
            U[k, j] = U[k + 1, j]


@kernel
def all_finite(a):
    """True when every entry of the array ``a`` is finite."""
    for value in a.ravel():
        if not np.isfinite(value):
            return False
    return True


@kernel
def sanitize_inputs(model, U, u_ref):
    """Make ``U`` (N, m) finite and admissible in place; return whether it was finite.

    A non-finite entry is replaced by the reference input ``u_ref`` (N, m) of the
    same step (the trim flight on the course; 0 where that is not finite either),
    then every row is projected onto the admissible set (eq. 6).
    """
    finite = True
    for k in range(U.shape[0]):
        for j in range(U.shape[1]):
            if not np.isfinite(U[k, j]):
                finite = False
                U[k, j] = u_ref[k, j] if np.isfinite(u_ref[k, j]) else 0.0
        model_project(model, U[k])
    return finite


@kernel
def projected_gradient_norm(model, U, G, scale, u_tmp):
    """Stationarity measure: ``max |P(u - S^2 g) - u| / S`` over steps and inputs.

    ``G`` (N, m) is dV/dU at ``U`` (N, m), ``scale`` (m,) the input scale ``S``
    [input units], ``u_tmp`` (m,) scratch; ``P`` is the projection of eq. (6).
    Zero exactly at a first-order stationary point of the constrained problem;
    NaN-safe (returns inf if ``G`` is not finite).
    """
    norm = 0.0
    for k in range(U.shape[0]):
        for j in range(U.shape[1]):
            if not np.isfinite(G[k, j]):
                return np.inf
            u_tmp[j] = U[k, j] - scale[j] * scale[j] * G[k, j]
        model_project(model, u_tmp)
        for j in range(U.shape[1]):
            norm = max(norm, abs(u_tmp[j] - U[k, j]) / scale[j])
    return norm


@kernel
def start_inputs(model, x0, U, u_ref):
    """Common entry check of the solvers: return ``(ok, status)``.

    Sanitises ``U`` (:func:`sanitize_inputs`); ``ok`` is False, with status
    ``STATUS_NONFINITE``, when ``x0`` or the warm start ``U`` was not finite.
    """
    finite = sanitize_inputs(model, U, u_ref)
    for i in range(x0.shape[0]):
        if not np.isfinite(x0[i]):
            finite = False
    return finite, STATUS_NONFINITE if not finite else STATUS_MAX_ITERATIONS


@kernel
def nonfinite_start(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X):
    """States and cost reported after a non-finite start: NaN when ``x0`` is not finite."""
    if all_finite(x0):
        return rollout_cost(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X)
    X[:, :] = np.nan
    return np.nan


@kernel
def diagonal_metric(model, cost, X, U, scale, groups, metric):
    """Per-step diagonal preconditioner of the gradient method, written into ``metric``.

    ``h[k, j] = r_j + b_j^T S_{k+1} b_j`` is the diagonal of the Hessian of the
    quadratic terms of eq. (5) (Q, R, Q_F) with respect to input ``j`` at step
    ``k``, condensed through the dynamics linearised along ``X`` (N+1, n) under
    ``U`` (N, m): ``S_N = Q_F``, ``S_k = Q + A_k^T S_{k+1} A_k`` (the proximity
    penalty is left out: its curvature changes sign). An input's effect on the
    rest of the horizon falls with the steps left, so ``h`` falls along the
    horizon (for the horizontal acceleration of the benchmark's problems, by 4x
    over N = 100 and 75x over N = 400), and it differs between inputs.

    In the scaled inputs (``scale`` (m,), :func:`evade.optim.solver.input_scale`)
    ``c = h S^2``, taken as its largest member over each group of ``groups``
    (m,) (coupled inputs need one metric for the projection of eq. (6) to stay
    exact), floored at 1e-12 of its largest value and divided by its geometric
    mean. ``metric[k, j] = S_j^2 / c[k, j]`` [input units^2, as ``S_j^2``]
    replaces ``S_j^2`` in the direction ``P(u - step metric g) - u``.
    """
    N = U.shape[0]
    m = input_count(cost)
    n = state_count(cost)
    q, r, qf = weight_arrays(cost)
    S = np.zeros((n, n))
    Hxx = np.empty((n, n))
    W = np.empty((n, n))
    A = np.empty((n, n))
    Bm = np.empty((n, m))
    Huu = np.empty((m, m))
    Hux = np.empty((m, n))
    vx = np.zeros(n)
    gx = np.empty(n)
    gu = np.empty(m)
    for i in range(n):
        S[i, i] = qf[i]
    largest = 0.0
    for k in range(N - 1, -1, -1):
        model_expansion(model, X[k], U[k], vx, S, gx, gu, Hxx, Huu, Hux, A, Bm, W)
        for j in range(m):
            metric[k, j] = (r[j] + Huu[j, j]) * scale[j] * scale[j]
        for j in range(m):  # one value per group: the largest
            for i in range(m):
                if groups[i] == groups[j] and metric[k, i] > metric[k, j]:
                    metric[k, j] = metric[k, i]
        for j in range(m):
            if np.isfinite(metric[k, j]):
                largest = max(largest, metric[k, j])
        for i in range(n):
            for c in range(n):
                S[i, c] = Hxx[i, c]
            S[i, i] += q[i]
    if not largest > 0.0 or not np.isfinite(largest):
        for k in range(N):  # nothing to scale by: the plain metric S^2
            for j in range(m):
                metric[k, j] = scale[j] * scale[j]
        return
    floor = 1e-12 * largest
    log_sum = 0.0
    for k in range(N):
        for j in range(m):
            value = metric[k, j]
            if not value >= floor:  # also NaN
                value = floor
            metric[k, j] = value
            log_sum += np.log(value)
    mean = np.exp(log_sum / (N * m))
    for k in range(N):
        for j in range(m):
            metric[k, j] = scale[j] * scale[j] * mean / metric[k, j]


@kernel
def solve_projected_gradient(model, cost, settings, x0, x_ref, u_ref, obstacles, valid, U, work):
    """Minimise V(U) of eq. (4) over admissible inputs, starting from ``U``.

    ``U`` (N, m) is the initial guess on entry and the best solution found on
    exit; it is always finite and within the input bounds. Returns ``(cost,
    iterations, status, projected_gradient_norm, elapsed_s)``; the cost and
    the projected-gradient norm are those of the returned ``U``.

    Statuses (``STATUS_TABLE``): converged only when the scaled projected
    gradient is at or below ``settings.tolerance``; the predicted-decrease
    stop (``STATUS_SMALL_DECREASE``) is tested only from the first iteration
    on, with this solve's own spectral step, so the step carried over from the
    previous solve cannot end a solve unchecked. Non-finite ``x0`` or warm
    start: ``STATUS_NONFINITE`` at once, ``U`` the sanitised warm start
    (:func:`sanitize_inputs`), cost NaN when ``x0`` is not finite (else the
    cost of that ``U``, possibly NaN), norm inf. A non-finite cost or gradient
    met during the solve: ``STATUS_NONFINITE`` with the best finite iterate.

    ``settings.preconditioner``: ``PRECONDITIONER_DIAGONAL`` replaces the metric
    ``S^2`` of the direction and of the spectral step by :func:`diagonal_metric`,
    computed once at the start unless the start is already stationary; the
    stationarity test keeps ``S``.

    Each rollout keeps the shaped penalty's partials (:func:`rollout_cost_keeping`), and
    the costate pass on that rollout's trajectory reads them
    (:func:`costate_gradient_kept_into`): the same results, to the bit, with the
    penalty evaluated once per iteration.
    """
    start = monotonic_ns()
    N = U.shape[0]
    m = input_count(cost)
    scale = work.input_scale
    X = work.X
    G = work.gradient
    D = work.direction
    u_tmp = work.u_tmp
    costate = work.costate
    costate_next = work.costate_next
    jac_a = work.A
    jac_b = work.B
    lx = work.lx
    lu = work.lu
    ok, status = start_inputs(model, x0, U, u_ref)
    if not ok:
        value = nonfinite_start(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X)
        return value, 0, status, np.inf, (monotonic_ns() - start) * 1e-9
    # the shaped penalty's partials of the last rollout, read by the costate pass that
    # follows it on the same trajectory
    partials = np.empty((obstacles.shape[0], N + 1, 3))
    value = rollout_cost_keeping(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X,
                                 partials)
    pg_norm = np.inf
    if not np.isfinite(value):
        return value, 0, STATUS_NONFINITE, pg_norm, (monotonic_ns() - start) * 1e-9
    costate_gradient_kept_into(model, cost, X, U, x_ref, u_ref, obstacles, valid, costate,
                               costate_next, jac_a, jac_b, lx, lu, u_tmp, partials, G)
    if not all_finite(G):
        return value, 0, STATUS_NONFINITE, pg_norm, (monotonic_ns() - start) * 1e-9
    precondition = settings.preconditioner == PRECONDITIONER_DIAGONAL
    metric = work.metric
    if precondition and projected_gradient_norm(model, U, G, scale, u_tmp) > \
            settings.tolerance:
        # only when the solve will iterate (a stationary warm start stops at once)
        diagonal_metric(model, cost, X, U, scale, work.input_group, metric)
    memory = max(1, min(settings.memory, _HISTORY))
    history = work.history
    for h in range(memory):
        history[h] = value
    step = work.step[0]
    if not np.isfinite(step):
        step = 1.0
    step = min(max(step, settings.step_min), settings.step_max)
    best = value
    best_is_current = True  # otherwise work.U_best / X_best hold the best iterate
    status = STATUS_MAX_ITERATIONS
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
            if precondition:
                for j in range(m):
                    u_tmp[j] = U[k, j] - step * metric[k, j] * G[k, j]
            else:
                for j in range(m):
                    u_tmp[j] = U[k, j] - step * scale[j] * scale[j] * G[k, j]
            model_project(model, u_tmp)
            for j in range(m):
                D[k, j] = u_tmp[j] - U[k, j]
                slope += G[k, j] * D[k, j]
        stop = -1
        if pg_norm <= settings.tolerance:
            stop = STATUS_CONVERGED
        elif iterations >= 1 and -slope <= settings.cost_tolerance * abs(value):
            stop = STATUS_SMALL_DECREASE
        if stop >= 0 and not best_is_current:
            # the claim must hold for the iterate returned: go back to the best one
            # and go on from there with a monotone search
            copy_into(U, work.U_best)
            copy_into(X, work.X_best)
            value = best
            best_is_current = True
            memory = 1
            history[0] = value
            costate_gradient_into(model, cost, X, U, x_ref, u_ref, obstacles, valid,
                                  costate, costate_next, jac_a, jac_b, lx, lu, u_tmp, G)
            continue
        if stop >= 0:
            status = stop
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
        finite = True
        trial = 0.0
        while alpha > 1e-12:
            for k in range(N):
                for j in range(m):
                    work.U_trial[k, j] = U[k, j] + alpha * D[k, j]
            trial = rollout_cost_keeping(model, cost, x0, work.U_trial, x_ref, u_ref,
                                         obstacles, valid, work.X_trial, partials)
            if not np.isfinite(trial):
                finite = False
                break
            if trial <= reference + settings.armijo * alpha * slope:
                accepted = True
                break
            # safeguarded quadratic interpolation of the step
            denominator = 2.0 * (trial - value - alpha * slope)
            new_alpha = -slope * alpha * alpha / denominator if denominator > 0.0 else 0.5 * alpha
            alpha = min(max(new_alpha, 0.1 * alpha), 0.5 * alpha)
        if not finite:
            status = STATUS_NONFINITE
            break
        if not accepted or slope >= 0.0:
            status = STATUS_LINE_SEARCH
            break
        # the accepted trial was the last rollout
        costate_gradient_kept_into(model, cost, work.X_trial, work.U_trial, x_ref, u_ref,
                                   obstacles, valid, costate, costate_next, jac_a, jac_b, lx,
                                   lu, u_tmp, partials, work.gradient_new)
        if not all_finite(work.gradient_new):
            status = STATUS_NONFINITE
            break
        iterations += 1
        ss = 0.0
        sy = 0.0
        for k in range(N):
            for j in range(m):
                s = work.U_trial[k, j] - U[k, j]
                y = work.gradient_new[k, j] - G[k, j]
                if precondition:
                    ss += s * s / metric[k, j]
                else:
                    ss += (s / scale[j]) ** 2
                sy += s * y
        step = settings.step_max if sy <= 0.0 else min(max(ss / sy, settings.step_min),
                                                       settings.step_max)
        if trial > best and best_is_current:
            copy_into(work.U_best, U)
            copy_into(work.X_best, X)
            best_is_current = False
        copy_into(U, work.U_trial)
        copy_into(X, work.X_trial)
        copy_into(G, work.gradient_new)
        value = trial
        if value <= best:
            best = value
            best_is_current = True
        history[iterations % memory] = value
    if not best_is_current:
        copy_into(U, work.U_best)
        copy_into(X, work.X_best)
        value = best
        # the reported stationarity measure belongs to the returned iterate
        costate_gradient_into(model, cost, X, U, x_ref, u_ref, obstacles, valid, costate,
                              costate_next, jac_a, jac_b, lx, lu, u_tmp, G)
        pg_norm = projected_gradient_norm(model, U, G, scale, u_tmp)
    work.step[0] = step
    elapsed = (monotonic_ns() - start) * 1e-9
    return value, iterations, status, pg_norm, elapsed
