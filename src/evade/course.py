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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._jit import kernel


class Course(NamedTuple):
    """The original course, compiled-side (build it with :func:`make_course`)."""

    route: np.ndarray  # (W, 3) waypoints [m]
    cruise_speed: float  # m/s
    leg_states: np.ndarray  # (W-1, n) trim state of each leg (position part unused)
    leg_inputs: np.ndarray  # (W-1, m) trim input of each leg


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
    return Course(route=route, cruise_speed=float(cruise_speed),
                  leg_states=np.ascontiguousarray(states, dtype=np.float64),
                  leg_inputs=np.ascontiguousarray(inputs, dtype=np.float64))


def reference_along(course: Course, model, position, dt: float, horizon: int):
    """Python access to :func:`course_reference`: ``(x_ref (N+1, n), u_ref (N, m))``."""
    x_ref = np.zeros((horizon + 1, model.n_states))
    u_ref = np.zeros((horizon, model.n_inputs))
    heading = -1 if model.heading_index is None else int(model.heading_index)
    course_reference(course, np.ascontiguousarray(position, dtype=np.float64), float(dt),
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
        along the route at cruise speed
    """
    route = course.route
    segment, fraction, _ = _segment_projection(route, position)
    n_segments = route.shape[0] - 1
    step = course.cruise_speed * dt
    length = _leg_length(route, segment)
    for k in range(x_ref.shape[0]):
        x_ref[k, :] = course.leg_states[segment]
        if k < u_ref.shape[0]:
            u_ref[k, :] = course.leg_inputs[segment]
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
