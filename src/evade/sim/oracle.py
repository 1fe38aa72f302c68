"""The escape oracle: what the vehicle could have achieved with perfect knowledge of the intruder.

For a single-intruder encounter the oracle answers two questions about the host
after the intruder enters sensor range:

* the largest minimum 3-D separation the host can reach, and whether it clears
  the collision radius;
* the largest minimum *cylinder margin* ``m(t) = max(rho / R, |dz| / H)`` (``rho``
  horizontal and ``dz`` vertical separation, ``R`` the radius and ``H`` the
  half-height of the protected volume), and whether the volume can be escaped
  (``min m >= 1``; on the boundary counts as outside, as in
  :mod:`evade.campaign.daa_metrics`).

The host knows the intruder's true trajectory, but reacts only after a delay:
from the detection state ``x_start`` it holds its trim input (the input that
holds its current velocity, ``model.trim``) for ``ceil(reaction_delay / dt)``
control periods, then flies the escape.

**Search (a lower bound).** The escapes are constant commands held from the
end of the delay to the end of the encounter: the horizontal acceleration at
the limit of the admissible set (``model.project`` of a large vector) in
``directions`` directions equally spaced from the host's course, or the trim
horizontal input (hold the course), each combined with the vertical-speed
commands full climb, 0 and full descent; plus the unmitigated candidate (trim
input throughout). The heading command is 0. Every candidate is rolled out
with the planning model (eq. 1) in one compiled kernel.

**Altitude floor.** The host cannot go below ``ground + altitude_floor``. The
vertical speed follows a first-order lag, ``vz' = vz + alpha (vz_cmd - vz)``
with ``z' = z + dt vz``; commanding 0 from ``(z, vz)`` stops at
``z + dt vz / alpha``. Each step the vertical command is raised, if needed, to
the least value that keeps that stopping altitude at or above the floor,
``(floor - z) / dt - vz / alpha``, so a descent brakes in time and settles on
the floor without crossing it. A host that starts below its floor is not
pushed up; its floor is its starting altitude. ``alpha`` is identified from
the model itself (two steps), which must have this vertical channel.

**Continuous-time separation.** Within each control period both vehicles move
in straight lines (the planning model's positions are explicit Euler steps;
the intruder is interpolated linearly between its samples), so the relative
motion is linear and its minima are computed in closed form: the closest
approach for the 3-D distance, and for the cylinder margin the minimum of the
convex function ``max(rho(s) / R, |dz(s)| / H)`` on the interval, which lies at
an end point, at the minimum of either part, or where the two parts are equal
(a quadratic).

**Refinement (optional).** ``refine=True`` polishes the best 3-D candidate by
an IPOPT maximin problem (CasADi, multiple shooting as in
:mod:`evade.optim.reference`): maximise ``s`` subject to the squared
separation ``>= s`` at every sample and every interval midpoint, the dynamics,
the model's input constraints, the heading command 0 and the altitude floor,
started from the best candidate. Its inputs are then rolled out and evaluated
in continuous time like the candidates; the refined figure is the better of
that and the search.

Units: SI, ENU frame of :mod:`evade.frames` (z up).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .._jit import inline_kernel, kernel
from ..errors import ConfigError, real_number
from ..vehicles.base import model_step

# columns of the per-candidate statistics
_MIN_SEPARATION, _SEPARATION_STEP, _SEPARATION_RHO, _SEPARATION_DZ = 0, 1, 2, 3
_MIN_MARGIN, _MARGIN_STEP, _MARGIN_RHO, _MARGIN_DZ = 4, 5, 6, 7
_MIN_ALTITUDE = 8
_N_STATISTICS = 9

_VERTICAL_INPUT = 2  # vz_cmd in the input vector [ax_cmd, ay_cmd, vz_cmd, ...]
_REQUIRED_INPUTS = ("ax_cmd", "ay_cmd", "vz_cmd")
_TIME_TOLERANCE = 1e-6  # s, allowed deviation of the intruder's sample spacing from dt


# --------------------------------------------------------------------------- kernels

@inline_kernel
def _margin_at(s, r0x, r0y, r0z, dx, dy, dz, radius, half_height, best, s_best):
    """``min(best, margin at s)`` and where, for the motion ``r0 + s d``."""
    hx = r0x + s * dx
    hy = r0y + s * dy
    vz = r0z + s * dz
    value = max(math.sqrt(hx * hx + hy * hy) / radius, abs(vz) / half_height)
    if value < best:
        return value, s
    return best, s_best


@inline_kernel
def _interval_minima(r0x, r0y, r0z, r1x, r1y, r1z, radius, half_height, margin_bound):
    """Minima over one period of linear relative motion ``r(s) = r0 + s (r1 - r0)``, s in [0, 1].

    Returns ``(distance, s_distance, margin, s_margin)``: the least 3-D distance
    [m] and where it occurs, and the least cylinder margin
    ``max(rho / radius, |dz| / half_height)`` and where. The margin is only
    computed when it could be below ``margin_bound`` (otherwise ``inf``), since
    ``margin >= distance / sqrt(radius^2 + half_height^2)``.
    """
    dx = r1x - r0x
    dy = r1y - r0y
    dz = r1z - r0z
    dd = dx * dx + dy * dy + dz * dz
    s_distance = 0.0
    if dd > 0.0:
        s_distance = min(max(-(r0x * dx + r0y * dy + r0z * dz) / dd, 0.0), 1.0)
    px = r0x + s_distance * dx
    py = r0y + s_distance * dy
    pz = r0z + s_distance * dz
    distance = math.sqrt(px * px + py * py + pz * pz)
    if distance / math.sqrt(radius * radius + half_height * half_height) >= margin_bound:
        return distance, s_distance, np.inf, 0.0

    # the minimum of the convex max(f, g) lies at an end point, at argmin f, at argmin g,
    # or where f = g
    margin, s_margin = _margin_at(0.0, r0x, r0y, r0z, dx, dy, dz, radius, half_height,
                                  np.inf, 0.0)
    margin, s_margin = _margin_at(1.0, r0x, r0y, r0z, dx, dy, dz, radius, half_height,
                                  margin, s_margin)
    hh = dx * dx + dy * dy
    if hh > 0.0:
        s = min(max(-(r0x * dx + r0y * dy) / hh, 0.0), 1.0)
        margin, s_margin = _margin_at(s, r0x, r0y, r0z, dx, dy, dz, radius, half_height,
                                      margin, s_margin)
    if dz != 0.0:
        s = min(max(-r0z / dz, 0.0), 1.0)
        margin, s_margin = _margin_at(s, r0x, r0y, r0z, dx, dy, dz, radius, half_height,
                                      margin, s_margin)
    # f = g:  H^2 |h0 + s dh|^2 - R^2 (z0 + s dz)^2 = a s^2 + b s + c = 0
    h2 = half_height * half_height
    r2 = radius * radius
    a = h2 * hh - r2 * dz * dz
    b = 2.0 * (h2 * (r0x * dx + r0y * dy) - r2 * r0z * dz)
    c = h2 * (r0x * r0x + r0y * r0y) - r2 * r0z * r0z
    first = -1.0
    second = -1.0
    if a == 0.0:
        if b != 0.0:
            first = -c / b
    else:
        disc = b * b - 4.0 * a * c
        if disc >= 0.0:
            q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
            first = q / a
            if q != 0.0:
                second = c / q
    if 0.0 <= first <= 1.0:
        margin, s_margin = _margin_at(first, r0x, r0y, r0z, dx, dy, dz, radius, half_height,
                                      margin, s_margin)
    if 0.0 <= second <= 1.0:
        margin, s_margin = _margin_at(second, r0x, r0y, r0z, dx, dy, dz, radius, half_height,
                                      margin, s_margin)
    return distance, s_distance, margin, s_margin


@inline_kernel
def _accumulate(stats, step, x0, x1, intruder, index, radius, half_height):
    """Update ``stats`` (9,) with the period from sample ``step`` (x0) to ``step + 1`` (x1)."""
    px, py, pz = index[0], index[1], index[2]
    r0x = x0[px] - intruder[step, 0]
    r0y = x0[py] - intruder[step, 1]
    r0z = x0[pz] - intruder[step, 2]
    r1x = x1[px] - intruder[step + 1, 0]
    r1y = x1[py] - intruder[step + 1, 1]
    r1z = x1[pz] - intruder[step + 1, 2]
    distance, s_distance, margin, s_margin = _interval_minima(
        r0x, r0y, r0z, r1x, r1y, r1z, radius, half_height, stats[4])
    if distance < stats[0]:
        hx = r0x + s_distance * (r1x - r0x)
        hy = r0y + s_distance * (r1y - r0y)
        stats[0] = distance
        stats[1] = step + s_distance
        stats[2] = math.sqrt(hx * hx + hy * hy)
        stats[3] = r0z + s_distance * (r1z - r0z)
    if margin < stats[4]:
        hx = r0x + s_margin * (r1x - r0x)
        hy = r0y + s_margin * (r1y - r0y)
        stats[4] = margin
        stats[5] = step + s_margin
        stats[6] = math.sqrt(hx * hx + hy * hy)
        stats[7] = r0z + s_margin * (r1z - r0z)
    stats[8] = min(stats[8], x1[pz])


@inline_kernel
def _floor_limited(command, z, vz, floor, dt, alpha, max_climb):
    """The vertical-speed command, raised so that the lag can still stop at the floor."""
    required = (floor - z) / dt - vz / alpha
    return max(command, min(required, max_climb))


@inline_kernel
def _floor_step(params, x, command, u, x_next, index, limits):
    """One planning step (eq. 1) from ``x`` under ``command`` (m,), its vertical speed raised
    by the floor rule; writes the input flown to ``u`` and the next state to ``x_next``
    (``index`` and ``limits`` as :func:`_search_kernel`)."""
    u[:] = command
    u[index[4]] = _floor_limited(command[index[4]], x[index[2]], x[index[3]], limits[0],
                                 limits[1], limits[2], limits[3])
    model_step(params, x, u, x_next)


@inline_kernel
def _init_stats(stats, z0):
    stats[0] = np.inf
    stats[1] = 0.0
    stats[2] = np.nan
    stats[3] = np.nan
    stats[4] = np.inf
    stats[5] = 0.0
    stats[6] = np.nan
    stats[7] = np.nan
    stats[8] = z0


@kernel
def _search_kernel(params, x_start, u_trim, n_delay, commands, intruder, index, limits, out):
    """Roll out every candidate and write its statistics.

    Parameters
    ----------
    params : the model's parameter record
    x_start : (n,) state at detection
    u_trim : (m,) input held during the reaction delay
    n_delay : int, control periods of reaction delay
    commands : (C, m) constant escape commands (before the floor limit)
    intruder : (K, 3) intruder positions [m] at the model's samples
    index : (5,) int64, state indices of x, y, z, vz and the input index of vz_cmd
    limits : (6,) floor [m], dt [s], vertical lag factor, max climb [m/s],
        radius R [m], half-height H [m]
    out : (C, 9) statistics per candidate (columns ``_MIN_SEPARATION`` ...)
    """
    n = x_start.shape[0]
    m = u_trim.shape[0]
    n_steps = intruder.shape[0] - 1
    radius, half_height = limits[4], limits[5]
    delay_stats = np.empty(_N_STATISTICS)
    _init_stats(delay_stats, x_start[index[2]])
    x = x_start.copy()
    x_next = np.empty(n)
    u = np.empty(m)
    delay_steps = min(n_delay, n_steps)
    for k in range(delay_steps):
        _floor_step(params, x, u_trim, u, x_next, index, limits)
        _accumulate(delay_stats, k, x, x_next, intruder, index, radius, half_height)
        x, x_next = x_next, x
    x_delay = x.copy()
    stats = np.empty(_N_STATISTICS)
    for c in range(commands.shape[0]):
        stats[:] = delay_stats
        x[:] = x_delay
        for k in range(delay_steps, n_steps):
            _floor_step(params, x, commands[c], u, x_next, index, limits)
            _accumulate(stats, k, x, x_next, intruder, index, radius, half_height)
            x, x_next = x_next, x
        out[c, :] = stats


@kernel
def _roll_candidate_kernel(params, x_start, u_trim, n_delay, command, n_steps, index, limits,
                           inputs, states):
    """The inputs (n_steps, m) and states (n_steps + 1, n) of one candidate (as the search)."""
    states[0, :] = x_start
    for k in range(n_steps):
        _floor_step(params, states[k], u_trim if k < n_delay else command, inputs[k],
                    states[k + 1], index, limits)


@kernel
def _evaluate_inputs_kernel(params, x_start, inputs, intruder, index, limits, out):
    """Statistics (9,) of the rollout of ``inputs`` (K-1, m) against ``intruder`` (K, 3)."""
    radius, half_height = limits[4], limits[5]
    x = x_start.copy()
    x_next = np.empty(x.shape[0])
    _init_stats(out, x_start[index[2]])
    for k in range(inputs.shape[0]):
        model_step(params, x, inputs[k], x_next)
        _accumulate(out, k, x, x_next, intruder, index, radius, half_height)
        x, x_next = x_next, x


@inline_kernel
def _accumulate_all(stats, step, x0, x1, intruders, known, index, radius, half_height):
    """:func:`_accumulate` over every intruder ``l`` of ``intruders`` (L, K, 3) with
    ``known[l]`` (the minima over them)."""
    for l in range(intruders.shape[0]):
        if known[l]:
            _accumulate(stats, step, x0, x1, intruders[l], index, radius, half_height)


@kernel
def _sequential_kernel(params, x_start, u_trim, n_delay, commands, intruders, sensor_range,
                       index, limits, objective, cap, out, chosen, detected):
    """Fly the sequential escape against several intruders (see :func:`sequential_escape_oracle`).

    ``intruders`` (L, K, 3) [m]; ``objective`` 0 chooses each command by the 3-D
    separation, 1 by the cylinder margin, each capped at ``cap`` (the first candidate
    reaching it wins: a sufficient escape rather than the most extreme); ``out`` (9,)
    the statistics of the flown sequence over every intruder; ``chosen`` (K - 1,) the
    command index flown each period (-1: the trim input of a reaction delay);
    ``detected`` (L,) the step at which each intruder came within ``sensor_range`` of
    the flown path (-1: never). Returns the number of decisions taken.
    """
    n = x_start.shape[0]
    m = u_trim.shape[0]
    n_intruders = intruders.shape[0]
    n_steps = intruders.shape[1] - 1
    radius, half_height = limits[4], limits[5]
    everyone = np.ones(n_intruders, dtype=np.bool_)
    known = np.zeros(n_intruders, dtype=np.bool_)
    range2 = sensor_range * sensor_range
    for l in range(n_intruders):
        detected[l] = -1
        d2 = 0.0
        for i in range(3):
            d2 += (x_start[index[i]] - intruders[l, 0, i]) ** 2
        if d2 <= range2:
            detected[l] = 0
    _init_stats(out, x_start[index[2]])
    x = x_start.copy()
    x_next = np.empty(n)
    y = np.empty(n)
    y_next = np.empty(n)
    u = np.empty(m)
    trial = np.empty(_N_STATISTICS)
    current = -1
    decisions = 0
    for k in range(n_steps):
        react = False
        for l in range(n_intruders):
            if detected[l] >= 0 and detected[l] + n_delay == k:
                known[l] = True
                react = True
        if react:
            decisions += 1
            best = -np.inf
            for c in range(commands.shape[0]):
                _init_stats(trial, x[index[2]])
                y[:] = x
                for j in range(k, n_steps):
                    _floor_step(params, y, commands[c], u, y_next, index, limits)
                    _accumulate_all(trial, j, y, y_next, intruders, known, index, radius,
                                    half_height)
                    y, y_next = y_next, y
                value = trial[_MIN_SEPARATION] if objective == 0 else trial[_MIN_MARGIN]
                value = min(value, cap)
                if value > best:
                    best = value
                    current = c
        _floor_step(params, x, u_trim if current < 0 else commands[current], u, x_next, index,
                    limits)
        _accumulate_all(out, k, x, x_next, intruders, everyone, index, radius, half_height)
        chosen[k] = current
        for l in range(n_intruders):
            if detected[l] < 0:
                d2 = 0.0
                for i in range(3):
                    d2 += (x_next[index[i]] - intruders[l, k + 1, i]) ** 2
                if d2 <= range2:
                    detected[l] = k + 1
        x, x_next = x_next, x
    return decisions


# --------------------------------------------------------------------------- result

@dataclass(frozen=True)
class OracleResult:
    """What :func:`escape_oracle` returns.

    The *separation* fields describe the best candidate for the 3-D minimum
    separation, the *volume* fields the best candidate for the cylinder margin.
    "Worst point": where that candidate's minimum occurs. Times are on the clock
    of ``intruder_time``. Vertical separations are signed, host above intruder
    positive.

    Attributes
    ----------
    best_min_separation_m : float [m], max over candidates of the minimum 3-D separation
    escapes_collision : bool, ``best_min_separation_m >= collision_radius_m``
    best_volume_margin : float [1], max over candidates of ``min_t max(rho / R, |dz| / H)``
    escapes_volume : bool, ``best_volume_margin >= 1``
    separation_command : (m,) the constant escape command of the best 3-D candidate
        (its vertical speed is then limited by the floor rule)
    separation_worst_time_s : float [s]
    separation_worst_horizontal_m, separation_worst_vertical_m : float [m]
    volume_command : (m,) the constant escape command of the best volume candidate
    volume_worst_time_s : float [s]
    volume_worst_horizontal_m, volume_worst_vertical_m : float [m]
    unmitigated_min_separation_m : float [m], the trim (no-escape) candidate
    unmitigated_volume_margin : float [1], the trim candidate's margin
    candidates_evaluated : int, number of candidates, the trim candidate included
    candidate_commands : (C, m), every candidate's command; row 0 is the trim input
    candidate_min_separation_m : (C,) [m]
    candidate_volume_margin : (C,) [1]
    candidate_min_altitude_m : (C,) [m], lowest altitude of each candidate
    collision_radius_m : float [m]
    volume_radius_m, volume_half_height_m : float [m], R and H
    reaction_delay_s : float [s], the delay flown: whole control periods, at least the asked one
    floor_m : float [m], the altitude floor applied (ground + floor, or the start altitude
        when lower)
    search_time_s : float [s], wall clock of the compiled search
    refined_min_separation_m : float [m] or None, with ``refine``: the better of the search and
        the IPOPT solution evaluated in continuous time (so never below the search)
    ipopt_min_separation_m : float [m] or None, the IPOPT solution's own minimum separation,
        evaluated in continuous time
    refined_inputs : (K-1, m) or None, the input sequence achieving ``refined_min_separation_m``
    refine_status : str, "not requested", "casadi unavailable", "no escape time", or IPOPT's
        return status
    """

    best_min_separation_m: float
    escapes_collision: bool
    best_volume_margin: float
    escapes_volume: bool
    separation_command: np.ndarray
    separation_worst_time_s: float
    separation_worst_horizontal_m: float
    separation_worst_vertical_m: float
    volume_command: np.ndarray
    volume_worst_time_s: float
    volume_worst_horizontal_m: float
    volume_worst_vertical_m: float
    unmitigated_min_separation_m: float
    unmitigated_volume_margin: float
    candidates_evaluated: int
    candidate_commands: np.ndarray
    candidate_min_separation_m: np.ndarray
    candidate_volume_margin: np.ndarray
    candidate_min_altitude_m: np.ndarray
    collision_radius_m: float
    volume_radius_m: float
    volume_half_height_m: float
    reaction_delay_s: float
    floor_m: float
    search_time_s: float
    refined_min_separation_m: float | None = None
    ipopt_min_separation_m: float | None = None
    refined_inputs: np.ndarray | None = None
    refine_status: str = "not requested"

    def to_dict(self) -> dict:
        """The scalar fields and the two best commands as plain Python values (for JSON)."""
        skip = {"candidate_commands", "candidate_min_separation_m", "candidate_volume_margin",
                "candidate_min_altitude_m", "refined_inputs"}
        out = {}
        for name in self.__dataclass_fields__:
            if name in skip:
                continue
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                value = [float(v) for v in value]
            elif isinstance(value, (bool, np.bool_)):
                value = bool(value)
            elif isinstance(value, (float, np.floating)):
                value = float(value)
            out[name] = value
        return out


# --------------------------------------------------------------------------- front door

def escape_oracle(model, x_start, intruder_time, intruder_position, *, volume=(15.24, 4.57),
                  collision_radius=5.0, altitude_floor=3.0, ground=0.0, reaction_delay_s=0.3,
                  directions=32, refine=False) -> OracleResult:
    """The best escape from one intruder with perfect knowledge of its trajectory.

    Parameters
    ----------
    model : planning model (:class:`~evade.vehicles.planning.RotorcraftPlanningModel` or any
        :class:`~evade.vehicles.base.VehicleModel` with inputs ``[ax_cmd, ay_cmd, vz_cmd, ...]``,
        a first-order vertical-speed lag and a ``dt`` [s])
    x_start : (n,) the host's planning state at detection [SI]
    intruder_time : (K,) [s] sample times of the intruder, from detection, spaced by ``model.dt``
    intruder_position : (K, 3) [m] the intruder's true ENU positions at those times
    volume : (R, H) [m] horizontal radius and half-height of the protected cylinder, or an
        object with ``horizontal_m`` and ``vertical_m`` (``daa_metrics.Threshold``)
    collision_radius : float [m], 3-D separation counted as a collision
    altitude_floor : float [m] above ``ground``, the lowest altitude the host may fly
    ground : float [m], ground height
    reaction_delay_s : float [s], time the host holds its trim input after detection
    directions : int, horizontal escape directions (equally spaced from the host's course)
    refine : bool, also polish the best 3-D candidate with IPOPT (needs CasADi)

    Returns
    -------
    OracleResult

    Raises
    ------
    ConfigError
        Naming the argument, for shapes, non-finite values, fewer than 2 samples, times not
        spaced by the model's dt, or a model without the required inputs or vertical lag.
    """
    setup = _prepare(model, x_start, intruder_time, intruder_position, volume, collision_radius,
                     altitude_floor, ground, reaction_delay_s, directions)
    commands = setup["commands"]
    stats = np.empty((commands.shape[0], _N_STATISTICS))
    started = time.perf_counter()
    _search_kernel(model.params, setup["x_start"], setup["u_trim"], setup["n_delay"], commands,
                   setup["intruder"], setup["index"], setup["limits"], stats)
    search_time = time.perf_counter() - started

    t0, dt = setup["t0"], setup["dt"]
    best_sep = int(np.argmax(stats[:, _MIN_SEPARATION]))
    best_vol = int(np.argmax(stats[:, _MIN_MARGIN]))
    radius, half_height = setup["limits"][4], setup["limits"][5]
    fields = dict(
        best_min_separation_m=float(stats[best_sep, _MIN_SEPARATION]),
        escapes_collision=bool(stats[best_sep, _MIN_SEPARATION] >= setup["collision_radius"]),
        best_volume_margin=float(stats[best_vol, _MIN_MARGIN]),
        escapes_volume=bool(stats[best_vol, _MIN_MARGIN] >= 1.0),
        separation_command=commands[best_sep].copy(),
        separation_worst_time_s=float(t0 + dt * stats[best_sep, _SEPARATION_STEP]),
        separation_worst_horizontal_m=float(stats[best_sep, _SEPARATION_RHO]),
        separation_worst_vertical_m=float(stats[best_sep, _SEPARATION_DZ]),
        volume_command=commands[best_vol].copy(),
        volume_worst_time_s=float(t0 + dt * stats[best_vol, _MARGIN_STEP]),
        volume_worst_horizontal_m=float(stats[best_vol, _MARGIN_RHO]),
        volume_worst_vertical_m=float(stats[best_vol, _MARGIN_DZ]),
        unmitigated_min_separation_m=float(stats[0, _MIN_SEPARATION]),
        unmitigated_volume_margin=float(stats[0, _MIN_MARGIN]),
        candidates_evaluated=int(commands.shape[0]),
        candidate_commands=commands,
        candidate_min_separation_m=stats[:, _MIN_SEPARATION].copy(),
        candidate_volume_margin=stats[:, _MIN_MARGIN].copy(),
        candidate_min_altitude_m=stats[:, _MIN_ALTITUDE].copy(),
        collision_radius_m=setup["collision_radius"],
        volume_radius_m=float(radius),
        volume_half_height_m=float(half_height),
        reaction_delay_s=float(setup["n_delay"] * dt),
        floor_m=float(setup["limits"][0]),
        search_time_s=float(search_time),
    )
    if refine:
        fields.update(_refine(model, setup, commands[best_sep],
                              float(stats[best_sep, _MIN_SEPARATION])))
    return OracleResult(**fields)


def _prepare(model, x_start, intruder_time, intruder_position, volume, collision_radius,
             altitude_floor, ground, reaction_delay_s, directions) -> dict:
    """Validate the arguments and build the candidate commands (see :func:`escape_oracle`)."""
    for attribute in ("params", "n_states", "n_inputs", "position_index", "velocity_index",
                      "trim", "project", "step"):
        if not hasattr(model, attribute):
            raise ConfigError("model", f"must be a planning model (it has no {attribute!r})")
    names = tuple(getattr(model, "input_names", ()))
    if names[:3] != _REQUIRED_INPUTS:
        raise ConfigError("model", f"inputs must start with {list(_REQUIRED_INPUTS)}, "
                                   f"got {list(names)}")
    dt = getattr(model.params, "dt", None)
    if dt is None or not (np.isfinite(dt) and dt > 0):
        raise ConfigError("model", "its params must have a positive sample time dt")
    dt = float(dt)
    n, m = model.n_states, model.n_inputs

    x_start = _finite_array("x_start", x_start, (n,))
    t = _finite_array("intruder_time", intruder_time, None)
    if t.ndim != 1:
        raise ConfigError("intruder_time", f"must be a vector (K,), got shape {t.shape}")
    if t.shape[0] < 2:
        raise ConfigError("intruder_time", f"needs at least 2 samples, got {t.shape[0]}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        raise ConfigError("intruder_time", "must be strictly increasing")
    if np.max(np.abs(steps - dt)) > _TIME_TOLERANCE:
        raise ConfigError("intruder_time", f"must be spaced by the model's dt = {dt} s")
    intruder = _finite_array("intruder_position", intruder_position, (t.shape[0], 3))

    radius, half_height = _volume(volume)
    collision_radius = real_number("collision_radius", collision_radius)
    if not (np.isfinite(collision_radius) and collision_radius > 0):
        raise ConfigError("collision_radius", f"must be a positive finite length, got "
                                              f"{collision_radius}")
    altitude_floor = real_number("altitude_floor", altitude_floor)
    if not (np.isfinite(altitude_floor) and altitude_floor >= 0):
        raise ConfigError("altitude_floor", f"must be finite and >= 0, got {altitude_floor}")
    ground = real_number("ground", ground)
    if not np.isfinite(ground):
        raise ConfigError("ground", "must be finite")
    reaction_delay_s = real_number("reaction_delay_s", reaction_delay_s)
    if not (np.isfinite(reaction_delay_s) and reaction_delay_s >= 0):
        raise ConfigError("reaction_delay_s", f"must be finite and >= 0, got {reaction_delay_s}")
    if isinstance(directions, bool) or not isinstance(directions, (int, np.integer)) \
            or directions < 1:
        raise ConfigError("directions", f"must be an integer >= 1, got {directions!r}")

    position_index = [int(i) for i in model.position_index]
    velocity_index = [int(i) for i in model.velocity_index]
    position = x_start[position_index]
    velocity = x_start[velocity_index]
    _, u_trim = model.trim(position, velocity)
    u_trim = np.ascontiguousarray(u_trim, dtype=float)
    alpha = _vertical_lag(model, x_start, u_trim, dt, position_index[2], velocity_index[2])

    # the admissible limits, from the model's own projection
    big = 10.0 * (np.max(np.abs(model.u_max)) + np.max(np.abs(model.u_min)) + 1.0)
    vertical = np.zeros(m)
    vertical[_VERTICAL_INPUT] = big
    max_climb = float(model.project(vertical)[_VERTICAL_INPUT])
    vertical[_VERTICAL_INPUT] = -big
    max_descent = float(model.project(vertical)[_VERTICAL_INPUT])
    heading_index = getattr(model, "heading_index", None)
    if np.hypot(velocity[0], velocity[1]) > 1e-6:
        course = float(np.arctan2(velocity[1], velocity[0]))
    elif heading_index is not None:
        course = float(x_start[heading_index])
    else:
        course = 0.0
    horizontal = [u_trim[:2]]
    for j in range(int(directions)):
        angle = course + 2.0 * np.pi * j / directions
        u = np.zeros(m)
        u[0], u[1] = big * np.cos(angle), big * np.sin(angle)
        horizontal.append(model.project(u)[:2])
    commands = [u_trim.copy()]
    commands[0][3:] = 0.0
    for acceleration in horizontal:
        for vz in (0.0, max_climb, max_descent):
            u = np.zeros(m)
            u[:2] = acceleration
            u[_VERTICAL_INPUT] = vz
            commands.append(u)
    commands = np.ascontiguousarray(commands, dtype=float)

    floor = min(ground + altitude_floor, float(position[2]))
    n_delay = int(math.ceil(reaction_delay_s / dt - 1e-9))
    index = np.array(position_index + [velocity_index[2], _VERTICAL_INPUT], dtype=np.int64)
    limits = np.array([floor, dt, alpha, max_climb, radius, half_height])
    return dict(x_start=x_start, u_trim=u_trim, n_delay=n_delay, commands=commands,
                intruder=intruder, index=index, limits=limits, dt=dt, t0=float(t[0]),
                collision_radius=collision_radius)


def _finite_array(field, value, shape):
    try:
        array = np.ascontiguousarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ConfigError(field, f"must be an array of real numbers ({error})") from None
    if shape is not None and array.shape != shape:
        raise ConfigError(field, f"must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ConfigError(field, "must be finite (no NaN or inf)")
    return array


def _volume(volume) -> tuple[float, float]:
    if hasattr(volume, "horizontal_m") and hasattr(volume, "vertical_m"):
        values = (volume.horizontal_m, volume.vertical_m)
    else:
        try:
            values = tuple(volume)
        except TypeError:
            raise ConfigError("volume", "must be (radius, half_height) in metres") from None
    if len(values) != 2:
        raise ConfigError("volume", f"must be (radius, half_height), got {len(values)} values")
    radius = real_number("volume", values[0])
    half_height = real_number("volume", values[1])
    if not (np.isfinite(radius) and np.isfinite(half_height) and radius > 0 and half_height > 0):
        raise ConfigError("volume", f"radius and half-height must be positive and finite, got "
                                    f"({radius}, {half_height})")
    return radius, half_height


def _vertical_lag(model, x_start, u_trim, dt, z_index, vz_index) -> float:
    """The lag factor alpha of ``vz' = vz + alpha (vz_cmd - vz)``, checked on two steps."""
    x = x_start.copy()
    x[vz_index] = 1.0
    u = u_trim.copy()
    u[_VERTICAL_INPUT] = 0.0
    after = model.step(x, u)
    alpha = 1.0 - float(after[vz_index])
    x[vz_index] = 0.0
    u[_VERTICAL_INPUT] = 1.0
    rise = float(model.step(x, u)[vz_index])
    climb = float(after[z_index] - x_start[z_index])
    if not (0.0 < alpha <= 1.0 and abs(rise - alpha) < 1e-9 and abs(climb - dt) < 1e-9):
        raise ConfigError("model", "its vertical speed must follow vz_cmd through a first-order "
                                   "lag with z' = z + dt vz (the floor rule relies on it)")
    return alpha


# --------------------------------------------------------------------------- several intruders

SUFFICIENCY = (np.inf, 1.5, 1.2)
"""Factors of the sequential oracle's rules (:func:`sequential_escape_oracle`)."""

@dataclass(frozen=True)
class SequentialOracleResult:
    """What :func:`sequential_escape_oracle` returns.

    Two flights are reported, the best rule choosing every command by the 3-D separation
    (the *separation* fields) and the best rule choosing by the cylinder margin (the
    *volume* fields); each is judged over every intruder, the ones it never detected
    included.

    Attributes
    ----------
    best_min_separation_m : float [m], the separation flight's minimum 3-D separation
    escapes_collision : bool, ``best_min_separation_m >= collision_radius_m``
    best_volume_margin : float [1], the volume flight's ``min_t max(rho / R, |dz| / H)``
    escapes_volume : bool, ``best_volume_margin >= 1``
    unmitigated_min_separation_m, unmitigated_volume_margin : the trim input throughout
    separation_decisions, volume_decisions : int, commands chosen (one per detection moment)
    separation_choice, volume_choice : (K - 1,) int, the candidate flown each period (-1: trim)
    separation_detection_step, volume_detection_step : (L,) int, the step at which each
        intruder came within sensor range of that flight (-1: never)
    separation_sufficiency, volume_sufficiency : float, the factor of the rule reported
    candidate_commands : (C, m), the candidates (as :func:`escape_oracle`; row 0 is trim)
    collision_radius_m, volume_radius_m, volume_half_height_m, sensor_range_m : float [m]
    reaction_delay_s : float [s], whole control periods, at least the asked delay
    floor_m : float [m], the altitude floor applied
    search_time_s : float [s], wall clock of both compiled flights
    """

    best_min_separation_m: float
    escapes_collision: bool
    best_volume_margin: float
    escapes_volume: bool
    unmitigated_min_separation_m: float
    unmitigated_volume_margin: float
    separation_decisions: int
    volume_decisions: int
    separation_choice: np.ndarray
    volume_choice: np.ndarray
    separation_detection_step: np.ndarray
    volume_detection_step: np.ndarray
    separation_sufficiency: float
    volume_sufficiency: float
    candidate_commands: np.ndarray
    collision_radius_m: float
    volume_radius_m: float
    volume_half_height_m: float
    sensor_range_m: float
    reaction_delay_s: float
    floor_m: float
    search_time_s: float

    def to_dict(self) -> dict:
        """The scalar fields as plain Python values (for JSON; an infinite factor is None)."""
        out = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                continue
            if isinstance(value, (bool, np.bool_)):
                value = bool(value)
            elif isinstance(value, (int, np.integer)):
                value = int(value)
            else:
                value = float(value) if math.isfinite(value) else None
            out[name] = value
        return out


def sequential_escape_oracle(model, x_start, intruder_time, intruder_positions, sensor_range, *,
                             volume=(15.24, 4.57), collision_radius=5.0, altitude_floor=3.0,
                             ground=0.0, reaction_delay_s=0.3, directions=32,
                             sufficiency=SUFFICIENCY) -> SequentialOracleResult:
    """The escape oracle of an encounter with several intruders, each known only once seen.

    A perfectly informed host of :func:`escape_oracle` knows an intruder's whole future
    trajectory, but only from the moment that intruder comes within ``sensor_range`` of
    the host's own (flown) path. It starts at ``x_start``, with at least one intruder
    in range, holds its trim input for the reaction delay, and then flies the candidate
    constant command (the same candidates as :func:`escape_oracle`, the floor rule
    included) that is best against the intruders it knows, judged from that moment to
    the end of the encounter. Each time a further intruder enters range, it chooses
    again, one reaction delay later, knowing that one as well. The flight is causal (it
    never uses an intruder it has not seen), so an escape it finds is one a real host
    with perfect tracks could fly: a lower bound, like the single-intruder search, which
    it equals with one intruder.

    "Best" is a rule, and the most extreme escape from the first intruder can fly into
    the path of the next. So several hosts are flown, one per factor ``f`` of
    ``sufficiency``: each takes the first candidate (trim first, then the vertical
    escapes holding the course, then the horizontal directions) whose separation reaches
    ``f`` times the collision radius, or whose margin reaches ``f``, and the best one
    otherwise (``f = inf``: always the best). The best of these few fixed rules is
    reported; that choice among rules is the oracle's only use of hindsight.

    Parameters
    ----------
    model, x_start, intruder_time : as :func:`escape_oracle`
    intruder_positions : (K, L, 3) [m] the intruders' true ENU positions at those times
    sensor_range : float [m], 3-D distance at which an intruder becomes known
    volume, collision_radius, altitude_floor, ground, reaction_delay_s, directions :
        as :func:`escape_oracle`
    sufficiency : sequence of float >= 1 (inf allowed), the rules' factors

    Returns
    -------
    SequentialOracleResult

    Raises
    ------
    ConfigError
        Naming the argument: as :func:`escape_oracle`, a non-positive ``sensor_range``, no
        intruder within it at ``x_start``, or a factor of ``sufficiency`` below 1.
    """
    positions = _finite_array("intruder_positions", intruder_positions, None)
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[1] < 1:
        raise ConfigError("intruder_positions", f"must have shape (K, L, 3), got "
                                                f"{positions.shape}")
    sensor_range = real_number("sensor_range", sensor_range)
    if not (np.isfinite(sensor_range) and sensor_range > 0):
        raise ConfigError("sensor_range", f"must be a positive finite length, got {sensor_range}")
    if positions.shape[0] != np.size(intruder_time):
        raise ConfigError("intruder_positions", f"must have one row per sample of "
                                                f"intruder_time ({np.size(intruder_time)}), "
                                                f"got {positions.shape[0]}")
    setup = _prepare(model, x_start, intruder_time, positions[:, 0], volume, collision_radius,
                     altitude_floor, ground, reaction_delay_s, directions)
    intruders = np.ascontiguousarray(positions.transpose(1, 0, 2))
    start = setup["x_start"][setup["index"][:3]]
    if np.min(np.linalg.norm(intruders[:, 0] - start, axis=1)) > sensor_range:
        raise ConfigError("x_start", "no intruder is within sensor_range at the start (start "
                                     "the oracle at the first detection)")
    try:
        factors = [float(f) for f in sufficiency]
    except (TypeError, ValueError):
        raise ConfigError("sufficiency", "must be a sequence of numbers >= 1") from None
    if not factors or any(not (f >= 1.0) for f in factors):
        raise ConfigError("sufficiency", f"must be a non-empty sequence of numbers >= 1, got "
                                         f"{factors}")
    n_steps = intruders.shape[1] - 1
    commands = setup["commands"]
    flights = []
    started = time.perf_counter()
    for objective, unit in ((0, setup["collision_radius"]), (1, 1.0)):
        best = None
        for factor in factors:
            stats = np.empty(_N_STATISTICS)
            chosen = np.empty(n_steps, dtype=np.int64)
            detected = np.empty(intruders.shape[0], dtype=np.int64)
            decisions = _sequential_kernel(model.params, setup["x_start"], setup["u_trim"],
                                           setup["n_delay"], commands, intruders,
                                           float(sensor_range), setup["index"],
                                           setup["limits"], objective, factor * unit, stats,
                                           chosen, detected)
            column = _MIN_SEPARATION if objective == 0 else _MIN_MARGIN
            if best is None or stats[column] > best[0][column]:
                best = (stats, chosen, detected, int(decisions), factor)
        flights.append(best)
    search_time = time.perf_counter() - started
    trim_inputs, _ = _roll_candidate(model, setup, commands[0])
    unmitigated = np.array([_evaluate(model, setup, trim_inputs, positions[:, l])
                            for l in range(intruders.shape[0])])
    (sep_stats, sep_choice, sep_detected, sep_decisions, sep_factor), \
        (vol_stats, vol_choice, vol_detected, vol_decisions, vol_factor) = flights
    radius, half_height = setup["limits"][4], setup["limits"][5]
    return SequentialOracleResult(
        best_min_separation_m=float(sep_stats[_MIN_SEPARATION]),
        escapes_collision=bool(sep_stats[_MIN_SEPARATION] >= setup["collision_radius"]),
        best_volume_margin=float(vol_stats[_MIN_MARGIN]),
        escapes_volume=bool(vol_stats[_MIN_MARGIN] >= 1.0),
        unmitigated_min_separation_m=float(unmitigated[:, _MIN_SEPARATION].min()),
        unmitigated_volume_margin=float(unmitigated[:, _MIN_MARGIN].min()),
        separation_decisions=sep_decisions, volume_decisions=vol_decisions,
        separation_choice=sep_choice, volume_choice=vol_choice,
        separation_detection_step=sep_detected, volume_detection_step=vol_detected,
        separation_sufficiency=sep_factor, volume_sufficiency=vol_factor,
        candidate_commands=commands, collision_radius_m=setup["collision_radius"],
        volume_radius_m=float(radius), volume_half_height_m=float(half_height),
        sensor_range_m=float(sensor_range), reaction_delay_s=float(setup["n_delay"] * setup["dt"]),
        floor_m=float(setup["limits"][0]), search_time_s=float(search_time))


# --------------------------------------------------------------------------- refinement

def _roll_candidate(model, setup, command):
    n_steps = setup["intruder"].shape[0] - 1
    inputs = np.empty((n_steps, model.n_inputs))
    states = np.empty((n_steps + 1, model.n_states))
    _roll_candidate_kernel(model.params, setup["x_start"], setup["u_trim"], setup["n_delay"],
                           np.ascontiguousarray(command, dtype=float), n_steps, setup["index"],
                           setup["limits"], inputs, states)
    return inputs, states


def _evaluate(model, setup, inputs, intruder=None):
    """Statistics (9,) of ``inputs`` (k, m) flown from ``x_start`` against the intruder."""
    intruder = setup["intruder"] if intruder is None else intruder
    out = np.empty(_N_STATISTICS)
    _evaluate_inputs_kernel(model.params, setup["x_start"], np.ascontiguousarray(inputs),
                            np.ascontiguousarray(intruder[:inputs.shape[0] + 1]),
                            setup["index"], setup["limits"], out)
    return out


def _refine(model, setup, command, search_value) -> dict:
    """IPOPT maximin polish of the best 3-D candidate (see the module docstring)."""
    from ..optim.reference import _casadi, _input_rows, ipopt_reference_available

    warm_inputs, warm_states = _roll_candidate(model, setup, command)
    kept = dict(refined_min_separation_m=float(search_value), ipopt_min_separation_m=None,
                refined_inputs=warm_inputs)
    if not ipopt_reference_available():
        return dict(kept, refine_status="casadi unavailable")
    n_steps = warm_inputs.shape[0]
    first = min(setup["n_delay"], n_steps)
    if first >= n_steps:
        return dict(kept, refine_status="no escape time")

    ca = _casadi()
    n, m = model.n_states, model.n_inputs
    intruder = setup["intruder"]
    pos = [int(i) for i in setup["index"][:3]]
    floor = float(setup["limits"][0])
    xs, us = ca.SX.sym("x", n), ca.SX.sym("u", m)
    step_fn = ca.Function("f", [xs, us], [model.casadi_step(xs, us)])
    u_lower, u_upper, rows = _input_rows(ca, model, us, m)
    u_lower[3:] = 0.0  # heading command 0, as in the search
    u_upper[3:] = 0.0
    rows_fn = ca.Function("h", [us], [ca.vertcat(*(e for e, _, _ in rows))]) if rows else None
    x_lower = np.full(n, -np.inf)
    x_lower[pos[2]] = floor

    s2 = ca.SX.sym("s2")
    w, lbw, ubw, w0 = [s2], [0.0], [np.inf], [0.0]
    g, lbg, ubg = [], [], []
    iu = []
    x_prev = ca.DM(warm_states[first])
    offset = 1
    separations = []
    for k in range(first, n_steps):
        u_k = ca.SX.sym(f"u{k}", m)
        x_k = ca.SX.sym(f"x{k + 1}", n)
        w += [u_k, x_k]
        lbw += list(u_lower) + list(x_lower)
        ubw += list(u_upper) + [np.inf] * n
        w0 += list(warm_inputs[k]) + list(warm_states[k + 1])
        iu.append(np.arange(offset, offset + m))
        offset += m + n
        g.append(step_fn(x_prev, u_k) - x_k)
        lbg += [0.0] * n
        ubg += [0.0] * n
        if rows_fn is not None:
            g.append(rows_fn(u_k))
            lbg += [lo for _, lo, _ in rows]
            ubg += [hi for _, _, hi in rows]
        p_prev = ca.vertcat(*(x_prev[i] for i in pos))
        p_next = ca.vertcat(*(x_k[i] for i in pos))
        mid = 0.5 * (p_prev + p_next) - 0.5 * (intruder[k] + intruder[k + 1])
        end = p_next - intruder[k + 1]
        separations += [ca.dot(mid, mid), ca.dot(end, end)]
        x_prev = x_k
    for d2 in separations:
        g.append(d2 - s2)
        lbg.append(0.0)
        ubg.append(np.inf)
    # the periods of the delay are fixed: their separation caps s
    if first > 0:
        fixed = _evaluate(model, setup, warm_inputs[:first])[_MIN_SEPARATION]
        ubw[0] = float(fixed) ** 2
    w0[0] = min(float(ca.Function("d", [ca.vertcat(*w[1:])], [ca.vertcat(*separations)])(
        ca.DM(w0[1:])).full().min()), ubw[0])
    nlp = {"x": ca.vertcat(*w), "f": -s2, "g": ca.vertcat(*g)}
    options = {"print_time": False,
               "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-9, "max_iter": 1000}}
    solver = ca.nlpsol("evade_oracle", "ipopt", nlp, options)
    solution = solver(x0=np.array(w0), lbx=np.array(lbw), ubx=np.array(ubw),
                      lbg=np.array(lbg), ubg=np.array(ubg))
    status = str(solver.stats().get("return_status", "unknown"))
    values = np.asarray(solution["x"]).ravel()
    inputs = warm_inputs.copy()
    for row, k in enumerate(range(first, n_steps)):
        inputs[k] = model.project(values[iu[row]])
    ipopt_value = float(_evaluate(model, setup, inputs)[_MIN_SEPARATION])
    if ipopt_value > search_value:
        return dict(refined_min_separation_m=ipopt_value, ipopt_min_separation_m=ipopt_value,
                    refined_inputs=inputs, refine_status=status)
    return dict(kept, ipopt_min_separation_m=ipopt_value, refine_status=status)


__all__ = ["OracleResult", "SequentialOracleResult", "escape_oracle", "sequential_escape_oracle"]
