"""A second-order solver of the same problem: control-limited iLQR / DDP, compiled.

The problem is that of :mod:`evade.optim.kernels`: minimise ``V(U)`` of eq. (4)
over inputs projected onto their admissible set (eq. 6). The method is the
control-limited differential dynamic programming of Tassa, Mansard & Todorov
(2014, "Control-limited differential dynamic programming", ICRA), with the
exact second derivatives of the cost (:mod:`evade.cost_second_order`) and the
second derivatives of f (for this model only the curvature of the quadratic
drag, the model's ``curvature`` kernel) once the solve is near a solution:

* far from it (scaled projected-gradient norm at or above
  ``settings.curvature_below``, default 0.5 of a maximum of 2) the dynamics are
  linearised (iLQR, a Gauss-Newton-like model), whose steps were the better
  ones there (the default was chosen by ``docs/scripts/ddp_curvature.py``);
* near it the term ``V'_x . f_xx`` is added to ``Q_xx`` (full DDP: Newton's
  method on V), so the end game converges quadratically instead of linearly
  at a rate set by the drag's curvature.

One iteration
-------------
1. **Costate gradient and stationarity.** dV/dU by the costate recursion
   (:func:`~evade.optim.kernels.costate_gradient`, the same code as the
   gradient method) and the same scaled projected-gradient norm; the solve
   stops as converged only when it is at or below the tolerance, so both
   solvers report the same stationarity measure.
2. **Backward pass** (k = N-1 .. 0), with ``V'`` the quadratic model of the
   cost-to-go at step k+1 (``V_N`` = F's gradient and Hessian)::

       Q_x  = l_x + A^T V'_x         Q_u  = l_u + B^T V'_x
       Q_xx = l_xx + A^T V'_xx A [+ V'_x . f_xx]
       Q_uu = l_uu + B^T V'_xx B [+ V'_x . f_uu]    Q_ux = l_ux + B^T V'_xx A [+ V'_x . f_ux]

   (the products come from the model's ``expansion`` kernel: sparse for the
   rotorcraft, dense from ``jacobians`` otherwise). The step ``k_k`` is the
   solution of the small constrained QP
   ``min  Q_u^T d + 1/2 d^T H d  s.t.  u_k + d`` admissible, ``H = Q_uu + mu S^-2``,
   by projected Newton iterations (below). The feedback acts only in the
   directions left free by the active constraints::

       K_k = -M^-1 P Q_ux,     M = P (H + C) P + (I - P)

   with ``P`` the projector onto the free directions and ``C`` the curvature
   of the active constraints (the model's ``tangent`` kernel). The value
   function follows from the quadratic model under the policy
   ``d = k + K dx`` (Tassa, Erez & Todorov 2012, eq. 11)::

       V_x  = Q_x + K^T H k + K^T Q_u + Q_ux^T k
       V_xx = Q_xx + K^T (H + C) K + K^T Q_ux + Q_ux^T K

3. **Forward pass with a line search**: ``u_k = proj(ubar_k + alpha k_k +
   K_k (x_k - xbar_k))`` rolled out from ``x0``, ``alpha = 1, 1/2, ..``; a step
   is accepted when the actual decrease is at least ``settings.armijo`` times
   the decrease the quadratic model predicts, ``-(alpha dV_1 + alpha^2 dV_2)``.
   Every term of eq. (5) is non-negative, so a trial stops as soon as its running
   cost exceeds V: it can no longer be accepted (the same decisions as full
   rollouts, with less work where the model is poor). An infinite trial cost is
   thus a rejected trial; a NaN one ends the solve (``nonfinite``).
4. **Safeguard**: the spectral projected-gradient step of the first-order
   method, ``proj(U - tau S^2 dV/dU)`` with the Barzilai-Borwein ``tau`` of the
   last two iterates, is rolled out too (one rollout, stopped as above once it
   exceeds the Armijo bound or the accepted DDP trial's cost; skipped after an
   end-game step, which it may not replace) and taken instead when it decreases
   V more (Armijo). Far from a
   minimum, where the quadratic model of a strongly non-convex proximity term
   holds only in a tiny region (a host within a metre or two of a predicted
   bogey), the gradient step is the better one; near a minimum the Newton step
   always wins, so the local convergence is DDP's (a dogleg in spirit: the
   Cauchy-like step guards the Newton step).
5. **End game**: below the rounding of V (a predicted decrease under
   ``1e3 eps |V|``) decreases cannot be measured; the full Newton step is then
   accepted if V does not grow beyond that rounding and the projected-gradient
   norm at least halves.

Input constraints: the disk
---------------------------
The rotorcraft's horizontal acceleration lies in the disk ``|a| <= a_max``. A
box QP (clamping each input) would be wrong on it. At a point on the rim with
``-g`` pointing outward, the only free direction of ``a`` is the tangent ``t``,
and moving along the rim (radial projection as retraction) has the second
derivative ``t^T H t + mu / a_max`` with the multiplier ``mu = -g . n``: the
constraint's curvature enters the reduced Hessian. The projected Newton
iteration of the QP takes the Newton step in the free subspace, ``s = -M^-1 P
g``, and projects back onto the set with an Armijo search along the projection
arc (Bertsekas 1982, "Projected Newton methods for optimization problems with
simple constraints"); with the curvature term it converges quadratically
along the rim too. The feedback gain then moves ``a`` only along the rim.

Regularisation (non-convex proximity terms)
-------------------------------------------
Eq. (8) and the building term are not convex, so ``Q_uu`` may be indefinite
(a host on the ridge of a bogey's penalty has negative curvature across it).
Levenberg-Marquardt terms ``sigma S^-2`` are added to ``Q_uu``, in inputs
scaled by ``S`` (the input scale, half the bound range), at two levels:

* per step, when the reduced matrix ``M`` of that step is not positive
  definite: twice the smallest shift of a geometric sequence (started from the
  Gershgorin bound / 16) that makes it so. Only the steps that need it are
  damped, and the pass never restarts (a global shift found by restarting,
  as in Tassa, Erez & Todorov 2012, spent most of its passes on restarts and
  then crawled with every step over-damped);
* globally, ``mu`` (every step), raised (x 8, at least 1e-3) after an
  iteration in which neither the DDP nor the safeguard step decreased V, and
  reset to 0 (pure Newton) after every accepted step.

The value function is updated with the regularised matrices, i.e. it is the
exact cost-to-go of the proximal linear-quadratic subproblem whose solution
the gains are, so the regularisation cannot make ``V_xx`` diverge. It changes
only the steps, never the stationarity test, so it cannot change where a solve
stops.

Cost per iteration: O(N (n^2 m + n m^2 + B)) for B bogeys: linear in N and B.
The entry :func:`solve_ddp` has the signature and return tuple of
:func:`~evade.optim.kernels.solve_projected_gradient`, with its own workspace
(:func:`make_ddp_workspace`); the statuses are those of ``STATUS_TABLE``.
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
from ..cost_second_order import add_stage_hessian, hessian_terms, terminal_hessian
from ..vehicles.base import (
    model_curvature,
    model_expansion,
    model_project,
    model_step,
    model_tangent,
)
from .kernels import (
    STATUS_CONVERGED,
    STATUS_LINE_SEARCH,
    STATUS_MAX_ITERATIONS,
    STATUS_NONFINITE,
    STATUS_SMALL_DECREASE,
    STATUS_TIME_BUDGET,
    all_finite,
    copy_into,
    costate_gradient,
    nonfinite_start,
    projected_gradient_norm,
    rollout_cost,
    rollout_cost_within,
    start_inputs,
)

QP_ITERATIONS = 20  # projected Newton iterations of the per-step input QP
QP_TOLERANCE = 1e-6  # its stop: Newton step below this fraction of the step found (scaled)
QP_SMALL_STEP = 1e-3  # or a full Newton step below this fraction, taken without re-checking
QP_STEP_CUT = 1e-12  # its line search gives up below this trial step (scaled inputs, which
#   are O(1)): rounding, where it otherwise halved the step 25-30 times, 20 times over
LINE_SEARCH_STEPS = 10  # alpha = 1, 1/2, ..., 1/512
ROUNDING = 1e3 * np.finfo(np.float64).eps  # relative size of V's rounding (end game)
REGULARISATION_MIN = 1e-3  # smallest non-zero mu (scaled inputs, where H is O(1))
REGULARISATION_MAX = 1e10  # mu above which the solve stops (STATUS_LINE_SEARCH)
REGULARISATION_GROWTH = 8.0  # mu after an iteration without decrease: max(8 mu, min)


class DDPWorkspace(NamedTuple):
    """Preallocated arrays of one DDP solver instance (horizon N, n states, m inputs).

    The backward pass allocates its own per-step scratch, with the compile-time sizes of
    :func:`evade.cost.state_count`; ``P`` to ``HP`` here serve :func:`input_qp` called
    alone (from Python), and ``A``, ``B``, ``lx``, ``lu``, ``u_tmp`` the costate gradient.
    """

    X: np.ndarray  # (N+1, n) states of the current iterate
    X_trial: np.ndarray  # (N+1, n)
    U_trial: np.ndarray  # (N, m)
    gradient: np.ndarray  # (N, m) dV/dU at the current iterate
    feedforward: np.ndarray  # (N, m) k_k
    feedback: np.ndarray  # (N, m, n) K_k
    costate: np.ndarray  # (n,) scratch of costate_gradient
    costate_next: np.ndarray  # (n,)
    A: np.ndarray  # (n, n) scratch of the dense fallbacks
    B: np.ndarray  # (n, m)
    lx: np.ndarray  # (n,) stage gradient
    lu: np.ndarray  # (m,)
    P: np.ndarray  # (m, m) projector onto the free input directions
    C: np.ndarray  # (m, m) curvature of the active constraints
    M: np.ndarray  # (m, m) reduced matrix
    L: np.ndarray  # (m, m) its Cholesky factor
    dx: np.ndarray  # (n,) forward-pass state deviation
    delta: np.ndarray  # (m,) QP iterate
    qp_u: np.ndarray  # (m,)
    qp_g: np.ndarray  # (m,)
    qp_s: np.ndarray  # (m,)
    qp_trial: np.ndarray  # (m,)
    qp_w: np.ndarray  # (m,)
    qp_z: np.ndarray  # (m,)
    qp_step: np.ndarray  # (m,)
    HP: np.ndarray  # (m, m) scratch
    u_tmp: np.ndarray  # (m,)
    input_scale: np.ndarray  # (m,) typical input magnitude S [input units]
    regularisation: np.ndarray  # (1,) mu at the end of the last solve
    U_alt: np.ndarray  # (N, m) the safeguard's projected-gradient candidate
    X_alt: np.ndarray  # (N+1, n)
    U_prev: np.ndarray  # (N, m) previous iterate and gradient (spectral step)
    G_prev: np.ndarray  # (N, m)
    G_trial: np.ndarray  # (N, m) gradient at a trial point (end game)
    counters: np.ndarray  # (6,) last solve: backward passes, rollouts, steps shifted to be
    #   positive definite, failed iterations, QP iterations off the fast path, gradient steps


def make_ddp_workspace(n_states: int, n_inputs: int, horizon: int, input_scale) -> DDPWorkspace:
    """Allocate a :class:`DDPWorkspace` for ``horizon`` steps.

    Parameters
    ----------
    n_states, n_inputs : int, n and m of the planning model
    horizon : int, N
    input_scale : (m,) typical magnitude of each input [input units] (> 0)
    """
    N, n, m = horizon, n_states, n_inputs
    z = np.zeros
    return DDPWorkspace(
        X=z((N + 1, n)), X_trial=z((N + 1, n)), U_trial=z((N, m)), gradient=z((N, m)),
        feedforward=z((N, m)), feedback=z((N, m, n)), costate=z(n), costate_next=z(n),
        A=z((n, n)), B=z((n, m)), lx=z(n), lu=z(m), P=z((m, m)),
        C=z((m, m)), M=z((m, m)), L=z((m, m)), dx=z(n), delta=z(m), qp_u=z(m),
        qp_g=z(m), qp_s=z(m), qp_trial=z(m), qp_w=z(m), qp_z=z(m), qp_step=z(m),
        HP=z((m, m)), u_tmp=z(m),
        input_scale=np.ascontiguousarray(input_scale, dtype=np.float64),
        regularisation=z(1), counters=z(6), U_alt=z((N, m)), X_alt=z((N + 1, n)), U_prev=z((N, m)),
        G_prev=z((N, m)), G_trial=z((N, m)),
    )


@inline_kernel
def _cholesky(M, L):
    """Lower Cholesky factor of the symmetric ``M`` into ``L``, with the *reciprocals*
    of its diagonal on the diagonal (divisions are slow); False if not positive definite."""
    m = M.shape[0]
    for i in range(m):
        for j in range(i + 1):
            acc = M[i, j]
            for c in range(j):
                acc -= L[i, c] * L[j, c]
            if i == j:
                if not acc > 0.0:  # also catches NaN
                    return False
                L[i, i] = 1.0 / np.sqrt(acc)
            else:
                L[i, j] = acc * L[j, j]
        for j in range(i + 1, m):
            L[i, j] = 0.0
    return True


@inline_kernel
def _cholesky_solve(L, b, out):
    """Solve ``M out = b`` with the factor of :func:`_cholesky`."""
    m = L.shape[0]
    for i in range(m):
        acc = b[i]
        for c in range(i):
            acc -= L[i, c] * out[c]
        out[i] = acc * L[i, i]
    for i in range(m - 1, -1, -1):
        acc = out[i]
        for c in range(i + 1, m):
            acc -= L[c, i] * out[c]
        out[i] = acc * L[i, i]


@inline_kernel
def _qp_value(Qu, H, d):
    value = 0.0
    m = d.shape[0]
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += H[i, j] * d[j]
        value += d[i] * (Qu[i] + 0.5 * acc)
    return value


@inline_kernel
def _reduced_factor(H, P, C, M, HP, L, scale, shift, constrained):
    """Factor ``M = P (H + C + shift S^-2) P + (I - P)`` (m, m) into ``L``.

    ``HP`` (m, m) is scratch; ``constrained`` False means ``P = I``, ``C = 0``.
    Returns False when ``M`` is not positive definite (or not finite).
    """
    m = H.shape[0]
    if not constrained:
        for i in range(m):
            for j in range(m):
                M[i, j] = H[i, j]
            M[i, i] += shift / (scale[i] * scale[i])
        return _cholesky(M, L)
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for c in range(m):
                value = H[i, c] + C[i, c]
                if i == c:
                    value += shift / (scale[c] * scale[c])
                acc += value * P[c, j]
            HP[i, j] = acc
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for c in range(m):
                acc += P[i, c] * HP[c, j] + P[j, c] * HP[c, i]
            value = 0.5 * acc - P[i, j]
            if i == j:
                value += 1.0
            M[i, j] = value
            M[j, i] = value
    return _cholesky(M, L)


@kernel
def _local_shift(H, P, C, M, HP, L, scale, constrained):
    """Shift ``H`` by ``sigma S^-2`` so that the reduced matrix is positive definite.

    ``sigma`` is twice the smallest value of ``g / 16, g / 8, ..`` that makes ``M``
    positive definite, ``g`` the Gershgorin bound of the scaled ``H + C`` (a shift of
    ``g`` always suffices), so ``M`` keeps a margin. Leaves ``L`` the factor of the
    shifted ``M`` and returns ``sigma`` (inf if none is found, e.g. not finite).
    """
    m = H.shape[0]
    bound = 0.0
    for i in range(m):
        row = (H[i, i] + C[i, i]) * scale[i] * scale[i]
        for j in range(m):
            if j != i:
                row -= abs(H[i, j] + C[i, j]) * scale[i] * scale[j]
        bound = max(bound, -row)
    if not np.isfinite(bound):
        return np.inf
    nu = 0.0
    for j in range(m):
        nu = max(nu, abs(H[j, j]) * scale[j] * scale[j])
    shift = max(bound / 16.0, 1e-8 * max(nu, 1e-12))
    for _attempt in range(60):
        if _reduced_factor(H, P, C, M, HP, L, scale, shift, constrained):
            shift *= 2.0
            for j in range(m):
                H[j, j] += shift / (scale[j] * scale[j])
            if _reduced_factor(H, P, C, M, HP, L, scale, 0.0, constrained):
                return shift
            return np.inf
        shift *= 2.0
    return np.inf


@inline_kernel
def input_qp(model, u_bar, Qu, H, P, C, M, HP, L, scale, d, u, g, s, trial, step, w, z, warm):
    """Solve ``min Qu^T d + 1/2 d^T H d, u_bar + d admissible`` by projected Newton.

    All arrays are (m,) or (m, m). Writes the step ``d``, and leaves ``P``,
    ``C`` and the factor ``L`` of the reduced matrix ``M`` at the solution (for
    the feedback gain). ``warm`` is a starting step, used when it is better
    than ``d = 0``; ``u, g, s, trial, step, w, z, HP`` are scratch. Returns
    ``(shift, constrained)``: ``shift`` is 0 when solved, else the shift (scaled
    inputs, > 0) that would have made ``M`` positive definite (inf: not finite);
    ``constrained`` tells whether a constraint is active at the solution.
    """
    m = H.shape[0]
    # fast path: when the unconstrained Newton point is admissible it is the solution
    if _cholesky(H, L):
        for j in range(m):
            trial[j] = -Qu[j]
        _cholesky_solve(L, trial, d)
        for j in range(m):
            u[j] = u_bar[j] + d[j]
            trial[j] = u[j]
        model_project(model, trial)
        admissible = True
        for j in range(m):
            if trial[j] != u[j]:
                admissible = False
        if admissible:
            return 0.0, False, 0
    else:
        for j in range(m):
            trial[j] = u_bar[j]
    # start from the best of: no step, the projected Newton point, the warm start
    for j in range(m):
        d[j] = 0.0
        u[j] = u_bar[j]
    value = 0.0
    for j in range(m):
        step[j] = trial[j] - u_bar[j]
    candidate = _qp_value(Qu, H, step)
    if candidate < value:
        value = candidate
        for j in range(m):
            d[j] = step[j]
            u[j] = trial[j]
    for j in range(m):
        trial[j] = u_bar[j] + warm[j]
    model_project(model, trial)
    for j in range(m):
        step[j] = trial[j] - u_bar[j]
    candidate = _qp_value(Qu, H, step)
    if candidate < value:
        value = candidate
        for j in range(m):
            d[j] = step[j]
            u[j] = trial[j]
    constrained = False
    total_shift = 0.0
    iteration = 0
    for iteration in range(QP_ITERATIONS + 1):
        for i in range(m):
            acc = Qu[i]
            for j in range(m):
                acc += H[i, j] * d[j]
            g[i] = acc
        constrained = model_tangent(model, u, g, scale, P, C, w, z)
        if not _reduced_factor(H, P, C, M, HP, L, scale, 0.0, constrained):
            # not positive definite on the free directions: Levenberg-Marquardt at this step
            shifted = _local_shift(H, P, C, M, HP, L, scale, constrained)
            if not np.isfinite(shifted):
                return np.inf, constrained, iteration
            total_shift += shifted
            value = _qp_value(Qu, H, d)
            if value > 0.0:
                # the start is no longer better than d = 0 for the shifted H: restart there
                for j in range(m):
                    u[j] = u_bar[j]
                    d[j] = 0.0
                value = 0.0
                continue
        for i in range(m):
            acc = 0.0
            for j in range(m):
                acc += P[i, j] * g[j]
            trial[i] = -acc
        _cholesky_solve(L, trial, s)  # Newton step in the free directions
        size = 0.0
        length = 0.0
        for j in range(m):
            size = max(size, abs(s[j]) / scale[j])
            length = max(length, abs(d[j]) / scale[j])
        if size <= QP_TOLERANCE * length + 1e-15 or iteration == QP_ITERATIONS:
            break
        alpha = 1.0
        accepted = False
        exact = False
        bent = 0.0
        new_value = value
        for _attempt in range(30):
            if alpha * size <= QP_STEP_CUT:
                break  # the trial step is rounding: no decrease left to find
            for j in range(m):
                trial[j] = u[j] + alpha * s[j]
            model_project(model, trial)
            slope = 0.0
            exact = alpha == 1.0
            bent = 0.0  # how far the projection moved the full step [scaled]
            for j in range(m):
                slope += g[j] * (trial[j] - u[j])
                if trial[j] != u[j] + s[j]:
                    exact = False
                bent = max(bent, abs(trial[j] - u[j] - alpha * s[j]) / scale[j])
                step[j] = trial[j] - u_bar[j]
            new_value = _qp_value(Qu, H, step)
            if new_value <= value + 1e-4 * slope and new_value <= value:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            break
        value = new_value
        moved = False
        for j in range(m):
            moved = moved or d[j] != step[j]
            d[j] = step[j]
            u[j] = trial[j]
        if not moved:
            break  # the accepted step left the iterate where it was: so would the next
        if exact and not constrained:
            # the unconstrained Newton point is admissible: the QP's solution, and
            # P = I, C = 0 and the factor of H still hold there
            break
        if alpha == 1.0 and size <= QP_SMALL_STEP * length and bent <= QP_SMALL_STEP * size:
            # a small full Newton step that stayed on the same faces (the projection only
            # bent it along the rim) leaves an error of order its square: stop, keeping
            # P, C and the factor of the point just left (an O(step) change)
            break
    return (total_shift if np.isfinite(value) else np.inf), constrained, iteration + 1


@inline_kernel
def _gains_and_value(k, constrained, n, m, Qx, Qu, Qxx, Qux, H, P, L, d, K, kff, Vx, Vxx, g, Z):
    """Step ``k`` of the backward pass after its QP, for ``n`` states and ``m`` inputs
    (compile-time constants in the pass, :func:`evade.cost.state_count`): the gains
    ``K[k]`` (m, n) and ``kff[k] = d``, the value model ``Vx``, ``Vxx`` at step k, and
    the step's terms of the model decrease ``(d^T Q_u, 1/2 d^T H d)``.

    With ``M = L L^T`` and ``Z = L^-1 P Q_ux`` (m, n, scratch): ``K = -L^-T Z``
    and ``V_xx = Q_xx + Q_ux^T K = Q_xx - Z^T Z`` (``M`` commutes with ``P``).
    Both triangular solves run on whole rows of ``Z``.
    """
    if constrained:
        for i in range(m):
            for c in range(n):
                acc = 0.0
                for j in range(m):
                    acc += P[i, j] * Qux[j, c]
                Z[i, c] = acc
    else:
        for i in range(m):
            for c in range(n):
                Z[i, c] = Qux[i, c]
    for i in range(m):  # Z = L^-1 Z (L holds the reciprocal of its diagonal)
        for j in range(i):
            factor = L[i, j]
            for c in range(n):
                Z[i, c] -= factor * Z[j, c]
        inverse = L[i, i]
        for c in range(n):
            Z[i, c] *= inverse
    for i in range(m - 1, -1, -1):  # K = -L^-T Z
        for c in range(n):
            K[k, i, c] = -Z[i, c]
        for j in range(i + 1, m):
            factor = L[j, i]
            for c in range(n):
                K[k, i, c] -= factor * K[k, j, c]
        inverse = L[i, i]
        for c in range(n):
            K[k, i, c] *= inverse
    # model decrease, and the QP's gradient at its solution, Q_u + H k
    dv1 = 0.0
    dv2 = 0.0
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += H[i, j] * d[j]
        dv1 += d[i] * Qu[i]
        dv2 += 0.5 * d[i] * acc
        g[i] = Qu[i] + acc
        kff[k, i] = d[i]
    for c in range(n):
        acc = Qx[c]
        for j in range(m):
            acc += Qux[j, c] * d[j]
        Vx[c] = acc
    if constrained:  # unconstrained, g = 0 up to rounding
        for j in range(m):
            for c in range(n):
                Vx[c] += K[k, j, c] * g[j]
    for a in range(n):
        for b in range(a + 1):
            acc = Qxx[a, b]
            for j in range(m):
                acc -= Z[j, a] * Z[j, b]
            Vxx[a, b] = acc
            Vxx[b, a] = acc
    return dv1, dv2


@inline_kernel
def _backward_pass(model, cost, X, U, x_ref, u_ref, obstacles, valid, mu, work, curvature,
                   shaped):
    """:func:`ddp_backward` for one penalty form (``shaped``, a literal)."""
    N = U.shape[0]
    m = input_count(cost)
    n = state_count(cost)
    q, r, qf = weight_arrays(cost)
    terms = hessian_terms(cost)
    hills = cost.hills
    buildings = cost.buildings
    # every array once, outside the loops (a field read from the workspace
    # record inside a loop costs a reference-count update per access)
    scale = work.input_scale
    K = work.feedback
    kff = work.feedforward
    # the per-step scratch is local, allocated with the compile-time sizes n and m: the
    # inlined QP and gains then see constant shapes, and their loops unroll
    Vx = np.zeros(n)
    Vxx = np.zeros((n, n))
    Qx = np.zeros(n)
    Qu = np.zeros(m)
    Qxx = np.zeros((n, n))
    Quu = np.zeros((m, m))
    Qux = np.zeros((m, n))
    H = np.zeros((m, m))
    P = np.zeros((m, m))
    C = np.zeros((m, m))
    M = np.zeros((m, m))
    HP = np.zeros((m, m))
    Z = np.zeros((m, n))
    L = np.zeros((m, m))
    lx = np.zeros(n)
    lu = np.zeros(m)
    none = no_partials()
    gx = np.zeros(n)
    gu = np.zeros(m)
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    W = np.zeros((n, n))
    d = np.zeros(m)
    qp_u = np.zeros(m)
    qp_g = np.zeros(m)
    qp_s = np.zeros(m)
    qp_trial = np.zeros(m)
    qp_step = np.zeros(m)
    qp_w = np.zeros(m)
    qp_z = np.zeros(m)
    terminal_gradient(cost, qf, X, x_ref, obstacles, valid, N, Vx, shaped, none, False)
    terminal_hessian(cost, qf, X, x_ref, obstacles, valid, N, Vxx, shaped)
    dv1 = 0.0
    dv2 = 0.0
    qp_total = 0
    shifted_steps = 0
    for k in range(N - 1, -1, -1):
        stage_gradient(cost, q, r, X, U, x_ref, u_ref, obstacles, valid, k, lx, lu, shaped,
                       none, False)
        model_expansion(model, X[k], U[k], Vx, Vxx, gx, gu, Qxx, Quu, Qux, A, B, W)
        if curvature:
            model_curvature(model, X[k], U[k], Vx, Qxx, Quu, Qux)
        add_stage_hessian(terms, hills, buildings, q, r, X, U, obstacles, valid, k, Qxx, Quu,
                          Qux, shaped)
        for i in range(n):
            Qx[i] = lx[i] + gx[i]
        for j in range(m):
            Qu[j] = lu[j] + gu[j]
        for i in range(m):
            for j in range(i + 1):
                value = 0.5 * (Quu[i, j] + Quu[j, i])
                H[i, j] = value
                H[j, i] = value
            H[i, i] += mu / (scale[i] * scale[i])
        shift, constrained, qp_iterations = input_qp(
            model, U[k], Qu, H, P, C, M, HP, L, scale, d, qp_u, qp_g, qp_s, qp_trial, qp_step,
            qp_w, qp_z, kff[k])
        if not np.isfinite(shift):
            return False, 0.0, 0.0, shifted_steps, qp_total
        if shift > 0.0:
            shifted_steps += 1
        qp_total += qp_iterations
        step_dv1, step_dv2 = _gains_and_value(k, constrained, n, m, Qx, Qu, Qxx, Qux, H, P, L,
                                              d, K, kff, Vx, Vxx, qp_g, Z)
        dv1 += step_dv1
        dv2 += step_dv2
    finite = np.isfinite(dv1) and np.isfinite(dv2) and all_finite(Vx)
    return finite, dv1, dv2, shifted_steps, qp_total


# one kernel per penalty form, each inlining its pass once (module :mod:`evade.cost`)
@kernel
def _backward_shaped(model, cost, X, U, x_ref, u_ref, obstacles, valid, mu, work, curvature):
    return _backward_pass(model, cost, X, U, x_ref, u_ref, obstacles, valid, mu, work,
                          curvature, True)


@kernel
def _backward_g_form(model, cost, X, U, x_ref, u_ref, obstacles, valid, mu, work, curvature):
    return _backward_pass(model, cost, X, U, x_ref, u_ref, obstacles, valid, mu, work,
                          curvature, False)


@kernel
def ddp_backward(model, cost, X, U, x_ref, u_ref, obstacles, valid, mu, work, curvature):
    """The backward pass: gains ``work.feedforward`` (N, m), ``work.feedback`` (N, m, n).

    ``mu`` is the global regularisation (scaled inputs), ``curvature`` (bool) whether
    the dynamics' second-order term (the model's ``curvature`` kernel) is added to
    ``Q_xx``, ``Q_uu``, ``Q_ux``. Returns ``(finite, dV1,
    dV2, shifted_steps, qp_iterations)``: the model of the change of V for a
    step ``alpha`` is ``alpha dV1 + alpha^2 dV2`` (negative: a decrease),
    ``shifted_steps`` how many steps needed a local shift, ``qp_iterations``
    the projected Newton iterations of the QPs that left the fast path.

    The value function is updated with the regularised ``H`` plus the
    constraint curvature ``C``: it is then the exact cost-to-go of the
    proximal linear-quadratic subproblem whose solution the gains are, and
    ``V_xx = Q_xx + K^T (H + C) K + K^T Q_ux + Q_ux^T K`` reduces to
    ``Q_xx + Q_ux^T K = Q_xx - Q_ux^T P M^-1 P Q_ux`` (``M P = P M``), which
    is what is computed.
    """
    if is_shaped(cost):
        return _backward_shaped(model, cost, X, U, x_ref, u_ref, obstacles, valid, mu, work,
                                curvature)
    return _backward_g_form(model, cost, X, U, x_ref, u_ref, obstacles, valid, mu, work,
                            curvature)


@inline_kernel
def _forward_pass(model, cost, x0, X, U, alpha, x_ref, u_ref, obstacles, valid, work, bound,
                  shaped):
    """:func:`ddp_forward` for one penalty form (``shaped``, a literal)."""
    N = U.shape[0]
    m = input_count(cost)
    n = state_count(cost)
    q, r, qf = weight_arrays(cost)
    Xn = work.X_trial
    Un = work.U_trial
    none = no_partials()
    K = work.feedback
    kff = work.feedforward
    dx = work.dx
    Xn[0, :] = x0
    value = 0.0
    for k in range(N):
        for i in range(n):
            dx[i] = Xn[k, i] - X[k, i]
        for j in range(m):
            acc = U[k, j] + alpha * kff[k, j]
            for i in range(n):
                acc += K[k, j, i] * dx[i]
            Un[k, j] = acc
        model_project(model, Un[k])
        value += stage_cost(cost, q, r, Xn, Un, x_ref, u_ref, obstacles, valid, k, shaped,
                            none, False)
        if value > bound:
            return np.inf
        model_step(model, Xn[k], Un[k], Xn[k + 1])
    value += terminal_cost(cost, qf, Xn, x_ref, obstacles, valid, N, shaped, none, False)
    return np.inf if value > bound else value


@kernel
def _forward_shaped(model, cost, x0, X, U, alpha, x_ref, u_ref, obstacles, valid, work, bound):
    return _forward_pass(model, cost, x0, X, U, alpha, x_ref, u_ref, obstacles, valid, work,
                         bound, True)


@kernel
def _forward_g_form(model, cost, x0, X, U, alpha, x_ref, u_ref, obstacles, valid, work, bound):
    return _forward_pass(model, cost, x0, X, U, alpha, x_ref, u_ref, obstacles, valid, work,
                         bound, False)


@kernel
def ddp_forward(model, cost, x0, X, U, alpha, x_ref, u_ref, obstacles, valid, work, bound):
    """Roll out the policy ``u = proj(ubar + alpha k + K dx)`` into ``work.X_trial`` /
    ``work.U_trial``; return its cost V, or ``inf`` as soon as the running sum exceeds
    ``bound`` (every term of eq. (5) is non-negative, so a trial that must beat ``bound``
    is rejected without the rest of the rollout; the trajectory is then incomplete).
    A NaN met before the bound is passed is returned as NaN."""
    if is_shaped(cost):
        return _forward_shaped(model, cost, x0, X, U, alpha, x_ref, u_ref, obstacles, valid,
                               work, bound)
    return _forward_g_form(model, cost, x0, X, U, alpha, x_ref, u_ref, obstacles, valid, work,
                           bound)


@kernel
def _gradient_candidate(model, cost, x0, U, G, tau, x_ref, u_ref, obstacles, valid, scale,
                        U_alt, X_alt, value, armijo, cap):
    """The spectral projected-gradient step ``U_alt = proj(U - tau S^2 G)`` of the
    first-order method, rolled out into ``X_alt``; returns ``(V, G^T (U_alt - U))``.

    ``V`` is ``inf`` once the rollout is known to fail the Armijo test from the cost
    ``value``, ``V <= value + armijo G^T (U_alt - U)``, or to exceed ``cap``; a NaN met
    before that stays NaN."""
    N = U.shape[0]
    m = input_count(cost)
    slope = 0.0
    for k in range(N):
        for j in range(m):
            U_alt[k, j] = U[k, j] - tau * scale[j] * scale[j] * G[k, j]
        model_project(model, U_alt[k])
        for j in range(m):
            slope += G[k, j] * (U_alt[k, j] - U[k, j])
    bound = min(value + armijo * slope, cap)
    return rollout_cost_within(model, cost, x0, U_alt, x_ref, u_ref, obstacles, valid, X_alt,
                               bound), slope


@kernel
def _spectral_step(U, G, U_prev, G_prev, scale, step_min, step_max):
    """Barzilai-Borwein step ``<s, s>_S / <s, y>`` between two iterates (as the gradient
    method), clamped to ``[step_min, step_max]``; ``step_max`` when ``<s, y> <= 0``."""
    ss = 0.0
    sy = 0.0
    for k in range(U.shape[0]):
        for j in range(U.shape[1]):
            s = U[k, j] - U_prev[k, j]
            ss += (s / scale[j]) ** 2
            sy += s * (G[k, j] - G_prev[k, j])
    if sy <= 0.0:
        return step_max
    return min(max(ss / sy, step_min), step_max)


@kernel
def solve_ddp(model, cost, settings, x0, x_ref, u_ref, obstacles, valid, U, work):
    """Minimise V(U) of eq. (4) over admissible inputs by control-limited iLQR.

    Arguments and return value are those of
    :func:`~evade.optim.kernels.solve_projected_gradient`, with ``work`` a
    :class:`DDPWorkspace`: ``U`` (N, m) is the warm start on entry and the best
    (always finite, admissible) solution on exit; returns ``(cost, iterations,
    status, projected_gradient_norm, elapsed_s)`` for that ``U``. The method
    is monotone (up to the rounding of V in the end game), so the current
    iterate is always the best one.

    ``settings`` (a :class:`~evade.optim.kernels.SolverSettings`):
    ``max_iterations``, ``tolerance`` (the stationarity test),
    ``cost_tolerance`` (stop with ``STATUS_SMALL_DECREASE`` from the first
    iteration on, when the decrease the quadratic model predicts for a full
    step is at most ``cost_tolerance |V|``), ``time_budget`` [s], ``armijo``
    (line-search acceptance ratio), ``step_min``/``step_max`` (the
    spectral step of the safeguard) and ``curvature_below`` (when the dynamics'
    second-order term is used) are used; ``memory`` belongs to the gradient
    method. Nothing is carried over from a previous solve: the
    regularisation starts at zero and the safeguard's step at 1.
    """
    start = monotonic_ns()
    scale = work.input_scale
    X = work.X
    G = work.gradient
    ok, status = start_inputs(model, x0, U, u_ref)
    if not ok:
        value = nonfinite_start(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X)
        return value, 0, status, np.inf, (monotonic_ns() - start) * 1e-9
    value = rollout_cost(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X)
    pg_norm = np.inf
    if not np.isfinite(value):
        return value, 0, STATUS_NONFINITE, pg_norm, (monotonic_ns() - start) * 1e-9
    work.feedforward[:, :] = 0.0
    counters = work.counters
    counters[:] = 0.0
    mu = 0.0
    tau = min(max(1.0, settings.step_min), settings.step_max)
    iterations = 0
    status = STATUS_MAX_ITERATIONS
    gradient_known = False
    while True:
        if not gradient_known:
            costate_gradient(model, cost, X, U, x_ref, u_ref, obstacles, valid, work, G)
            pg_norm = projected_gradient_norm(model, U, G, scale, work.u_tmp)
            gradient_known = True
            if not np.isfinite(pg_norm):
                status = STATUS_NONFINITE
                break
            if iterations > 0:
                tau = _spectral_step(U, G, work.U_prev, work.G_prev, scale, settings.step_min,
                                     settings.step_max)
            if pg_norm <= settings.tolerance:
                status = STATUS_CONVERGED
                break
            if iterations >= settings.max_iterations:
                status = STATUS_MAX_ITERATIONS
                break
        if settings.time_budget > 0.0 and (monotonic_ns() - start) * 1e-9 >= settings.time_budget:
            status = STATUS_TIME_BUDGET
            break
        finite, dv1, dv2, shifted, qp_total = ddp_backward(
            model, cost, X, U, x_ref, u_ref, obstacles, valid, mu, work,
            pg_norm < settings.curvature_below)
        counters[0] += 1.0
        counters[2] += shifted
        counters[4] += qp_total
        if not finite:
            status = STATUS_NONFINITE
            break
        if iterations >= 1 and -(dv1 + dv2) <= settings.cost_tolerance * abs(value):
            status = STATUS_SMALL_DECREASE
            break
        alpha = 1.0
        accepted = False
        trial = value
        for _attempt in range(LINE_SEARCH_STEPS):
            trial = ddp_forward(model, cost, x0, X, U, alpha, x_ref, u_ref, obstacles, valid,
                                work, value)
            counters[1] += 1.0
            if np.isnan(trial):
                break
            predicted = -(alpha * dv1 + alpha * alpha * dv2)
            if trial < value and value - trial >= settings.armijo * predicted:
                accepted = True
                break
            alpha *= 0.5
        if np.isnan(trial):
            status = STATUS_NONFINITE
            break
        polished = False
        trial_norm = np.inf
        if not accepted and -(dv1 + dv2) <= ROUNDING * abs(value):
            # below the rounding of V a decrease cannot be seen: accept the full Newton
            # step if it halves the stationarity measure instead (end game)
            trial = ddp_forward(model, cost, x0, X, U, 1.0, x_ref, u_ref, obstacles, valid,
                                work, value + ROUNDING * abs(value))
            counters[1] += 1.0
            if np.isfinite(trial):
                costate_gradient(model, cost, work.X_trial, work.U_trial, x_ref, u_ref,
                                 obstacles, valid, work, work.G_trial)
                trial_norm = projected_gradient_norm(model, work.U_trial, work.G_trial, scale,
                                                     work.u_tmp)
                if trial_norm < 0.5 * pg_norm:
                    accepted = True
                    polished = True
        # safeguard: the spectral projected-gradient step, kept when it does better
        gradient_step = False
        if not polished:  # a polished step is kept whatever the gradient step does
            alternative, slope = _gradient_candidate(
                model, cost, x0, U, G, tau, x_ref, u_ref, obstacles, valid, scale, work.U_alt,
                work.X_alt, value, settings.armijo, trial if accepted else value)
            counters[1] += 1.0
            if np.isnan(alternative):
                status = STATUS_NONFINITE
                break
            # it must beat the accepted DDP trial, or else the current cost
            gradient_step = alternative < (trial if accepted else value)
        if accepted or gradient_step:
            copy_into(work.U_prev, U)
            copy_into(work.G_prev, G)
            if gradient_step:
                copy_into(U, work.U_alt)
                copy_into(X, work.X_alt)
                value = alternative
                counters[5] += 1.0
            else:
                copy_into(U, work.U_trial)
                copy_into(X, work.X_trial)
                value = trial
            iterations += 1
            gradient_known = False
            if polished:
                copy_into(G, work.G_trial)
                pg_norm = trial_norm
                gradient_known = True
                tau = _spectral_step(U, G, work.U_prev, work.G_prev, scale, settings.step_min,
                                     settings.step_max)
                if pg_norm <= settings.tolerance:
                    status = STATUS_CONVERGED
                    break
                if iterations >= settings.max_iterations:
                    status = STATUS_MAX_ITERATIONS
                    break
            mu = 0.0  # try a pure Newton step next
        else:
            counters[3] += 1.0
            mu = max(mu * REGULARISATION_GROWTH, REGULARISATION_MIN)
            tau = max(0.25 * tau, settings.step_min)
            if mu > REGULARISATION_MAX:
                status = STATUS_LINE_SEARCH
                break
    work.regularisation[0] = mu
    elapsed = (monotonic_ns() - start) * 1e-9
    return value, iterations, status, pg_norm, elapsed


# --- Python access to the new kernels (tests and analysis) ---


@kernel
def _call_expansion(params, x, u, vx, Vxx, gx, gu, Hxx, Huu, Hux, A, B, W):
    model_expansion(params, x, u, vx, Vxx, gx, gu, Hxx, Huu, Hux, A, B, W)


@kernel
def _call_curvature(params, x, u, vx, Hxx, Huu, Hux):
    model_curvature(params, x, u, vx, Hxx, Huu, Hux)


@kernel
def _call_tangent(params, u, g, scale, P, C, w, z):
    return model_tangent(params, u, g, scale, P, C, w, z)


def dynamics_expansion(model, x, u, vx, Vxx):
    """``(A^T vx, B^T vx, A^T Vxx A, B^T Vxx B, B^T Vxx A)`` as the backward pass forms them.

    ``x`` (n,), ``u`` (m,), ``vx`` (n,), ``Vxx`` (n, n); the model's
    ``expansion`` kernel if it has one, the dense fallback otherwise.
    """
    n, m = model.n_states, model.n_inputs
    arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (x, u, vx, Vxx)]
    gx, gu = np.empty(n), np.empty(m)
    Hxx, Huu, Hux = np.empty((n, n)), np.empty((m, m)), np.empty((m, n))
    _call_expansion(model.params, *arrays, gx, gu, Hxx, Huu, Hux, np.empty((n, n)),
                    np.empty((n, m)), np.empty((n, n)))
    return gx, gu, Hxx, Huu, Hux


def dynamics_curvature(model, x, u, vx):
    """``(Hxx (n, n), Huu (m, m), Hux (m, n))``: the Hessian of ``vx^T f(x, u)``, the
    second-order term the backward pass adds near a solution (the model's ``curvature``
    kernel; zeros for a model without one). ``x`` (n,), ``u`` (m,), ``vx`` (n,)."""
    n, m = model.n_states, model.n_inputs
    Hxx, Huu, Hux = np.zeros((n, n)), np.zeros((m, m)), np.zeros((m, n))
    _call_curvature(model.params, *[np.ascontiguousarray(a, dtype=np.float64)
                                    for a in (x, u, vx)], Hxx, Huu, Hux)
    return Hxx, Huu, Hux


def input_tangent(model, u, g, scale=None):
    """``(active, P (m, m), C (m, m))`` of the model's ``tangent`` kernel (or its fallback).

    ``u`` (m,) admissible input, ``g`` (m,) objective gradient, ``scale`` (m,)
    the input scale (default: half the bound range).
    """
    from .solver import input_scale

    m = model.n_inputs
    scale = input_scale(model) if scale is None else np.asarray(scale, dtype=np.float64)
    P, C = np.empty((m, m)), np.empty((m, m))
    active = _call_tangent(model.params, np.ascontiguousarray(u, dtype=np.float64),
                           np.ascontiguousarray(g, dtype=np.float64),
                           np.ascontiguousarray(scale), P, C, np.empty(m), np.empty(m))
    return bool(active), P, C
