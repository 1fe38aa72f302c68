"""Python front door of the optimiser: the problem, the result, the solvers.

``solve_trajectory(problem, x0, solver="gradient" | "ddp" | "auto")`` is the one-call
form; :class:`GradientSolver` (the paper's costate gradient method) and
:class:`DDPSolver` (control-limited iLQR, :mod:`evade.optim.ddp`) keep their
workspace and the warm start between calls (the closed loop uses the compiled
kernels directly, with the same workspace layouts). ``"auto"`` is not a third
method: :func:`resolve_solver` picks one of the two by the horizon.

Every argument is checked here, before any compiled code runs: a wrong type,
shape, dtype or a non-finite value raises :class:`~evade.errors.ConfigError`
naming the argument. The compiled kernels themselves never fail on
non-finite data: they return ``STATUS_NONFINITE`` (see :class:`PlanResult`).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from ..cost import CostParams
from ..errors import ConfigError, real_number
from ..vehicles.base import planning_kernels
from .ddp import make_ddp_workspace, solve_ddp
from .kernels import (
    PRECONDITIONER_NONE,
    PRECONDITIONERS,
    STATUS_CONVERGED,
    STATUS_MESSAGES,
    STATUS_NAMES,
    SolverSettings,
    costate_gradient,
    make_workspace,
    project_inputs,
    rollout_cost,
    shift_inputs,
    solve_projected_gradient,
)

SOLVERS = ("gradient", "ddp", "auto")
SOLVER_CONFIGS = {
    "gradient": ("gradient", "none"),
    "ddp": ("ddp", "none"),
    "gradient_diagonal": ("gradient", "diagonal"),
    "auto": ("auto", "none"),
}
"""The configurations the benchmarks compare: name -> (``planner.solver``,
``planner.preconditioner``)."""

AUTO_DDP_FROM = 140
"""Horizon N [steps] from which ``solver="auto"`` picks ddp; below it, the gradient method
with the diagonal preconditioner. Measured crossover of their converged cold solves on
the benchmark's problems (README, "One setting for every horizon";
``docs/scripts/auto_crossover.py``): in two runs, the gradient method was the faster on
6 of 11 problems at N = 125, and ddp on 9 and 7 of 11 at N = 150."""


def resolve_solver(solver: str, preconditioner: str, horizon: int) -> tuple[str, str]:
    """The method and the preconditioner that ``solver`` names at ``horizon`` [steps].

    ``"gradient"`` and ``"ddp"`` are returned as given; ``"auto"`` is
    ``("gradient", "diagonal")`` for ``horizon < AUTO_DDP_FROM`` and ``("ddp", "none")``
    from it on (``preconditioner`` must then be ``"none"``: auto chooses it).
    """
    if solver not in SOLVERS:
        raise ConfigError("solver", f"must be one of {', '.join(SOLVERS)}, got {solver!r}")
    if solver != "auto":
        return solver, preconditioner
    if preconditioner != "none":
        raise ConfigError("preconditioner", "must be none with solver auto, which chooses it")
    return ("gradient", "diagonal") if horizon < AUTO_DDP_FROM else ("ddp", "none")


def default_settings(**changes) -> SolverSettings:
    """Solver settings with documented defaults, overridden by ``changes``.

    Defaults: at most 60 iterations, tolerance 1e-3 on the scaled projected
    gradient (the only test that reports "converged"), 1e-5 on the predicted
    relative decrease of the next step (|g^T d| / |V| for the gradient method,
    the quadratic model's full-step decrease for DDP; its own status), a 10 ms
    wall-clock budget (a quarter of the 40 ms control period; 0 = none),
    Armijo constant 1e-4, non-monotone memory 8, spectral step in [1e-8, 1e3],
    ``preconditioner="none"`` (or ``"diagonal"``: the per-step diagonal metric of
    :func:`evade.optim.kernels.diagonal_metric`) (the last four: gradient method;
    DDP uses the Armijo constant as its line-search acceptance ratio and ignores the
    preconditioner), ``curvature_below=0.5`` (DDP: the scaled projected-gradient norm
    below which the backward pass adds the dynamics' second-order term; 0 = never,
    above 2 = always; :mod:`evade.optim.ddp`).
    """
    values = dict(max_iterations=60, tolerance=1e-3, cost_tolerance=1e-5, time_budget=0.010,
                  armijo=1e-4, memory=8, step_min=1e-8, step_max=1e3,
                  preconditioner=PRECONDITIONER_NONE, curvature_below=0.5)
    unknown = set(changes) - set(values)
    if unknown:
        raise ConfigError(sorted(unknown)[0], "unknown solver setting")
    values.update(changes)
    preconditioner = values["preconditioner"]
    if isinstance(preconditioner, str):
        if preconditioner not in PRECONDITIONERS:
            raise ConfigError("preconditioner", f"must be one of {', '.join(PRECONDITIONERS)}"
                                                f", got {preconditioner!r}")
        values["preconditioner"] = PRECONDITIONERS[preconditioner]
    elif isinstance(preconditioner, bool) or preconditioner not in PRECONDITIONERS.values():
        raise ConfigError("preconditioner", f"must be one of {', '.join(PRECONDITIONERS)}, "
                                            f"got {preconditioner!r}")
    values["preconditioner"] = int(values["preconditioner"])
    for name in ("max_iterations", "memory"):
        value = values[name]
        if isinstance(value, bool) or not isinstance(value, numbers.Integral | float) or (
                isinstance(value, float) and not value.is_integer()):
            raise ConfigError(name, f"must be an integer, got {value!r}")
        values[name] = int(value)
    for name in ("tolerance", "cost_tolerance", "time_budget", "armijo", "step_min",
                 "step_max", "curvature_below"):
        values[name] = real_number(name, values[name])
        if not np.isfinite(values[name]):
            raise ConfigError(name, "must be finite")
    if values["max_iterations"] < 0:
        raise ConfigError("max_iterations", "must be >= 0")
    if not values["tolerance"] > 0:
        raise ConfigError("tolerance", "must be > 0")
    if not values["cost_tolerance"] >= 0:
        raise ConfigError("cost_tolerance", "must be >= 0")
    if not 1 <= values["memory"] <= 16:
        raise ConfigError("memory", "must be between 1 and 16")
    if not values["curvature_below"] >= 0:
        raise ConfigError("curvature_below", "must be >= 0")
    if not 0 < values["armijo"] < 1:
        raise ConfigError("armijo", "must be in (0, 1)")
    if not 0 < values["step_min"] <= values["step_max"]:
        raise ConfigError("step_min", "needs 0 < step_min <= step_max")
    return SolverSettings(**values)


def _checked_settings(settings) -> SolverSettings:
    if settings is None:
        return default_settings()
    if not isinstance(settings, SolverSettings):
        raise ConfigError("settings", f"must be a SolverSettings (default_settings()), got "
                                      f"{type(settings).__name__}")
    return default_settings(**settings._asdict())


def _real_array(value, name: str, shape=None, finite: bool = True) -> np.ndarray:
    """``value`` as a C-contiguous float64 array, or ConfigError naming ``name``."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        raise ConfigError(name, "must be an array of real numbers") from None
    if array.dtype.kind not in "biuf":
        raise ConfigError(name, f"must be an array of real numbers, got dtype {array.dtype}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if shape is not None and array.shape != tuple(shape):
        raise ConfigError(name, f"must have shape {tuple(shape)}, got {array.shape}")
    if finite and not np.all(np.isfinite(array)):
        raise ConfigError(name, "contains NaN or infinite values")
    return array


def _check_model(model) -> None:
    params = getattr(model, "params", None)
    try:
        planning_kernels(type(params))
    except KeyError:
        raise ConfigError("model", f"{type(model).__name__} is not a planning model with "
                                   "registered kernels (see evade.vehicles.base)") from None
    for name in ("n_states", "n_inputs", "u_min", "u_max"):
        if not hasattr(model, name):
            raise ConfigError("model", f"{type(model).__name__} has no {name}")


def _checked_cost(cost, model) -> CostParams:
    """A CostParams of the right sizes for ``model``, with canonical field types."""
    if not isinstance(cost, CostParams):
        raise ConfigError("cost", f"must be a CostParams (evade.cost.build_cost), got "
                                  f"{type(cost).__name__}")
    n, m = model.n_states, model.n_inputs
    try:
        fields = dict(
            state_weight=tuple(float(v) for v in cost.state_weight),
            input_weight=tuple(float(v) for v in cost.input_weight),
            terminal_weight=tuple(float(v) for v in cost.terminal_weight),
            position_index=tuple(int(v) for v in cost.position_index),
            velocity_index=tuple(int(v) for v in cost.velocity_index),
            heading_index=int(cost.heading_index),
            proximity_shape=tuple(float(v) for v in cost.proximity_shape),
            volume_extent=tuple(float(v) for v in cost.volume_extent),
        )
        for name in ("speed_limit", "climb_limit", "descent_limit", "altitude_floor",
                     "admissible_weight", "proximity_gain", "proximity_epsilon",
                     "proximity_radius", "obstacle_gain", "obstacle_epsilon",
                     "volume_power", "inflation", "sphere_weight"):
            fields[name] = float(getattr(cost, name))
    except (TypeError, ValueError) as error:
        raise ConfigError("cost", f"fields must be numbers ({error})") from None
    if len(fields["state_weight"]) != n or len(fields["terminal_weight"]) != n:
        raise ConfigError("cost", f"state weights must have {n} entries (the model's states)")
    if len(fields["input_weight"]) != m:
        raise ConfigError("cost", f"input weights must have {m} entries (the model's inputs)")
    indices = (*fields["position_index"], *fields["velocity_index"])
    if len(fields["position_index"]) != 3 or len(fields["velocity_index"]) != 3 or len(
            fields["proximity_shape"]) != 3 or not all(
            0 <= i < n for i in indices) or not -1 <= fields["heading_index"] < n:
        raise ConfigError("cost", "position/velocity/heading indices do not fit the model")
    if len(fields["volume_extent"]) != 2 or min(fields["volume_extent"]) < 0:
        raise ConfigError("cost", "volume_extent must be (R, H) >= 0 [m]")
    if fields["volume_power"] < 1 or fields["inflation"] < 0 or fields["sphere_weight"] < 0:
        raise ConfigError("cost", "volume_power must be >= 1, inflation and sphere_weight "
                                  ">= 0")
    for name, value in fields.items():
        values = value if isinstance(value, tuple) else (value,)
        if not all(np.isfinite(values)):
            raise ConfigError("cost", f"{name} must be finite")
    fields["hills"] = _real_array(cost.hills, "cost.hills").reshape(-1, 4) if np.size(
        cost.hills) else np.zeros((0, 4))
    fields["buildings"] = _real_array(cost.buildings, "cost.buildings").reshape(-1, 7) if \
        np.size(cost.buildings) else np.zeros((0, 7))
    return CostParams(**fields)


@dataclass(frozen=True)
class OptimalControlProblem:
    """One instance of the receding-horizon problem of eq. (3)-(5).

    Attributes
    ----------
    model : VehicleModel, the planning model (eq. 1)
    cost : CostParams, the weights of the current mode (eq. 5, 8)
    x_ref : (N+1, n) reference states along the original course
    u_ref : (N, m) reference inputs (zeros: the paper's 1/2 u^T R u)
    obstacles : (B, N+1, 3) predicted bogey positions over the horizon [m], or (B, N+1, 5)
        with each prediction's 1-sigma horizontal and vertical uncertainty [m] (evade.cost)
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
        """Check every argument (ConfigError naming it) and make contiguous float arrays."""
        _check_model(model)
        cost = _checked_cost(cost, model)
        n, m = model.n_states, model.n_inputs
        x_ref = _real_array(x_ref, "x_ref")
        if x_ref.ndim != 2 or x_ref.shape[1] != n or x_ref.shape[0] < 2:
            raise ConfigError("x_ref", f"must have shape (N+1, {n}) with N >= 1, got "
                                       f"{x_ref.shape}")
        N = x_ref.shape[0] - 1
        u_ref = np.zeros((N, m)) if u_ref is None else _real_array(u_ref, "u_ref", (N, m))
        if obstacles is None:
            obstacles = np.zeros((0, N + 1, 3))
        obstacles = _real_array(obstacles, "obstacles", finite=False)
        if obstacles.ndim != 3 or obstacles.shape[1] != N + 1 or obstacles.shape[2] not in (3, 5):
            raise ConfigError("obstacles", f"must have shape (B, {N + 1}, 3) or (B, {N + 1}, 5)"
                                           f" (with the 1-sigma spreads), got {obstacles.shape}")
        B = obstacles.shape[0]
        if valid is None:
            valid = np.ones(B, dtype=np.bool_)
        valid_array = np.asarray(valid)
        if valid_array.dtype.kind not in "biu" or valid_array.shape != (B,) or not np.all(
                (valid_array == 0) | (valid_array == 1)):
            raise ConfigError("valid", f"must be {B} booleans (one per bogey)")
        valid = np.ascontiguousarray(valid_array, dtype=np.bool_)
        if not valid.all():
            obstacles = obstacles.copy()
            obstacles[~valid] = 0.0  # untracked bogeys are masked; their rows are unused
        if not np.all(np.isfinite(obstacles)):
            raise ConfigError("obstacles", "contains NaN or infinite values")
        return cls(model, cost, x_ref, u_ref, obstacles, valid)

    def _inputs(self, U, name="U") -> np.ndarray:
        return _real_array(U, name, (self.horizon, self.model.n_inputs))

    def cost_of(self, x0, U) -> float:
        """V of eq. (4) for inputs ``U`` (N, m) from ``x0`` (n,) (after saturation)."""
        x0 = _x0(self, x0)
        U = self._inputs(U).copy()
        project_inputs(self.model.params, U)
        X = np.empty((self.horizon + 1, self.model.n_states))
        return float(rollout_cost(self.model.params, self.cost, x0, U, self.x_ref,
                                  self.u_ref, self.obstacles, self.valid, X))

    def gradient_of(self, x0, U) -> np.ndarray:
        """dV/dU (N, m) by the costate recursion, at ``U`` (N, m) as given (no saturation)."""
        x0 = _x0(self, x0)
        U = self._inputs(U)
        work = make_workspace(self.model.n_states, self.model.n_inputs, self.horizon,
                              np.ones(self.model.n_inputs))
        rollout_cost(self.model.params, self.cost, x0, U, self.x_ref, self.u_ref,
                     self.obstacles, self.valid, work.X)
        gradient = np.empty_like(U)
        costate_gradient(self.model.params, self.cost, work.X, U, self.x_ref, self.u_ref,
                         self.obstacles, self.valid, work, gradient)
        return gradient

    def rollout(self, x0, U) -> np.ndarray:
        """States (N+1, n) of eq. (1) from ``x0`` (n,) under ``U`` (N, m) as given."""
        x0 = _x0(self, x0)
        U = self._inputs(U)
        X = np.empty((self.horizon + 1, self.model.n_states))
        rollout_cost(self.model.params, self.cost, x0, U, self.x_ref, self.u_ref,
                     self.obstacles, self.valid, X)
        return X


def _x0(problem, x0) -> np.ndarray:
    n = problem.model.n_states
    try:
        return _real_array(x0, "x0", (n,))
    except ConfigError as error:
        raise ConfigError("x0", f"must be a finite vector of {n} states ({error.reason})") \
            from None


def _check_problem(problem) -> None:
    """A problem made without :meth:`OptimalControlProblem.build` is checked as strictly."""
    if not isinstance(problem, OptimalControlProblem):
        raise ConfigError("problem", f"must be an OptimalControlProblem, got "
                                     f"{type(problem).__name__}")
    _check_model(problem.model)
    if not isinstance(problem.cost, CostParams):
        raise ConfigError("problem.cost", "must be a CostParams")
    n, m = problem.model.n_states, problem.model.n_inputs
    N = problem.u_ref.shape[0] if isinstance(problem.u_ref, np.ndarray) else -1
    expected = (("x_ref", (N + 1, n)), ("u_ref", (N, m)))
    for name, shape in expected:
        a = getattr(problem, name)
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == shape
                and a.flags.c_contiguous and np.all(np.isfinite(a))):
            raise ConfigError(f"problem.{name}", "invalid: build problems with "
                                                 "OptimalControlProblem.build")
    o, v = problem.obstacles, problem.valid
    if not (isinstance(o, np.ndarray) and o.dtype == np.float64 and o.ndim == 3
            and o.shape[1] == N + 1 and o.shape[2] in (3, 5) and o.flags.c_contiguous
            and np.all(np.isfinite(o)) and isinstance(v, np.ndarray) and v.dtype == np.bool_
            and v.shape == (o.shape[0],)):
        raise ConfigError("problem.obstacles", "invalid: build problems with "
                                               "OptimalControlProblem.build")


@dataclass(frozen=True)
class PlanResult:
    """What one solve returns (in the manner of ``scipy.optimize.OptimizeResult``).

    Attributes
    ----------
    u : (N, m) optimal inputs u*, always finite and within the input bounds
    x : (N+1, n) predicted states y* under ``u`` (NaN when ``x0`` was not finite)
    cost : float, V(u) of eq. (4) (NaN when it could not be evaluated)
    iterations : int, accepted iterations
    status : int, why the solver stopped (``evade.optim.kernels.STATUS_TABLE``):

        * 0 ``converged``: the scaled projected gradient is at or below the
          tolerance (the only status that claims stationarity);
        * 1 ``max_iterations``: iteration limit reached;
        * 2 ``time_budget``: the wall-clock budget ran out; ``u`` is the best
          iterate found;
        * 3 ``line_search``: no step gave a further decrease (DDP: even with
          the largest regularisation);
        * 4 ``small_decrease``: the decrease predicted for the next step was
          below ``cost_tolerance |V|`` (tested from the first iteration on);
        * 5 ``nonfinite``: a non-finite ``x0``, warm start, cost or gradient;
          ``u`` is the best finite iterate, or the warm start with each
          non-finite entry replaced by the reference input and projected
          (eq. 6); the caller should not fly it as an optimum.

    message : str, the status in words (``STATUS_MESSAGES``)
    projected_gradient_norm : float, scaled stationarity measure at ``u`` (inf if unknown)
    solve_time : float [s], wall clock inside the compiled solver
    solver : str, "gradient" or "ddp"
    """

    u: np.ndarray
    x: np.ndarray
    cost: float
    iterations: int
    status: int
    message: str
    projected_gradient_norm: float
    solve_time: float
    solver: str = "gradient"

    @property
    def success(self) -> bool:
        return self.status == STATUS_CONVERGED

    @property
    def status_name(self) -> str:
        """The short name of ``status`` ("converged", "nonfinite", ...)."""
        return STATUS_NAMES[self.status]


class _Solver:
    """Shared front door of the compiled solvers (workspace, warm start, checks)."""

    name = ""

    def __init__(self, model, horizon: int, settings: SolverSettings | None = None):
        _check_model(model)
        if isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral):
            raise ConfigError("horizon", f"must be an integer, got {horizon!r}")
        if int(horizon) < 1:
            raise ConfigError("horizon", "must be >= 1")
        self.model = model
        self.horizon = int(horizon)
        self.settings = _checked_settings(settings)
        self.work = self._make_workspace(model.n_states, model.n_inputs, self.horizon,
                                         input_scale(model), input_groups(model))
        self.u = np.zeros((self.horizon, model.n_inputs))

    def solve(self, problem: OptimalControlProblem, x0, u0=None) -> PlanResult:
        """Solve from ``x0`` (n,); start from ``u0`` (N, m) or the kept warm start."""
        _check_problem(problem)
        if problem.horizon != self.horizon:
            raise ConfigError("horizon", f"problem has N={problem.horizon}, solver {self.horizon}")
        if type(problem.model.params) is not type(self.model.params) or (
                problem.model.params != self.model.params):
            raise ConfigError("problem", "its model differs from the solver's")
        x0 = _x0(problem, x0)
        if u0 is not None:
            self.u[:] = _real_array(u0, "u0", self.u.shape)
        cost = _checked_cost(problem.cost, problem.model)
        value, iterations, status, pg_norm, elapsed = self._kernel(
            self.model.params, cost, self.settings, x0, problem.x_ref, problem.u_ref,
            problem.obstacles, problem.valid, self.u, self.work)
        return PlanResult(u=self.u.copy(), x=self.work.X.copy(), cost=float(value),
                          iterations=int(iterations), status=int(status),
                          message=STATUS_MESSAGES[int(status)],
                          projected_gradient_norm=float(pg_norm), solve_time=float(elapsed),
                          solver=self.name)

    def shift(self) -> None:
        """Warm start for the next period: shift the inputs one step earlier."""
        shift_inputs(self.u)


class GradientSolver(_Solver):
    """The indirect (costate) projected-gradient method with a kept warm start.

    Parameters
    ----------
    model : VehicleModel
    horizon : int, N
    settings : SolverSettings (see :func:`default_settings`)
    """

    name = "gradient"

    @staticmethod
    def _make_workspace(n, m, N, scale, groups):
        return make_workspace(n, m, N, scale, groups)

    @staticmethod
    def _kernel(*args):
        return solve_projected_gradient(*args)


class DDPSolver(_Solver):
    """Control-limited iLQR / DDP (:mod:`evade.optim.ddp`) with a kept warm start.

    Parameters
    ----------
    model : VehicleModel
    horizon : int, N
    settings : SolverSettings (see :func:`default_settings`)
    """

    name = "ddp"

    @staticmethod
    def _make_workspace(n, m, N, scale, groups):
        return make_ddp_workspace(n, m, N, scale)

    @staticmethod
    def _kernel(*args):
        return solve_ddp(*args)


def input_scale(model) -> np.ndarray:
    """Typical magnitude of each input [input units]: half its bound range."""
    scale = 0.5 * (np.asarray(model.u_max, dtype=float) - np.asarray(model.u_min, dtype=float))
    return np.where(scale > 0, scale, 1.0)


def input_groups(model) -> np.ndarray:
    """Which inputs share a metric in the diagonal preconditioner (m,) ints: the model's
    ``input_groups`` (inputs coupled by eq. (6) in one group), else all in one group."""
    groups = getattr(model, "input_groups", None)
    if groups is None:
        return np.zeros(model.n_inputs, dtype=np.int64)
    groups = np.asarray(groups, dtype=np.int64)
    if groups.shape != (model.n_inputs,):
        raise ConfigError("model", f"{type(model).__name__}.input_groups needs "
                                   f"{model.n_inputs} entries, one per input")
    return groups


def make_solver(model, horizon: int, settings: SolverSettings | None = None,
                solver: str = "gradient") -> _Solver:
    """A :class:`GradientSolver` or a :class:`DDPSolver` by name ("gradient" | "ddp"), or
    the one "auto" picks at ``horizon`` (:func:`resolve_solver`; with the gradient method
    it sets ``settings.preconditioner`` to the diagonal one)."""
    if solver == "auto":
        if isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral):
            raise ConfigError("horizon", f"must be an integer, got {horizon!r}")
        solver, preconditioner = resolve_solver("auto", "none", int(horizon))
        settings = _checked_settings(settings)._replace(
            preconditioner=PRECONDITIONERS[preconditioner])
    if solver == "gradient":
        return GradientSolver(model, horizon, settings)
    if solver == "ddp":
        return DDPSolver(model, horizon, settings)
    raise ConfigError("solver", f"must be one of {', '.join(SOLVERS)}, got {solver!r}")


def solve_trajectory(problem: OptimalControlProblem, x0, u0=None,
                     settings: SolverSettings | None = None,
                     solver: str = "gradient") -> PlanResult:
    """Solve ``problem`` from ``x0`` (n,) once (cold start at zero inputs unless ``u0`` (N, m)).

    ``solver``: "gradient" (the costate projected-gradient method), "ddp"
    (control-limited iLQR) or "auto" (one of them by the horizon, :func:`resolve_solver`);
    each returns a :class:`PlanResult`, whose ``solver`` names the method that ran.
    """
    if solver not in SOLVERS:
        raise ConfigError("solver", f"must be one of {', '.join(SOLVERS)}, got {solver!r}")
    _check_problem(problem)
    return make_solver(problem.model, problem.horizon, settings, solver).solve(problem, x0, u0)
