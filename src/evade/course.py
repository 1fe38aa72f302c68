"""The original course: a straight leg or a waypoint route flown at cruise speed.

The MPC's reference (the ``x_ref`` of eq. 5) is the course *ahead of the
vehicle*: from the point of the route nearest to the vehicle, marching along
it at cruise speed. After an evasion the vehicle therefore rejoins the path and
carries on at cruise speed, without racing to catch up with a clock.
Past the last waypoint the final leg is extended.
"""

from __future__ import annotations

import numpy as np

from ._jit import kernel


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
def course_reference(route, cruise_speed, position, dt, position_index, velocity_index,
                     heading_index, x_ref, u_ref):
    """Fill the reference ``x_ref`` (N+1, n) and ``u_ref`` (N, m) along the route.

    Parameters
    ----------
    route : (W, 3) waypoints [m], W >= 2
    cruise_speed : float [m/s]
    position : (3,) current vehicle position [m]
    dt : float, MPC sample time [s]
    position_index, velocity_index : 3-tuples of state indices
    heading_index : int, heading state (-1: none); the reference heading is the course
    x_ref, u_ref : outputs; states other than position, velocity and heading are 0,
        and ``u_ref`` is 0 (the paper's 1/2 u^T R u)
    """
    segment, fraction, _ = _segment_projection(route, position)
    n_segments = route.shape[0] - 1
    x_ref[:, :] = 0.0
    u_ref[:, :] = 0.0
    step = cruise_speed * dt
    for k in range(x_ref.shape[0]):
        dx = route[segment + 1, 0] - route[segment, 0]
        dy = route[segment + 1, 1] - route[segment, 1]
        dz = route[segment + 1, 2] - route[segment, 2]
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        ux = dx / length if length > 0 else 0.0
        uy = dy / length if length > 0 else 0.0
        uz = dz / length if length > 0 else 0.0
        for a in range(3):
            x_ref[k, position_index[a]] = route[segment, a] + fraction * (
                route[segment + 1, a] - route[segment, a])
        x_ref[k, velocity_index[0]] = cruise_speed * ux
        x_ref[k, velocity_index[1]] = cruise_speed * uy
        x_ref[k, velocity_index[2]] = cruise_speed * uz
        if heading_index >= 0:
            x_ref[k, heading_index] = np.arctan2(uy, ux)
        # advance one step along the route, moving to later segments as needed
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
                dx = route[segment + 1, 0] - route[segment, 0]
                dy = route[segment + 1, 1] - route[segment, 1]
                dz = route[segment + 1, 2] - route[segment, 2]
                length = np.sqrt(dx * dx + dy * dy + dz * dz)
    # the heading reference must be continuous for the wrapped error; keep it unwrapped
    if heading_index >= 0:
        for k in range(1, x_ref.shape[0]):
            d = x_ref[k, heading_index] - x_ref[k - 1, heading_index]
            while d > np.pi:
                d -= 2.0 * np.pi
            while d < -np.pi:
                d += 2.0 * np.pi
            x_ref[k, heading_index] = x_ref[k - 1, heading_index] + d


def straight_route(start, course_heading: float, length: float) -> np.ndarray:
    """A one-leg route (2, 3) from ``start`` [m] along ``course_heading`` [rad], ``length`` [m]."""
    start = np.asarray(start, dtype=float)
    direction = np.array([np.cos(course_heading), np.sin(course_heading), 0.0])
    return np.stack([start, start + length * direction])
