"""The original course: a straight leg or a waypoint route flown at cruise speed.

The MPC's reference (the ``x_ref`` of eq. 5) is the course *ahead of the
vehicle*: from the point of the route nearest to the vehicle, marching along
it at cruise speed. After an evasion the vehicle therefore rejoins the path and
carries on at cruise speed, without racing to catch up with a clock.
Past the last waypoint the final leg is extended.

Along each leg the reference is the model's trim flight at cruise speed
(``model.trim``): positions march along the leg, the other states and the
reference input ``u_ref`` are those of the trim. For a model whose trim input
is zero this is exactly the paper's ``1/2 u^T R u``; for the R-50 planning
model the trim input holds the cruise speed against drag.

**Time-parameterised courses** (:func:`make_timed_course`,
:func:`track_course`). A recorded track (the ownship of a replayed ``.daa``
file) is flown at its recorded speed: the reference at run time ``t`` is the
track's position *at* ``t``, with its velocity, not the point nearest the
vehicle marching at cruise speed. The course then holds a table of reference
states and inputs at ``t_j = j * step`` (the trim of the track's velocity at
each sample, built once in Python) and :func:`course_reference` fills the
horizon ``t, t + dt, ..., t + N dt`` from it (linear interpolation between table
samples; an exact lookup when ``dt`` and the control period equal ``step``, as
the loop builds it). Past the end of the table the last sample's velocity is
held (the track's final leg extended). After an evasion the vehicle therefore
catches up with the recorded aircraft rather than merely rejoining its path.
Its ``route`` (for the deviation metric and the end-of-route check) is the
table's polyline sampled at most every :data:`TIMED_ROUTE_SPACING_S` seconds; it
ends a horizon past the run, so a run on a timed course ends at its time limit,
not on reaching the route's end.

The loop's :func:`course_reference` is given no time: a timed course counts its
calls in ``clock`` (the loop calls it once per control period, ``period`` s) and
:func:`course_reference_at` is the same reference at an explicit time, which
leaves the clock alone. Waypoint and straight courses ignore both and compute
exactly what they always did.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._jit import kernel

TIMED_ROUTE_SPACING_S = 1.0
"""Largest time between two points of a timed course's route polyline [s] (module doc)."""


class Course(NamedTuple):
    """The original course, compiled-side (build it with :func:`make_course`, or
    :func:`make_timed_course` / :func:`track_course` for a time-parameterised one)."""

    route: np.ndarray  # (W, 3) waypoints [m] (timed: the track polyline)
    cruise_speed: float  # m/s (timed: the mean horizontal speed, informative)
    leg_states: np.ndarray  # (W-1, n) trim state of each leg (position part unused)
    leg_inputs: np.ndarray  # (W-1, m) trim input of each leg
    timed_states: np.ndarray  # (T, n) reference states at t_j = j * timed_step; (0, n): none
    timed_inputs: np.ndarray  # (T, m) reference inputs at t_j
    timed_step: float  # s, table period; 0.0: a route course (not time-parameterised)
    period: float  # s, the control period one course_reference call stands for (timed)
    clock: np.ndarray  # (1,) int64, course_reference calls so far (timed)

    @property
    def timed(self) -> bool:
        """Whether the course is time-parameterised."""
        return self.timed_step > 0.0


def make_course(model, route, cruise_speed: float) -> Course:
    """The :class:`Course` of ``route`` (W, 3) [m] flown at ``cruise_speed`` [m/s] by ``model``."""
    route = np.ascontiguousarray(route, dtype=np.float64)
    if route.ndim != 2 or route.shape[1] != 3 or route.shape[0] < 2:
        raise ValueError("route must have shape (W, 3) with W >= 2")
    states, inputs = [], []
    for a, b in zip(route[:-1], route[1:], strict=True):
        leg = b - a
        length = float(np.linalg.norm(leg))
        direction = leg / length if length > 0 else np.array([1.0, 0.0, 0.0])
        x, u = model.trim(a, cruise_speed * direction)
        states.append(x)
        inputs.append(u)
    states = np.ascontiguousarray(states, dtype=np.float64)
    inputs = np.ascontiguousarray(inputs, dtype=np.float64)
    return Course(route=route, cruise_speed=float(cruise_speed), leg_states=states,
                  leg_inputs=inputs, timed_states=np.zeros((0, states.shape[1])),
                  timed_inputs=np.zeros((0, inputs.shape[1])), timed_step=0.0, period=0.0,
                  clock=np.zeros(1, dtype=np.int64))


def make_timed_course(model, positions, velocities, step: float, *, period: float | None = None,
                      route=None, field: str = "track") -> Course:
    """A time-parameterised :class:`Course`: reference samples at ``t_j = j * step``.

    Parameters
    ----------
    model : VehicleModel, the planning model (its ``trim`` gives each sample's
        state and input)
    positions : array_like (T, 3), reference positions [m] at ``t_j`` (T >= 2)
    velocities : array_like (T, 3), reference velocities [m/s] at ``t_j``
    step : float, table period [s] (> 0)
    period : float, optional, control period [s] a :func:`course_reference` call
        advances the course's clock by (default ``step``)
    route : array_like (W, 3), optional, the polyline of the deviation metric
        (default: ``positions`` every :data:`TIMED_ROUTE_SPACING_S` s)
    field : str, the name used in error messages

    Returns
    -------
    Course
        with ``timed_states`` (T, n) and ``timed_inputs`` (T, m); headings are
        unwrapped along the table (continuous).

    Raises
    ------
    ConfigError
        on bad shapes, non-finite samples, a non-positive step, or a sample the
        model has no steady flight for (e.g. a fixed-wing aircraft below its
        minimum speed), naming the time.
    """
    from .errors import ConfigError

    positions = np.asarray(positions, dtype=float)
    velocities = np.asarray(velocities, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3 or positions.shape[0] < 2 \
            or velocities.shape != positions.shape:
        raise ConfigError(field, f"positions and velocities must be (T, 3) with T >= 2, got "
                                 f"{positions.shape} and {velocities.shape}")
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))):
        raise ConfigError(field, "positions and velocities must be finite")
    step = float(step)
    period = step if period is None else float(period)
    if not (np.isfinite(step) and step > 0 and np.isfinite(period) and period > 0):
        raise ConfigError(field, f"step and period must be > 0 s, got {step!r}, {period!r}")
    states, inputs = [], []
    for j, (p, v) in enumerate(zip(positions, velocities, strict=True)):
        try:
            x, u = model.trim(p, v)
        except ConfigError as error:
            raise ConfigError(field, f"at t = {j * step:.2f} s: {error.reason}") from None
        states.append(x)
        inputs.append(u)
    states = np.ascontiguousarray(states, dtype=np.float64)
    inputs = np.ascontiguousarray(inputs, dtype=np.float64)
    heading = model.heading_index
    if heading is not None:
        states[:, int(heading)] = np.unwrap(states[:, int(heading)])
    if route is None:
        stride = max(1, int(round(TIMED_ROUTE_SPACING_S / step)))
        picks = list(range(0, positions.shape[0], stride))
        if picks[-1] != positions.shape[0] - 1:
            picks.append(positions.shape[0] - 1)
        route = positions[picks]
    route = np.ascontiguousarray(route, dtype=np.float64)
    if route.ndim != 2 or route.shape[1] != 3 or route.shape[0] < 2:
        raise ConfigError(field, "route must have shape (W, 3) with W >= 2")
    speed = float(np.mean(np.hypot(velocities[:, 0], velocities[:, 1])))
    return Course(route=route, cruise_speed=speed, leg_states=states[:1].copy(),
                  leg_inputs=inputs[:1].copy(), timed_states=states, timed_inputs=inputs,
                  timed_step=step, period=period, clock=np.zeros(1, dtype=np.int64))


def track_course(model, trajectory, *, dt: float, n_steps: int, horizon: int,
                 period: float | None = None, field: str = "track") -> Course:
    """The time-parameterised :class:`Course` of a recorded track.

    Parameters
    ----------
    model : VehicleModel, the planning model
    trajectory : evade.traffic.RecordedTrajectory, the track; run time ``t`` is
        record time ``t + trajectory.time_offset_s``
    dt : float, table period [s] (the MPC sample time)
    n_steps : int, control periods of the run; the record must cover run times
        ``[0, n_steps * period]``
    horizon : int, N; the table runs ``horizon`` samples beyond the run, past the
        record's end along its last velocity
    period : float, optional, control period [s] (default ``dt``)
    field : str, the name used in error messages

    Returns
    -------
    Course
    """
    from .errors import ConfigError

    period = float(dt if period is None else period)
    if int(n_steps) < 1 or int(horizon) < 1:
        raise ConfigError(field, "n_steps and horizon must be >= 1")
    run_end = int(n_steps) * period
    trajectory.check_covers(0.0, run_end, field)
    count = int(np.ceil((run_end + int(horizon) * float(dt)) / float(dt) - 1e-9)) + 1
    times = np.arange(count) * float(dt)
    last = trajectory.run_span[1]
    inside = times <= last
    states = np.empty((count, 6))
    states[inside] = trajectory.states(times[inside], field)
    if not np.all(inside):
        end = trajectory.states(np.array([last]), field)[0]
        beyond = times[~inside] - last
        states[~inside, :3] = end[:3] + beyond[:, None] * end[3:]
        states[~inside, 3:] = end[3:]
    return make_timed_course(model, states[:, :3], states[:, 3:], float(dt), period=period,
                             field=field)


def reference_along(course: Course, model, position, dt: float, horizon: int,
                    time: float | None = None):
    """Python access to :func:`course_reference`: ``(x_ref (N+1, n), u_ref (N, m))``.

    ``time`` [s]: for a timed course, the run time of the reference
    (:func:`course_reference_at`, the clock untouched); None: the course's
    clock (which then advances one period, as in the loop).
    """
    x_ref = np.zeros((horizon + 1, model.n_states))
    u_ref = np.zeros((horizon, model.n_inputs))
    heading = -1 if model.heading_index is None else int(model.heading_index)
    position = np.ascontiguousarray(position, dtype=np.float64)
    if time is None:
        course_reference(course, position, float(dt), tuple(model.position_index), heading,
                         x_ref, u_ref)
    else:
        course_reference_at(course, float(time), position, float(dt),
                            tuple(model.position_index), heading, x_ref, u_ref)
    return x_ref, u_ref


@kernel
def _segment_projection(route, position):
    """Index of the nearest segment, the fraction along it, and the distance [m]."""
    best_segment = 0
    best_fraction = 0.0
    best_distance = np.inf
    for s in range(route.shape[0] - 1):
        dx = route[s + 1, 0] - route[s, 0]
        dy = route[s + 1, 1] - route[s, 1]
        dz = route[s + 1, 2] - route[s, 2]
        length2 = dx * dx + dy * dy + dz * dz
        fraction = 0.0
        if length2 > 0.0:
            fraction = ((position[0] - route[s, 0]) * dx + (position[1] - route[s, 1]) * dy
                        + (position[2] - route[s, 2]) * dz) / length2
        last = s == route.shape[0] - 2
        fraction = max(0.0, fraction) if last else min(max(fraction, 0.0), 1.0)
        ex = route[s, 0] + fraction * dx - position[0]
        ey = route[s, 1] + fraction * dy - position[1]
        ez = route[s, 2] + fraction * dz - position[2]
        distance = np.sqrt(ex * ex + ey * ey + ez * ez)
        if distance < best_distance:
            best_distance = distance
            best_segment = s
            best_fraction = fraction
    return best_segment, best_fraction, best_distance


@kernel
def distance_to_course(route, position):
    """3-D distance [m] from ``position`` (3,) to the route polyline (W, 3)."""
    return _segment_projection(route, position)[2]


@kernel
def course_reference(course, position, dt, position_index, heading_index, x_ref, u_ref):
    """Fill the reference ``x_ref`` (N+1, n) and ``u_ref`` (N, m) along the course.

    Parameters
    ----------
    course : Course
    position : (3,) current vehicle position [m]
    dt : float, MPC sample time [s]
    position_index : 3-tuple of the position states
    heading_index : int, heading state (-1: none); kept continuous (unwrapped)
    x_ref, u_ref : outputs, the trim of the current leg with the position marched
        along the route at cruise speed; for a timed course the table at the
        clock's time (module doc), and the clock advances one period
    """
    if course.timed_step > 0.0:
        t = course.clock[0] * course.period
        course.clock[0] += 1
        _timed_reference(course, t, dt, heading_index, x_ref, u_ref)
        return
    route = course.route
    # the record's arrays once, outside the loop (a field read costs a reference-count
    # update per access)
    leg_states = course.leg_states
    leg_inputs = course.leg_inputs
    n = x_ref.shape[1]
    m = u_ref.shape[1]
    segment, fraction, _ = _segment_projection(route, position)
    n_segments = route.shape[0] - 1
    step = course.cruise_speed * dt
    length = _leg_length(route, segment)
    for k in range(x_ref.shape[0]):
        for i in range(n):
            x_ref[k, i] = leg_states[segment, i]
        if k < u_ref.shape[0]:
            for j in range(m):
                u_ref[k, j] = leg_inputs[segment, j]
        for a in range(3):
            x_ref[k, position_index[a]] = route[segment, a] + fraction * (
                route[segment + 1, a] - route[segment, a])
        # advance one step along the route, moving to later legs as needed
        remaining = step
        while remaining > 0.0:
            left = (1.0 - fraction) * length
            if segment == n_segments - 1 or remaining < left:
                fraction += remaining / length if length > 0 else 0.0
                remaining = 0.0
            else:
                remaining -= left
                segment += 1
                fraction = 0.0
                length = _leg_length(route, segment)
    if heading_index >= 0:
        for k in range(1, x_ref.shape[0]):
            d = x_ref[k, heading_index] - x_ref[k - 1, heading_index]
            while d > np.pi:
                d -= 2.0 * np.pi
            while d < -np.pi:
                d += 2.0 * np.pi
            x_ref[k, heading_index] = x_ref[k - 1, heading_index] + d


@kernel
def course_reference_at(course, t, position, dt, position_index, heading_index, x_ref, u_ref):
    """:func:`course_reference` at run time ``t`` [s] for a timed course (its clock is left
    alone); a route course ignores ``t`` (and advances nothing either)."""
    if course.timed_step > 0.0:
        _timed_reference(course, t, dt, heading_index, x_ref, u_ref)
    else:
        course_reference(course, position, dt, position_index, heading_index, x_ref, u_ref)


@kernel
def _timed_reference(course, t, dt, heading_index, x_ref, u_ref):
    """The timed table at ``t, t + dt, ...`` (linear between samples, held velocity past
    its end); headings shifted by a whole number of turns so the first lies in [-pi, pi]."""
    states = course.timed_states
    inputs = course.timed_inputs
    last = states.shape[0] - 1
    step = course.timed_step
    start = t / step
    ratio = dt / step
    n = x_ref.shape[1]
    for k in range(x_ref.shape[0]):
        s = start + k * ratio
        j = min(max(int(np.floor(s)), 0), last - 1)
        if s >= last:  # past the table: moved on along the last sample's rate of change
            beyond = s - last
            for a in range(n):
                x_ref[k, a] = states[last, a] + beyond * (states[last, a] - states[last - 1, a])
            if k < u_ref.shape[0]:
                u_ref[k, :] = inputs[last]
            continue
        fraction = s - j
        if fraction == 0.0:  # on a sample (the loop's case): an exact lookup
            x_ref[k, :] = states[j]
            if k < u_ref.shape[0]:
                u_ref[k, :] = inputs[j]
            continue
        for a in range(n):
            x_ref[k, a] = states[j, a] + fraction * (states[j + 1, a] - states[j, a])
        if k < u_ref.shape[0]:
            for a in range(u_ref.shape[1]):
                u_ref[k, a] = inputs[j, a] + fraction * (inputs[j + 1, a] - inputs[j, a])
    if heading_index >= 0:
        turns = np.floor((x_ref[0, heading_index] + np.pi) / (2.0 * np.pi))
        if turns != 0.0:
            for k in range(x_ref.shape[0]):
                x_ref[k, heading_index] -= turns * 2.0 * np.pi


@kernel
def _leg_length(route, segment):
    dx = route[segment + 1, 0] - route[segment, 0]
    dy = route[segment + 1, 1] - route[segment, 1]
    dz = route[segment + 1, 2] - route[segment, 2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def straight_route(start, course_heading: float, length: float) -> np.ndarray:
    """A one-leg route (2, 3) from ``start`` [m] along ``course_heading`` [rad], ``length`` [m]."""
    start = np.asarray(start, dtype=float)
    direction = np.array([np.cos(course_heading), np.sin(course_heading), 0.0])
    return np.stack([start, start + length * direction])


def load_track(spec, field: str = "host.track"):
    """The :class:`~evade.traffic.RecordedTrajectory` of a host's ``track`` specification.

    Parameters
    ----------
    spec : evade.sim.scenario.TrackSpec (``path``, ``aircraft``, ``time_offset_s``,
        ``interpolation``, ``origin``)
    field : str, the scenario field, for error messages

    Returns
    -------
    RecordedTrajectory
        of ``aircraft`` (default: a traffic file's ownship; a CSV or Parquet
        record has one aircraft).
    """
    from pathlib import Path

    from .traffic.daa import read_traffic_file
    from .traffic.recorded import RecordedTrajectory, load_record_samples
    from .traffic.tracks import GeodeticOrigin

    origin = GeodeticOrigin(*spec.origin) if spec.origin is not None else None
    path = Path(spec.path)
    options = dict(interpolation=spec.interpolation, time_offset_s=spec.time_offset_s,
                   field=field)
    if path.suffix.lower() in (".daa", ".xyz"):
        record = read_traffic_file(path, origin=origin)
        name = record.ownship if spec.aircraft is None else spec.aircraft
        track = record.track(name, field=f"{field}.aircraft")
        return RecordedTrajectory.from_track(track, source=f"{path} aircraft {name!r}",
                                             **options)
    time, position, velocity, source = load_record_samples(path, aircraft=spec.aircraft,
                                                           origin=origin, field=field)
    return RecordedTrajectory.from_samples(time, position, velocity, source=source, **options)
