"""``mpc``: the paper's planner, the indirect-gradient NMPC of eq. (3)-(8) with Fig. 2's modes.

Per period: NORMAL flies the course weights; EVASION the evasion weights, with
the proximity term of eq. (8) over every tracked intruder's prediction and its
gain multiplied while the predicted separation is below sigma_a (the critical
flag of the supervisor); the head-on tie-break of :mod:`evade.supervisor`
acts in EVASION. The solver warm-starts from the previous plan shifted one step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import kernel
from ..optim.ddp import make_ddp_workspace, solve_ddp
from ..optim.kernels import STATUS_NONFINITE, copy_into, solve_projected_gradient
from ..optim.solver import input_scale
from ..supervisor import MODE_EVASION, break_head_on_tie, break_tie_volume
from .base import (
    ALERT_NONE,
    ALERT_RESOLVING,
    REPORT_ALERT,
    REPORT_COST,
    REPORT_ITERATIONS,
    REPORT_SOLVE_TIME,
    REPORT_STATUS,
    REPORT_TIE,
    StrategySetup,
    fly_standby,
    register_strategy,
)

SOLVER_GRADIENT = 0
SOLVER_DDP = 1
SOLVERS = {"gradient": SOLVER_GRADIENT, "ddp": SOLVER_DDP}


class MpcParams(NamedTuple):
    """The MPC's records: the three cost sets, the solver and the supervisor thresholds."""

    costs: object  # ModeCosts (normal, evasion, critical)
    solver: object  # SolverSettings
    supervisor: object  # SupervisorParams (the tie-break constants)
    solver_kind: int  # SOLVER_GRADIENT (the paper's costate method) or SOLVER_DDP


class MpcMemory(NamedTuple):
    """Per-host state of the tie-break rule."""

    tie_latched: np.ndarray  # (I,) bool, a tie latched per intruder
    vertical: np.ndarray  # (I,) float, a vertical tie per intruder (+1 climb, -1 descend)
    standoff: np.ndarray  # (1,) bool, a stand-off declared
    ddp: object  # DDPWorkspace (horizon N with the ddp solver, 1 otherwise)


@kernel
def mpc_plan(params, guidance, vehicle, host, k, dt, x0, entered):
    """One MPC period (module doc); writes ``host.U``, ``host.work.X`` and the report."""
    evading = host.mode_state[0] == MODE_EVASION
    memory = host.memory  # read once: each read counts a reference to its ~50 arrays
    tie = False
    if evading and params.supervisor.volume_radius > 0.0:
        tie = break_tie_volume(params.supervisor, vehicle.planning, host.shifted, host.U,
                               host.x_ref, vehicle.position_index, vehicle.velocity_index,
                               vehicle.accel_inputs, host.obstacles, host.valid,
                               host.settled, entered, memory.tie_latched,
                               memory.vertical, memory.standoff)
    elif evading:
        tie = break_head_on_tie(params.supervisor, vehicle.planning, host.shifted, host.U,
                                host.x_ref, vehicle.position_index, vehicle.velocity_index,
                                vehicle.accel_inputs, host.obstacles, host.valid, entered,
                                memory.tie_latched, memory.standoff)
    else:
        memory.tie_latched[:] = False
        memory.vertical[:] = 0.0
        memory.standoff[0] = False
    if evading:
        cost = params.costs.critical if host.mode_state[1] == 1.0 else params.costs.evasion
    else:
        cost = params.costs.normal
    if params.solver_kind == SOLVER_DDP:
        value, iterations, status, _, solve_time = solve_ddp(
            vehicle.planning, cost, params.solver, x0, host.x_ref, host.u_ref,
            host.obstacles, host.valid, host.U, memory.ddp)
        copy_into(host.work.X, memory.ddp.X)
    else:
        value, iterations, status, _, solve_time = solve_projected_gradient(
            vehicle.planning, cost, params.solver, x0, host.x_ref, host.u_ref,
            host.obstacles, host.valid, host.U, host.work)
    if status == STATUS_NONFINITE:
        fly_standby(vehicle, host, x0)
    host.report[REPORT_ALERT] = ALERT_RESOLVING if evading else ALERT_NONE
    host.report[REPORT_TIE] = 1.0 if tie else 0.0
    host.report[REPORT_ITERATIONS] = iterations
    host.report[REPORT_STATUS] = status
    host.report[REPORT_COST] = value
    host.report[REPORT_SOLVE_TIME] = solve_time


def _solver(setup: StrategySetup) -> str:
    return getattr(setup.scenario.planner, "solver", "gradient")


def _build(setup: StrategySetup) -> MpcParams:
    return MpcParams(costs=setup.costs, solver=setup.solver, supervisor=setup.supervisor,
                     solver_kind=SOLVERS[_solver(setup)])


def _memory(setup: StrategySetup) -> MpcMemory:
    model = setup.model
    horizon = setup.horizon if _solver(setup) == "ddp" else 1
    return MpcMemory(tie_latched=np.zeros(setup.n_intruders, dtype=np.bool_),
                     vertical=np.zeros(setup.n_intruders), standoff=np.zeros(1, dtype=np.bool_),
                     ddp=make_ddp_workspace(model.n_states, model.n_inputs, horizon,
                                            input_scale(model)))


register_strategy("mpc", MpcParams, plan=mpc_plan, build=_build, memory=_memory,
                  uses_supervisor=True,
                  description="the paper's NMPC planner (eq. 3-8) with the modes of Fig. 2")
