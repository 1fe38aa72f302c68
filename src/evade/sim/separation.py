"""Separation in continuous time: the closest approach within every control period.

The loop records positions once per period (40 ms by default). A fast intruder
covers many metres between two samples (600 m/s: 24 m), so minima taken at the
samples alone overstate the separation and can miss a collision outright.
Every safety figure of ``evade`` is therefore computed on the continuous
relative motion between samples, taken as linear within each period (the
period is short against the vehicles' dynamics)::

    r(tau) = r_k + tau (r_{k+1} - r_k),   tau in [0, 1],   t = t_k + tau (t_{k+1} - t_k)

with ``r = intruder - host`` [m] (ENU, z up). Per period the 3-D minimum is the
closest point of that segment to the origin; the horizontal minimum the same in
the x-y plane; the vertical minimum is 0 when ``r_z`` changes sign, else the
smaller end. A cylinder (horizontal radius ``R``, half-height ``H``, the NMAC /
well-clear volumes) is entered when, at the same instant, ``|r_xy(tau)| < R``
and ``|r_z(tau)| < H``: the first is a quadratic inequality in ``tau`` (one
interval, since ``|r_xy|^2`` is convex), the second a linear one, so the time
inside within a period is the length of the intersection of two intervals.

Functions here are vectorised numpy (metrics, after a run) plus one compiled
kernel, :func:`segment_min_distance`, that the closed loop uses to stop at a
collision that happens between two samples.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel


def segment_closest_approach(r0, r1):
    """Closest approach to the origin of the segments ``r0 -> r1`` (..., D).

    Returns ``(distance (...,), tau (...,))``: the minimum norm over the segment
    [m] and where it is reached (0 = at ``r0``, 1 = at ``r1``).
    """
    r0 = np.asarray(r0, dtype=float)
    d = np.asarray(r1, dtype=float) - r0
    dd = np.einsum("...i,...i->...", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(dd > 0.0, -np.einsum("...i,...i->...", r0, d) / dd, 0.0)
    tau = np.clip(tau, 0.0, 1.0)
    closest = r0 + tau[..., None] * d
    return np.sqrt(np.einsum("...i,...i->...", closest, closest)), tau


def _vertical_minimum(z0, z1):
    """Minimum of ``|z|`` on the segments ``z0 -> z1`` and where it is reached."""
    crosses = (z0 <= 0.0) & (z1 >= 0.0) | (z0 >= 0.0) & (z1 <= 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau_cross = np.where(z0 != z1, z0 / (z0 - z1), 0.0)
    at_end = np.abs(z1) < np.abs(z0)
    value = np.where(crosses, 0.0, np.minimum(np.abs(z0), np.abs(z1)))
    tau = np.where(crosses, np.clip(tau_cross, 0.0, 1.0), np.where(at_end, 1.0, 0.0))
    return value, tau


def _interval_quadratic_below(r0, r1, radius):
    """``tau`` interval in [0, 1] where ``|r0 + tau (r1 - r0)| < radius`` (2-D rows).

    Returns ``(lo, hi)``; empty where ``lo >= hi``.
    """
    d = r1 - r0
    a = np.einsum("...i,...i->...", d, d)
    b = 2.0 * np.einsum("...i,...i->...", r0, d)
    c = np.einsum("...i,...i->...", r0, r0) - radius * radius
    lo = np.ones_like(a)
    hi = np.zeros_like(a)
    still = a <= 1e-300
    # no relative motion: inside for the whole period or not at all
    lo = np.where(still & (c < 0.0), 0.0, lo)
    hi = np.where(still & (c < 0.0), 1.0, hi)
    disc = b * b - 4.0 * a * c
    moving = ~still & (disc > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.where(moving, disc, 0.0))
        t1 = (-b - root) / (2.0 * np.where(moving, a, 1.0))
        t2 = (-b + root) / (2.0 * np.where(moving, a, 1.0))
    lo = np.where(moving, np.maximum(t1, 0.0), lo)
    hi = np.where(moving, np.minimum(t2, 1.0), hi)
    return lo, hi


def _interval_linear_below(z0, z1, half_height):
    """``tau`` interval in [0, 1] where ``|z0 + tau (z1 - z0)| < half_height``."""
    dz = z1 - z0
    flat = dz == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (-half_height - z0) / np.where(flat, 1.0, dz)
        tb = (half_height - z0) / np.where(flat, 1.0, dz)
    lo = np.maximum(np.minimum(ta, tb), 0.0)
    hi = np.minimum(np.maximum(ta, tb), 1.0)
    inside_flat = np.abs(z0) < half_height
    lo = np.where(flat, np.where(inside_flat, 0.0, 1.0), lo)
    hi = np.where(flat, np.where(inside_flat, 1.0, 0.0), hi)
    return lo, hi


def cylinder_intervals(relative, radius: float, half_height: float):
    """Per period, the part of it spent inside the cylinder (``radius``, ``half_height``) [m].

    ``relative`` (S+1, B, 3): intruder minus host at the samples. Returns
    ``(lo, hi)`` (S, B): the fraction of each period where the intruder enters
    and leaves the cylinder; the period is free of it where ``lo >= hi``.
    """
    r0 = relative[:-1]
    r1 = relative[1:]
    lo_h, hi_h = _interval_quadratic_below(r0[..., :2], r1[..., :2], radius)
    lo_v, hi_v = _interval_linear_below(r0[..., 2], r1[..., 2], half_height)
    return np.maximum(lo_h, lo_v), np.minimum(hi_h, hi_v)


def _margin_on_segment(r0, d, tau, radius, half_height):
    """``max(|r_xy(tau)| / R, |r_z(tau)| / H)`` on the segments ``r0 + tau d`` (..., 3)."""
    point = r0 + tau[..., None] * d
    return np.maximum(np.hypot(point[..., 0], point[..., 1]) / radius,
                      np.abs(point[..., 2]) / half_height)


def cylinder_margin_minimum(relative, radius: float, half_height: float):
    """Least cylinder margin ``m = max(rho / R, |dz| / H)`` within every period.

    ``relative`` (S+1, B, 3): intruder minus host at the samples [m]. ``m < 1`` is inside
    the cylinder (radius ``R``, half-height ``H``; :meth:`ProtectedVolume.margin_of`).
    On a period the motion is linear, so ``m`` is the maximum of two convex functions
    of ``tau``; its minimum lies at an end, at the minimum of either part, or where the
    two parts are equal (a quadratic in ``tau``). Returns ``(margin, tau)`` (S, B).
    """
    relative = np.asarray(relative, dtype=float)
    r0 = relative[:-1]
    d = relative[1:] - r0
    candidates = [np.zeros(r0.shape[:-1]), np.ones(r0.shape[:-1])]
    hh = d[..., 0] ** 2 + d[..., 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        # the horizontal part's minimum, the vertical part's zero
        candidates.append(np.where(hh > 0.0, -(r0[..., 0] * d[..., 0] + r0[..., 1] * d[..., 1])
                                   / hh, 0.0))
        candidates.append(np.where(d[..., 2] != 0.0, -r0[..., 2] / d[..., 2], 0.0))
        # H^2 |h0 + tau dh|^2 = R^2 (z0 + tau dz)^2:  a tau^2 + b tau + c = 0
        h2, r2 = half_height * half_height, radius * radius
        a = h2 * hh - r2 * d[..., 2] ** 2
        b = 2.0 * (h2 * (r0[..., 0] * d[..., 0] + r0[..., 1] * d[..., 1])
                   - r2 * r0[..., 2] * d[..., 2])
        c = h2 * (r0[..., 0] ** 2 + r0[..., 1] ** 2) - r2 * r0[..., 2] ** 2
        disc = b * b - 4.0 * a * c
        root = np.sqrt(np.where(disc >= 0.0, disc, 0.0))
        quadratic = (a != 0.0) & (disc >= 0.0)
        safe_a = np.where(a != 0.0, a, 1.0)
        candidates.append(np.where(quadratic, (-b - root) / (2.0 * safe_a),
                                   np.where((a == 0.0) & (b != 0.0), -c / np.where(
                                       b != 0.0, b, 1.0), 0.0)))
        candidates.append(np.where(quadratic, (-b + root) / (2.0 * safe_a), 0.0))
    taus = np.clip(np.stack(candidates), 0.0, 1.0)
    values = np.stack([_margin_on_segment(r0, d, tau, radius, half_height) for tau in taus])
    best = np.argmin(values, axis=0)
    return (np.take_along_axis(values, best[None], axis=0)[0],
            np.take_along_axis(taus, best[None], axis=0)[0])


def volume_margin(time, host_position, intruder_position, radius: float,
                  half_height: float) -> dict:
    """The least cylinder margin of a run, in continuous time, and when and with whom.

    ``time`` (S+1,) [s], ``host_position`` (S+1, 3) and ``intruder_position`` (S+1, B, 3)
    [m]. Returns ``min_margin`` (< 1: the cylinder was entered; inf without intruders),
    ``time_s`` (NaN without intruders) and ``bogey`` (-1 without intruders).
    """
    time = np.asarray(time, dtype=float)
    intruders = np.asarray(intruder_position, dtype=float)
    if intruders.ndim != 3 or intruders.shape[1] == 0 or len(time) == 0:
        return {"min_margin": math.inf, "time_s": math.nan, "bogey": -1}
    relative = intruders - np.asarray(host_position, dtype=float)[:, None, :]
    if len(time) == 1:
        relative = np.concatenate([relative, relative])
        time = np.concatenate([time, time])
    margin, tau = cylinder_margin_minimum(relative, radius, half_height)
    k, b = np.unravel_index(np.argmin(margin), margin.shape)
    return {"min_margin": float(margin[k, b]),
            "time_s": float(time[k] + tau[k, b] * (time[k + 1] - time[k])), "bogey": int(b)}


def continuous_separation(time, host_position, intruder_position) -> dict:
    """Minimum 3-D, horizontal and vertical separation over a run, in continuous time.

    Parameters
    ----------
    time : (S+1,) sample times [s]
    host_position : (S+1, 3) host positions [m]
    intruder_position : (S+1, B, 3) intruder positions [m]

    Returns
    -------
    dict with ``min_separation_m`` and its ``time_of_min_separation_s``,
    ``horizontal_separation_at_min_m``, ``vertical_separation_at_min_m`` and
    ``closest_bogey``; ``min_horizontal_separation_m``, ``time_of_min_horizontal_s``,
    ``vertical_at_min_horizontal_m``; ``min_vertical_separation_m``,
    ``time_of_min_vertical_s``, ``horizontal_at_min_vertical_m``. With no
    intruder the minima are inf, the times NaN and ``closest_bogey`` -1.
    A run of a single sample is evaluated at that sample.
    """
    time = np.asarray(time, dtype=float)
    host = np.asarray(host_position, dtype=float)
    intruders = np.asarray(intruder_position, dtype=float)
    if intruders.ndim != 3 or intruders.shape[1] == 0 or len(time) == 0:
        return {
            "min_separation_m": math.inf, "time_of_min_separation_s": math.nan,
            "horizontal_separation_at_min_m": math.inf,
            "vertical_separation_at_min_m": math.inf, "closest_bogey": -1,
            "min_horizontal_separation_m": math.inf, "time_of_min_horizontal_s": math.nan,
            "vertical_at_min_horizontal_m": math.inf,
            "min_vertical_separation_m": math.inf, "time_of_min_vertical_s": math.nan,
            "horizontal_at_min_vertical_m": math.inf,
        }
    relative = intruders - host[:, None, :]
    if len(time) == 1:  # a single sample: nothing between samples to look at
        relative = np.concatenate([relative, relative])
        time = np.concatenate([time, time])
    r0, r1 = relative[:-1], relative[1:]
    span = np.diff(time)[:, None]

    def at(tau_field, k, b):
        tau = tau_field[k, b]
        point = r0[k, b] + tau * (r1[k, b] - r0[k, b])
        return float(time[k] + tau * span[k, 0]), point

    distance, tau3 = segment_closest_approach(r0, r1)
    k, b = np.unravel_index(np.argmin(distance), distance.shape)
    t3, p3 = at(tau3, k, b)
    horizontal, tau_h = segment_closest_approach(r0[..., :2], r1[..., :2])
    kh, bh = np.unravel_index(np.argmin(horizontal), horizontal.shape)
    th, ph = at(tau_h, kh, bh)
    vertical, tau_v = _vertical_minimum(r0[..., 2], r1[..., 2])
    kv, bv = np.unravel_index(np.argmin(vertical), vertical.shape)
    tv, pv = at(tau_v, kv, bv)
    return {
        "min_separation_m": float(distance[k, b]),
        "time_of_min_separation_s": t3,
        "horizontal_separation_at_min_m": float(np.hypot(p3[0], p3[1])),
        "vertical_separation_at_min_m": float(abs(p3[2])),
        "closest_bogey": int(b),
        "min_horizontal_separation_m": float(horizontal[kh, bh]),
        "time_of_min_horizontal_s": th,
        "vertical_at_min_horizontal_m": float(abs(ph[2])),
        "min_vertical_separation_m": float(vertical[kv, bv]),
        "time_of_min_vertical_s": tv,
        "horizontal_at_min_vertical_m": float(np.hypot(pv[0], pv[1])),
    }


def cylinder_entry(time, host_position, intruder_position, radius: float,
                   half_height: float) -> tuple[bool, float, float]:
    """Whether any intruder enters the cylinder, when first [s], and for how long [s].

    Continuous time (module doc). The duration is the time during which at
    least one intruder is inside (the union of the intruders' stays).
    """
    time = np.asarray(time, dtype=float)
    intruders = np.asarray(intruder_position, dtype=float)
    if intruders.ndim != 3 or intruders.shape[1] == 0 or len(time) == 0:
        return False, math.nan, 0.0
    relative = intruders - np.asarray(host_position, dtype=float)[:, None, :]
    if len(time) == 1:
        inside = (np.hypot(relative[0, :, 0], relative[0, :, 1]) < radius) & (
            np.abs(relative[0, :, 2]) < half_height)
        return bool(inside.any()), (float(time[0]) if inside.any() else math.nan), 0.0
    lo, hi = cylinder_intervals(relative, radius, half_height)
    inside = hi > lo
    if not inside.any():
        return False, math.nan, 0.0
    span = np.diff(time)
    entry = np.where(inside, lo, np.inf).min(axis=1)  # (S,)
    first = int(np.flatnonzero(np.isfinite(entry))[0])
    # union of the intervals of every intruder within each period: sort by entry, sweep
    lo = np.where(inside, lo, np.inf)
    hi = np.where(inside, hi, -np.inf)
    order = np.argsort(lo, axis=1)
    lo = np.take_along_axis(lo, order, axis=1)
    hi = np.take_along_axis(hi, order, axis=1)
    covered = np.maximum.accumulate(hi, axis=1)
    previous = np.concatenate([np.full((hi.shape[0], 1), -np.inf), covered[:, :-1]], axis=1)
    length = np.clip(hi - np.maximum(lo, previous), 0.0, None).sum(axis=1)
    return True, float(time[first] + entry[first] * span[first]), float(np.sum(length * span))


@kernel
def segment_min_distance(r0x, r0y, r0z, r1x, r1y, r1z):
    """Minimum distance [m] to the origin on the segment ``r0 -> r1`` (compiled, scalar)."""
    dx = r1x - r0x
    dy = r1y - r0y
    dz = r1z - r0z
    dd = dx * dx + dy * dy + dz * dz
    tau = 0.0
    if dd > 0.0:
        tau = -(r0x * dx + r0y * dy + r0z * dz) / dd
        tau = min(max(tau, 0.0), 1.0)
    cx = r0x + tau * dx
    cy = r0y + tau * dy
    cz = r0z + tau * dz
    return np.sqrt(cx * cx + cy * cy + cz * cz)
