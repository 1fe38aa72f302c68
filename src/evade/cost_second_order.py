"""Second derivatives of the stage cost L of eq. (5) and the terminal cost F, term by term.

The second-order solver (:mod:`evade.optim.ddp`) needs the Hessians of every
term of :mod:`evade.cost` with respect to the state and the input. Each term
has one small kernel here that *adds* its Hessian into ``lxx`` (n, n), in the
order of :mod:`evade.cost`, so a new or reshaped term needs one new kernel and
one line in :func:`add_state_terms_hessian`:

=============================  =====================================================
term (cost.py)                 Hessian
=============================  =====================================================
tracking ``1/2 e^T Q e``       ``Q`` (diagonal; the heading wrap has unit slope)
speed hinge of S(x)            ``w_S [n n^T + (s / |v_h|) (I - n n^T)]`` on (vx, vy),
                               ``s = |v_h| - v_max > 0``, ``n = v_h / |v_h|``
climb / descent hinges         ``w_S`` on ``vz`` where the hinge is active
floor hinge (with terrain)     ``w_S [grad b grad b^T + b hess b]`` on (x, y, z),
                               ``b = z_floor + h(x, y) - z > 0``
proximity, eq. (8), per bogey  ``w_P [8 (G d)(G d)^T / D^3 - 2 G / D^2]``,
                               ``D = d^T G d + epsilon`` (zero outside sigma_min)
buildings, per solid           ``w_O [8 d d^T / D^3 - 2 J / D^2]``, ``D = |d|^2 + eps_O``,
                               ``J = dd/dp`` the Jacobian of the offset to the solid
input effort                   ``R`` (diagonal); no term couples ``x`` and ``u``
=============================  =====================================================

The hinge terms ``max(0, .)^2`` have a jump in their second derivative on the
hinge itself; the kernels use the one-sided value of the active side (zero on
the inactive side), which is what a Newton method needs. The proximity and
building terms are not convex: their Hessians are indefinite near an intruder
or a solid, and the solver regularises (see :mod:`evade.optim.ddp`).

Every per-term kernel takes a :class:`HessianTerms` record, the scalar part
of :class:`~evade.cost.CostParams` (made once per pass by
:func:`hessian_terms`), and the terrain / building arrays separately: passing a
record that holds arrays into a compiled function costs a reference-count
update per array per call, which at a few nanoseconds each would dominate
these small kernels.

Shapes and units: ``X`` (N+1, n), ``U`` (N, m), ``x_ref`` (N+1, n), ``u_ref``
(N, m), ``obstacles`` (B, N+1, 3) [m], ``valid`` (B,); ``lxx`` (n, n),
``luu`` (m, m), ``lux`` (m, n) in the units of the cost per product of the
state / input units.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._jit import inline_kernel, kernel
from .cost import CostParams, building_offset, is_shaped, weight_arrays


class HessianTerms(NamedTuple):
    """The scalar weights and limits of :class:`~evade.cost.CostParams` (no arrays)."""

    position_index: tuple  # 3 ints
    velocity_index: tuple  # 3 ints
    speed_limit: float  # m/s
    climb_limit: float  # m/s
    descent_limit: float  # m/s (positive)
    altitude_floor: float  # m above ground
    admissible_weight: float  # w_S
    proximity_gain: float  # w_P
    proximity_shape: tuple  # 3 floats, diag G
    proximity_epsilon: float  # m^2
    proximity_radius: float  # sigma_min [m]; <= 0: always on
    obstacle_gain: float  # w_O
    obstacle_epsilon: float  # m^2
    volume_extent: tuple  # (R, H) [m] of the volume-shaped penalty; (0, 0): the paper's G
    volume_power: float
    inflation: float
    sphere_weight: float


@inline_kernel
def hessian_terms(cost):
    """The :class:`HessianTerms` of a :class:`~evade.cost.CostParams` record."""
    return HessianTerms(cost.position_index, cost.velocity_index, cost.speed_limit,
                        cost.climb_limit, cost.descent_limit, cost.altitude_floor,
                        cost.admissible_weight, cost.proximity_gain, cost.proximity_shape,
                        cost.proximity_epsilon, cost.proximity_radius, cost.obstacle_gain,
                        cost.obstacle_epsilon, cost.volume_extent, cost.volume_power,
                        cost.inflation, cost.sphere_weight)


@inline_kernel
def tracking_hessian(q, lxx):
    """Add ``diag(q)`` (the tracking term ``1/2 e^T Q e``) into ``lxx``."""
    for i in range(q.shape[0]):
        lxx[i, i] += q[i]


@inline_kernel
def speed_hinge_hessian(terms, vx, vy, lxx):
    """Add the Hessian of ``1/2 w_S max(0, |v_h| - v_max)^2`` in (vx, vy) [m/s]."""
    speed = np.sqrt(vx * vx + vy * vy)
    excess = speed - terms.speed_limit
    if excess <= 0.0 or speed == 0.0:
        return
    v0, v1, _ = terms.velocity_index
    w = terms.admissible_weight
    nx = vx / speed
    ny = vy / speed
    ratio = excess / speed  # curvature of |v_h| times the excess
    lxx[v0, v0] += w * (nx * nx + ratio * (1.0 - nx * nx))
    lxx[v0, v1] += w * (nx * ny - ratio * nx * ny)
    lxx[v1, v0] += w * (nx * ny - ratio * nx * ny)
    lxx[v1, v1] += w * (ny * ny + ratio * (1.0 - ny * ny))


@inline_kernel
def vertical_hinge_hessian(terms, vz, lxx):
    """Add the Hessian of the climb and descent hinges of S(x) in vz [m/s]."""
    if vz > terms.climb_limit or vz < -terms.descent_limit:
        v2 = terms.velocity_index[2]
        lxx[v2, v2] += terms.admissible_weight


@inline_kernel
def terrain_curvature(hills, x, y):
    """Ground height h(x, y) [m], its slopes and second derivatives [1/m] from hills (K, 4).

    Returns ``(h, h_x, h_y, h_xx, h_xy, h_yy)`` for the Gaussian hills of
    :func:`evade.cost.terrain_height`.
    """
    h = 0.0
    hx = 0.0
    hy = 0.0
    hxx = 0.0
    hxy = 0.0
    hyy = 0.0
    for i in range(hills.shape[0]):
        dx = x - hills[i, 0]
        dy = y - hills[i, 1]
        inv = 1.0 / (hills[i, 3] * hills[i, 3])
        e = hills[i, 2] * np.exp(-0.5 * (dx * dx + dy * dy) * inv)
        h += e
        hx -= e * dx * inv
        hy -= e * dy * inv
        hxx += e * (dx * dx * inv - 1.0) * inv
        hxy += e * dx * dy * inv * inv
        hyy += e * (dy * dy * inv - 1.0) * inv
    return h, hx, hy, hxx, hxy, hyy


@inline_kernel
def floor_hinge_hessian(terms, hills, x, y, z, lxx):
    """Add the Hessian of ``1/2 w_S max(0, z_floor + h(x, y) - z)^2`` in (x, y, z) [m]."""
    h = 0.0
    hx = 0.0
    hy = 0.0
    hxx = 0.0
    hxy = 0.0
    hyy = 0.0
    if hills.shape[0] > 0:
        h, hx, hy, hxx, hxy, hyy = terrain_curvature(hills, x, y)
    below = terms.altitude_floor + h - z
    if below <= 0.0:
        return
    p0, p1, p2 = terms.position_index
    w = terms.admissible_weight
    # gradient of b = z_floor + h - z is (h_x, h_y, -1); its Hessian is that of h
    lxx[p0, p0] += w * (hx * hx + below * hxx)
    lxx[p0, p1] += w * (hx * hy + below * hxy)
    lxx[p1, p0] += w * (hx * hy + below * hxy)
    lxx[p1, p1] += w * (hy * hy + below * hyy)
    lxx[p0, p2] -= w * hx
    lxx[p2, p0] -= w * hx
    lxx[p1, p2] -= w * hy
    lxx[p2, p1] -= w * hy
    lxx[p2, p2] += w


@inline_kernel
def proximity_hessian(terms, dx, dy, dz, lxx):
    """Add the Hessian of ``w_P P(d)`` of eq. (8) for the offset ``d`` [m] from one bogey."""
    radius = terms.proximity_radius
    if radius > 0.0 and dx * dx + dy * dy + dz * dz >= radius * radius:
        return
    g_form_hessian(terms, terms.proximity_gain, dx, dy, dz, lxx)


@inline_kernel
def g_form_hessian(terms, gain, dx, dy, dz, lxx):
    """Add the Hessian of ``gain / (d^T G d + epsilon)`` (eq. 8's form) into ``lxx``."""
    p0, p1, p2 = terms.position_index
    g0, g1, g2 = terms.proximity_shape
    denominator = g0 * dx * dx + g1 * dy * dy + g2 * dz * dz + terms.proximity_epsilon
    inv = 1.0 / denominator
    outer = 8.0 * gain * inv * inv * inv
    diagonal = -2.0 * gain * inv * inv
    gdx = g0 * dx
    gdy = g1 * dy
    gdz = g2 * dz
    lxx[p0, p0] += outer * gdx * gdx + diagonal * g0
    lxx[p1, p1] += outer * gdy * gdy + diagonal * g1
    lxx[p2, p2] += outer * gdz * gdz + diagonal * g2
    lxx[p0, p1] += outer * gdx * gdy
    lxx[p1, p0] += outer * gdx * gdy
    lxx[p0, p2] += outer * gdx * gdz
    lxx[p2, p0] += outer * gdx * gdz
    lxx[p1, p2] += outer * gdy * gdz
    lxx[p2, p1] += outer * gdy * gdz


@inline_kernel
def shaped_proximity_hessian(terms, dx, dy, dz, sigma_h, sigma_z, lxx):
    """Add the Hessian of ``w_P P`` of the volume-shaped penalty (evade.cost's module doc)::

        P = 1 / (R^2 s + eps),  s = (a^p + b^p)^(1/p),  a = rho^2 / R_k^2,  b = dz^2 / H_k^2
        d2P = 2 R^4 (grad s)(grad s)^T / D^3 - R^2 d2s / D^2
        d2s = s_aa ga ga^T + s_ab (ga gb^T + gb ga^T) + s_bb gb gb^T + s_a d2a + s_b d2b

    plus the collision sphere's ``lambda w_P / (d^T G d + eps)`` (``sphere_weight``).
    """
    radius = terms.proximity_radius
    if radius > 0.0 and dx * dx + dy * dy + dz * dz >= radius * radius:
        return
    if terms.sphere_weight > 0.0:
        g_form_hessian(terms, terms.sphere_weight * terms.proximity_gain, dx, dy, dz, lxx)
    p0, p1, p2 = terms.position_index
    base = terms.volume_extent[0]
    r_k = base + terms.inflation * sigma_h
    h_k = terms.volume_extent[1] + terms.inflation * sigma_z
    ir2 = 1.0 / (r_k * r_k)
    ih2 = 1.0 / (h_k * h_k)
    a = (dx * dx + dy * dy) * ir2
    b = dz * dz * ih2
    power = terms.volume_power
    if power == 1.0:
        s = a + b
        s_a = 1.0
        s_b = 1.0
        s_aa = 0.0
        s_ab = 0.0
        s_bb = 0.0
    else:
        total = a ** power + b ** power
        if total <= 0.0:
            return
        s = total ** (1.0 / power)
        c = total ** (1.0 / power - 2.0)
        am1 = a ** (power - 1.0)
        bm1 = b ** (power - 1.0)
        s_a = total ** (1.0 / power - 1.0) * am1
        s_b = total ** (1.0 / power - 1.0) * bm1
        s_ab = (1.0 - power) * c * am1 * bm1
        # (p - 1) s_a / a written without the division: finite at a = 0 for p >= 2
        s_aa = ((1.0 - power) * c * am1 * am1
                + (power - 1.0) * total ** (1.0 / power - 1.0) * a ** (power - 2.0))
        s_bb = ((1.0 - power) * c * bm1 * bm1
                + (power - 1.0) * total ** (1.0 / power - 1.0) * b ** (power - 2.0))
    denominator = base * base * s + terms.proximity_epsilon
    inv = 1.0 / denominator
    w = terms.proximity_gain
    g = (s_a * 2.0 * dx * ir2, s_a * 2.0 * dy * ir2, s_b * 2.0 * dz * ih2)  # grad s
    ga = (2.0 * dx * ir2, 2.0 * dy * ir2, 0.0)
    gb = (0.0, 0.0, 2.0 * dz * ih2)
    index = (p0, p1, p2)
    outer = 2.0 * w * base ** 4 * inv * inv * inv
    inner = -w * base * base * inv * inv
    for i in range(3):
        for j in range(3):
            d2s = (s_aa * ga[i] * ga[j] + s_ab * (ga[i] * gb[j] + gb[i] * ga[j])
                   + s_bb * gb[i] * gb[j])
            if i == j:
                d2s += s_a * 2.0 * ir2 if i < 2 else s_b * 2.0 * ih2
            lxx[index[i], index[j]] += outer * g[i] * g[j] + inner * d2s


@inline_kernel
def building_hessian(terms, building, x, y, z, lxx):
    """Add the Hessian of ``w_O / (|d|^2 + eps_O)`` for one building (7,) at (x, y, z) [m].

    ``d`` is the offset from the nearest point of the solid
    (:func:`evade.cost.building_offset`) and ``J = dd/dp`` its Jacobian:
    ``diag`` of the active faces for a box; for a cylinder of radius ``a`` at
    horizontal distance ``r > a``, ``n n^T + (1 - a/r)(I - n n^T)`` in (x, y)
    with ``n`` the radial direction, and 1 in z above or below it. ``J d = d``.
    """
    dx, dy, dz = building_offset(building, x, y, z)
    p0, p1, p2 = terms.position_index
    inv = 1.0 / (dx * dx + dy * dy + dz * dz + terms.obstacle_epsilon)
    outer = 8.0 * terms.obstacle_gain * inv * inv * inv
    diagonal = -2.0 * terms.obstacle_gain * inv * inv
    jzz = 1.0 if (z < building[3] or z > building[3] + building[6]) else 0.0
    jxx = 0.0
    jxy = 0.0
    jyy = 0.0
    rx = x - building[1]
    ry = y - building[2]
    if building[0] == 0.0:  # box: each axis on its own
        jxx = 1.0 if abs(rx) > building[4] else 0.0
        jyy = 1.0 if abs(ry) > building[5] else 0.0
    else:
        r = np.sqrt(rx * rx + ry * ry)
        if r > building[4] and r > 0.0:
            nx = rx / r
            ny = ry / r
            shrink = 1.0 - building[4] / r
            jxx = nx * nx + shrink * (1.0 - nx * nx)
            jxy = nx * ny - shrink * nx * ny
            jyy = ny * ny + shrink * (1.0 - ny * ny)
    lxx[p0, p0] += outer * dx * dx + diagonal * jxx
    lxx[p1, p1] += outer * dy * dy + diagonal * jyy
    lxx[p2, p2] += outer * dz * dz + diagonal * jzz
    lxx[p0, p1] += outer * dx * dy + diagonal * jxy
    lxx[p1, p0] += outer * dx * dy + diagonal * jxy
    lxx[p0, p2] += outer * dx * dz
    lxx[p2, p0] += outer * dx * dz
    lxx[p1, p2] += outer * dy * dz
    lxx[p2, p1] += outer * dy * dz


@inline_kernel
def add_state_terms_hessian(terms, hills, buildings, q, X, obstacles, valid, k, lxx, shaped):
    """Add into ``lxx`` (n, n) the Hessian of every state term at ``X[k]`` (weights ``q``;
    ``shaped`` from :func:`evade.cost.is_shaped`, a literal in the horizon loops).

    ``terms`` from :func:`hessian_terms`; ``hills`` (K, 4) and ``buildings``
    (M, 7) are the arrays of the cost record.
    """
    p0, p1, p2 = terms.position_index
    v0, v1, v2 = terms.velocity_index
    tracking_hessian(q, lxx)
    speed_hinge_hessian(terms, X[k, v0], X[k, v1], lxx)
    vertical_hinge_hessian(terms, X[k, v2], lxx)
    floor_hinge_hessian(terms, hills, X[k, p0], X[k, p1], X[k, p2], lxx)
    if terms.proximity_gain != 0.0:
        spreads = obstacles.shape[2] >= 5
        for l in range(obstacles.shape[0]):
            if not valid[l]:
                continue
            dx = X[k, p0] - obstacles[l, k, 0]
            dy = X[k, p1] - obstacles[l, k, 1]
            dz = X[k, p2] - obstacles[l, k, 2]
            if shaped:
                shaped_proximity_hessian(terms, dx, dy, dz,
                                         obstacles[l, k, 3] if spreads else 0.0,
                                         obstacles[l, k, 4] if spreads else 0.0, lxx)
            else:
                proximity_hessian(terms, dx, dy, dz, lxx)
    for o in range(buildings.shape[0]):
        building_hessian(terms, buildings[o], X[k, p0], X[k, p1], X[k, p2], lxx)


@inline_kernel
def add_stage_hessian(terms, hills, buildings, q, r, X, U, obstacles, valid, k, hxx, huu,
                      hux, shaped):
    """Add the Hessians of ``L_k`` into ``hxx`` (n, n), ``huu`` (m, m) and ``hux`` (m, n).

    ``hux`` is untouched: no term of eq. (5) couples the state and the input.
    """
    add_state_terms_hessian(terms, hills, buildings, q, X, obstacles, valid, k, hxx, shaped)
    for j in range(U.shape[1]):
        huu[j, j] += r[j]


@inline_kernel
def _zero(a):
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] = 0.0


@inline_kernel
def stage_hessian(cost, q, r, X, U, x_ref, u_ref, obstacles, valid, k, lxx, luu, lux, shaped):
    """Write the Hessians of ``L_k``: ``lxx`` (n, n), ``luu`` (m, m), ``lux`` (m, n)."""
    _zero(lxx)
    _zero(luu)
    _zero(lux)
    add_stage_hessian(hessian_terms(cost), cost.hills, cost.buildings, q, r, X, U, obstacles,
                      valid, k, lxx, luu, lux, shaped)


@inline_kernel
def terminal_hessian(cost, qf, X, x_ref, obstacles, valid, k, lxx, shaped):
    """Write the Hessian of ``F(x_N)`` (n, n) into ``lxx``."""
    _zero(lxx)
    add_state_terms_hessian(hessian_terms(cost), cost.hills, cost.buildings, qf, X, obstacles,
                            valid, k, lxx, shaped)


@kernel
def _stage_hessian_py(cost, x, u, x_ref, u_ref, obstacles, valid, k, lxx, luu, lux):
    q, r, _ = weight_arrays(cost)
    X = x.reshape((1, x.shape[0]))
    U = u.reshape((1, u.shape[0]))
    XR = x_ref.reshape((1, x_ref.shape[0]))
    UR = u_ref.reshape((1, u_ref.shape[0]))
    stage_hessian(cost, q, r, X, U, XR, UR, obstacles[:, k:k + 1], valid, 0, lxx, luu, lux,
                  is_shaped(cost))


@kernel
def _terminal_hessian_py(cost, x, x_ref, obstacles, valid, k, lxx):
    _, _, qf = weight_arrays(cost)
    X = x.reshape((1, x.shape[0]))
    XR = x_ref.reshape((1, x_ref.shape[0]))
    terminal_hessian(cost, qf, X, XR, obstacles[:, k:k + 1], valid, 0, lxx, is_shaped(cost))


def evaluate_stage_hessian(cost: CostParams, x, u, x_ref, u_ref, obstacles, valid, k: int):
    """Python access: ``(d2L/dx2 (n, n), d2L/du2 (m, m), d2L/dudx (m, n))`` at step ``k``.

    Arguments as :func:`evade.cost.evaluate_stage`: ``x`` (n,), ``u`` (m,),
    ``x_ref`` (n,), ``u_ref`` (m,), ``obstacles`` (B, N+1, 3) [m], ``valid`` (B,).
    """
    x, u, x_ref, u_ref = (np.ascontiguousarray(a, dtype=float) for a in (x, u, x_ref, u_ref))
    obstacles = np.ascontiguousarray(obstacles, dtype=float)
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    lxx = np.empty((x.shape[0], x.shape[0]))
    luu = np.empty((u.shape[0], u.shape[0]))
    lux = np.empty((u.shape[0], x.shape[0]))
    _stage_hessian_py(cost, x, u, x_ref, u_ref, obstacles, valid, k, lxx, luu, lux)
    return lxx, luu, lux


def evaluate_terminal_hessian(cost: CostParams, x, x_ref, obstacles, valid, k: int):
    """Python access: ``d2F/dx2`` (n, n) at the terminal step ``k``."""
    x, x_ref = (np.ascontiguousarray(a, dtype=float) for a in (x, x_ref))
    obstacles = np.ascontiguousarray(obstacles, dtype=float)
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    lxx = np.empty((x.shape[0], x.shape[0]))
    _terminal_hessian_py(cost, x, x_ref, obstacles, valid, k, lxx)
    return lxx
