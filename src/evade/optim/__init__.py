"""The optimiser: the paper's indirect (costate) gradient method and control-limited
iLQR / DDP, compiled, behind one problem / result interface."""

from .ddp import DDPWorkspace, make_ddp_workspace, solve_ddp
from .kernels import (
    STATUS_CONVERGED,
    STATUS_LINE_SEARCH,
    STATUS_MAX_ITERATIONS,
    STATUS_MESSAGES,
    STATUS_NAMES,
    STATUS_NONFINITE,
    STATUS_SMALL_DECREASE,
    STATUS_TABLE,
    STATUS_TIME_BUDGET,
    SolverSettings,
    solve_projected_gradient,
)
from .solver import (
    SOLVERS,
    DDPSolver,
    GradientSolver,
    OptimalControlProblem,
    PlanResult,
    default_settings,
    input_scale,
    make_solver,
    resolve_solver,
    solve_trajectory,
)

__all__ = [
    "SOLVERS",
    "STATUS_CONVERGED",
    "STATUS_LINE_SEARCH",
    "STATUS_MAX_ITERATIONS",
    "STATUS_MESSAGES",
    "STATUS_NAMES",
    "STATUS_NONFINITE",
    "STATUS_SMALL_DECREASE",
    "STATUS_TABLE",
    "STATUS_TIME_BUDGET",
    "DDPSolver",
    "DDPWorkspace",
    "GradientSolver",
    "OptimalControlProblem",
    "PlanResult",
    "SolverSettings",
    "default_settings",
    "input_scale",
    "make_ddp_workspace",
    "make_solver",
    "resolve_solver",
    "solve_ddp",
    "solve_projected_gradient",
    "solve_trajectory",
]
