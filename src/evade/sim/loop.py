"""The closed loop of Fig. 1, compiled: one kernel per block over a per-host state.

Per control period ``dt``, for every host (a UAV running an avoidance strategy)::

    truth -> sense -> perceive (track, predict) -> decide (course reference,
          supervisor, strategy) -> [link] -> control (eq. 7) -> plant -> (next period)

and then every aircraft moves on together and the period is recorded. Each
block is its own kernel over a :class:`HostState` (the host's plant, tracks,
plan and scratch arrays; the kernels get it as a :class:`HostRef`, the same arrays
behind one pointer) and explicit inputs; the link of the centralized fleet
and the recording sit between the blocks, not inside them:

* :func:`sense` - range-limited detection of the intruders (:mod:`evade.sensing`);
* :func:`perceive` - the Kalman tracks and the predictions over the horizon
  (:mod:`evade.tracking`, :mod:`evade.prediction`);
* :func:`decide` - the course reference, the mode supervisor of Fig. 2
  (:mod:`evade.supervisor`) and the avoidance strategy
  (:func:`evade.strategies.base.strategy_plan`: the MPC of the paper or a
  baseline), which writes the plan ``U``, ``X``;
* :func:`control` - the tracking law of eq. (7) (:mod:`evade.control`);
* :func:`actuate` - the plant over one period (:mod:`evade.vehicles`).

Several hosts may fly together. Each host's *intruders* are the other hosts
followed by the passive bogeys. Decentralized, each host senses and tracks its
intruders and plans alone. Centralized, a ground station plans for every host
from broadcast states, using the other hosts' latest plans as their predicted
trajectories, and sends each plan (inputs and predicted states) over a link
with a fixed latency and a loss probability; the vehicle tracks the latest plan
it received, indexed by the time elapsed since it was computed (eq. 7 runs on
board).

Intruder truth is a precomputed table (:class:`Traffic`): the kernel only looks
it up, so any intruder motion (straight, turning, recorded) flies unchanged.

:func:`step_period` advances every host by one period (the step-wise API of
:class:`~evade.sim.simulator.Simulation` calls it); :func:`fly` is the
compiled loop over it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.experimental import structref

from .._jit import RecordRefType, kernel
from ..clock import monotonic_ns
from ..control import apply_tracking_law
from ..course import course_reference, distance_to_course
from ..optim.kernels import copy_into, rollout_cost, shift_inputs
from ..prediction import PREDICT_KALMAN, predict_bogeys, predict_spreads
from ..sensing import detect_reports, extrapolate_reports, reset_truth_history, seed_kernel_rng
from ..strategies.base import REPORT_ALERT, REPORT_FALLBACK, REPORT_SIZE, strategy_plan
from ..supervisor import (
    MODE_EVASION,
    predicted_separation,
    predicted_volume_entry,
    supervise,
    supervise_volume,
)
from ..tracking import reset_tracks, update_tracks
from ..vehicles.base import plant_advance, plant_output
from .separation import segment_min_distance

END_TIME_LIMIT = 0
END_COLLISION = 1
END_DESTINATION = 2
END_REASONS = {END_TIME_LIMIT: "time limit", END_COLLISION: "collision",
               END_DESTINATION: "reached destination"}

# slots of HostState.period, the loop's own per-period outputs
PERIOD_SEPARATION = 0  # m, the previous plan vs the predictions (the supervisor's input)
PERIOD_PLAN_SEPARATION = 1  # m, the new plan vs the undisplaced predictions
PERIOD_RECEIVED = 2  # 1.0 when a plan reached the vehicle (centralized)
PERIOD_STRATEGY_TIME = 3  # s, wall time of the strategy block
PERIOD_FALLBACK = 4  # 1.0 when the previous plan, shifted, was flown instead
PERIOD_SIZE = 6

# slots of World.status
STATUS_STEPS = 0
STATUS_END = 1
STATUS_DONE = 2


class LoopSettings(NamedTuple):
    """Scalars of one closed-loop run."""

    dt: float  # s, control period = MPC sample time
    n_steps: int  # control periods to fly at most
    prediction_mode: int  # PREDICT_EQ9 or PREDICT_KALMAN
    plan_from_plan: bool  # start each plan from the previous plan's prediction (see README)
    reset_distance: float  # m, re-plan from the measurement when it is this far from the plan
    reference_from_plan: bool  # in NORMAL, the course reference starts where the plan starts
    collision_radius: float  # m
    seed: int  # seed of the sensor noise, detection and link-loss draws
    stop_at_destination: bool
    avoidance: bool  # run the mode supervisor (False: it never leaves NORMAL)
    stop_at_collision: bool  # end the run at the first collision (else fly on, flagged)
    centralized: bool  # one ground station plans for every host
    latency_steps: int  # periods a plan takes to reach its vehicle (centralized)
    loss_probability: float  # probability that a plan message is lost (centralized)


class Vehicle(NamedTuple):
    """A host's models: planner's view, true input limits, plant, tracking gain, indices."""

    planning: object  # planning-model record the planner plans with (may restrict inputs)
    saturation: object  # planning-model record of the vehicle's true input limits (eq. 6 of eq. 7)
    plant: object  # plant parameter record
    gain: np.ndarray  # (m, n) K of eq. (7)
    position_index: tuple
    velocity_index: tuple
    heading_index: int
    accel_inputs: tuple  # the two inputs that command horizontal acceleration (x, y)


class Guidance(NamedTuple):
    """The nominal course-following problem every strategy flies between alerts."""

    normal: object  # CostParams of the NORMAL mode (eq. 5 without the proximity term)
    solver: object  # SolverSettings


class Traffic(NamedTuple):
    """Passive bogeys' true trajectories, precomputed at every sample time."""

    truth: np.ndarray  # (S+1, B, 6) position [m] and velocity [m/s] at t_k = k dt


class HostState(NamedTuple):
    """Everything one host carries from block to block and period to period."""

    plant_state: np.ndarray  # (np,) plant state
    plant_next: np.ndarray  # (np,) scratch
    y: np.ndarray  # (n,) measured output now (eq. 2)
    y_next: np.ndarray  # (n,) measured output after this period
    course: object  # Course, the original route
    table: object  # TrackTable of the intruders
    mode_state: np.ndarray  # (4,) supervisor state (see supervisor.supervise)
    U: np.ndarray  # (N, m) planned inputs: warm start in, plan out
    work: object  # solver Workspace; work.X (N+1, n) holds the plan's states
    last_plan: np.ndarray  # (N+1, n) the latest plan, made at last_plan_step
    last_plan_step: np.ndarray  # (1,) int64
    memory: object  # the strategy's own persistent state
    intruders: np.ndarray  # (I, 3) true intruder positions (input of the sensor)
    intruder_velocities: np.ndarray  # (I, 3) true intruder velocities [m/s]
    history: object  # TruthHistory of the intruders (report latency, evade.sensing)
    detected: np.ndarray  # (I,) bool
    measurements: np.ndarray  # (I, 3) m
    ages: np.ndarray  # (I,) s, age of each report
    reported_velocities: np.ndarray  # (I, 3) m/s, the velocity each report carries
    predicted: np.ndarray  # (I, N+1, 5) [x, y, z, sigma_h, sigma_z] m of each prediction
    valid: np.ndarray  # (I,) bool
    settled: np.ndarray  # (I,) bool, the track has settled (supervisor's settle rule)
    obstacles: np.ndarray  # (I, N+1, 5) the predictions as the strategy used them
    cooperative: np.ndarray  # (I,) bool, the intruder runs the same strategy
    x_ref: np.ndarray  # (N+1, n) course reference
    u_ref: np.ndarray  # (N, m)
    shifted: np.ndarray  # (N+1, n) the previous plan re-indexed to now
    x0: np.ndarray  # (n,) start of this period's plan
    position: np.ndarray  # (3,) m, the host's measured position
    reference_anchor: np.ndarray  # (3,) m, where this period's course reference starts
    u_plan: np.ndarray  # (m,) u* tracked this period
    y_plan: np.ndarray  # (n,) y* tracked this period
    u_cmd: np.ndarray  # (m,) the command of eq. (7)
    link_plan: np.ndarray  # (slots, N+1, n) plans in flight (centralized)
    link_inputs: np.ndarray  # (slots, N, m)
    link_step: np.ndarray  # (slots,) int64, -1: lost
    held_plan: np.ndarray  # (N+1, n) the newest plan the vehicle holds
    held_inputs: np.ndarray  # (N, m)
    held_step: np.ndarray  # (1,) int64
    report: np.ndarray  # (REPORT_SIZE,) the strategy's report (strategies.base)
    period: np.ndarray  # (PERIOD_SIZE,) the loop's per-period outputs
    standby: np.ndarray  # (N, m) the previous plan's inputs, shifted (the fallback)


@structref.register
class HostRefType(RecordRefType):
    """numba type of :class:`HostRef`."""


class HostRef(structref.StructRefProxy):
    """A :class:`HostState` as the compiled blocks receive it: the same arrays behind one
    reference (:func:`host_ref`).

    Why: numba passes a NamedTuple by value and counts a reference to every array in it
    on each call; a host holds about 120 arrays (its tracks, solver workspace and strategy
    memory included), so each block call cost about 1.5 us in reference counting alone.
    A StructRef is passed as one pointer. Python code keeps reading the HostState.
    """


structref.define_proxy(HostRef, HostRefType, list(HostState._fields))


@kernel
def _new_host_ref(fields):
    return HostRef(*fields)


def host_ref(state: HostState) -> HostRef:
    """The :class:`HostRef` of ``state``: its arrays shared, not copied, so what the
    kernels write through the reference is read back through ``state``."""
    return _new_host_ref(tuple(state))


class World(NamedTuple):
    """The truth every host sees: all aircraft (hosts first, then bogeys) and the run's status."""

    positions: np.ndarray  # (H+B, 3) m
    velocities: np.ndarray  # (H+B, 3) m/s
    previous: np.ndarray  # (H+B, 3) m, one period earlier
    deviation: np.ndarray  # (H,) m, distance of each host to its route
    status: np.ndarray  # (3,) int64: steps flown, end reason, done


def make_host_state(*, plant_state, n_states, n_inputs, horizon, course, table, work, memory,
                    n_intruders, cooperative, latency_steps, warm_start, history=None
                    ) -> HostState:
    """Allocate a :class:`HostState` (Python side; shapes in the class)."""
    n, m, N, intruders = n_states, n_inputs, horizon, n_intruders
    slots = latency_steps + 1
    plant_state = np.ascontiguousarray(plant_state, dtype=np.float64).copy()
    return HostState(
        plant_state=plant_state, plant_next=np.zeros_like(plant_state), y=np.zeros(n),
        y_next=np.zeros(n), course=course, table=table, mode_state=np.zeros(4),
        U=np.ascontiguousarray(warm_start, dtype=np.float64).copy(), work=work,
        last_plan=np.zeros((N + 1, n)), last_plan_step=np.zeros(1, dtype=np.int64),
        memory=memory, intruders=np.zeros((intruders, 3)),
        intruder_velocities=np.zeros((intruders, 3)),
        history=history if history is not None else _default_history(intruders),
        detected=np.zeros(intruders, dtype=np.bool_), measurements=np.zeros((intruders, 3)),
        ages=np.zeros(intruders), reported_velocities=np.zeros((intruders, 3)),
        predicted=np.zeros((intruders, N + 1, 5)), valid=np.zeros(intruders, dtype=np.bool_),
        settled=np.zeros(intruders, dtype=np.bool_), obstacles=np.zeros((intruders, N + 1, 5)),
        cooperative=np.ascontiguousarray(cooperative, dtype=np.bool_),
        x_ref=np.zeros((N + 1, n)), u_ref=np.zeros((N, m)), shifted=np.zeros((N + 1, n)),
        x0=np.zeros(n), position=np.zeros(3), reference_anchor=np.zeros(3),
        u_plan=np.zeros(m), y_plan=np.zeros(n),
        u_cmd=np.zeros(m), link_plan=np.zeros((slots, N + 1, n)),
        link_inputs=np.zeros((slots, N, m)), link_step=np.full(slots, -1, dtype=np.int64),
        held_plan=np.zeros((N + 1, n)), held_inputs=np.zeros((N, m)),
        held_step=np.zeros(1, dtype=np.int64), report=np.zeros(REPORT_SIZE),
        period=np.zeros(PERIOD_SIZE), standby=np.zeros((N, m)),
    )


def _default_history(n_intruders: int):
    from ..sensing import LASER, new_truth_history

    return new_truth_history(n_intruders, LASER, 1.0)


def make_world(n_hosts: int, n_bogeys: int) -> World:
    """Allocate the :class:`World` of ``n_hosts`` hosts and ``n_bogeys`` bogeys."""
    total = n_hosts + n_bogeys
    return World(positions=np.zeros((total, 3)), velocities=np.zeros((total, 3)),
                 previous=np.zeros((total, 3)), deviation=np.zeros(n_hosts),
                 status=np.zeros(3, dtype=np.int64))


@kernel
def _intruder_of(h, j, n_hosts):
    """Index into the all-aircraft arrays (hosts, then bogeys) of host ``h``'s intruder ``j``."""
    if j < n_hosts - 1:
        return j if j < h else j + 1
    return j + 1


@kernel
def _plan_from(plan, plan_step, k, out):
    """The stored plan (N+1, n) made at ``plan_step``, re-indexed to start at period ``k``."""
    last = plan.shape[0] - 1
    for i in range(out.shape[0]):
        out[i, :] = plan[min(k - plan_step + i, last)]


# ----------------------------------------------------------------------------------------
# the blocks


@kernel
def sense(sensor, host, t, dt):
    """Sensing block: detect ``host.intruders`` (true positions and velocities) from
    ``host.position``; reports with a latency (ADS-B) are brought to the present with
    the velocity they carry (:func:`evade.sensing.detect_reports`; without update period
    and latency, as the laser and vision profiles, exactly :func:`evade.sensing.detect`)."""
    detect_reports(sensor, host.history, t, dt, host.position, host.intruders,
                   host.intruder_velocities, host.detected, host.measurements, host.ages,
                   host.reported_velocities)
    if sensor.latency > 0.0:
        extrapolate_reports(host.detected, host.measurements, host.ages,
                            host.reported_velocities)


@kernel
def perceive(tracker, supervisor, prediction_mode, host, t, dt):
    """Tracking and prediction block: fold this period's detections into the tracks,
    predict every tracked intruder over the horizon with the 1-sigma uncertainty of each
    prediction (``host.predicted``, ``host.valid``), and tell the settled tracks."""
    update_tracks(tracker, host.table, t, dt, host.detected, host.measurements)
    N = host.U.shape[0]
    predict_bogeys(prediction_mode, host.table, t, dt, N, host.predicted, host.valid)
    if prediction_mode == PREDICT_KALMAN:
        predict_spreads(host.table, t, dt, N, tracker.accel_noise, host.predicted)
    else:
        host.predicted[:, :, 3:] = 0.0
    table = host.table
    for j in range(host.valid.shape[0]):
        variance = (table.covariance[j, 3, 3] + table.covariance[j, 4, 4]) / 2.0
        host.settled[j] = (host.valid[j]
                           and table.n_detections[j] >= supervisor.settle_detections
                           and np.sqrt(max(variance, 0.0)) <= max(
                               supervisor.settle_velocity_std, 0.0)
                           ) if supervisor.settle_detections > 0 else host.valid[j]


@kernel
def broadcast(vehicle, host, h, hosts, world, k, dt):
    """Centralized perception: the station knows every host's plan (broadcast) and sees
    the bogeys (surveillance): intruder ``j`` is predicted from its plan or its truth."""
    H = len(hosts)
    N = host.U.shape[0]
    pi = vehicle.position_index
    host.predicted[:, :, 3:] = 0.0  # broadcast plans and surveillance: no uncertainty modelled
    for j in range(host.predicted.shape[0]):
        o = _intruder_of(h, j, H)
        host.detected[j] = True
        host.valid[j] = True
        host.settled[j] = True
        if o < H:
            other = hosts[o]
            _plan_from(other.last_plan, other.last_plan_step[0], k, host.shifted)
            for i in range(N + 1):
                for a in range(3):
                    host.predicted[j, i, a] = host.shifted[i, pi[a]]
        else:
            for i in range(N + 1):
                for a in range(3):
                    host.predicted[j, i, a] = world.positions[o, a] + \
                        world.velocities[o, a] * i * dt


@kernel
def decide(settings, supervisor, strategy, guidance, vehicle, host, k):
    """Decision block: course reference, plan start, the supervisor of Fig. 2 and the
    strategy, which writes the plan ``host.U``, ``host.work.X``."""
    dt = settings.dt
    pi = vehicle.position_index
    if k > 0:
        shift_inputs(host.U)  # warm start: the previous plan one step on
    copy_into(host.standby, host.U)
    # the host's own previous plan, re-indexed to now: start point and supervision
    _plan_from(host.last_plan, host.last_plan_step[0], k, host.shifted)
    host.x0[:] = host.y
    if settings.plan_from_plan and k > 0:
        gap = 0.0
        for a in range(3):
            gap = max(gap, abs(host.shifted[0, pi[a]] - host.y[pi[a]]))
        if gap < settings.reset_distance:
            host.x0[:] = host.shifted[0]
    separation, _, _ = predicted_separation(host.shifted, pi, host.predicted, host.valid)
    entered = False
    if settings.avoidance:
        if supervisor.volume_radius > 0.0:
            margin, entry = predicted_volume_entry(host.shifted, pi, host.predicted,
                                                   host.valid, supervisor, dt)
            entered = supervise_volume(supervisor, host.mode_state, separation, margin,
                                       entry, dt)
        else:
            entered = supervise(supervisor, host.mode_state, separation, dt)
    # The course reference starts at the route projection of the measured position; in
    # NORMAL with reference_from_plan, at that of the plan's own start x0. Course
    # following then measures a plan that starts from the previous plan against that
    # plan's own reference, and a steady wind, which the tracking law absorbs, no longer
    # moves the reference by the tracking error and forces a re-solve of a plan that is
    # already optimal. An evasion keeps the measured position: the plan is timed
    # against where the vehicle is (anchored at the plan, harsh-campaign collisions
    # rose from 31 to 38 over four seeds).
    from_plan = settings.reference_from_plan and host.mode_state[0] != MODE_EVASION
    anchor = host.reference_anchor
    for a in range(3):
        anchor[a] = host.x0[pi[a]] if from_plan else host.position[a]
    course_reference(host.course, anchor, dt, pi, vehicle.heading_index, host.x_ref,
                     host.u_ref)
    copy_into(host.obstacles, host.predicted)
    host.report[REPORT_FALLBACK] = 0.0
    started = monotonic_ns()
    strategy_plan(strategy, guidance, vehicle, host, k, dt, host.x0, entered)
    host.period[PERIOD_STRATEGY_TIME] = (monotonic_ns() - started) * 1e-9
    copy_into(host.last_plan, host.work.X)
    host.last_plan_step[0] = k
    best, _, _ = predicted_separation(host.work.X, pi, host.predicted, host.valid)
    host.period[PERIOD_SEPARATION] = separation
    host.period[PERIOD_PLAN_SEPARATION] = best
    host.period[PERIOD_FALLBACK] = host.report[REPORT_FALLBACK]


@kernel
def transmit(settings, host, k):
    """The link between planner and vehicle: what the vehicle tracks this period, the
    plan just made, or (centralized) the newest one that arrived over the lossy link."""
    N = host.U.shape[0]
    received = True
    if settings.centralized:
        slots = host.link_step.shape[0]
        slot = k % slots
        host.link_plan[slot] = host.work.X
        host.link_inputs[slot] = host.U
        lost = np.random.random() < settings.loss_probability  # noqa: NPY002
        host.link_step[slot] = -1 if lost else k
        arriving = (k - settings.latency_steps) % slots
        received = (k >= settings.latency_steps
                    and host.link_step[arriving] == k - settings.latency_steps)
        if received:
            host.held_plan[:, :] = host.link_plan[arriving]
            host.held_inputs[:, :] = host.link_inputs[arriving]
            host.held_step[0] = host.link_step[arriving]
        offset = k - host.held_step[0]
        host.u_plan[:] = host.held_inputs[min(offset, N - 1)]
        host.y_plan[:] = host.held_plan[min(offset, N)]
    else:
        host.u_plan[:] = host.U[0]
        host.y_plan[:] = host.work.X[0]
    host.period[PERIOD_RECEIVED] = 1.0 if received else 0.0


@kernel
def control(vehicle, host):
    """Tracking-law block, eq. (7) then eq. (6): ``u = sat(u* + K (y* - y))``."""
    apply_tracking_law(vehicle.saturation, host.u_plan, host.y_plan, host.y, vehicle.gain,
                       vehicle.heading_index, host.u_cmd)


@kernel
def actuate(vehicle, host, wind):
    """Plant block: the vehicle over one control period under ``host.u_cmd`` and ``wind``."""
    plant_advance(vehicle.plant, host.plant_state, host.u_cmd, wind, host.plant_next)
    host.plant_state[:] = host.plant_next
    plant_output(vehicle.plant, host.plant_state, host.y_next)


# ----------------------------------------------------------------------------------------
# recording (outside the blocks)


@kernel
def _record_host_period(rec, h, k, vehicle, host):
    """What host ``h`` did in period ``k``."""
    rec.command[h, k, :] = host.u_cmd
    rec.planned_input[h, k, :] = host.u_plan
    rec.mode[h, k] = np.int8(host.mode_state[0])
    rec.critical[h, k] = host.mode_state[1] == 1.0
    rec.alert[h, k] = np.int8(host.report[REPORT_ALERT])
    rec.tie_break[h, k] = host.report[1] != 0.0
    rec.predicted_separation[h, k] = host.period[PERIOD_SEPARATION]
    rec.plan_separation[h, k] = host.period[PERIOD_PLAN_SEPARATION]
    rec.detected[h, k, :] = host.detected
    rec.tracked[h, k, :] = host.valid
    rec.iterations[h, k] = np.int32(host.report[2])
    rec.solver_status[h, k] = np.int8(host.report[3])
    rec.plan_cost[h, k] = host.report[4]
    rec.solve_time[h, k] = host.report[5]
    rec.strategy_time[h, k] = host.period[PERIOD_STRATEGY_TIME]
    rec.fallback[h, k] = host.period[PERIOD_FALLBACK] != 0.0
    rec.plan_received[h, k] = host.period[PERIOD_RECEIVED] != 0.0
    if rec.plans.shape[1] > k:
        pi = vehicle.position_index
        for i in range(host.work.X.shape[0]):
            for a in range(3):
                rec.plans[h, k, i, a] = host.work.X[i, pi[a]]
        rec.plan_inputs[h, k] = host.U
        rec.plan_start[h, k] = host.x0
        rec.plan_reference[h, k] = host.x_ref
        rec.predicted[h, k] = host.obstacles


@kernel
def _record_world(rec, world, n_hosts, k):
    """Truth of sample ``k``: bogeys, separations of every host to its intruders."""
    B = rec.bogey_position.shape[1]
    positions = world.positions
    for l in range(B):
        rec.bogey_position[k, l, :] = positions[n_hosts + l]
    n_intruders = n_hosts - 1 + B
    for h in range(n_hosts):
        for j in range(n_intruders):
            o = _intruder_of(h, j, n_hosts)
            d = 0.0
            for a in range(3):
                d += (positions[h, a] - positions[o, a]) ** 2
            rec.separation[h, k, j] = np.sqrt(d)
        rec.course_deviation[h, k] = world.deviation[h]


@kernel
def _place(vehicle, host, world, h):
    """The world's copy of host ``h``'s measured position and velocity, and its deviation."""
    pi = vehicle.position_index
    vi = vehicle.velocity_index
    for a in range(3):
        world.positions[h, a] = host.y[pi[a]]
        world.velocities[h, a] = host.y[vi[a]]
        host.position[a] = host.y[pi[a]]
    world.deviation[h] = distance_to_course(host.course.route, world.positions[h])


@kernel
def _place_bogeys(traffic, world, n_hosts, k):
    for l in range(traffic.truth.shape[1]):
        for a in range(3):
            world.positions[n_hosts + l, a] = traffic.truth[k, l, a]
            world.velocities[n_hosts + l, a] = traffic.truth[k, l, 3 + a]


# ----------------------------------------------------------------------------------------
# the loop


@kernel
def begin(settings, vehicles, guidances, traffic, hosts, world, rec):
    """Start a run: reset the tracks, read every plant's output, the first warm starts."""
    seed_kernel_rng(settings.seed)
    H = len(hosts)
    for h in range(H):
        host = hosts[h]
        vehicle = vehicles[h]
        reset_tracks(host.table)
        reset_truth_history(host.history)
        host.mode_state[:] = 0.0
        plant_output(vehicle.plant, host.plant_state, host.y)
        host.x0[:] = host.y
        host.valid[:] = False
        rollout_cost(vehicle.planning, guidances[h].normal, host.x0, host.U, host.x_ref,
                     host.u_ref, host.predicted, host.valid, host.last_plan)
        host.last_plan_step[0] = 0
        host.held_plan[:, :] = host.last_plan
        host.held_inputs[:, :] = host.U
        host.held_step[0] = 0
        host.link_step[:] = -1
        _place(vehicle, host, world, h)
        rec.plant_state[h, 0, :] = host.plant_state
        rec.measured[h, 0, :] = host.y
    _place_bogeys(traffic, world, H, 0)
    _record_world(rec, world, H, 0)
    world.status[:] = 0


@kernel
def step_period(settings, vehicles, guidances, strategies, supervisor, sensor, tracker, wind,
                traffic, hosts, world, rec, k):
    """Fly period ``k`` for every host, move every aircraft, record; True when the run ends."""
    started = monotonic_ns()
    H = len(hosts)
    dt = settings.dt
    t = k * dt
    for h in range(H):
        host = hosts[h]
        vehicle = vehicles[h]
        for j in range(host.intruders.shape[0]):
            o = _intruder_of(h, j, H)
            host.intruders[j] = world.positions[o]
            host.intruder_velocities[j] = world.velocities[o]
        if settings.centralized:
            broadcast(vehicle, host, h, hosts, world, k, dt)
        else:
            sense(sensor, host, t, dt)
            perceive(tracker, supervisor, settings.prediction_mode, host, t, dt)
        decide(settings, supervisor, strategies[h], guidances[h], vehicle, host, k)
        transmit(settings, host, k)
        control(vehicle, host)
        actuate(vehicle, host, wind)
        _record_host_period(rec, h, k, vehicle, host)
    # every aircraft moves on together
    copy_into(world.previous, world.positions)
    for h in range(H):
        host = hosts[h]
        host.y[:] = host.y_next
        _place(vehicles[h], host, world, h)
        rec.plant_state[h, k + 1, :] = host.plant_state
        rec.measured[h, k + 1, :] = host.y
    _place_bogeys(traffic, world, H, k + 1)
    _record_world(rec, world, H, k + 1)
    rec.time[k + 1] = (k + 1) * dt
    rec.step_time[k] = (monotonic_ns() - started) * 1e-9
    world.status[STATUS_STEPS] = k + 1
    positions = world.positions
    previous = world.previous
    n_intruders = hosts[0].intruders.shape[0]
    collided = False  # in continuous time: the closest approach within the period
    for h in range(H):
        for j in range(n_intruders):
            o = _intruder_of(h, j, H)
            d = segment_min_distance(
                previous[o, 0] - previous[h, 0], previous[o, 1] - previous[h, 1],
                previous[o, 2] - previous[h, 2], positions[o, 0] - positions[h, 0],
                positions[o, 1] - positions[h, 1], positions[o, 2] - positions[h, 2])
            if d < settings.collision_radius:
                collided = True
    done = False
    if collided:
        world.status[STATUS_END] = END_COLLISION
        if settings.stop_at_collision:
            done = True
    if not done and settings.stop_at_destination:
        arrived = True
        for h in range(H):
            host = hosts[h]
            route = host.course.route
            final = route[route.shape[0] - 1]
            d = 0.0
            for a in range(3):
                d += (positions[h, a] - final[a]) ** 2
            if np.sqrt(d) >= 1.0 or host.mode_state[0] == 1.0:
                arrived = False
        if arrived:
            world.status[STATUS_END] = END_DESTINATION
            done = True
    if k + 1 >= settings.n_steps:
        done = True
    world.status[STATUS_DONE] = 1 if done else 0
    return done


@kernel
def fly(settings, vehicles, guidances, strategies, supervisor, sensor, tracker, wind, traffic,
        hosts, world, rec):
    """Fly the closed loop from the start; fill ``rec``. Returns ``(steps, end_reason)``."""
    begin(settings, vehicles, guidances, traffic, hosts, world, rec)
    for k in range(settings.n_steps):
        if step_period(settings, vehicles, guidances, strategies, supervisor, sensor, tracker,
                       wind, traffic, hosts, world, rec, k):
            break
    return world.status[STATUS_STEPS], world.status[STATUS_END]
