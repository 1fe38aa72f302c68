"""Intruder motion as data: specifications and the truth tables built from them.

A bogey's motion is a list of segments (``motion = [...]`` in a scenario),
each a pydantic model told apart by ``kind``:

``straight``
    hold the velocity (no turn, no acceleration, no change of vertical speed)
    from ``start_s``, for ``duration_s`` or, without it, until the next segment.
    It is what an intruder does between segments anyway; it exists to state
    that explicitly (and it reserves every channel, see below).
``turn``
    a constant course rate ``turn_rate_deg_s`` [deg/s] from ``start_s`` for
    ``duration_s``. Positive is counter-clockwise seen from above (a left
    turn), the convention of the ENU frame (:mod:`evade.frames`); the standard
    rate turn of manned aircraft is 3 deg/s. The horizontal speed is
    unchanged, so the path is a circular arc of radius ``speed / rate``.
``climb``
    the vertical speed ``vertical_speed_mps`` [m/s, up positive; negative
    descends] from ``start_s``; with ``duration_s`` the vertical speed then
    returns to what it was before (a level intruder levels off), without it
    the climb lasts until the next vertical segment.
``speed_change``
    the horizontal speed changes at ``acceleration_mps2`` [m/s^2, a magnitude]
    from ``start_s`` until it reaches ``target_speed_mps`` [m/s], along the
    current course (an intruder at rest accelerates along its course, east if
    it never had one).
``waypoints``
    ENU waypoints [m] flown from ``start_s`` at the horizontal speed
    ``speed_mps`` (default the speed at ``start_s``) with a bounded course rate
    and a bounded vertical speed (the guidance law is described below). The
    segment ends when the last waypoint is passed; the intruder then levels off
    and holds its course and speed.
``recorded``
    time-stamped positions from a file (:mod:`evade.traffic.recorded`). A record
    replaces the whole motion of that intruder: it must be the only segment.

**Composition.** Each kind acts on channels: the course (lateral), the
horizontal speed, the vertical speed. ``turn`` uses the course, ``speed_change``
the speed, ``climb`` the vertical speed, ``straight`` and ``waypoints`` all
three. Segments are applied in order of ``start_s`` (equal starts keep the list
order). Between segments every channel holds its value: no turn, constant
speed, constant vertical speed. Segments on *different* channels may overlap
and combine exactly (a climbing turn; a turn while accelerating is a spiral).
Segments on the *same* channel may not overlap: a segment with a fixed span
(``turn``; ``climb`` or ``straight`` with ``duration_s``) that another segment of
one of its channels starts inside is an error. A segment whose end is implicit
(``climb`` or ``straight`` without ``duration_s``, ``speed_change`` until its
target, ``waypoints`` until its last waypoint) ends when the next segment on
one of its channels starts.

**Truth tables.** :func:`truth_table` evaluates every intruder at the control
step times: ``(S+1, B, 6)`` positions and velocities in ENU. Every kind but
``waypoints`` and ``recorded`` is flown in closed form: within a piece where
the course rate ``w``, the horizontal acceleration ``a`` and the vertical speed
are constant, the horizontal velocity is ``(s0 + a t) e^{i(chi0 + w t)}`` and
its integral is exact (``t e^{i chi0} (s0 E1(w t) + a t E2(w t))`` with
``E1(x) = (e^{ix} - 1)/(ix)`` and ``E2(x) = int_0^1 u e^{ixu} du``, evaluated by
series for small ``x``). A straight intruder is ``p0 + v t``, the very
arithmetic of the loop it replaces.

**The waypoint guidance law** (a numba kernel, recomputed every
:data:`GUIDANCE_STEP_S` s, the motion between updates exact): the commanded
course rate is ``clip(wrap(bearing - chi) / tau, -w_max, w_max)`` towards the
active waypoint's horizontal bearing, ``tau = heading_time_constant_s``; the
vertical speed is ``clip((z_wp - z) s / d, -vz_max, vz_max)``, the slope that
reaches the waypoint's height on arrival (``d`` its horizontal distance). A
waypoint is passed when within ``acceptance_radius_m`` or when the aircraft
crosses the plane through it perpendicular to the leg (from the previous
waypoint, or from the start), so a waypoint inside the turn circle cannot be
orbited forever. Waypoints are passed horizontally (a waypoint straight above
the intruder is passed at once). After the last one the intruder levels off
and holds its course and speed.
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal, get_args

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    TypeAdapter,
    ValidationError,
    model_validator,
)

from .._jit import kernel
from ..errors import ConfigError, close_key_hint, known_keys

GUIDANCE_STEP_S = 0.02
"""Update period of the waypoint guidance law [s]."""

Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)]
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]

LATERAL, SPEED, VERTICAL = "course", "speed", "vertical"


class _Segment(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    start_s: NonNegative = 0.0

    channels: ClassVar[tuple[str, ...]] = ()  # the channels the kind acts on

    @property
    def end_s(self) -> float | None:
        """End of a fixed span [s], or None when the end is implicit."""
        duration = getattr(self, "duration_s", None)
        return None if duration is None else self.start_s + duration


class StraightMotion(_Segment):
    """Hold the velocity from ``start_s`` (for ``duration_s`` [s], or until the next segment)."""

    channels: ClassVar[tuple[str, ...]] = (LATERAL, SPEED, VERTICAL)
    kind: Literal["straight"]
    duration_s: Positive | None = None


class TurnMotion(_Segment):
    """Constant course rate [deg/s, + counter-clockwise seen from above] for ``duration_s``."""

    channels: ClassVar[tuple[str, ...]] = (LATERAL,)
    kind: Literal["turn"]
    turn_rate_deg_s: Finite
    duration_s: Positive


class ClimbMotion(_Segment):
    """Vertical speed [m/s, + up] from ``start_s``; after ``duration_s`` back to the one before."""

    channels: ClassVar[tuple[str, ...]] = (VERTICAL,)
    kind: Literal["climb"]
    vertical_speed_mps: Finite
    duration_s: Positive | None = None


class SpeedChangeMotion(_Segment):
    """Horizontal speed to ``target_speed_mps`` at ``acceleration_mps2`` from ``start_s``."""

    channels: ClassVar[tuple[str, ...]] = (SPEED,)
    kind: Literal["speed_change"]
    target_speed_mps: NonNegative
    acceleration_mps2: Positive


class WaypointsMotion(_Segment):
    """ENU waypoints [m] flown with a bounded course rate and vertical speed."""

    channels: ClassVar[tuple[str, ...]] = (LATERAL, SPEED, VERTICAL)
    kind: Literal["waypoints"]
    waypoints: Annotated[list[tuple[Finite, Finite, Finite]], Field(min_length=1)]
    speed_mps: Positive | None = None  # horizontal speed; None: the speed at start_s
    max_turn_rate_deg_s: Positive = 3.0
    max_vertical_speed_mps: Positive = 5.0
    heading_time_constant_s: Positive = 2.0
    acceptance_radius_m: NonNegative = 0.0


class RecordedMotion(_Segment):
    """Time-stamped positions from a file; replaces the intruder's whole motion.

    ``path``: a CSV file (columns ``time,x,y,z`` in ENU m or ``time,lat,lon,alt``
    in deg, deg, m), a Parquet file with the same columns, or a ``.daa`` /
    ``.xyz`` traffic file (``aircraft`` names the intruder; default its only
    one). A relative path is resolved against the scenario's directory.
    ``time_offset_s``: record time = run time + offset. ``interpolation``:
    ``cubic`` (default), ``pchip`` or ``hermite`` (the file's velocities; traffic
    files only); see :mod:`evade.traffic.recorded`. ``origin``: [lat deg, lon
    deg, alt m] of the scenario's ENU origin, needed for geodetic CSV/Parquet
    records; for a geodetic traffic file it defaults to the file's ownship
    first fix.
    """

    channels: ClassVar[tuple[str, ...]] = (LATERAL, SPEED, VERTICAL)
    kind: Literal["recorded"]
    path: Annotated[str, Strict(), Field(min_length=1)]
    aircraft: Annotated[str, Strict()] | None = None
    time_offset_s: Finite = 0.0
    interpolation: Literal["cubic", "pchip", "hermite"] = "cubic"
    origin: tuple[Finite, Finite, Finite] | None = None

    @model_validator(mode="after")
    def _origin(self):
        if self.origin is not None and abs(self.origin[0]) > 90.0:
            raise ValueError("origin: latitude must be within +-90 deg")
        return self


Motion = Annotated[StraightMotion | TurnMotion | ClimbMotion | SpeedChangeMotion
                   | WaypointsMotion | RecordedMotion, Field(discriminator="kind")]
"""One motion segment, told apart by ``kind``."""


def motion_sequence_problem(motions) -> tuple[str, str] | None:
    """The first composition error of a motion list as ``(field, reason)``, or None.

    ``field`` is relative to the list (``"2.start_s"``). Checks: a recorded
    motion is alone; no segment starts inside a fixed-span segment that shares
    a channel with it.
    """
    motions = list(motions)
    if any(isinstance(m, RecordedMotion) for m in motions) and len(motions) > 1:
        i = next(i for i, m in enumerate(motions) if isinstance(m, RecordedMotion))
        return f"{i}.kind", "a recorded motion replaces the whole motion; it must be the only one"
    order = sorted(range(len(motions)), key=lambda i: motions[i].start_s)
    for position, i in enumerate(order):
        fixed = motions[i]
        if fixed.end_s is None:
            continue
        for j in order[position + 1:]:
            other = motions[j]
            if other.start_s >= fixed.end_s:
                break
            shared = set(fixed.channels) & set(other.channels)
            if shared:
                return (f"{j}.start_s",
                        f"{other.kind} at {other.start_s!r} s starts inside {fixed.kind} "
                        f"{i} ({fixed.start_s!r} to {fixed.end_s!r} s) on the same "
                        f"{'/'.join(sorted(shared))} channel")
    return None


def _check_sequence(motions):
    problem = motion_sequence_problem(motions)
    if problem is not None:
        field, reason = problem
        raise ValueError(f"{field}: {reason}")
    return motions


MotionSequence = Annotated[list[Motion], AfterValidator(_check_sequence)]
"""A bogey's ``motion`` list, validated as a whole (embed it in a pydantic model).

Composition errors are raised as ``ValueError("<index>.<field>: <reason>")``, the
``field: reason`` convention of :mod:`evade.sim.scenario`, so they name e.g.
``bogeys.0.motion.2.start_s``.
"""

_SEQUENCE = TypeAdapter(MotionSequence)


def parse_motions(data, field: str = "motion") -> list:
    """Validate a motion list (plain data, e.g. from TOML) into motion models.

    Parameters
    ----------
    data : list of dict
    field : str, name of the list in error messages

    Returns
    -------
    list of motion models

    Raises
    ------
    ConfigError
        one line naming the first bad field (``motion.1.duration_s: ...``).
    """
    try:
        return _SEQUENCE.validate_python(data)
    except ValidationError as error:
        first = error.errors()[0]
        loc = list(first["loc"])
        raw_loc = list(loc)
        if len(loc) > 1 and isinstance(loc[0], int) and loc[1] in MOTION_KINDS:
            del loc[1]  # pydantic puts the discriminator value in a tagged union's location
        location = ".".join([field, *(str(p) for p in loc)])
        message = first["msg"]
        if first["type"] == "extra_forbidden":
            message = "unknown key" + close_key_hint(
                raw_loc[-1], known_keys(MotionSequence, raw_loc[:-1]))
        elif first["type"] == "missing":
            message = "missing required field"
        elif message.startswith("Value error, "):
            message = message[len("Value error, "):]
            sub, sep, rest = message.partition(": ")
            if sep and " " not in sub:
                location, message = f"{location}.{sub}", rest
        raise ConfigError(location, message) from None


MOTION_KINDS = tuple(get_args(segment.model_fields["kind"].annotation)[0]
                     for segment in get_args(get_args(Motion)[0]))
"""The ``kind`` of each motion segment, from the segment models of :data:`Motion` (pydantic
also puts it in an error's location)."""


# ----------------------------------------------------------------------------- truth tables

def truth_table(initial_positions, initial_velocities, motions, times, *,
                base_dir=None, field: str = "bogeys") -> np.ndarray:
    """True positions and velocities of B intruders at every time.

    Parameters
    ----------
    initial_positions : array_like (B, 3), ENU positions at t = 0 [m]
    initial_velocities : array_like (B, 3), ENU velocities at t = 0 [m/s]
    motions : sequence of B motion lists (models or plain dicts; ``[]`` flies straight)
    times : array_like (S+1,), non-decreasing times >= 0 [s], e.g. ``k * dt``
    base_dir : str or Path, optional, directory against which relative
        ``recorded`` paths are resolved (the scenario file's)
    field : str, prefix of error messages (``bogeys.2.motion.0.path: ...``)

    Returns
    -------
    ndarray (S+1, B, 6), ``[..., :3]`` position [m] and ``[..., 3:]`` velocity [m/s]

    Raises
    ------
    ConfigError
        on bad shapes, non-finite values, unsorted times, a bad motion list, or a
        record that cannot be read or does not cover the times.

    Notes
    -----
    A ``recorded`` intruder ignores its initial position and velocity.
    """
    positions = _finite_array(initial_positions, f"{field} initial positions")
    velocities = _finite_array(initial_velocities, f"{field} initial velocities")
    if positions.ndim != 2 or positions.shape[1] != 3 or velocities.shape != positions.shape:
        raise ConfigError(field, f"initial positions and velocities must be (B, 3), got "
                                 f"{positions.shape} and {velocities.shape}")
    motions = list(motions)
    if len(motions) != positions.shape[0]:
        raise ConfigError(field, f"{len(motions)} motion lists for {positions.shape[0]} "
                                 "intruders")
    times = _check_times(times, f"{field} times")
    table = np.empty((times.size, positions.shape[0], 6))
    for b in range(positions.shape[0]):
        table[:, b] = intruder_truth(positions[b], velocities[b], motions[b], times,
                                     base_dir=base_dir, field=f"{field}.{b}.motion")
    return table


def intruder_truth(initial_position, initial_velocity, motions, times, *, base_dir=None,
                   field: str = "motion") -> np.ndarray:
    """True position and velocity of one intruder at every time.

    Parameters
    ----------
    initial_position : array_like (3,), ENU position at t = 0 [m]
    initial_velocity : array_like (3,), ENU velocity at t = 0 [m/s]
    motions : list of motion models or dicts (``[]``: straight line)
    times : array_like (S+1,), non-decreasing times >= 0 [s]
    base_dir : directory for relative ``recorded`` paths
    field : str, name of the motion list in error messages

    Returns
    -------
    ndarray (S+1, 6), position [m] and velocity [m/s]
    """
    position = _finite_array(initial_position, f"{field} initial position").reshape(-1)
    velocity = _finite_array(initial_velocity, f"{field} initial velocity").reshape(-1)
    if position.shape != (3,) or velocity.shape != (3,):
        raise ConfigError(field, "initial position and velocity must be 3-vectors")
    times = _check_times(times, f"{field} times")
    motions = _as_models(motions, field)
    if motions and isinstance(motions[0], RecordedMotion):
        from .recorded import load_recorded_motion

        record = load_recorded_motion(motions[0], base_dir=base_dir, field=f"{field}.0")
        return record.states(times, field=f"{field}.0")
    return _fly(position, velocity, motions, times)


def _as_models(motions, field) -> list:
    motions = list(motions)
    if all(isinstance(m, _Segment) for m in motions):
        problem = motion_sequence_problem(motions)
        if problem is not None:
            raise ConfigError(f"{field}.{problem[0]}", problem[1])
        return motions
    return parse_motions([m.model_dump() if isinstance(m, _Segment) else m for m in motions],
                         field)


def _finite_array(values, field) -> np.ndarray:
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field, "must be numbers") from None
    if not np.all(np.isfinite(array)):
        raise ConfigError(field, "must be finite (no NaN or inf)")
    return array


def _check_times(times, field) -> np.ndarray:
    times = _finite_array(times, field).reshape(-1)
    if times.size == 0:
        raise ConfigError(field, "no times")
    if times[0] < 0:
        raise ConfigError(field, f"must be >= 0, got {times[0]!r}")
    if np.any(np.diff(times) < 0):
        raise ConfigError(field, "must be non-decreasing")
    return times


class _State:
    """Kinematic state between pieces: position, horizontal velocity, course, vertical speed.

    Straight stretches are evaluated from an anchor (the time and position where
    the velocity last changed), so an intruder that never changes velocity is
    ``p0 + v t`` to the last bit, however many segment boundaries it crosses.
    """

    def __init__(self, position, velocity):
        self.x, self.y, self.z = (float(v) for v in position)
        self.vx, self.vy, self.vz = (float(v) for v in velocity)
        self.speed = math.hypot(self.vx, self.vy)
        self.course = math.atan2(self.vy, self.vx) if self.speed > 0 else 0.0
        self.horizontal_anchor = (0.0, self.x, self.y)
        self.vertical_anchor = (0.0, self.z)

    def set_polar(self, speed, course, t):
        self.speed, self.course = speed, course
        self.vx, self.vy = speed * math.cos(course), speed * math.sin(course)
        self.horizontal_anchor = (t, self.x, self.y)

    def set_vertical_speed(self, vz, t):
        if vz != self.vz:
            self.vz = vz
            self.vertical_anchor = (t, self.z)


def _fly(position, velocity, motions, times) -> np.ndarray:
    """Event-driven flight of one intruder through its segments (see the module notes)."""
    out = np.empty((times.size, 6))
    state = _State(position, velocity)
    order = sorted(range(len(motions)), key=lambda i: motions[i].start_s)
    t_final = float(times[-1])
    t = 0.0
    nxt = 0  # position in `order` of the next segment to start
    rate = 0.0  # course rate [rad/s]
    accel = 0.0  # signed horizontal acceleration [m/s^2]
    reach = None  # (time, speed) at which the acceleration stops
    fixed_ends: dict[int, float] = {}  # segment -> end of its fixed span
    restore_vz: dict[int, float] = {}  # climb with a duration -> vertical speed before it
    owner: dict[str, int] = {}  # channel -> segment acting on it
    while True:
        while nxt < len(order) and motions[order[nxt]].start_s <= t:
            i = order[nxt]
            segment = motions[i]
            nxt += 1
            for channel in segment.channels:  # an implicit segment ends when taken over
                previous = owner.get(channel)
                if previous is not None:
                    for other in motions[previous].channels:
                        if owner.get(other) == previous:
                            del owner[other]
                    if isinstance(motions[previous], SpeedChangeMotion):
                        accel, reach = 0.0, None
                owner[channel] = i
            if segment.end_s is not None:
                fixed_ends[i] = segment.end_s
            if isinstance(segment, TurnMotion):
                rate = math.radians(segment.turn_rate_deg_s)
            elif isinstance(segment, ClimbMotion):
                if segment.duration_s is not None:
                    restore_vz[i] = state.vz
                state.set_vertical_speed(segment.vertical_speed_mps, t)
            elif isinstance(segment, SpeedChangeMotion):
                change = segment.target_speed_mps - state.speed
                accel = math.copysign(segment.acceleration_mps2, change)
                reach = (t + abs(change) / segment.acceleration_mps2, segment.target_speed_mps)
            elif isinstance(segment, StraightMotion):
                rate, accel, reach = 0.0, 0.0, None
            elif isinstance(segment, WaypointsMotion):
                rate, accel, reach = 0.0, 0.0, None
                t = _fly_waypoint_segment(segment, state, t,
                                          _next_start(motions, order, nxt, t_final), times, out)
                for channel in segment.channels:
                    del owner[channel]
        if t >= t_final:
            break
        t_next = _next_start(motions, order, nxt, t_final)
        if fixed_ends:
            t_next = min(t_next, min(fixed_ends.values()))
        if reach is not None:
            t_next = min(t_next, reach[0])
        _write_piece(state, rate, accel, t, t_next, times, out, last=False)
        _advance(state, rate, accel, t, t_next)
        t = t_next
        if reach is not None and reach[0] <= t:
            state.set_polar(reach[1], state.course, t)
            accel, reach = 0.0, None
            if SPEED in owner and isinstance(motions[owner[SPEED]], SpeedChangeMotion):
                del owner[SPEED]
        for i in [i for i, end in fixed_ends.items() if end <= t]:
            del fixed_ends[i]
            segment = motions[i]
            if isinstance(segment, TurnMotion):
                rate = 0.0
            if i in restore_vz:
                state.set_vertical_speed(restore_vz.pop(i), t)
            for channel in segment.channels:
                if owner.get(channel) == i:
                    del owner[channel]
    _write_piece(state, rate, accel, t, t, times, out, last=True)  # samples at t_final
    return out


def _next_start(motions, order, nxt, t_final) -> float:
    return min(motions[order[nxt]].start_s, t_final) if nxt < len(order) else t_final


def _write_piece(state, rate, accel, t0, t1, times, out, last):
    """Closed-form states at the times in [t0, t1) (every time from t0 on when ``last``)."""
    lo = np.searchsorted(times, t0, side="left")
    hi = times.size if last else np.searchsorted(times, t1, side="left")
    if hi > lo:
        out[lo:hi] = _piece_states(state, rate, accel, t0, times[lo:hi])


def _advance(state, rate, accel, t0, t1):
    """Move ``state`` from ``t0`` to ``t1`` [s] along the piece."""
    end = _piece_states(state, rate, accel, t0, np.array([t1]))[0]
    tau = t1 - t0
    state.x, state.y, state.z = end[0], end[1], end[2]
    if rate == 0.0 and accel == 0.0:
        return
    course = state.course + rate * tau
    if accel == 0.0:
        state.vx, state.vy, state.course = end[3], end[4], course
        state.horizontal_anchor = (t1, state.x, state.y)
    else:
        state.set_polar(max(state.speed + accel * tau, 0.0), course, t1)


def _piece_states(state, rate, accel, t0, t) -> np.ndarray:
    """(n, 6) states at times ``t`` (n,) [s] of a piece from ``t0`` with constant course rate,
    acceleration and vertical speed."""
    out = np.empty((t.size, 6))
    anchor_t, anchor_z = state.vertical_anchor
    out[:, 2] = anchor_z + state.vz * (t - anchor_t)
    out[:, 5] = state.vz
    if rate == 0.0 and accel == 0.0:
        anchor_t, anchor_x, anchor_y = state.horizontal_anchor
        out[:, 0] = anchor_x + state.vx * (t - anchor_t)
        out[:, 1] = anchor_y + state.vy * (t - anchor_t)
        out[:, 3] = state.vx
        out[:, 4] = state.vy
        return out
    tau = t - t0
    x = rate * tau
    turn = np.exp(1j * x)
    if accel == 0.0:
        velocity0 = complex(state.vx, state.vy)
        displacement = velocity0 * tau * _e1(x)
        velocity = velocity0 * turn
    else:
        heading = complex(math.cos(state.course), math.sin(state.course))
        displacement = heading * tau * (state.speed * _e1(x) + accel * tau * _e2(x))
        velocity = heading * (state.speed + accel * tau) * turn
    out[:, 0] = state.x + displacement.real
    out[:, 1] = state.y + displacement.imag
    out[:, 3] = velocity.real
    out[:, 4] = velocity.imag
    return out


_SERIES_LIMIT = 0.1
# E2(x) = sum_k (ix)^k / (k! (k + 2)); 12 terms are exact to rounding for |x| < 0.1
_E2_SERIES = np.array([1j**k / (math.factorial(k) * (k + 2)) for k in range(12)])[::-1]


def _e1(x) -> np.ndarray:
    """E1(x) = (e^{ix} - 1) / (ix) = e^{ix/2} sin(x/2) / (x/2), accurate for every x."""
    x = np.asarray(x, dtype=float)
    return np.exp(0.5j * x) * np.sinc(x / (2.0 * math.pi))


def _e2(x) -> np.ndarray:
    """E2(x) = int_0^1 u e^{ixu} du = e^{ix}/(ix) + (e^{ix} - 1)/x^2, accurate for every x
    (a power series below |x| = 0.1, where the closed form cancels)."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < _SERIES_LIMIT
    safe = np.where(small, 1.0, x)
    closed = np.exp(1j * safe) / (1j * safe) + (np.exp(1j * safe) - 1.0) / safe**2
    if not small.any():
        return closed
    return np.where(small, np.polyval(_E2_SERIES, x), closed)


# ----------------------------------------------------------------------------- waypoints

def _fly_waypoint_segment(segment: WaypointsMotion, state: _State, t0: float, t_limit: float,
                          times, out) -> float:
    """Fly ``segment`` from ``t0`` until its last waypoint or ``t_limit``; write the outputs.

    Returns the time the segment ended (``state`` is updated to it).
    """
    speed = state.speed if segment.speed_mps is None else segment.speed_mps
    waypoints = np.array(segment.waypoints, dtype=float).reshape(-1, 3)
    lo = np.searchsorted(times, t0, side="left")
    if t_limit >= times[-1]:
        hi = times.size
    else:
        hi = np.searchsorted(times, t_limit, side="left")
    sample_times = np.ascontiguousarray(times[lo:hi])
    result = np.empty((sample_times.size, 6))
    final = np.array([state.x, state.y, state.z, state.course, speed, state.vz])
    t_end, written = _waypoint_kernel(final, waypoints, math.radians(segment.max_turn_rate_deg_s),
                                      segment.heading_time_constant_s,
                                      segment.max_vertical_speed_mps, segment.acceptance_radius_m,
                                      GUIDANCE_STEP_S, t0, t_limit, sample_times, result)
    out[lo:lo + written] = result[:written]
    state.x, state.y, state.z = final[0], final[1], final[2]
    state.set_polar(final[4], final[3], float(t_end))
    state.vz = final[5]
    state.vertical_anchor = (float(t_end), state.z)
    return float(t_end)


@kernel
def _wrap(angle):
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@kernel
def _arc_step(state, rate, tau, into):
    """State (x, y, z, course, speed, vz) after ``tau`` s of constant rate and vertical speed."""
    x = rate * tau
    speed = state[4]
    c0 = math.cos(state[3])
    s0 = math.sin(state[3])
    if abs(x) < 1e-6:
        e1_re = 1.0 - x * x / 6.0
        e1_im = x / 2.0 - x * x * x / 24.0
    else:
        e1_re = math.sin(x) / x
        e1_im = (1.0 - math.cos(x)) / x
    into[0] = state[0] + speed * tau * (c0 * e1_re - s0 * e1_im)
    into[1] = state[1] + speed * tau * (s0 * e1_re + c0 * e1_im)
    into[2] = state[2] + state[5] * tau
    into[3] = state[3] + x
    into[4] = speed
    into[5] = state[5]


@kernel
def _guidance(state, waypoints, active, leg_from, max_rate, tau_heading, max_vz):
    """Commanded course rate [rad/s] and vertical speed [m/s] towards waypoint ``active``."""
    dx = waypoints[active, 0] - state[0]
    dy = waypoints[active, 1] - state[1]
    bearing = math.atan2(dy, dx)
    rate = _wrap(bearing - state[3]) / tau_heading
    rate = min(max(rate, -max_rate), max_rate)
    distance = math.hypot(dx, dy)
    dz = waypoints[active, 2] - state[2]
    if distance > 1e-9:
        vz = dz * state[4] / distance
    else:
        vz = math.copysign(max_vz, dz) if dz != 0.0 else 0.0
    vz = min(max(vz, -max_vz), max_vz)
    return rate, vz


@kernel
def _passed(state, waypoints, active, leg_from, acceptance):
    dx = state[0] - waypoints[active, 0]
    dy = state[1] - waypoints[active, 1]
    if math.hypot(dx, dy) <= acceptance:
        return True
    lx = waypoints[active, 0] - leg_from[0]
    ly = waypoints[active, 1] - leg_from[1]
    return dx * lx + dy * ly >= 0.0 and (lx != 0.0 or ly != 0.0)


@kernel
def _waypoint_kernel(state, waypoints, max_rate, tau_heading, max_vz, acceptance, step, t0,
                     t_limit, sample_times, out):
    """Fly the waypoint guidance law; ``state`` (x, y, z, course, speed, vz) is updated in place.

    Writes the state at each of ``sample_times`` reached before the last waypoint
    is passed (or ``t_limit``) into ``out`` (n, 6) as position and ENU velocity.
    Returns (end time, number of samples written).
    """
    n_wp = waypoints.shape[0]
    leg_from = np.empty(3)
    leg_from[:] = state[:3]
    active = 0
    t = t0
    k = 0
    trial = np.empty(6)
    done = False
    while not done and t < t_limit:
        while active < n_wp and _passed(state, waypoints, active, leg_from, acceptance):
            leg_from[:] = waypoints[active]
            active += 1
        if active >= n_wp:
            break
        rate, vz = _guidance(state, waypoints, active, leg_from, max_rate, tau_heading, max_vz)
        state[5] = vz
        t_step = min(t + step, t_limit)
        while k < sample_times.shape[0] and sample_times[k] < t_step:
            _arc_step(state, rate, sample_times[k] - t, trial)
            out[k, 0] = trial[0]
            out[k, 1] = trial[1]
            out[k, 2] = trial[2]
            out[k, 3] = trial[4] * math.cos(trial[3])
            out[k, 4] = trial[4] * math.sin(trial[3])
            out[k, 5] = trial[5]
            k += 1
        _arc_step(state, rate, t_step - t, trial)
        state[:] = trial
        t = t_step
    if active >= n_wp:
        state[5] = 0.0  # level off after the last waypoint
    return t, k
