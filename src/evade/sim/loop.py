"""The closed loop of Fig. 1, compiled: one kernel calling one kernel per block.

Per control period ``dt``::

    truth -> sensing.detect -> tracking.update_tracks -> prediction.predict_bogeys
          -> course.course_reference -> supervisor.supervise (+ tie-break)
          -> optim.solve_projected_gradient -> control.apply_tracking_law
          -> plant_advance -> plant_output -> (next period)

Everything the loop produces goes into a preallocated :class:`Recorder`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import kernel
from ..clock import monotonic_ns
from ..control import apply_tracking_law
from ..course import course_reference, distance_to_course
from ..optim.kernels import rollout_cost, shift_inputs, solve_projected_gradient
from ..prediction import predict_bogeys
from ..sensing import detect, seed_kernel_rng
from ..supervisor import MODE_EVASION, break_head_on_tie, predicted_separation, supervise
from ..tracking import reset_tracks, update_tracks
from ..vehicles.base import plant_advance, plant_output

END_TIME_LIMIT = 0
END_COLLISION = 1
END_DESTINATION = 2
END_REASONS = {END_TIME_LIMIT: "time limit", END_COLLISION: "collision",
               END_DESTINATION: "reached destination"}


class LoopSettings(NamedTuple):
    """Scalars of one closed-loop run."""

    dt: float  # s, control period = MPC sample time
    n_steps: int  # control periods to fly at most
    prediction_mode: int  # PREDICT_EQ9 or PREDICT_KALMAN
    plan_from_plan: bool  # start each plan from the previous plan's prediction (see README)
    reset_distance: float  # m, re-plan from the measurement when it is this far from the plan
    collision_radius: float  # m
    seed: int  # seed of the sensor noise and detection draws
    stop_at_destination: bool
    avoidance: bool  # False: the supervisor never leaves NORMAL (the unequipped baseline)


class Vehicle(NamedTuple):
    """The host: planning model, plant, tracking gain, and their indices."""

    planning: object  # planning-model parameter record
    plant: object  # plant parameter record
    gain: np.ndarray  # (m, n) K of eq. (7)
    position_index: tuple
    velocity_index: tuple
    heading_index: int


class ModeCosts(NamedTuple):
    """Cost records of NORMAL, EVASION and EVASION below sigma_a (eq. 5)."""

    normal: object
    evasion: object
    critical: object


class Traffic(NamedTuple):
    """Bogeys flying straight lines: position ``start + velocity * t`` [m]."""

    start: np.ndarray  # (B, 3) m
    velocity: np.ndarray  # (B, 3) m/s


class Recorder(NamedTuple):
    """Preallocated time series of one run (S = n_steps)."""

    time: np.ndarray  # (S+1,) s
    plant_state: np.ndarray  # (S+1, n_plant)
    measured: np.ndarray  # (S+1, n) plant output in planning coordinates
    command: np.ndarray  # (S, m) input sent to the plant (eq. 7)
    planned_input: np.ndarray  # (S, m) u*
    mode: np.ndarray  # (S,) int8
    critical: np.ndarray  # (S,) bool
    tie_break: np.ndarray  # (S,) bool
    predicted_separation: np.ndarray  # (S,) m
    bogey_position: np.ndarray  # (S+1, B, 3) m, truth
    separation: np.ndarray  # (S+1, B) m, truth
    detected: np.ndarray  # (S, B) bool
    tracked: np.ndarray  # (S, B) bool
    course_deviation: np.ndarray  # (S+1,) m
    iterations: np.ndarray  # (S,) int32
    solver_status: np.ndarray  # (S,) int8
    plan_cost: np.ndarray  # (S,)
    solve_time: np.ndarray  # (S,) s
    step_time: np.ndarray  # (S,) s, wall time of the whole period (all blocks)
    plans: np.ndarray  # (S or 0, N+1, 3) planned positions, when recorded
    plan_inputs: np.ndarray  # (S or 0, N, m) planned inputs u*, when recorded
    plan_start: np.ndarray  # (S or 0, n) initial state x0 of each plan, when recorded
    predicted: np.ndarray  # (S or 0, B, N+1, 3) bogey predictions used, when recorded


@kernel
def _truth(traffic, t, out):
    for l in range(traffic.start.shape[0]):
        for a in range(3):
            out[l, a] = traffic.start[l, a] + traffic.velocity[l, a] * t


@kernel
def _record_state(vehicle, rec, traffic_position, route, x_plant, y, k):
    rec.plant_state[k, :] = x_plant
    rec.measured[k, :] = y
    pi = vehicle.position_index
    for l in range(traffic_position.shape[0]):
        rec.bogey_position[k, l, :] = traffic_position[l]
        dx = y[pi[0]] - traffic_position[l, 0]
        dy = y[pi[1]] - traffic_position[l, 1]
        dz = y[pi[2]] - traffic_position[l, 2]
        rec.separation[k, l] = np.sqrt(dx * dx + dy * dy + dz * dz)
    position = np.empty(3)
    for a in range(3):
        position[a] = y[pi[a]]
    rec.course_deviation[k] = distance_to_course(route, position)


@kernel
def fly(settings, vehicle, costs, solver, supervisor, sensor, tracker, course, wind, traffic,
        x_plant0, U, work, table, rec):
    """Fly the closed loop; fill ``rec``. Returns ``(steps_flown, end_reason)``.

    ``U`` (N, m) is the initial warm start and ends as the last plan's inputs;
    ``work`` is the solver workspace, ``table`` the tracker's track table.
    """
    seed_kernel_rng(settings.seed)
    reset_tracks(table)
    N = U.shape[0]
    n = work.X.shape[1]
    m = U.shape[1]
    B = traffic.start.shape[0]
    dt = settings.dt
    pi = vehicle.position_index
    truth = np.zeros((B, 3))
    detected = np.zeros(B, dtype=np.bool_)
    measurements = np.zeros((B, 3))
    predicted = np.zeros((B, N + 1, 3))
    valid = np.zeros(B, dtype=np.bool_)
    x_ref = np.zeros((N + 1, n))
    u_ref = np.zeros((N, m))
    plan = np.zeros((N + 1, n))  # previous plan, shifted to start at the current period
    x0 = np.zeros(n)
    y = np.zeros(n)
    u_cmd = np.zeros(m)
    x_plant = x_plant0.copy()
    x_plant_next = np.zeros_like(x_plant0)
    mode_state = np.zeros(3)
    host_position = np.zeros(3)
    plant_output(vehicle.plant, x_plant, y)
    _truth(traffic, 0.0, truth)
    _record_state(vehicle, rec, truth, course.route, x_plant, y, 0)
    rec.time[0] = 0.0
    x0[:] = y
    rollout_cost(vehicle.planning, costs.normal, x0, U, x_ref, u_ref, predicted, valid, plan)
    end_reason = END_TIME_LIMIT
    steps = 0
    final_point = course.route[course.route.shape[0] - 1]
    for k in range(settings.n_steps):
        started = monotonic_ns()
        t = k * dt
        for a in range(3):
            host_position[a] = y[pi[a]]
        detect(sensor, host_position, truth, detected, measurements)
        update_tracks(tracker, table, t, dt, detected, measurements)
        predict_bogeys(settings.prediction_mode, table, t, dt, N, predicted, valid)
        course_reference(course, host_position, dt, vehicle.position_index,
                         vehicle.heading_index, x_ref, u_ref)
        # where the plan starts: the previous plan's prediction, unless the plant left it
        x0[:] = y
        if settings.plan_from_plan and k > 0:
            gap = 0.0
            for a in range(3):
                gap = max(gap, abs(plan[0, pi[a]] - y[pi[a]]))
            if gap < settings.reset_distance:
                x0[:] = plan[0]
        separation, _, _ = predicted_separation(plan, vehicle.position_index, predicted, valid)
        entered = False
        if settings.avoidance:
            entered = supervise(supervisor, mode_state, separation, dt)
        tie = False
        if mode_state[0] == MODE_EVASION:
            tie = break_head_on_tie(supervisor, vehicle.planning, plan, U, x_ref,
                                    vehicle.position_index, vehicle.velocity_index,
                                    predicted, valid, entered)
        if mode_state[0] == MODE_EVASION:
            cost = costs.critical if mode_state[1] == 1.0 else costs.evasion
        else:
            cost = costs.normal
        value, iterations, status, _, solve_time = solve_projected_gradient(
            vehicle.planning, cost, solver, x0, x_ref, u_ref, predicted, valid, U, work)
        apply_tracking_law(vehicle.planning, U[0], work.X[0], y, vehicle.gain,
                           vehicle.heading_index, u_cmd)
        plant_advance(vehicle.plant, x_plant, u_cmd, wind, x_plant_next)
        x_plant[:] = x_plant_next
        plant_output(vehicle.plant, x_plant, y)
        # record the period
        rec.command[k, :] = u_cmd
        rec.planned_input[k, :] = U[0]
        rec.mode[k] = np.int8(mode_state[0])
        rec.critical[k] = mode_state[1] == 1.0
        rec.tie_break[k] = tie
        rec.predicted_separation[k] = separation
        rec.detected[k, :] = detected
        rec.tracked[k, :] = valid
        rec.iterations[k] = iterations
        rec.solver_status[k] = status
        rec.plan_cost[k] = value
        rec.solve_time[k] = solve_time
        if rec.plans.shape[0] > k:
            for i in range(N + 1):
                for a in range(3):
                    rec.plans[k, i, a] = work.X[i, pi[a]]
            rec.plan_inputs[k] = U
            rec.plan_start[k] = x0
            rec.predicted[k] = predicted
        # warm start and host prediction for the next period
        shift_inputs(U)
        for i in range(N):
            plan[i, :] = work.X[i + 1]
        plan[N, :] = work.X[N]
        t_next = (k + 1) * dt
        _truth(traffic, t_next, truth)
        _record_state(vehicle, rec, truth, course.route, x_plant, y, k + 1)
        rec.time[k + 1] = t_next
        rec.step_time[k] = (monotonic_ns() - started) * 1e-9
        steps = k + 1
        collided = False
        for l in range(B):
            if rec.separation[k + 1, l] < settings.collision_radius:
                collided = True
        if collided:
            end_reason = END_COLLISION
            break
        if settings.stop_at_destination:
            d = 0.0
            for a in range(3):
                d += (y[pi[a]] - final_point[a]) ** 2
            if np.sqrt(d) < 1.0 and mode_state[0] != MODE_EVASION:
                end_reason = END_DESTINATION
                break
    return steps, end_reason
