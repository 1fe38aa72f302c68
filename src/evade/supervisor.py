"""The mode supervisor of Fig. 2, its hysteresis, and the head-on tie-break rule.

NORMAL -> EVASION when the predicted separation between the host's planned
trajectory and any tracked bogey's predicted trajectory falls below sigma_c
anywhere in the horizon. Inside EVASION a *critical* flag raises the proximity
gain when the predicted separation falls below sigma_a < sigma_c.

Hysteresis: EVASION is left only after the predicted separation has stayed
above ``sigma_c + release_margin`` for ``release_hold`` seconds; the critical
flag clears only after it has stayed above ``sigma_a + critical_release_margin``
for ``release_hold`` seconds too. On leaving, the course
reference (always on) brings the vehicle back to its route.

Tie-break (right-of-way rule): while in EVASION, if the predicted closest
approach with an intruder ahead lies within ``tie_tolerance`` of the host's
course line (an exact or near head-on geometry, where the lateral gradient of
eq. (8) vanishes and a gradient method would only brake into the bogey, or two
cooperating vehicles would brake into a stand-off), the rule acts on the
planner's inputs, deterministically:

* the tie is latched for that intruder until it is behind the host, and its
  predicted positions are displaced by ``tie_offset`` to the *left* of the
  host's course, so the gradient of eq. (8) points right;
* on entering EVASION the warm start is also seeded with a turn to the right
  (a lateral acceleration of ``tie_accel`` until the predicted closest approach);
* a stand-off, where the host's speed along its course has fallen below
  ``standoff_progress`` of the cruise speed (several symmetric vehicles whose
  gradients cancel all brake into a stand-off), moves the host's course
  reference ``standoff_offset`` to the right until EVASION ends, so
  converging vehicles all keep right and circulate like a roundabout.

Both aircraft of a symmetric encounter running the same rule turn right and
pass left-to-left, as the rules of the air prescribe, instead of mirroring each
other. ``tie_accel = tie_offset = standoff_offset = 0`` switch the rule off.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._jit import inline_kernel, kernel
from .cost import CostWeights
from .vehicles.base import model_add_horizontal_accel, model_project, model_step

MODE_NORMAL = 0
MODE_EVASION = 1
FULL_AUTHORITY = 1.0e3  # m/s^2 and m/s: an input demand the projection of eq. (6) saturates
MODE_NAMES = {MODE_NORMAL: "NORMAL", MODE_EVASION: "EVASION"}


class SupervisorParams(NamedTuple):
    """Thresholds of Fig. 2 [m, s, m/s^2]."""

    caution_radius: float  # sigma_c
    safety_radius: float  # sigma_a
    release_margin: float  # m above sigma_c before leaving EVASION
    release_hold: float  # s the margin must hold
    critical_release_margin: float  # m above sigma_a before clearing the critical flag
    critical_gain_factor: float  # proximity gain multiplier below sigma_a
    tie_tolerance: float  # m, lateral miss below which the geometry counts as a tie
    tie_accel: float  # m/s^2, lateral acceleration of the right-turn seed
    tie_offset: float  # m, leftward displacement of a tied bogey's prediction
    standoff_progress: float  # speed along the course / cruise speed below which: stand-off
    standoff_offset: float  # m, the course reference moves this far right in a stand-off
    # the protected volume (the daa profile; volume_radius 0: the paper's distance rules)
    volume_radius: float  # m, R x (1 + margin) of the grown protected volume
    volume_height: float  # m, H x (1 + margin)
    inflation: float  # sigmas of prediction uncertainty added to both
    alert_time: float  # s, alert on a predicted entry of the grown volume this soon
    critical_release: float  # 1, volume margin above 1 before the critical flag clears
    vertical_tie: float  # 1.0: break a co-altitude tie vertically too
    vertical_tolerance: float  # m, vertical miss counted as a co-altitude tie
    tie_vertical_offset: float  # m, vertical displacement of a vertically tied prediction
    tie_climb: float  # m/s, the vertical seed of the warm start
    climb_input: float  # index of the climb-rate input (-1: none)
    altitude_floor: float  # m, the floor a descent must keep room above
    settle_detections: float  # detections before a track may latch a tie
    settle_velocity_std: float  # m/s
    tie_release: float  # m, release a latch whose intruder clears the course by this
    escape_directions: float  # horizontal directions of the escape seeds (0: no seeding)
    keep_escape_sense: float  # 1.0: the seeds keep their vertical sense through the episode


PAPER_RULES = dict(volume_radius=0.0, volume_height=0.0, inflation=0.0, alert_time=0.0,
                   critical_release=0.2, vertical_tie=0.0, vertical_tolerance=1.0,
                   tie_vertical_offset=0.0, tie_climb=0.0, climb_input=-1.0,
                   altitude_floor=3.0, settle_detections=0.0, settle_velocity_std=0.0,
                   tie_release=0.0, escape_directions=0.0, keep_escape_sense=0.0)
"""The volume fields off: the paper's supervisor (distance thresholds, lateral tie)."""


def default_supervisor_params(**changes) -> SupervisorParams:
    """Paper thresholds (sigma_c = 50 m, sigma_a = 10 m) and chosen hysteresis."""
    values = dict(caution_radius=50.0, safety_radius=10.0, release_margin=5.0,
                  release_hold=1.0, critical_release_margin=3.0, critical_gain_factor=3.0,
                  tie_tolerance=1.0, tie_accel=2.0, tie_offset=4.0,
                  standoff_progress=0.3, standoff_offset=10.0, **PAPER_RULES)
    values.update(changes)
    return SupervisorParams(**{k: float(v) for k, v in values.items()})


class ModeCosts(NamedTuple):
    """Cost records (:class:`evade.cost.CostParams`) of NORMAL, EVASION and EVASION below
    sigma_a (the critical flag), eq. (5)."""

    normal: object
    evasion: object
    critical: object


# Parameter sets of the two modes (chosen; see the README's parameter table).
NORMAL_WEIGHTS = CostWeights(mode="normal")
EVASION_WEIGHTS = CostWeights(
    mode="evasion",  # the input weights R: the vehicle's own, lighter for evasion
    position=(0.05, 0.05, 0.2),
    velocity=(0.2, 0.2, 0.2),
    heading=0.2,
    terminal_factor=10.0,
    proximity_gain=2000.0,
)


@kernel
def predicted_separation(plan, position_index, obstacles, valid):
    """Minimum distance [m] between the planned host positions and the predicted bogeys.

    Returns ``(distance, bogey, step)``; ``distance`` is inf with no valid bogey.
    """
    best = np.inf
    best_bogey = -1
    best_step = -1
    steps = min(plan.shape[0], obstacles.shape[1])
    for l in range(obstacles.shape[0]):
        if not valid[l]:
            continue
        for k in range(steps):
            dx = plan[k, position_index[0]] - obstacles[l, k, 0]
            dy = plan[k, position_index[1]] - obstacles[l, k, 1]
            dz = plan[k, position_index[2]] - obstacles[l, k, 2]
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            if d < best:
                best = d
                best_bogey = l
                best_step = k
    return best, best_bogey, best_step


@kernel
def supervise(params, state, separation, dt):
    """Advance the mode machine one control period.

    ``state`` (4,) float array, updated in place: ``[mode, critical, clear_time,
    critical_clear_time]``; the clear times [s] are how long the separation has
    stayed above the release threshold of EVASION and of the critical flag.
    ``separation`` [m] is the predicted minimum separation. Returns ``True``
    when EVASION was entered at this step.
    """
    entered = False
    if state[0] == MODE_NORMAL:
        if separation < params.caution_radius:
            state[0] = MODE_EVASION
            state[2] = 0.0
            entered = True
    else:
        if separation > params.caution_radius + params.release_margin:
            state[2] += dt
            if state[2] >= params.release_hold:
                state[0] = MODE_NORMAL
                state[2] = 0.0
        else:
            state[2] = 0.0
    if state[0] == MODE_NORMAL:
        state[1] = 0.0
        state[3] = 0.0
    elif separation < params.safety_radius:
        state[1] = 1.0
        state[3] = 0.0
    elif state[1] == 1.0:
        # the raised gain moves the plan away, which would clear the flag at once and
        # bring the plan back: the flag too needs its margin held for release_hold
        if separation > params.safety_radius + params.critical_release_margin:
            state[3] += dt
            if state[3] >= params.release_hold:
                state[1] = 0.0
                state[3] = 0.0
        else:
            state[3] = 0.0
    return entered


@inline_kernel
def course_direction(x_ref, plan, velocity_index):
    """``(ahead_x, ahead_y, speed)``: the unit horizontal direction of the course (the
    reference velocity at step 0, else the plan's) and that speed [m/s]; ``(1, 0, speed)``
    when both are below 1e-6 m/s."""
    vx = x_ref[0, velocity_index[0]]
    vy = x_ref[0, velocity_index[1]]
    speed = np.sqrt(vx * vx + vy * vy)
    if speed < 1e-6:
        vx = plan[0, velocity_index[0]]
        vy = plan[0, velocity_index[1]]
        speed = np.sqrt(vx * vx + vy * vy)
    if speed < 1e-6:
        return 1.0, 0.0, speed
    return vx / speed, vy / speed, speed


@kernel
def break_head_on_tie(params, model, plan, U, x_ref, position_index, velocity_index,
                      accel_inputs, obstacles, valid, seed, latched, standoff):
    """Apply the right-of-way rule (module doc) to a tied geometry.

    A tie is latched per intruder (``latched`` (B,) bool, updated in place) until
    that intruder is behind the host, so the displacement holds through the
    manoeuvre. Displaces a latched intruder's predictions ``obstacles``
    (B, N+1, 3) in place and, when ``seed`` is true (on entering EVASION), adds
    the right-turn seed to the warm start ``U`` (N, m), a horizontal acceleration
    turned into inputs by the model (``accel_inputs``: its world-frame acceleration
    inputs). A stand-off is latched in ``standoff`` (1,) bool and moves the course
    reference ``x_ref`` to the right. The lateral direction comes from the
    reference course velocity. Returns ``True`` when the rule acted.
    """
    if params.tie_accel <= 0.0 and params.tie_offset <= 0.0 and params.standoff_offset <= 0.0:
        return False
    ahead_x, ahead_y, speed = course_direction(x_ref, plan, velocity_index)
    if speed < 1e-6:
        return False
    right_x = ahead_y
    right_y = -ahead_x
    p0 = position_index[0]
    p1 = position_index[1]
    # release ties with intruders that are now behind the host
    for l in range(obstacles.shape[0]):
        if latched[l] and (not valid[l] or (obstacles[l, 0, 0] - plan[0, p0]) * ahead_x
                           + (obstacles[l, 0, 1] - plan[0, p1]) * ahead_y < 0.0):
            latched[l] = False
    _, bogey, step = predicted_separation(plan, position_index, obstacles, valid)
    # a stand-off (the host has all but stopped, as symmetric cooperative vehicles do when
    # every gradient cancels): keep right, by moving the course reference to the right
    v0 = velocity_index[0]
    v1 = velocity_index[1]
    progress = plan[0, v0] * ahead_x + plan[0, v1] * ahead_y
    if progress < params.standoff_progress * speed:
        standoff[0] = True
    if standoff[0]:
        for k in range(x_ref.shape[0]):
            x_ref[k, p0] += params.standoff_offset * right_x
            x_ref[k, p1] += params.standoff_offset * right_y
    if bogey >= 0 and not latched[bogey]:
        # lateral miss of the predicted closest approach, positive to the right
        lateral = ((obstacles[bogey, step, 0] - plan[step, p0]) * right_x
                   + (obstacles[bogey, step, 1] - plan[step, p1]) * right_y)
        ahead = ((obstacles[bogey, 0, 0] - plan[0, p0]) * ahead_x
                 + (obstacles[bogey, 0, 1] - plan[0, p1]) * ahead_y)
        if abs(lateral) <= params.tie_tolerance and ahead > 0.0:
            latched[bogey] = True
            if seed:
                for k in range(min(max(step, 1), U.shape[0])):
                    model_add_horizontal_accel(model, plan[k], params.tie_accel * right_x,
                                               params.tie_accel * right_y, U[k], accel_inputs)
                    model_project(model, U[k])
    acted = bool(standoff[0])
    for l in range(obstacles.shape[0]):
        if latched[l]:
            acted = True
            for k in range(obstacles.shape[1]):
                obstacles[l, k, 0] -= params.tie_offset * right_x
                obstacles[l, k, 1] -= params.tie_offset * right_y
    return acted


# ----------------------------------------------------------------------------------------
# the protected volume (the daa profile)


@kernel
def predicted_volume_entry(plan, position_index, obstacles, valid, params, dt):
    """How near the plan comes to the grown protected volume of any predicted intruder.

    The margin at step ``k`` is ``max(rho / R_k, |dz| / H_k)`` (>= 1 outside the
    cylinder), with ``R_k = volume_radius + inflation sigma_h`` and ``H_k`` the
    same vertically (obstacle rows with 5 columns carry the sigmas). Returns
    ``(minimum margin, time of the first step inside [s] or inf)``.
    """
    best = np.inf
    entry = np.inf
    steps = min(plan.shape[0], obstacles.shape[1])
    spreads = obstacles.shape[2] >= 5
    for l in range(obstacles.shape[0]):
        if not valid[l]:
            continue
        for k in range(steps):
            radius = params.volume_radius
            height = params.volume_height
            if spreads:
                radius += params.inflation * obstacles[l, k, 3]
                height += params.inflation * obstacles[l, k, 4]
            dx = plan[k, position_index[0]] - obstacles[l, k, 0]
            dy = plan[k, position_index[1]] - obstacles[l, k, 1]
            dz = plan[k, position_index[2]] - obstacles[l, k, 2]
            margin = max(np.sqrt(dx * dx + dy * dy) / radius, abs(dz) / height)
            if margin < best:
                best = margin
            if margin < 1.0 and k * dt < entry:
                entry = k * dt
                break
    return best, entry


@kernel
def supervise_volume(params, state, separation, margin, entry_time, dt):
    """Fig. 2 with the protected volume (the daa profile); ``state`` as :func:`supervise`.

    NORMAL -> EVASION when the predicted separation falls below sigma_c or the
    plan is predicted to enter the grown volume within ``alert_time``. EVASION
    is left after the separation has stayed above sigma_c + release_margin and
    no entry has been predicted for ``release_hold``. The critical flag (the
    raised proximity gain) is set while the plan enters the grown volume
    (``margin < 1``) and clears after the margin has stayed above
    ``1 + critical_release`` for ``release_hold``. Returns True on entering EVASION.
    """
    entered = False
    alerting = separation < params.caution_radius or entry_time < params.alert_time
    if state[0] == MODE_NORMAL:
        if alerting:
            state[0] = MODE_EVASION
            state[2] = 0.0
            entered = True
    else:
        if separation > params.caution_radius + params.release_margin and \
                not entry_time < params.alert_time:
            state[2] += dt
            if state[2] >= params.release_hold:
                state[0] = MODE_NORMAL
                state[2] = 0.0
        else:
            state[2] = 0.0
    if state[0] == MODE_NORMAL:
        state[1] = 0.0
        state[3] = 0.0
    elif margin < 1.0:
        state[1] = 1.0
        state[3] = 0.0
    elif state[1] == 1.0:
        if margin > 1.0 + params.critical_release:
            state[3] += dt
            if state[3] >= params.release_hold:
                state[1] = 0.0
                state[3] = 0.0
        else:
            state[3] = 0.0
    return entered


@kernel
def vertical_escape_sense(params, model, plan, U, climb, p2, intruder_z, step):
    """The vertical sense of a co-altitude tie: +1 climb or -1 descend, whichever leaves
    more vertical separation [m] at the predicted closest approach (``step``) when held
    at the vehicle's climb or descent limit from its present state ``plan[0]`` (so the
    vertical speed it already has, and its lag, count: a host already descending is
    reversed only when the climb still clears more by the closest approach).
    ``intruder_z`` (N+1,) [m] is the intruder's predicted height, and
    ``U`` (N, m) the warm start whose other inputs are held. The climb wins an equal
    result; the descent needs the room over ``altitude_floor`` of the volume height plus
    the tie offset, and must stay above the floor to the closest approach."""
    step = min(max(step, 1), U.shape[0])
    room = plan[0, p2] - params.altitude_floor > params.volume_height + params.tie_vertical_offset
    x = np.empty(plan.shape[1])
    x_next = np.empty(plan.shape[1])
    u = np.empty(U.shape[1])
    separation_up = 0.0
    separation_down = -np.inf
    for option in range(2 if room else 1):
        sense = 1.0 if option == 0 else -1.0
        for i in range(plan.shape[1]):
            x[i] = plan[0, i]
        lowest = x[p2]
        for k in range(step):
            for j in range(U.shape[1]):
                u[j] = U[k, j]
            u[climb] = sense * FULL_AUTHORITY
            model_project(model, u)
            model_step(model, x, u, x_next)
            for i in range(plan.shape[1]):
                x[i] = x_next[i]
            lowest = min(lowest, x[p2])
        separation = sense * (x[p2] - intruder_z[step])
        if option == 0:
            separation_up = separation
        elif lowest > params.altitude_floor:
            separation_down = separation
    return -1.0 if separation_down > separation_up else 1.0


@kernel
def break_tie_volume(params, model, plan, U, x_ref, position_index, velocity_index,
                     accel_inputs, obstacles, valid, settled, seed, latched, vertical, standoff):
    """The right-of-way rule of the daa profile: lateral and vertical, on settled tracks.

    As :func:`break_head_on_tie`, and besides: a tie latches only on a settled
    track (``settled`` (B,) bool); a lateral latch lets go when the intruder's
    predicted closest point clears the host's course line by more than
    ``tie_release`` (the geometry it latched on no longer holds: a young track
    that settles onto the other side); and when the predicted closest approach
    is also co-altitude (``|dz| <= vertical_tolerance``) and climbing is
    available, a vertical tie latches (``vertical`` (B,) float: +1 climb, -1
    descend, 0 none) in the sense of :func:`vertical_escape_sense` (the one that
    leaves more vertical separation at the closest approach at the vehicle's climb
    or descent limit, from its present vertical speed; descent only with room over
    the floor); the tied
    prediction is displaced by ``tie_vertical_offset`` the other way and, on
    entering EVASION, the warm start seeded with a climb (or descent) of
    ``tie_climb``. Returns True when the rule acted.
    """
    ahead_x, ahead_y, speed = course_direction(x_ref, plan, velocity_index)
    if speed < 1e-6:
        return False
    right_x = ahead_y
    right_y = -ahead_x
    p0 = position_index[0]
    p1 = position_index[1]
    p2 = position_index[2]
    climb = int(params.climb_input)
    can_climb = climb >= 0 and params.vertical_tie != 0.0 and model.max_climb > 0.0
    for l in range(obstacles.shape[0]):
        behind = (obstacles[l, 0, 0] - plan[0, p0]) * ahead_x + \
            (obstacles[l, 0, 1] - plan[0, p1]) * ahead_y < 0.0
        if (latched[l] or vertical[l] != 0.0) and (not valid[l] or behind):
            latched[l] = False
            vertical[l] = 0.0
        elif latched[l] and params.tie_release > 0.0:
            # where the intruder passes the course line (the reference), on the undisplaced
            # prediction: a pass clear of the line on either side ends the tie
            best = np.inf
            lateral = 0.0
            for k in range(obstacles.shape[1]):
                ex = obstacles[l, k, 0] - x_ref[min(k, x_ref.shape[0] - 1), p0]
                ey = obstacles[l, k, 1] - x_ref[min(k, x_ref.shape[0] - 1), p1]
                d = ex * ex + ey * ey
                if d < best:
                    best = d
                    lateral = ex * right_x + ey * right_y
            if abs(lateral) > params.tie_release:
                latched[l] = False
                vertical[l] = 0.0
    _, bogey, step = predicted_separation(plan, position_index, obstacles, valid)
    v0 = velocity_index[0]
    v1 = velocity_index[1]
    progress = plan[0, v0] * ahead_x + plan[0, v1] * ahead_y
    if progress < params.standoff_progress * speed:
        standoff[0] = True
    if standoff[0]:
        for k in range(x_ref.shape[0]):
            x_ref[k, p0] += params.standoff_offset * right_x
            x_ref[k, p1] += params.standoff_offset * right_y
    if bogey >= 0 and not latched[bogey] and settled[bogey]:
        lateral = ((obstacles[bogey, step, 0] - plan[step, p0]) * right_x
                   + (obstacles[bogey, step, 1] - plan[step, p1]) * right_y)
        ahead = ((obstacles[bogey, 0, 0] - plan[0, p0]) * ahead_x
                 + (obstacles[bogey, 0, 1] - plan[0, p1]) * ahead_y)
        if abs(lateral) <= params.tie_tolerance and ahead > 0.0:
            latched[bogey] = True
            dz = plan[step, p2] - obstacles[bogey, step, 2]  # host above the intruder: > 0
            if can_climb and abs(dz) <= params.vertical_tolerance:
                vertical[bogey] = vertical_escape_sense(params, model, plan, U, climb, p2,
                                                        obstacles[bogey, :, 2], step)
            if seed:
                for k in range(min(max(step, 1), U.shape[0])):
                    model_add_horizontal_accel(model, plan[k], params.tie_accel * right_x,
                                               params.tie_accel * right_y, U[k], accel_inputs)
                    if vertical[bogey] != 0.0:
                        U[k, climb] += vertical[bogey] * params.tie_climb
                    model_project(model, U[k])
    acted = bool(standoff[0])
    for l in range(obstacles.shape[0]):
        if latched[l]:
            acted = True
            for k in range(obstacles.shape[1]):
                obstacles[l, k, 0] -= params.tie_offset * right_x
                obstacles[l, k, 1] -= params.tie_offset * right_y
                obstacles[l, k, 2] -= vertical[l] * params.tie_vertical_offset
    return acted
