"""The optimiser: the paper's indirect (costate) gradient method, compiled."""

from .kernels import SolverSettings
from .solver import (
    GradientSolver,
    OptimalControlProblem,
    PlanResult,
    default_settings,
    input_scale,
    solve_trajectory,
)

__all__ = [
    "GradientSolver",
    "OptimalControlProblem",
    "PlanResult",
    "SolverSettings",
    "default_settings",
    "input_scale",
    "solve_trajectory",
]
