"""The stage cost L of eq. (5), the proximity penalty of eq. (8) and the terminal cost F.

With ``e = x - x_ref`` (the heading component wrapped to [-pi, pi)) and
``d_l = p - eta_l(k)`` the offset of the vehicle position ``p`` from the
predicted position of bogey ``l`` at horizon step ``k``::

    L_k(x, u) = 1/2 e^T Q e + 1/2 (u - u_ref)^T R (u - u_ref) + S(x)
                + sum_l w_P P(d_l)                                     (5)
    P(d)      = 1 / (d^T G d + epsilon),   G = diag(g_x, g_y, g_z)     (8)
    S(x)      = 1/2 w_S [ max(0, |v_h| - v_max)^2 + max(0, v_z - c_max)^2
                        + max(0, -d_max - v_z)^2 + max(0, z_floor - z)^2 ]
    F(x_N)    = 1/2 e_N^T Q_F e_N + S(x_N) + sum_l w_P P(d_l) + O(x_N)

The environment adds two terms to every state (stage and terminal):

* terrain: the altitude floor is above the ground ``h(x, y)`` (a sum of
  Gaussian hills), ``max(0, z_floor + h(x, y) - z)^2`` inside S(x);
* stationary obstacles (buildings: boxes and vertical cylinders) treated as the
  paper treats stationary obstacles, eq. (8) with ``G = I`` on the distance
  ``d_o`` from the vehicle to the nearest point of each solid:
  ``O(x) = sum_o w_O / (d_o^2 + epsilon_O)``, in every mode.

**The penalty shaped to a protected volume** (the ``daa`` profile). With
``volume_extent = (R, H)`` > 0, eq. (8)'s quadratic form becomes the normalised
distance to a vertical cylinder of radius ``R`` and half-height ``H``, rounded
with the exponent ``p = volume_power`` (1: an ellipsoid, the paper's own ``G =
diag(1/R^2, 1/R^2, 1/H^2)``; larger ``p`` approaches the cylinder's flat lid)::

    a = (dx^2 + dy^2) / R_k^2,   b = dz^2 / H_k^2,   s = (a^p + b^p)^(1/p)
    P = 1 / (R^2 s + epsilon),   R_k = R + kappa sigma_h,   H_k = H + kappa sigma_z

so ``P`` equals the paper's ``G = I`` penalty horizontally and weighs vertical
separation by ``(R/H)^2``, and the volume grows with the 1-sigma uncertainty
``(sigma_h, sigma_z)`` of each prediction, the 4th and 5th columns of the
obstacle rows (``inflation`` = kappa; the DAIDALUS-style sensor-uncertainty
mitigation). Obstacle rows are ``[x, y, z]`` or ``[x, y, z, sigma_h, sigma_z]``.
The collision sphere ``lambda / (d^T G d + epsilon)`` (``sphere_weight`` = lambda, eq. (8)'s
own form) is added to ``P``: near the cylinder's axis its flat lid has no sideways
gradient, and a small UAS's 5 m collision sphere reaches above the sNMAC's 4.57 m lid.

``Q``, ``R`` and ``Q_F`` are diagonal. The proximity penalty has the paper's two
variants: always on (``sigma_min <= 0``), or on only while the 3-D distance is
below ``sigma_min`` (the paper's second scenario). The supervisor chooses the
parameter set (``CostParams``) of each mode.

The horizon loops are compiled once per penalty form: the kernels below take
``shaped`` (:func:`is_shaped`), and each loop passes it as a literal ``True`` or
``False`` to an inlined copy of itself, so that neither form's code is in the other's
loop (with both in one loop the paper's G form ran 1.8 times slower, though the
shaped branch was never taken).

All kernels take one :class:`CostParams` record; weights are per state or per
input in the model's own order, and ``position_index`` / ``velocity_index`` /
``heading_index`` tell the cost which states are the position [m], the velocity
[m/s] and the heading [rad] (``-1``: none).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._jit import inline_kernel, kernel


class CostParams(NamedTuple):
    """Weights and limits of eq. (5) and (8) for one mode (compiled-side record)."""

    state_weight: tuple  # (n,) floats, diag Q
    input_weight: tuple  # (m,) floats, diag R
    terminal_weight: tuple  # (n,) floats, diag Q_F
    position_index: tuple  # 3 ints
    velocity_index: tuple  # 3 ints
    heading_index: int  # -1 when the model has no heading state
    speed_limit: float  # m/s, admissible horizontal speed
    climb_limit: float  # m/s
    descent_limit: float  # m/s (positive)
    altitude_floor: float  # m above ground
    admissible_weight: float  # w_S
    proximity_gain: float  # w_P
    proximity_shape: tuple  # 3 floats, diag G [1/m^2 scaling of each axis]
    proximity_epsilon: float  # epsilon of eq. (8)
    proximity_radius: float  # sigma_min [m]; <= 0 means always on
    hills: np.ndarray  # (K, 4) terrain: x, y [m], peak height [m], width sigma [m]
    buildings: np.ndarray  # (M, 7) kind (0 box, 1 cylinder), cx, cy, base z, a, b, height [m]
    obstacle_gain: float  # w_O of the stationary obstacles
    obstacle_epsilon: float  # epsilon_O [m^2]
    volume_extent: tuple  # (R, H) [m] the penalty is shaped to; (0, 0): the paper's G form
    volume_power: float  # p of the rounded cylinder (1: ellipsoid)
    inflation: float  # kappa: sigmas of prediction uncertainty added to R and H
    sphere_weight: float  # lambda: weight of the collision-sphere term added to the shaped one


@inline_kernel
def _wrap(angle):
    # errors are near zero: two branches are cheaper than a floating modulo
    while angle >= np.pi:
        angle -= 2.0 * np.pi
    while angle < -np.pi:
        angle += 2.0 * np.pi
    return angle


@inline_kernel
def state_count(cost):
    """n, the number of states, as a compile-time constant.

    The weights are tuples, so their length is part of the record's numba type: every
    kernel is compiled for one (n, m) anyway, and the solvers' loops over the state and
    the input unroll when they run to these sizes instead of the arrays' run-time shapes
    (the same floating-point operations in the same order, so the same results to the
    bit). The cost's own loops below keep the run-time shapes: unrolled, they made the
    volume-shaped penalty's closed loop 3-7 % slower.
    """
    return len(cost.state_weight)


@inline_kernel
def input_count(cost):
    """m, the number of inputs, as a compile-time constant (:func:`state_count`)."""
    return len(cost.input_weight)


@inline_kernel
def weight_arrays(cost):
    """Diag Q, R and Q_F as local arrays, hoisted once per horizon pass (speed)."""
    q = np.empty(len(cost.state_weight))
    qf = np.empty(len(cost.terminal_weight))
    r = np.empty(len(cost.input_weight))
    for i in range(q.shape[0]):
        q[i] = cost.state_weight[i]
        qf[i] = cost.terminal_weight[i]
    for j in range(r.shape[0]):
        r[j] = cost.input_weight[j]
    return q, r, qf


@inline_kernel
def is_shaped(cost):
    """True when the penalty is shaped to a protected volume (``volume_extent`` > 0)."""
    return cost.volume_extent[0] > 0.0


@inline_kernel
def proximity_penalty(cost, dx, dy, dz):
    """Eq. (8) for the offset ``(dx, dy, dz)`` [m] of the vehicle from a bogey."""
    radius = cost.proximity_radius
    if radius > 0.0 and dx * dx + dy * dy + dz * dz >= radius * radius:
        return 0.0
    g0, g1, g2 = cost.proximity_shape
    return 1.0 / (g0 * dx * dx + g1 * dy * dy + g2 * dz * dz + cost.proximity_epsilon)


# The penalty kernels below take the spreads as numbers, not the obstacle array: the
# array passed into these inlined, branching kernels inside the horizon loop kept
# reference-count updates in the loop, which made a rollout three times slower.


@inline_kernel
def _shaped(cost, sigma_h, sigma_z, dx, dy, dz):
    """The volume-shaped penalty (module doc): ``(P, dP/ddx, dP/ddy, dP/ddz)``."""
    base = cost.volume_extent[0]
    radius = base + cost.inflation * sigma_h
    height = cost.volume_extent[1] + cost.inflation * sigma_z
    a = (dx * dx + dy * dy) / (radius * radius)
    b = dz * dz / (height * height)
    power = cost.volume_power
    if power == 1.0:
        s = a + b
        ds_da = 1.0
        ds_db = 1.0
    else:
        if power == 2.0:
            ap = a * a
            bp = b * b
        else:
            ap = a ** power
            bp = b ** power
        total = ap + bp
        if total <= 0.0:
            return (1.0 + cost.sphere_weight) / cost.proximity_epsilon, 0.0, 0.0, 0.0
        # the square root where p = 2: the power's call was most of the penalty's cost
        s = np.sqrt(total) if power == 2.0 else total ** (1.0 / power)
        ds_da = s * ap / (a * total) if a > 0.0 else 0.0
        ds_db = s * bp / (b * total) if b > 0.0 else 0.0
    denominator = base * base * s + cost.proximity_epsilon
    value = 1.0 / denominator
    scale = -base * base * value * value
    gx = scale * ds_da * 2.0 * dx / (radius * radius)
    gy = scale * ds_da * 2.0 * dy / (radius * radius)
    gz = scale * ds_db * 2.0 * dz / (height * height)
    # the collision sphere: the cylinder's flat lid gives no reason to move sideways
    # near its axis, but a collision is judged by the 3-D distance. Added without a
    # branch on lambda > 0 (lambda = 0 adds exact zeros): with the branch, numba's code
    # for the whole shaped rollout and costate pass ran 3-5 times slower, even with
    # no intruder (docs/scripts/penalty_gradient_share.py).
    weight = cost.sphere_weight
    g0, g1, g2 = cost.proximity_shape
    inverse = 1.0 / (g0 * dx * dx + g1 * dy * dy + g2 * dz * dz + cost.proximity_epsilon)
    value += weight * inverse
    factor = -2.0 * weight * inverse * inverse
    gx += factor * g0 * dx
    gy += factor * g1 * dy
    gz += factor * g2 * dz
    return value, gx, gy, gz


@inline_kernel
def proximity_term(cost, shaped, sigma_h, sigma_z, dx, dy, dz):
    """Eq. (8), or its volume-shaped form (``shaped``, :func:`is_shaped`), for the
    vehicle's offset ``(dx, dy, dz)`` [m] from a predicted bogey position with 1-sigma
    spreads ``(sigma_h, sigma_z)`` [m] (without the gain w_P)."""
    if not shaped:
        return proximity_penalty(cost, dx, dy, dz)
    radius = cost.proximity_radius
    if radius > 0.0 and dx * dx + dy * dy + dz * dz >= radius * radius:
        return 0.0
    return _shaped(cost, sigma_h, sigma_z, dx, dy, dz)[0]


@inline_kernel
def no_partials():
    """The ``partials`` argument of a pass that neither keeps nor reads them (an empty
    (0, 0, 3) array: the argument is typed in every caller, though never touched)."""
    return np.empty((0, 0, 3))


@inline_kernel
def proximity_gradient(cost, sigma_h, sigma_z, dx, dy, dz):
    """Gradient of ``w_P P`` (eq. 8, or its volume-shaped form) with respect to the vehicle
    position [cost/m] for its offset ``(dx, dy, dz)`` [m] from a predicted bogey position
    with 1-sigma spreads ``(sigma_h, sigma_z)`` [m]."""
    radius = cost.proximity_radius
    if radius > 0.0 and dx * dx + dy * dy + dz * dz >= radius * radius:
        return 0.0, 0.0, 0.0
    if cost.volume_extent[0] > 0.0:
        _, gx, gy, gz = _shaped(cost, sigma_h, sigma_z, dx, dy, dz)
        return (cost.proximity_gain * gx, cost.proximity_gain * gy,
                cost.proximity_gain * gz)
    g0, g1, g2 = cost.proximity_shape
    denominator = g0 * dx * dx + g1 * dy * dy + g2 * dz * dz + cost.proximity_epsilon
    scale = -2.0 * cost.proximity_gain / (denominator * denominator)
    return scale * g0 * dx, scale * g1 * dy, scale * g2 * dz


@inline_kernel
def terrain_height(hills, x, y):
    """Ground height h(x, y) [m] and its slopes (dh/dx, dh/dy) from Gaussian hills (K, 4)."""
    h = 0.0
    hx = 0.0
    hy = 0.0
    for i in range(hills.shape[0]):
        dx = x - hills[i, 0]
        dy = y - hills[i, 1]
        inv = 1.0 / (hills[i, 3] * hills[i, 3])
        e = hills[i, 2] * np.exp(-0.5 * (dx * dx + dy * dy) * inv)
        h += e
        hx -= e * dx * inv
        hy -= e * dy * inv
    return h, hx, hy


@inline_kernel
def building_offset(building, x, y, z):
    """Offset (dx, dy, dz) [m] from the nearest point of one building to ``(x, y, z)``."""
    top = building[3] + building[6]
    dz = 0.0
    if z < building[3]:
        dz = z - building[3]
    elif z > top:
        dz = z - top
    rx = x - building[1]
    ry = y - building[2]
    if building[0] == 0.0:  # box with half-widths a, b
        dx = rx - building[4] if rx > building[4] else (rx + building[4] if rx < -building[4]
                                                           else 0.0)
        dy = ry - building[5] if ry > building[5] else (ry + building[5] if ry < -building[5]
                                                           else 0.0)
        return dx, dy, dz
    r = np.sqrt(rx * rx + ry * ry)  # vertical cylinder of radius a
    if r <= building[4] or r == 0.0:
        return 0.0, 0.0, dz
    scale = (r - building[4]) / r
    return rx * scale, ry * scale, dz


@inline_kernel
def _state_terms(cost, q, X, x_ref, obstacles, valid, k, shaped, partials, keep):
    """Tracking, S(x) and proximity terms at state ``X[k]`` with weights ``q``; with
    ``keep`` (a literal, shaped penalty only) the penalty's partials are written into
    ``partials`` (I, N+1, 3): ``dP/d(dx, dy, dz)`` of bogey ``l`` at step ``k`` wherever
    the penalty is nonzero, for the costate pass on this trajectory to read rather than
    evaluate again (the same operations, so the same bits)."""
    p0, p1, p2 = cost.position_index
    v0, v1, v2 = cost.velocity_index
    heading = cost.heading_index
    tracking = 0.0
    for i in range(X.shape[1]):
        e = X[k, i] - x_ref[k, i]
        if i == heading:
            e = _wrap(e)
        tracking += q[i] * e * e
    vx = X[k, v0]
    vy = X[k, v1]
    vz = X[k, v2]
    over_speed = max(0.0, np.sqrt(vx * vx + vy * vy) - cost.speed_limit)
    over_climb = max(0.0, vz - cost.climb_limit)
    over_descent = max(0.0, -cost.descent_limit - vz)
    ground = 0.0
    if cost.hills.shape[0] > 0:
        ground = terrain_height(cost.hills, X[k, p0], X[k, p1])[0]
    below_floor = max(0.0, cost.altitude_floor + ground - X[k, p2])
    value = 0.5 * tracking + 0.5 * cost.admissible_weight * (
        over_speed * over_speed + over_climb * over_climb
        + over_descent * over_descent + below_floor * below_floor)
    if cost.proximity_gain != 0.0:
        spread = obstacles.shape[2] >= 5
        for l in range(obstacles.shape[0]):
            if valid[l]:
                sigma_h = obstacles[l, k, 3] if spread else 0.0
                sigma_z = obstacles[l, k, 4] if spread else 0.0
                dx = X[k, p0] - obstacles[l, k, 0]
                dy = X[k, p1] - obstacles[l, k, 1]
                dz = X[k, p2] - obstacles[l, k, 2]
                if shaped and keep:
                    # proximity_term, keeping the partials where it is nonzero (written
                    # here, not in a kernel of its own: an array passed into an inlined,
                    # branching kernel made the rollout four times slower, as above)
                    radius = cost.proximity_radius
                    if radius > 0.0 and dx * dx + dy * dy + dz * dz >= radius * radius:
                        term = 0.0
                    else:
                        term, gx, gy, gz = _shaped(cost, sigma_h, sigma_z, dx, dy, dz)
                        partials[l, k, 0] = gx
                        partials[l, k, 1] = gy
                        partials[l, k, 2] = gz
                else:
                    term = proximity_term(cost, shaped, sigma_h, sigma_z, dx, dy, dz)
                value += cost.proximity_gain * term
    for o in range(cost.buildings.shape[0]):
        dx, dy, dz = building_offset(cost.buildings[o], X[k, p0], X[k, p1], X[k, p2])
        value += cost.obstacle_gain / (dx * dx + dy * dy + dz * dz + cost.obstacle_epsilon)
    return value


@inline_kernel
def _state_terms_gradient(cost, q, X, x_ref, obstacles, valid, k, lx, shaped, partials,
                          kept):
    """Write the gradient of :func:`_state_terms` with respect to ``X[k]`` into ``lx``;
    with ``kept`` (a literal, shaped penalty only) the penalty's partials are read from
    ``partials``, as the rollout of this very ``X`` kept them."""
    p0, p1, p2 = cost.position_index
    v0, v1, v2 = cost.velocity_index
    heading = cost.heading_index
    for i in range(X.shape[1]):
        e = X[k, i] - x_ref[k, i]
        if i == heading:
            e = _wrap(e)
        lx[i] = q[i] * e
    w = cost.admissible_weight
    vx = X[k, v0]
    vy = X[k, v1]
    vz = X[k, v2]
    speed = np.sqrt(vx * vx + vy * vy)
    over_speed = speed - cost.speed_limit
    if over_speed > 0.0 and speed > 0.0:
        lx[v0] += w * over_speed * vx / speed
        lx[v1] += w * over_speed * vy / speed
    if vz > cost.climb_limit:
        lx[v2] += w * (vz - cost.climb_limit)
    if vz < -cost.descent_limit:
        lx[v2] += w * (vz + cost.descent_limit)
    ground = 0.0
    ground_x = 0.0
    ground_y = 0.0
    if cost.hills.shape[0] > 0:
        ground, ground_x, ground_y = terrain_height(cost.hills, X[k, p0], X[k, p1])
    below = cost.altitude_floor + ground - X[k, p2]
    if below > 0.0:
        lx[p2] -= w * below
        lx[p0] += w * below * ground_x
        lx[p1] += w * below * ground_y
    for o in range(cost.buildings.shape[0]):
        dx, dy, dz = building_offset(cost.buildings[o], X[k, p0], X[k, p1], X[k, p2])
        denominator = dx * dx + dy * dy + dz * dz + cost.obstacle_epsilon
        # the nearest point moves with the vehicle only along the solid's surface, so the
        # gradient of the squared distance is 2 (dx, dy, dz) (envelope theorem, convex solid)
        scale = -2.0 * cost.obstacle_gain / (denominator * denominator)
        lx[p0] += scale * dx
        lx[p1] += scale * dy
        lx[p2] += scale * dz
    if cost.proximity_gain != 0.0:
        g0, g1, g2 = cost.proximity_shape
        radius = cost.proximity_radius
        spread = obstacles.shape[2] >= 5
        for l in range(obstacles.shape[0]):
            if not valid[l]:
                continue
            dx = X[k, p0] - obstacles[l, k, 0]
            dy = X[k, p1] - obstacles[l, k, 1]
            dz = X[k, p2] - obstacles[l, k, 2]
            if radius > 0.0 and dx * dx + dy * dy + dz * dz >= radius * radius:
                continue
            if shaped:
                if kept:
                    gx = partials[l, k, 0]
                    gy = partials[l, k, 1]
                    gz = partials[l, k, 2]
                else:
                    sigma_h = obstacles[l, k, 3] if spread else 0.0
                    sigma_z = obstacles[l, k, 4] if spread else 0.0
                    _, gx, gy, gz = _shaped(cost, sigma_h, sigma_z, dx, dy, dz)
                lx[p0] += cost.proximity_gain * gx
                lx[p1] += cost.proximity_gain * gy
                lx[p2] += cost.proximity_gain * gz
                continue
            denominator = g0 * dx * dx + g1 * dy * dy + g2 * dz * dz + cost.proximity_epsilon
            scale = -2.0 * cost.proximity_gain / (denominator * denominator)
            lx[p0] += scale * g0 * dx
            lx[p1] += scale * g1 * dy
            lx[p2] += scale * g2 * dz


@inline_kernel
def stage_cost(cost, q, r, X, U, x_ref, u_ref, obstacles, valid, k, shaped, partials,
               keep):
    """``L_k`` of eq. (5) at horizon step ``k`` (``q``, ``r`` from :func:`weight_arrays`;
    ``shaped`` from :func:`is_shaped`; ``partials`` (I, N+1, 3) and ``keep``:
    :func:`_state_terms`)."""
    value = _state_terms(cost, q, X, x_ref, obstacles, valid, k, shaped, partials, keep)
    effort = 0.0
    for j in range(U.shape[1]):
        e = U[k, j] - u_ref[k, j]
        effort += r[j] * e * e
    return value + 0.5 * effort


@inline_kernel
def stage_gradient(cost, q, r, X, U, x_ref, u_ref, obstacles, valid, k, lx, lu, shaped,
                   partials, kept):
    """Write ``dL_k/dx`` into ``lx`` (n,) and ``dL_k/du`` into ``lu`` (m,) (``partials``
    and ``kept``: :func:`_state_terms_gradient`)."""
    _state_terms_gradient(cost, q, X, x_ref, obstacles, valid, k, lx, shaped, partials, kept)
    for j in range(U.shape[1]):
        lu[j] = r[j] * (U[k, j] - u_ref[k, j])


@inline_kernel
def terminal_cost(cost, qf, X, x_ref, obstacles, valid, k, shaped, partials,
                  keep):
    """``F(x_N)`` at the last horizon step ``k = N``."""
    return _state_terms(cost, qf, X, x_ref, obstacles, valid, k, shaped, partials, keep)


@inline_kernel
def terminal_gradient(cost, qf, X, x_ref, obstacles, valid, k, lx, shaped, partials,
                      kept):
    """Write ``dF/dx_N`` into ``lx`` (n,)."""
    _state_terms_gradient(cost, qf, X, x_ref, obstacles, valid, k, lx, shaped, partials, kept)


@kernel
def _stage_py(cost, x, u, x_ref, u_ref, obstacles, valid, k, lx, lu):
    q, r, _ = weight_arrays(cost)
    X = x.reshape((1, x.shape[0]))
    U = u.reshape((1, u.shape[0]))
    XR = x_ref.reshape((1, x_ref.shape[0]))
    UR = u_ref.reshape((1, u_ref.shape[0]))
    shaped = is_shaped(cost)
    none = no_partials()
    stage_gradient(cost, q, r, X, U, XR, UR, obstacles[:, k:k + 1], valid, 0, lx, lu, shaped,
                   none, False)
    return stage_cost(cost, q, r, X, U, XR, UR, obstacles[:, k:k + 1], valid, 0, shaped, none,
                      False)


@kernel
def _terminal_py(cost, x, x_ref, obstacles, valid, k, lx):
    _, _, qf = weight_arrays(cost)
    X = x.reshape((1, x.shape[0]))
    XR = x_ref.reshape((1, x_ref.shape[0]))
    shaped = is_shaped(cost)
    none = no_partials()
    terminal_gradient(cost, qf, X, XR, obstacles[:, k:k + 1], valid, 0, lx, shaped, none,
                      False)
    return terminal_cost(cost, qf, X, XR, obstacles[:, k:k + 1], valid, 0, shaped, none, False)


def evaluate_stage(cost: CostParams, x, u, x_ref, u_ref, obstacles, valid, k: int):
    """Python access: ``(L_k, dL/dx (n,), dL/du (m,))`` for tests and analysis.

    ``obstacles`` (B, N+1, 3) [m] are the predicted bogeys; step ``k`` is used.
    """
    x, u, x_ref, u_ref = (np.ascontiguousarray(a, dtype=float) for a in (x, u, x_ref, u_ref))
    obstacles = np.ascontiguousarray(obstacles, dtype=float)
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    lx = np.empty_like(x)
    lu = np.empty_like(u)
    value = _stage_py(cost, x, u, x_ref, u_ref, obstacles, valid, k, lx, lu)
    return value, lx, lu


def evaluate_terminal(cost: CostParams, x, x_ref, obstacles, valid, k: int):
    """Python access: ``(F, dF/dx (n,))``."""
    x, x_ref = (np.ascontiguousarray(a, dtype=float) for a in (x, x_ref))
    obstacles = np.ascontiguousarray(obstacles, dtype=float)
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    lx = np.empty_like(x)
    value = _terminal_py(cost, x, x_ref, obstacles, valid, k, lx)
    return value, lx


# --- Python side: named weights, validated, turned into a CostParams record ---

from dataclasses import dataclass  # noqa: E402

from .errors import ConfigError  # noqa: E402


@dataclass(frozen=True)
class CostWeights:
    """Named weights of eq. (5) and (8) for one mode of the supervisor.

    Tracking weights are per quantity and are mapped onto the model's states
    through its ``position_index`` / ``velocity_index`` / ``heading_index``.
    ``input`` holds diag R in the model's input order; None takes the vehicle's
    own default for ``mode`` (``model.input_weights[mode]``, declared on the
    model, since inputs differ between vehicles), or 0.1 each without one.
    """

    position: tuple[float, float, float] = (1.0, 1.0, 2.0)  # 1/m^2 per step
    velocity: tuple[float, float, float] = (1.0, 1.0, 1.0)  # s^2/m^2
    heading: float = 0.5  # 1/rad^2
    input: tuple[float, ...] | None = None
    mode: str = "normal"  # which of the vehicle's default input weights None means
    terminal_factor: float = 10.0  # Q_F = terminal_factor * Q
    speed_limit: float = 12.0  # m/s
    climb_limit: float = 3.0  # m/s
    descent_limit: float = 2.0  # m/s
    altitude_floor: float = 3.0  # m AGL
    admissible_weight: float = 200.0  # w_S
    proximity_gain: float = 0.0  # w_P
    proximity_shape: tuple[float, float, float] = (1.0, 1.0, 1.0)  # diag G
    proximity_epsilon: float = 1.0  # m^2
    proximity_radius: float = 0.0  # sigma_min [m]; 0 = always on
    obstacle_gain: float = 500.0  # w_O, stationary obstacles (every mode)
    obstacle_epsilon: float = 1.0  # m^2
    volume_extent: tuple[float, float] = (0.0, 0.0)  # (R, H) [m]; (0, 0): the paper's G
    volume_power: float = 1.0  # exponent of the rounded cylinder (module doc)
    inflation: float = 0.0  # kappa [sigmas]
    sphere_weight: float = 0.0  # lambda, the collision sphere of the shaped penalty

    def __post_init__(self):
        if not isinstance(self.mode, str):
            raise ConfigError("mode", "must be a mode name")
        for name in ("position", "velocity", "proximity_shape"):
            values = getattr(self, name)
            if len(values) != 3:
                raise ConfigError(name, "needs three values (x, y, z)")
        for name, value in self._scalars():
            if not np.isfinite(value):
                raise ConfigError(name, "must be a finite number")
            if value < 0:
                raise ConfigError(name, "must not be negative")
        if min(self.proximity_shape) <= 0:
            raise ConfigError("proximity_shape", "G must be positive definite (all > 0)")
        if self.proximity_epsilon <= 0:
            raise ConfigError("proximity_epsilon", "epsilon must be > 0")
        if self.obstacle_epsilon <= 0:
            raise ConfigError("obstacle_epsilon", "epsilon must be > 0")
        extent = tuple(self.volume_extent)
        if len(extent) != 2 or not all(np.isfinite(extent)) or min(extent) < 0 or (
                min(extent) == 0 < max(extent)):
            raise ConfigError("volume_extent", "needs (R, H) > 0 in metres, or (0, 0)")
        if not (self.volume_power == 1.0 or self.volume_power >= 2.0):
            raise ConfigError("volume_power", "must be 1 (an ellipsoid) or >= 2 (a rounded "
                                              "cylinder, twice differentiable)")

    def _scalars(self):
        yield from zip(("position",) * 3, self.position, strict=True)
        yield from zip(("velocity",) * 3, self.velocity, strict=True)
        yield from zip(("proximity_shape",) * 3, self.proximity_shape, strict=True)
        yield from zip(("input",) * len(self.input or ()), self.input or (), strict=True)
        for name in ("heading", "terminal_factor", "speed_limit", "climb_limit",
                     "descent_limit", "altitude_floor", "admissible_weight",
                     "proximity_gain", "proximity_epsilon", "proximity_radius",
                     "obstacle_gain", "obstacle_epsilon", "volume_power", "inflation",
                     "sphere_weight"):
            yield name, getattr(self, name)

    def replace(self, **changes) -> CostWeights:
        """A copy with ``changes`` applied (validated again)."""
        from dataclasses import replace

        return replace(self, **changes)


def build_cost(model, weights: CostWeights, hills=None, buildings=None) -> CostParams:
    """The compiled-side :class:`CostParams` of ``weights`` for ``model``.

    ``hills`` (K, 4) and ``buildings`` (M, 7) describe the environment (see
    :class:`CostParams`); both default to none.
    """
    n, m = model.n_states, model.n_inputs
    q = np.zeros(n)
    q[list(model.position_index)] = weights.position
    q[list(model.velocity_index)] = weights.velocity
    heading = -1 if model.heading_index is None else int(model.heading_index)
    if heading >= 0:
        q[heading] = weights.heading
    if weights.input is not None:
        r = np.asarray(weights.input, dtype=float)
    else:
        defaults = getattr(model, "input_weights", {}) or {}
        r = np.asarray(defaults.get(weights.mode, np.full(m, 0.1)), dtype=float)
    if r.shape != (m,):
        raise ConfigError("input", f"needs {m} weights, one per input {model.input_names}")
    return CostParams(
        state_weight=tuple(float(v) for v in q),
        input_weight=tuple(float(v) for v in r),
        terminal_weight=tuple(float(weights.terminal_factor * v) for v in q),
        position_index=tuple(int(i) for i in model.position_index),
        velocity_index=tuple(int(i) for i in model.velocity_index),
        heading_index=heading,
        speed_limit=float(weights.speed_limit),
        climb_limit=float(weights.climb_limit),
        descent_limit=float(weights.descent_limit),
        altitude_floor=float(weights.altitude_floor),
        admissible_weight=float(weights.admissible_weight),
        proximity_gain=float(weights.proximity_gain),
        proximity_shape=tuple(float(v) for v in weights.proximity_shape),
        proximity_epsilon=float(weights.proximity_epsilon),
        proximity_radius=float(weights.proximity_radius),
        hills=_environment_array(hills, 4, "hills"),
        buildings=_environment_array(buildings, 7, "buildings"),
        obstacle_gain=float(weights.obstacle_gain),
        obstacle_epsilon=float(weights.obstacle_epsilon),
        volume_extent=tuple(float(v) for v in weights.volume_extent),
        volume_power=float(weights.volume_power),
        inflation=float(weights.inflation),
        sphere_weight=float(weights.sphere_weight),
    )


def _environment_array(values, width: int, name: str) -> np.ndarray:
    array = np.zeros((0, width)) if values is None else np.asarray(values, dtype=np.float64)
    array = np.ascontiguousarray(array.reshape(-1, width) if array.size == 0 else array)
    if array.ndim != 2 or array.shape[1] != width or not np.all(np.isfinite(array)):
        raise ConfigError(name, f"must be a finite array of shape (count, {width})")
    return array
