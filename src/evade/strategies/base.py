"""The avoidance-strategy interface: one registry, one compiled entry, one signature.

A strategy is what the closed loop asks, every control period, for the
short-horizon reference the vehicle then tracks with eq. (7): planned inputs
``U`` (N, m) and the planned states ``X`` (N+1, n) they produce in the planning
model from the plan's start ``x0``. Every strategy receives the same tracks and
predictions and flies through the same tracking law and the same plant, so the
vehicle's limits bind them all equally.

A strategy is one file that defines

1. a parameter record (a ``typing.NamedTuple``; its class identifies the
   strategy inside numba, as for vehicle models),
2. a compiled ``plan`` kernel::

       plan(params, guidance, vehicle, host, k, dt, x0, entered)

   which writes ``host.U`` and ``host.work.X`` and the report slots of
   ``host.report`` (:data:`REPORT_ALERT`, ``REPORT_TIE``, ``REPORT_ITERATIONS``,
   ``REPORT_STATUS``, ``REPORT_COST``, ``REPORT_SOLVE_TIME``),
3. and a call to :func:`register_strategy` with its name, the kernel, a
   Python ``build(setup)`` returning the parameter record, and ``memory(setup)``
   returning its per-host persistent state (a NamedTuple of arrays).

Nothing else changes: the loop calls :func:`strategy_plan`, which resolves to
the registered kernel at compile time; the campaign runner and the aggregates
read the strategy's name.

What a ``plan`` kernel can read (all in the project frame, SI):

* ``host.x_ref`` (N+1, n), ``host.u_ref`` (N, m): the original course ahead and
  its trim inputs; ``host.y`` (n,): the measured state; ``x0`` (n,): the plan's
  start (the previous plan's prediction, or the measurement);
* ``host.predicted`` (I, N+1, 5): each intruder's predicted position [m] and the
  1-sigma horizontal and vertical uncertainty of that prediction [m],
  ``host.valid`` (I,): which are tracked, ``host.settled`` (I,): which tracks
  have settled, ``host.cooperative`` (I,): intruders that run the same
  strategy; ``host.obstacles`` (I, N+1, 5): a copy of the predictions that the
  strategy may alter (the MPC's tie-break);
* ``host.mode_state``: the supervisor of Fig. 2 (``[mode, critical, ...]``) and
  ``entered``: EVASION was entered this period;
* ``host.memory``: its own persistent state; ``guidance``: the nominal
  course-following problem (NORMAL weights and solver settings, shared by
  every strategy, so that all fly the same route between alerts);
  ``vehicle``: the planning model, limits and indices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from .._jit import kernel
from ..optim.kernels import STATUS_NONFINITE, solve_projected_gradient
from ..vehicles.base import model_project, model_step, model_track_velocity

REPORT_ALERT = 0  # 0 none, 1 advisory, 2 resolving, 3 recovering
REPORT_TIE = 1  # 1.0 when the right-of-way rule acted
REPORT_ITERATIONS = 2
REPORT_STATUS = 3
REPORT_COST = 4
REPORT_SOLVE_TIME = 5  # s inside a solver
REPORT_FALLBACK = 6  # 1.0 when the plan was unusable and the previous one, shifted, is flown
REPORT_SIZE = 8

ALERT_NONE = 0
ALERT_ADVISORY = 1
ALERT_RESOLVING = 2
ALERT_RECOVERING = 3


@dataclass(frozen=True)
class StrategySetup:
    """What a strategy's Python ``build`` and ``memory`` get to make its records."""

    scenario: object  # the validated Scenario
    host: int  # which host (0 = scenario.host)
    model: object  # its planning model (VehicleModel)
    costs: object  # ModeCosts of eq. (5): normal, evasion, critical
    supervisor: object  # SupervisorParams of Fig. 2
    solver: object  # SolverSettings
    n_intruders: int
    horizon: int  # N
    dt: float  # s


@dataclass(frozen=True)
class StrategySpec:
    """A registered strategy, Python side."""

    name: str
    params_class: type
    build: Callable  # build(setup) -> parameter record
    memory: Callable  # memory(setup) -> per-host NamedTuple of arrays
    uses_supervisor: bool  # run the mode supervisor of Fig. 2 (else it stays NORMAL)
    description: str


_KERNELS: dict[type, object] = {}
STRATEGIES: dict[str, StrategySpec] = {}
"""Every registered strategy by name (see :func:`strategy_names`)."""


def register_strategy(name: str, params_class: type, *, plan, build: Callable,
                      memory: Callable, uses_supervisor: bool = True,
                      description: str = "") -> StrategySpec:
    """Register a strategy (module doc). Returns its :class:`StrategySpec`."""
    if not (isinstance(params_class, type) and issubclass(params_class, tuple)
            and hasattr(params_class, "_fields")):
        raise TypeError(f"{params_class!r} must be a typing.NamedTuple subclass")
    spec = StrategySpec(name=name, params_class=params_class, build=build, memory=memory,
                        uses_supervisor=uses_supervisor, description=description)
    _KERNELS[params_class] = plan
    STRATEGIES[name] = spec
    return spec


def strategy_names() -> list[str]:
    """Names of the registered strategies (after importing :mod:`evade.strategies`)."""
    return list(STRATEGIES)


def get_strategy(name: str) -> StrategySpec:
    """The registered strategy ``name`` (ConfigError naming the known ones if unknown)."""
    from ..errors import ConfigError, unknown_name

    if name not in STRATEGIES:
        raise ConfigError("strategy", unknown_name("strategy", name, STRATEGIES))
    return STRATEGIES[name]


def strategy_plan(params, guidance, vehicle, host, k, dt, x0, entered):
    """Run the strategy of ``params`` for one host and period (compiled code only)."""
    raise TypeError("strategy_plan is only callable from compiled code")


@overload(strategy_plan)
def _resolve_plan(params, guidance, vehicle, host, k, dt, x0, entered):
    target = _KERNELS.get(getattr(params, "instance_class", None))
    if target is None:
        return None

    def implementation(params, guidance, vehicle, host, k, dt, x0, entered):
        target(params, guidance, vehicle, host, k, dt, x0, entered)

    return implementation


# ----------------------------------------------------------------------------------------
# helpers every strategy may use


@kernel
def preferred_velocity(vehicle, host, gain, out):
    """The velocity [m/s] that follows the course: the reference velocity plus a pull of
    ``gain`` [1/s] toward the nearest point of the route (``host.x_ref[0]``)."""
    pi = vehicle.position_index
    vi = vehicle.velocity_index
    for a in range(3):
        out[a] = host.x_ref[0, vi[a]] + gain * (host.x_ref[0, pi[a]] - host.y[pi[a]])


@kernel
def intruder_estimate(host, j, dt, position, velocity):
    """Estimated position [m] and velocity [m/s] of intruder ``j`` now, from its prediction."""
    for a in range(3):
        position[a] = host.predicted[j, 0, a]
        velocity[a] = (host.predicted[j, 1, a] - host.predicted[j, 0, a]) / dt


@kernel
def velocity_reference(vehicle, host, x0, velocity):
    """Fill ``host.U`` and ``host.work.X`` with the planning model flying ``velocity`` (3,)
    [m/s]: each step the model's velocity-tracking command (``model_track_velocity``),
    saturated (eq. 6), rolled out from ``x0``. The reference a velocity-based method
    hands to eq. (7): what the vehicle can actually fly toward that velocity."""
    X = host.work.X
    U = host.U
    X[0, :] = x0
    for i in range(U.shape[0]):
        model_track_velocity(vehicle.planning, X[i], velocity, U[i])
        model_project(vehicle.planning, U[i])
        model_step(vehicle.planning, X[i], U[i], X[i + 1])


@kernel
def fly_standby(vehicle, host, x0):
    """The fallback: the previous plan's inputs shifted one step (``host.standby``), rolled
    out from ``x0``, as this period's plan (a solve came back non-finite)."""
    host.U[:, :] = host.standby
    host.work.X[0, :] = x0
    for i in range(host.U.shape[0]):
        model_project(vehicle.planning, host.U[i])
        model_step(vehicle.planning, host.work.X[i], host.U[i], host.work.X[i + 1])
    host.report[REPORT_FALLBACK] = 1.0


@kernel
def nominal_plan(guidance, vehicle, host, x0):
    """The nominal course-following plan (NORMAL weights) into ``host.U``, ``host.work.X``,
    with its solver report: what every strategy flies between its alerts."""
    value, iterations, status, _, solve_time = solve_projected_gradient(
        vehicle.planning, guidance.normal, guidance.solver, x0, host.x_ref, host.u_ref,
        host.obstacles, host.valid, host.U, host.work)
    if status == STATUS_NONFINITE:
        fly_standby(vehicle, host, x0)
    host.report[REPORT_ITERATIONS] = iterations
    host.report[REPORT_STATUS] = status
    host.report[REPORT_COST] = value
    host.report[REPORT_SOLVE_TIME] = solve_time


# ----------------------------------------------------------------------------------------
# methods that decide a velocity (ORCA, MVP, ArduPilot, bands)

PREFERRED_GAIN = 0.5  # 1/s, chosen: pull toward the route in the preferred velocity


class VelocityMemory(NamedTuple):
    """Per-host state of a velocity-deciding method: its own memory and scratch vectors."""

    state: np.ndarray  # (M,) the method's own memory
    own_position: np.ndarray  # (3,) m
    own_velocity: np.ndarray  # (3,) m/s
    preferred: np.ndarray  # (3,) m/s, the course-following velocity
    desired: np.ndarray  # (3,) m/s, the method's decision
    intruder_position: np.ndarray  # (I, 3) m
    intruder_velocity: np.ndarray  # (I, 3) m/s


def velocity_memory(setup: StrategySetup, size: int) -> VelocityMemory:
    """A zeroed :class:`VelocityMemory` with ``size`` values of the method's own memory."""
    I = setup.n_intruders
    return VelocityMemory(state=np.zeros(max(int(size), 1)), own_position=np.zeros(3),
                          own_velocity=np.zeros(3), preferred=np.zeros(3), desired=np.zeros(3),
                          intruder_position=np.zeros((I, 3)),
                          intruder_velocity=np.zeros((I, 3)))


@kernel
def gather_velocity_inputs(vehicle, host, dt, memory):
    """Fill the method's inputs: own state (measured), the preferred course-following
    velocity, and every intruder's estimated position and velocity (from its prediction)."""
    pi = vehicle.position_index
    vi = vehicle.velocity_index
    for a in range(3):
        memory.own_position[a] = host.y[pi[a]]
        memory.own_velocity[a] = host.y[vi[a]]
    preferred_velocity(vehicle, host, PREFERRED_GAIN, memory.preferred)
    for j in range(host.predicted.shape[0]):
        if host.valid[j]:
            intruder_estimate(host, j, dt, memory.intruder_position[j],
                              memory.intruder_velocity[j])
        else:
            memory.intruder_position[j, :] = np.nan
            memory.intruder_velocity[j, :] = np.nan


@kernel
def fly_velocity_decision(guidance, vehicle, host, x0, alert, desired):
    """The plan of a velocity-deciding method: while it resolves or recovers (alert >= 2)
    the planning model flying ``desired`` (:func:`velocity_reference`), else the nominal
    course; the report."""
    if alert >= ALERT_RESOLVING:
        velocity_reference(vehicle, host, x0, desired)
        host.report[REPORT_ITERATIONS] = 0
        host.report[REPORT_STATUS] = 0
        host.report[REPORT_COST] = np.nan
        host.report[REPORT_SOLVE_TIME] = 0.0
    else:
        nominal_plan(guidance, vehicle, host, x0)
    host.report[REPORT_ALERT] = alert
    host.report[REPORT_TIE] = 0.0


def vehicle_limits(setup: StrategySetup) -> dict:
    """The vehicle's limits as the velocity methods name them (from the planning model
    and the EVASION admissible-speed limit)."""
    model = setup.model
    u_max = np.asarray(model.u_max, dtype=float)
    u_min = np.asarray(model.u_min, dtype=float)
    climb = model.climb_input
    ax, _ = model.accel_inputs
    return {"max_horizontal_speed": float(setup.costs.evasion.speed_limit),
            "max_climb_rate": float(u_max[climb]) if climb is not None else 0.0,
            "max_descent_rate": float(-u_min[climb]) if climb is not None else 0.0,
            "max_horizontal_accel": float(u_max[ax])}
