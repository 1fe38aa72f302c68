"""An independent reference solution of the receding-horizon problem, by CasADi + IPOPT.

The same optimal-control problem as :class:`~evade.optim.solver.OptimalControlProblem`
(eq. 3-5 and 8 with the input constraints of eq. 6), written symbolically and
solved by an interior-point method, so the compiled costate gradient method can
be checked against a solver that shares none of its code: not the cost kernels,
not the gradient, not the projection.

Transcription: multiple shooting. The decision variables are the inputs
``u_0 .. u_{N-1}`` and the states ``x_1 .. x_N``; the dynamics
``x_{k+1} = f(x_k, u_k)`` (``model.casadi_step``) are equality constraints, and
the admissible inputs (``model.casadi_input_constraints``) are bounds where a
row is a plain input and general constraints otherwise (the acceleration disk).
Exact Hessians come from CasADi's algorithmic differentiation.

The cost is written term by term as in :mod:`evade.cost`:

* tracking ``1/2 e^T Q e`` with the heading error wrapped, as
  ``atan2(sin e, cos e)`` (equal to the kernel's wrap to [-pi, pi) in value,
  smooth except at the wrap point itself);
* ``1/2 (u - u_ref)^T R (u - u_ref)``;
* ``S(x)`` with its ``max(0, .)^2`` terms (``fmax``);
* ``w_P P(d)`` of eq. (8) per valid bogey, with the bogey positions of step
  ``k`` (stages ``k = 0 .. N-1`` at ``x_k``, the terminal cost at ``x_N``), the
  ``sigma_min`` variant by ``if_else``, and the penalty shaped to a protected
  volume (``volume_extent``, ``volume_power``, ``inflation`` with the obstacle
  rows' uncertainty columns, and the collision sphere's ``sphere_weight``) when the
  cost has one;
* the terminal weights ``Q_F``.

The horizontal speed inside ``S(x)`` is ``sqrt(vx^2 + vy^2 + 1e-12)`` (the same
regularisation as ``casadi_step``) so that its derivatives are finite at rest;
the difference from the kernel is below 1e-12 m/s at the speeds where the
penalty is active.

CasADi is an optional dependency: ``pip install evade[reference]``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

_INSTALL_HINT = (
    "the IPOPT reference solver needs CasADi: install evade[reference] "
    "(pip install 'evade[reference]')"
)
_SPEED_EPS = 1e-12  # m^2/s^2, regularisation of |v_h| (as in casadi_step)


def _casadi():
    try:
        import casadi
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError(_INSTALL_HINT) from error
    return casadi


def ipopt_reference_available() -> bool:
    """True when CasADi is importable and ships the IPOPT plugin."""
    try:
        ca = _casadi()
    except ImportError:
        return False
    try:
        return bool(ca.has_nlpsol("ipopt"))
    except Exception:  # pragma: no cover - very old CasADi
        return False


@dataclass(frozen=True)
class ReferenceResult:
    """What :func:`solve_reference` returns.

    Attributes
    ----------
    u : (N, m) inputs of the IPOPT solution, projected onto the admissible set
        (removes IPOPT's bound relaxation, of the order of its tolerance)
    x : (N+1, n) states of eq. (1) under ``u`` (a rollout, not IPOPT's shooting states)
    cost : float, IPOPT's objective at its solution
    cost_check : float, ``problem.cost_of(x0, u)``: the compiled cost at the same
        inputs; it differs from ``cost`` only by the dynamics defect of the
        shooting solution and the final projection, so a larger mismatch means
        the two formulations are not the same problem
    success : bool, IPOPT reported success (solved, or solved to acceptable level)
    status : str, IPOPT's return status
    solve_time : float [s], wall clock of the IPOPT call (excluding the build)
    iterations : int, IPOPT iterations
    build_time : float [s], wall clock of building the NLP and the solver
    max_defect : float, largest dynamics-constraint violation of the shooting states
    """

    u: np.ndarray
    x: np.ndarray
    cost: float
    cost_check: float
    success: bool
    status: str
    solve_time: float
    iterations: int
    build_time: float = 0.0
    max_defect: float = 0.0

    @property
    def message(self) -> str:
        """IPOPT's return status (the name :class:`PlanResult` uses)."""
        return self.status

    @property
    def cost_mismatch(self) -> float:
        """``|cost - cost_check| / max(1, |cost_check|)``."""
        return abs(self.cost - self.cost_check) / max(1.0, abs(self.cost_check))


def _symbolic_shaped_penalty(cost, obstacles, l, dx, dy, dz):
    """The volume-shaped form of eq. (8) (``evade.cost`` module doc) for bogey column ``l``.

    ``obstacles`` is (3, B) or (5, B): rows 3 and 4 are the prediction's 1-sigma
    horizontal and vertical position uncertainty [m], which grow the volume by
    ``inflation`` sigmas.
    """
    base, half_height = (float(v) for v in cost.volume_extent)
    radius, height = base, half_height
    if obstacles.shape[0] >= 5:
        radius = base + cost.inflation * obstacles[3, l]
        height = half_height + cost.inflation * obstacles[4, l]
    a = (dx * dx + dy * dy) / (radius * radius)
    b = dz * dz / (height * height)
    power = float(cost.volume_power)
    s = a + b if power == 1.0 else (a**power + b**power) ** (1.0 / power)
    value = 1 / (base * base * s + cost.proximity_epsilon)
    weight = float(cost.sphere_weight)
    if weight > 0.0:
        g = cost.proximity_shape
        value += weight / (g[0] * dx * dx + g[1] * dy * dy + g[2] * dz * dz
                           + cost.proximity_epsilon)
    return value


def _symbolic_state_cost(ca, cost, weights, x, x_ref, obstacles):
    """``_state_cost`` of :mod:`evade.cost` with CasADi expressions.

    ``x_ref`` (n,) and ``obstacles`` (3, B) (the valid bogeys' positions at this
    step) may be symbols or numbers.
    """
    value = 0
    for i, w in enumerate(weights):
        if w == 0.0:
            continue
        e = x[i] - x_ref[i]
        if i == cost.heading_index:
            e = ca.atan2(ca.sin(e), ca.cos(e))
        value += 0.5 * w * e * e
    # S(x): admissible-state penalty
    vi = cost.velocity_index
    pi = cost.position_index
    if cost.admissible_weight != 0.0:
        vx, vy, vz = x[vi[0]], x[vi[1]], x[vi[2]]
        speed = ca.sqrt(vx * vx + vy * vy + _SPEED_EPS)
        over_speed = ca.fmax(0, speed - cost.speed_limit)
        over_climb = ca.fmax(0, vz - cost.climb_limit)
        over_descent = ca.fmax(0, -cost.descent_limit - vz)
        ground = 0
        for hx, hy, height, width in np.asarray(cost.hills):
            ground += height * ca.exp(-0.5 * ((x[pi[0]] - hx) ** 2 + (x[pi[1]] - hy) ** 2)
                                      / width**2)
        below_floor = ca.fmax(0, cost.altitude_floor + ground - x[pi[2]])
        value += 0.5 * cost.admissible_weight * (
            over_speed**2 + over_climb**2 + over_descent**2 + below_floor**2)
    # eq. (8), per valid bogey at its predicted position of this step
    if cost.proximity_gain != 0.0:
        g = cost.proximity_shape
        for l in range(obstacles.shape[1]):
            dx = x[pi[0]] - obstacles[0, l]
            dy = x[pi[1]] - obstacles[1, l]
            dz = x[pi[2]] - obstacles[2, l]
            if cost.volume_extent[0] > 0.0:
                penalty = _symbolic_shaped_penalty(cost, obstacles, l, dx, dy, dz)
            else:
                penalty = 1 / (g[0] * dx * dx + g[1] * dy * dy + g[2] * dz * dz
                               + cost.proximity_epsilon)
            if cost.proximity_radius > 0.0:
                d2 = dx * dx + dy * dy + dz * dz
                penalty = ca.if_else(d2 >= cost.proximity_radius**2, 0, penalty)
            value += cost.proximity_gain * penalty
    # stationary obstacles: distance to the nearest point of each solid
    for kind, cx, cy, base, a, b, height in np.asarray(cost.buildings):
        px, py, pz = x[pi[0]], x[pi[1]], x[pi[2]]
        dz = ca.fmax(base - pz, 0) + ca.fmin(base + height - pz, 0)
        if kind == 0.0:
            rx, ry = px - cx, py - cy
            dx = ca.fmax(rx - a, 0) + ca.fmin(rx + a, 0)
            dy = ca.fmax(ry - b, 0) + ca.fmin(ry + b, 0)
            d2 = dx * dx + dy * dy + dz * dz
        else:
            r = ca.sqrt((px - cx) ** 2 + (py - cy) ** 2 + 1e-12)
            dr = ca.fmax(r - a, 0)
            d2 = dr * dr + dz * dz
        value += cost.obstacle_gain / (d2 + cost.obstacle_epsilon)
    return value


def _input_rows(ca, model, u, m):
    """Split the model's input constraints into variable bounds and general rows."""
    lower = np.asarray(model.u_min, dtype=float).copy()
    upper = np.asarray(model.u_max, dtype=float).copy()
    rows = []
    for expression, lo, hi in model.casadi_input_constraints(u):
        index = None
        if expression.is_symbolic():
            for j in range(m):
                if ca.is_equal(expression, u[j]):
                    index = j
                    break
        if index is None:
            rows.append((expression, float(lo), float(hi)))
        else:
            lower[index] = max(lower[index], float(lo))
            upper[index] = min(upper[index], float(hi))
    return lower, upper, rows


def build_reference_nlp(problem, x0):
    """The multiple-shooting NLP of ``problem`` from ``x0``.

    Returns ``(nlp, bounds)``: ``nlp`` is CasADi's ``{"x", "f", "g"}`` dict with
    the decision vector ``[u_0, x_1, u_1, x_2, ..., u_{N-1}, x_N]``; ``bounds``
    holds ``lbx``, ``ubx``, ``lbg``, ``ubg`` and the index arrays ``iu`` (N, m)
    and ``ix`` (N, n) of the inputs and states in the decision vector.
    """
    ca = _casadi()
    model, cost = problem.model, problem.cost
    N, n, m = problem.horizon, model.n_states, model.n_inputs
    x0 = np.asarray(x0, dtype=float)
    valid = np.flatnonzero(problem.valid)
    obstacles = problem.obstacles[valid]  # (B_valid, N+1, 3)

    # one symbolic stage, terminal, dynamics and input-constraint function,
    # called once per step (CasADi inlines SX functions called on SX arguments)
    xs, us = ca.SX.sym("x", n), ca.SX.sym("u", m)
    xr, ur = ca.SX.sym("x_ref", n), ca.SX.sym("u_ref", m)
    ob = ca.SX.sym("eta", obstacles.shape[2], len(valid))  # [x, y, z(, sigma_h, sigma_z)]
    R = cost.input_weight
    stage = _symbolic_state_cost(ca, cost, cost.state_weight, xs, xr, ob)
    for j in range(m):
        if R[j] != 0.0:
            stage += 0.5 * R[j] * (us[j] - ur[j]) ** 2
    stage_fn = ca.Function("L", [xs, us, xr, ur, ob], [stage])
    terminal_fn = ca.Function("F", [xs, xr, ob], [_symbolic_state_cost(
        ca, cost, cost.terminal_weight, xs, xr, ob)])
    step_fn = ca.Function("f", [xs, us], [model.casadi_step(xs, us)])
    u_lower, u_upper, input_rows = _input_rows(ca, model, us, m)
    rows_fn = ca.Function("h", [us], [ca.vertcat(*(e for e, _, _ in input_rows))]) \
        if input_rows else None

    U = [ca.SX.sym(f"u{k}", m) for k in range(N)]
    X = [ca.SX(ca.DM(x0))] + [ca.SX.sym(f"x{k + 1}", n) for k in range(N)]
    w, lbx, ubx, g, lbg, ubg = [], [], [], [], [], []
    iu = np.zeros((N, m), dtype=int)
    ix = np.zeros((N, n), dtype=int)
    offset = 0
    f = 0
    for k in range(N):
        w.append(U[k])
        lbx.extend(u_lower)
        ubx.extend(u_upper)
        iu[k] = np.arange(offset, offset + m)
        offset += m
        w.append(X[k + 1])
        lbx.extend([-np.inf] * n)
        ubx.extend([np.inf] * n)
        ix[k] = np.arange(offset, offset + n)
        offset += n
        f += stage_fn(X[k], U[k], problem.x_ref[k], problem.u_ref[k], obstacles[:, k, :].T)
        g.append(step_fn(X[k], U[k]) - X[k + 1])  # eq. (1)
        lbg.extend([0.0] * n)
        ubg.extend([0.0] * n)
        if rows_fn is not None:  # eq. (6), rows that are not plain bounds
            g.append(rows_fn(U[k]))
            lbg.extend(lo for _, lo, _ in input_rows)
            ubg.extend(hi for _, _, hi in input_rows)
    f += terminal_fn(X[N], problem.x_ref[N], obstacles[:, N, :].T)
    nlp = {"x": ca.vertcat(*w), "f": f, "g": ca.vertcat(*g)}
    bounds = dict(lbx=np.array(lbx), ubx=np.array(ubx), lbg=np.array(lbg), ubg=np.array(ubg),
                  iu=iu, ix=ix)
    return nlp, bounds


def solve_reference(problem, x0, u0=None, *, max_iter: int = 3000, tol: float = 1e-10,
                    print_level: int = 0) -> ReferenceResult:
    """Solve ``problem`` from ``x0`` with IPOPT (multiple shooting, exact Hessian).

    Parameters
    ----------
    problem : OptimalControlProblem
    x0 : (n,) initial state
    u0 : (N, m) initial guess of the inputs (e.g. the gradient method's solution);
        zeros when None. It is projected onto the admissible set, and the states
        are initialised with its rollout.
    max_iter, tol, print_level : IPOPT's options of the same names

    Raises
    ------
    ImportError
        When CasADi is not installed ("install evade[reference]").
    """
    ca = _casadi()
    model = problem.model
    N, n, m = problem.horizon, model.n_states, model.n_inputs
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (n,) or not np.all(np.isfinite(x0)):
        raise ConfigError("x0", f"must be a finite vector of {n} states")
    if u0 is None:
        u_guess = np.zeros((N, m))
    else:
        u_guess = np.array(u0, dtype=float)
        if u_guess.shape != (N, m):
            raise ConfigError("u0", f"must have shape ({N}, {m})")
    u_guess = np.array([model.project(u) for u in u_guess])
    x_guess = problem.rollout(x0, u_guess)

    started = time.perf_counter()
    nlp, bounds = build_reference_nlp(problem, x0)
    options = {
        "print_time": False,
        "ipopt": {
            "max_iter": int(max_iter),
            "tol": float(tol),
            "print_level": int(print_level),
            "sb": "yes",
            "mu_strategy": "adaptive",
        },
    }
    solver = ca.nlpsol("evade_reference", "ipopt", nlp, options)
    build_time = time.perf_counter() - started

    w0 = np.zeros(nlp["x"].shape[0])
    w0[bounds["iu"]] = u_guess
    w0[bounds["ix"]] = x_guess[1:]
    started = time.perf_counter()
    solution = solver(x0=w0, lbx=bounds["lbx"], ubx=bounds["ubx"], lbg=bounds["lbg"],
                      ubg=bounds["ubg"])
    solve_time = time.perf_counter() - started
    stats = solver.stats()

    w = np.asarray(solution["x"]).ravel()
    u = np.array([model.project(row) for row in w[bounds["iu"]]])
    x_shoot = np.vstack([x0, w[bounds["ix"]]])
    x = problem.rollout(x0, u)
    defect = max((float(np.max(np.abs(model.step(x_shoot[k], w[bounds["iu"][k]])
                                      - x_shoot[k + 1]))) for k in range(N)), default=0.0)
    return ReferenceResult(
        u=u, x=x, cost=float(solution["f"]), cost_check=problem.cost_of(x0, u),
        success=bool(stats.get("success", False)),
        status=str(stats.get("return_status", "unknown")),
        solve_time=float(solve_time), iterations=int(stats.get("iter_count", -1)),
        build_time=float(build_time), max_defect=defect,
    )


__all__ = ["ReferenceResult", "build_reference_nlp", "ipopt_reference_available",
           "solve_reference"]
