"""``mpc``: the paper's planner, the indirect-gradient NMPC of eq. (3)-(8) with Fig. 2's modes.

Per period: NORMAL flies the course weights; EVASION the evasion weights, with
the proximity term of eq. (8) over every tracked intruder's prediction and its
gain multiplied while the predicted separation is below sigma_a (the critical
flag of the supervisor); the head-on tie-break of :mod:`evade.supervisor`
acts in EVASION. The solver warm-starts from the previous plan shifted one step.

Escape seeds (the daa profile, ``planner.escape_directions > 0``): eq. (4) is not
convex, and a local solver started from the shifted plan stays on that plan's side of
the intruder and in its vertical sense. In every period in which the plan enters the
protected volume (the critical flag; a young track's prediction changes from one
period to the next as it settles), the warm start is compared, by the cost V of
eq. (4) it would have, with full-authority escapes held until the plan's
last predicted closest approach to an intruder: the horizontal acceleration at its
limit in ``escape_directions`` directions equally spaced from the course, or none,
each with full climb, the warm start's own vertical input, or full descent. The
solver starts from the cheapest of them, so the planner commits to the escape (side
and vertical sense) that its own cost prefers, not to whichever its previous plan
happened to lean towards. A latched tie-break keeps its say: only its vertical sense,
and no leftward direction while a lateral tie holds.

A kept sense (``keep_escape_sense``, the daa profile): once a climbing or descending
seed has won, the following critical periods' seeds keep to that vertical sense until
the critical flag clears, as TCAS II keeps an advisory's sense. Chosen afresh each
period on a young track's prediction, which moves from one period to the next, the
sense flipped, and with the vertical-speed lag the host climbed and descended in turn.
An intruder first tracked after the sense was chosen frees the choice for the rest of
the episode: the sense was not chosen against it (a climb kept against one intruder
flew into a second one above). The solver itself stays free.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import kernel
from ..optim.ddp import make_ddp_workspace, solve_ddp
from ..optim.kernels import (
    STATUS_NONFINITE,
    copy_into,
    rollout_cost,
    rollout_cost_within,
    solve_projected_gradient,
)
from ..optim.solver import input_scale, resolve_solver
from ..supervisor import (
    FULL_AUTHORITY,
    MODE_EVASION,
    break_head_on_tie,
    break_tie_volume,
    course_direction,
)
from ..vehicles.base import model_add_horizontal_accel, model_project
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
    kept_sense: np.ndarray  # (1,) float, the seeds' kept vertical sense (+1, -1; 0: none)
    sense_free: np.ndarray  # (1,) bool, an intruder tracked since: no sense kept
    sense_tracks: np.ndarray  # (I,) bool, the intruders tracked when it was chosen


@kernel
def _last_closest_approach(plan, position_index, obstacles, valid):
    """The latest of the steps at which the plan comes closest to each valid prediction
    (-1 with none valid): the escape seeds hold until the last intruder has passed."""
    last = -1
    steps = min(plan.shape[0], obstacles.shape[1])
    for l in range(obstacles.shape[0]):
        if not valid[l]:
            continue
        best = np.inf
        best_step = 0
        for k in range(steps):
            dx = plan[k, position_index[0]] - obstacles[l, k, 0]
            dy = plan[k, position_index[1]] - obstacles[l, k, 1]
            dz = plan[k, position_index[2]] - obstacles[l, k, 2]
            d = dx * dx + dy * dy + dz * dz
            if d < best:
                best = d
                best_step = k
        last = max(last, best_step)
    return last


@kernel
def _latched_sense(vertical):
    """The vertical sense of a latched vertical tie (+1 climb, -1 descend, 0 none)."""
    for value in vertical:
        if value != 0.0:
            return value
    return 0.0


@kernel
def episode_sense(memory, critical, valid):
    """The vertical sense the escape seeds keep this period (+1 climb, -1 descend, 0 a
    free choice; module doc): the one chosen earlier in this critical episode, unless an
    intruder not tracked then (``valid`` (I,) bool) is tracked now, which frees the choice
    for the rest of the episode. Outside a critical episode it is forgotten."""
    if not critical:
        memory.kept_sense[0] = 0.0
        memory.sense_free[0] = False
        return 0.0
    if memory.kept_sense[0] != 0.0 and not memory.sense_free[0]:
        for l in range(valid.shape[0]):
            if valid[l] and not memory.sense_tracks[l]:
                memory.sense_free[0] = True
    return 0.0 if memory.sense_free[0] else memory.kept_sense[0]


@kernel
def remember_sense(memory, chosen, valid):
    """Keep ``chosen``, the winning seed's vertical sense (0: level, nothing to keep),
    with the intruders tracked now, when this episode keeps none yet."""
    if chosen != 0.0 and memory.kept_sense[0] == 0.0 and not memory.sense_free[0]:
        memory.kept_sense[0] = chosen
        memory.sense_tracks[:] = valid


@kernel
def seed_escape(params, model, cost, x0, U, x_ref, u_ref, obstacles, valid, position_index,
                velocity_index, accel_inputs, sense, keep_right, U_try, X_try, U_keep,
                X_base):
    """Start the solve from the cheapest escape seed (module doc). Returns (replaced,
    sense): True when a seed replaced the warm start ``U`` (N, m), and that seed's
    vertical sense (+1 full climb, -1 full descent, 0 the warm start's own). ``U_try``,
    ``X_try``, ``U_keep`` and ``X_base`` (the warm start's states) are scratch of the
    solver's shapes (the solver's trial and best-iterate arrays, free before the solve).
    The seeds keep to the right-of-way rule of :mod:`evade.supervisor` and to a kept
    sense: with ``sense`` +1 (climb) or -1 (descend) only that vertical sense is tried
    (0: any), and with a lateral tie latched (``keep_right``) no direction with a
    leftward component."""
    directions = int(params.escape_directions)
    best = rollout_cost(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X_base)
    if not np.isfinite(best):
        return False, 0.0
    hold = _last_closest_approach(X_base, position_index, obstacles, valid)
    if hold < 0:
        return False, 0.0
    hold = min(max(hold, 1), U.shape[0])
    ahead_x, ahead_y, _ = course_direction(x_ref, X_base, velocity_index)
    climb = int(params.climb_input)
    senses = 3 if climb >= 0 and model.max_climb > 0.0 else 1
    replaced = False
    chosen = 0.0
    for option in range(senses):
        vertical = 0.0 if option == 0 else (1.0 if option == 1 else -1.0)
        if vertical != 0.0 and sense != 0.0 and vertical != sense:
            continue
        for d in range(directions + 1):
            if d == directions and option == 0:
                continue  # no horizontal and no vertical change: the warm start itself
            angle = 2.0 * np.pi * d / max(directions, 1)
            if keep_right and d < directions and np.sin(angle) < -1e-9:
                continue
            copy_into(U_try, U)
            ax = 0.0
            ay = 0.0
            if d < directions:
                # angle measured from the course towards the right
                ax = FULL_AUTHORITY * (np.cos(angle) * ahead_x + np.sin(angle) * ahead_y)
                ay = FULL_AUTHORITY * (np.cos(angle) * ahead_y - np.sin(angle) * ahead_x)
            for k in range(hold):
                if d < directions:
                    model_add_horizontal_accel(model, X_base[k], ax, ay, U_try[k],
                                               accel_inputs)
                if vertical != 0.0:
                    U_try[k, climb] = vertical * FULL_AUTHORITY
                model_project(model, U_try[k])
            value = rollout_cost_within(model, cost, x0, U_try, x_ref, u_ref, obstacles,
                                        valid, X_try, best)
            if value < best:
                best = value
                copy_into(U_keep, U_try)
                replaced = True
                chosen = vertical
    if replaced:
        copy_into(U, U_keep)
    return replaced, chosen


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
    critical = evading and host.mode_state[1] == 1.0
    kept = episode_sense(memory, critical, host.valid)
    if critical and params.supervisor.escape_directions > 0.0:
        work = host.work
        keep = params.supervisor.keep_escape_sense != 0.0
        sense = _latched_sense(memory.vertical)  # a latched vertical tie comes first
        if sense == 0.0 and keep:
            sense = kept
        replaced, chosen = seed_escape(
            params.supervisor, vehicle.planning, cost, x0, host.U, host.x_ref, host.u_ref,
            host.obstacles, host.valid, vehicle.position_index, vehicle.velocity_index,
            vehicle.accel_inputs, sense, bool(memory.tie_latched.any()), work.U_trial,
            work.X_trial, work.U_best, work.X_best)
        if replaced and keep:
            remember_sense(memory, chosen, host.valid)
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
    """The method the planner runs: "gradient" or "ddp" ("auto" resolved by the horizon)."""
    return resolve_solver(getattr(setup.scenario.planner, "solver", "gradient"), "none",
                          setup.horizon)[0]


def _build(setup: StrategySetup) -> MpcParams:
    return MpcParams(costs=setup.costs, solver=setup.solver, supervisor=setup.supervisor,
                     solver_kind=SOLVERS[_solver(setup)])


def _memory(setup: StrategySetup) -> MpcMemory:
    model = setup.model
    horizon = setup.horizon if _solver(setup) == "ddp" else 1
    return MpcMemory(tie_latched=np.zeros(setup.n_intruders, dtype=np.bool_),
                     vertical=np.zeros(setup.n_intruders), standoff=np.zeros(1, dtype=np.bool_),
                     ddp=make_ddp_workspace(model.n_states, model.n_inputs, horizon,
                                            input_scale(model)),
                     kept_sense=np.zeros(1), sense_free=np.zeros(1, dtype=np.bool_),
                     sense_tracks=np.zeros(setup.n_intruders, dtype=np.bool_))


register_strategy("mpc", MpcParams, plan=mpc_plan, build=_build, memory=_memory,
                  uses_supervisor=True,
                  description="the paper's NMPC planner (eq. 3-8) with the modes of Fig. 2")
