"""Python front door of the optimiser: the problem, the result, the solver.

``solve_trajectory(problem, x0)`` is the one-call form; :class:`GradientSolver`
keeps its workspace and the warm start between calls (the closed loop uses the
compiled kernels directly, with the same workspace layout).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cost import CostParams
from ..errors import ConfigError
from .kernels import (
    STATUS_CONVERGED,
    STATUS_MESSAGES,
    SolverSettings,
    Workspace,
    costate_gradient,
    make_workspace,
    project_inputs,
    rollout_cost,
    shift_inputs,
    solve_projected_gradient,
)


def default_settings(**changes) -> SolverSettings:
    """Solver settings with documented defaults, overridden by ``changes``.

    Defaults: at most 60 iterations, tolerance 1e-3 on the scaled projected
    gradient or 1e-5 on the predicted relative decrease of the next spectral
    step (|g^T d| / |V|), a 10 ms wall-clock budget (a quarter of the 40 ms control period),
    Armijo constant 1e-4, non-monotone memory 8, spectral step in [1e-8, 1e3].
    """
    values = dict(max_iterations=60, tolerance=1e-3, cost_tolerance=1e-5, time_budget=0.010,
                  armijo=1e-4, memory=8, step_min=1e-8, step_max=1e3)
    unknown = set(changes) - set(values)
    if unknown:
        raise ConfigError(sorted(unknown)[0], "unknown solver setting")
    values.update(changes)
    if int(values["max_iterations"]) < 0:
        raise ConfigError("max_iterations", "must be >= 0")
    if not values["tolerance"] > 0:
        raise ConfigError("tolerance", "must be > 0")
    if not values["cost_tolerance"] >= 0:
        raise ConfigError("cost_tolerance", "must be >= 0")
    if not 1 <= int(values["memory"]) <= 16:
        raise ConfigError("memory", "must be between 1 and 16")
    return SolverSettings(
        max_iterations=int(values["max_iterations"]), tolerance=float(values["tolerance"]),
        cost_tolerance=float(values["cost_tolerance"]),
        time_budget=float(values["time_budget"]), armijo=float(values["armijo"]),
        memory=int(values["memory"]), step_min=float(values["step_min"]),
        step_max=float(values["step_max"]),
    )


@dataclass(frozen=True)
class OptimalControlProblem:
    """One instance of the receding-horizon problem of eq. (3)-(5).

    Attributes
    ----------
    model : VehicleModel, the planning model (eq. 1)
    cost : CostParams, the weights of the current mode (eq. 5, 8)
    x_ref : (N+1, n) reference states along the original course
    u_ref : (N, m) reference inputs (zeros: the paper's 1/2 u^T R u)
    obstacles : (B, N+1, 3) predicted bogey positions over the horizon [m]
    valid : (B,) bool, which bogeys are tracked
    """

    model: object
    cost: CostParams
    x_ref: np.ndarray
    u_ref: np.ndarray
    obstacles: np.ndarray
    valid: np.ndarray

    @property
    def horizon(self) -> int:
        return self.u_ref.shape[0]

    @classmethod
    def build(cls, model, cost, x_ref, u_ref=None, obstacles=None, valid=None):
        """Check shapes and make contiguous float arrays."""
        x_ref = np.ascontiguousarray(x_ref, dtype=np.float64)
        if x_ref.ndim != 2 or x_ref.shape[1] != model.n_states or x_ref.shape[0] < 2:
            raise ConfigError("x_ref", f"must have shape (N+1, {model.n_states})")
        N = x_ref.shape[0] - 1
        u_ref = np.zeros((N, model.n_inputs)) if u_ref is None else u_ref
        u_ref = np.ascontiguousarray(u_ref, dtype=np.float64)
        if u_ref.shape != (N, model.n_inputs):
            raise ConfigError("u_ref", f"must have shape ({N}, {model.n_inputs})")
        obstacles = np.zeros((0, N + 1, 3)) if obstacles is None else obstacles
        obstacles = np.ascontiguousarray(obstacles, dtype=np.float64)
        if obstacles.ndim != 3 or obstacles.shape[1:] != (N + 1, 3):
            raise ConfigError("obstacles", f"must have shape (B, {N + 1}, 3)")
        valid = np.ones(obstacles.shape[0], dtype=np.bool_) if valid is None else valid
        valid = np.ascontiguousarray(valid, dtype=np.bool_)
        if valid.shape != (obstacles.shape[0],):
            raise ConfigError("valid", f"must have shape ({obstacles.shape[0]},)")
        if not valid.all():
            obstacles = obstacles.copy()
            obstacles[~valid] = 0.0  # untracked bogeys are masked; their rows are unused
        for name, a in (("x_ref", x_ref), ("u_ref", u_ref), ("obstacles", obstacles)):
            if not np.all(np.isfinite(a)):
                raise ConfigError(name, "contains NaN or infinite values")
        return cls(model, cost, x_ref, u_ref, obstacles, valid)

    def cost_of(self, x0, U) -> float:
        """V of eq. (4) for inputs ``U`` (N, m) from ``x0`` (after saturation)."""
        U = np.array(U, dtype=np.float64)
        project_inputs(self.model.params, U)
        X = np.empty((self.horizon + 1, self.model.n_states))
        return float(rollout_cost(self.model.params, self.cost, _x0(self, x0), U, self.x_ref,
                                  self.u_ref, self.obstacles, self.valid, X))

    def gradient_of(self, x0, U) -> np.ndarray:
        """dV/dU (N, m) by the costate recursion, at ``U`` as given (no saturation)."""
        U = np.ascontiguousarray(U, dtype=np.float64)
        work = make_workspace(self.model.n_states, self.model.n_inputs, self.horizon,
                              np.ones(self.model.n_inputs))
        rollout_cost(self.model.params, self.cost, _x0(self, x0), U, self.x_ref, self.u_ref,
                     self.obstacles, self.valid, work.X)
        gradient = np.empty_like(U)
        costate_gradient(self.model.params, self.cost, work.X, U, self.x_ref, self.u_ref,
                         self.obstacles, self.valid, work, gradient)
        return gradient

    def rollout(self, x0, U) -> np.ndarray:
        """States (N+1, n) of eq. (1) under ``U`` as given."""
        X = np.empty((self.horizon + 1, self.model.n_states))
        rollout_cost(self.model.params, self.cost, _x0(self, x0),
                     np.ascontiguousarray(U, dtype=np.float64), self.x_ref, self.u_ref,
                     self.obstacles, self.valid, X)
        return X


def _x0(problem, x0) -> np.ndarray:
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    if x0.shape != (problem.model.n_states,) or not np.all(np.isfinite(x0)):
        raise ConfigError("x0", f"must be a finite vector of {problem.model.n_states} states")
    return x0


@dataclass(frozen=True)
class PlanResult:
    """What one solve returns (in the manner of ``scipy.optimize.OptimizeResult``).

    Attributes
    ----------
    u : (N, m) optimal inputs u*, always within the input bounds
    x : (N+1, n) predicted states y* under ``u``
    cost : float, V(u) of eq. (4)
    iterations : int
    status : int, 0 converged, 1 iteration limit, 2 time budget, 3 line search
    message : str, why the solver stopped
    projected_gradient_norm : float, scaled stationarity measure at ``u``
    solve_time : float [s], wall clock inside the compiled solver
    """

    u: np.ndarray
    x: np.ndarray
    cost: float
    iterations: int
    status: int
    message: str
    projected_gradient_norm: float
    solve_time: float

    @property
    def success(self) -> bool:
        return self.status == STATUS_CONVERGED


class GradientSolver:
    """The indirect (costate) projected-gradient method with a kept warm start.

    Parameters
    ----------
    model : VehicleModel
    horizon : int, N
    settings : SolverSettings (see :func:`default_settings`)
    """

    def __init__(self, model, horizon: int, settings: SolverSettings | None = None):
        if int(horizon) < 1:
            raise ConfigError("horizon", "must be >= 1")
        self.model = model
        self.horizon = int(horizon)
        self.settings = settings or default_settings()
        self.work: Workspace = make_workspace(model.n_states, model.n_inputs, self.horizon,
                                              input_scale(model))
        self.u = np.zeros((self.horizon, model.n_inputs))

    def solve(self, problem: OptimalControlProblem, x0, u0=None) -> PlanResult:
        """Solve from ``x0``; start from ``u0`` (N, m) or the kept warm start."""
        if problem.horizon != self.horizon:
            raise ConfigError("horizon", f"problem has N={problem.horizon}, solver {self.horizon}")
        if u0 is not None:
            u0 = np.asarray(u0, dtype=np.float64)
            if u0.shape != self.u.shape:
                raise ConfigError("u0", f"must have shape {self.u.shape}")
            self.u[:] = u0
        value, iterations, status, pg_norm, elapsed = solve_projected_gradient(
            self.model.params, problem.cost, self.settings, _x0(problem, x0), problem.x_ref,
            problem.u_ref, problem.obstacles, problem.valid, self.u, self.work)
        return PlanResult(u=self.u.copy(), x=self.work.X.copy(), cost=float(value),
                          iterations=int(iterations), status=int(status),
                          message=STATUS_MESSAGES[int(status)],
                          projected_gradient_norm=float(pg_norm), solve_time=float(elapsed))

    def shift(self) -> None:
        """Warm start for the next period: shift the inputs one step earlier."""
        shift_inputs(self.u)


def input_scale(model) -> np.ndarray:
    """Typical magnitude of each input [input units]: half its bound range."""
    scale = 0.5 * (np.asarray(model.u_max, dtype=float) - np.asarray(model.u_min, dtype=float))
    return np.where(scale > 0, scale, 1.0)


def solve_trajectory(problem: OptimalControlProblem, x0, u0=None,
                     settings: SolverSettings | None = None) -> PlanResult:
    """Solve ``problem`` from ``x0`` once (cold start at zero inputs unless ``u0``)."""
    solver = GradientSolver(problem.model, problem.horizon, settings)
    return solver.solve(problem, x0, u0)
