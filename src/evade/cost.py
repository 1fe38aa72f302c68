"""The stage cost L of eq. (5), the proximity penalty of eq. (8) and the terminal cost F.

With ``e = x - x_ref`` (the heading component wrapped to [-pi, pi)) and
``d_l = p - eta_l(k)`` the offset of the vehicle position ``p`` from the
predicted position of bogey ``l`` at horizon step ``k``::

    L_k(x, u) = 1/2 e^T Q e + 1/2 (u - u_ref)^T R (u - u_ref) + S(x)
                + sum_l w_P P(d_l)                                     (5)
    P(d)      = 1 / (d^T G d + epsilon),   G = diag(g_x, g_y, g_z)     (8)
    S(x)      = 1/2 w_S [ max(0, |v_h| - v_max)^2 + max(0, v_z - c_max)^2
                        + max(0, -d_max - v_z)^2 + max(0, z_floor - z)^2 ]
    F(x_N)    = 1/2 e_N^T Q_F e_N + S(x_N) + sum_l w_P P(d_l)

``Q``, ``R`` and ``Q_F`` are diagonal. The proximity penalty has the paper's two
variants: always on (``sigma_min <= 0``), or on only while the 3-D distance is
below ``sigma_min`` (the paper's second scenario). The supervisor chooses the
parameter set (``CostParams``) of each mode.

All kernels take one :class:`CostParams` record; weights are per state or per
input in the model's own order, and ``position_index`` / ``velocity_index`` /
``heading_index`` tell the cost which states are the position [m], the velocity
[m/s] and the heading [rad] (``-1``: none).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._jit import inline_kernel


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


@inline_kernel
def _wrap(angle):
    # errors are near zero: two branches are cheaper than a floating modulo
    while angle >= np.pi:
        angle -= 2.0 * np.pi
    while angle < -np.pi:
        angle += 2.0 * np.pi
    return angle


@inline_kernel
def _state_error(cost, x, x_ref, i):
    e = x[i] - x_ref[i]
    if i == cost.heading_index:
        e = _wrap(e)
    return e


@inline_kernel
def proximity_penalty(cost, dx, dy, dz):
    """Eq. (8) for the offset ``(dx, dy, dz)`` [m] of the vehicle from a bogey."""
    radius = cost.proximity_radius
    if radius > 0.0 and dx * dx + dy * dy + dz * dz >= radius * radius:
        return 0.0
    g = cost.proximity_shape
    return 1.0 / (g[0] * dx * dx + g[1] * dy * dy + g[2] * dz * dz + cost.proximity_epsilon)


@inline_kernel
def _admissible_penalty(cost, x):
    vi = cost.velocity_index
    pi = cost.position_index
    vx = x[vi[0]]
    vy = x[vi[1]]
    vz = x[vi[2]]
    over_speed = max(0.0, np.sqrt(vx * vx + vy * vy) - cost.speed_limit)
    over_climb = max(0.0, vz - cost.climb_limit)
    over_descent = max(0.0, -cost.descent_limit - vz)
    below_floor = max(0.0, cost.altitude_floor - x[pi[2]])
    return 0.5 * cost.admissible_weight * (
        over_speed * over_speed + over_climb * over_climb
        + over_descent * over_descent + below_floor * below_floor
    )


@inline_kernel
def _state_cost(cost, weights, x, x_ref, obstacles, valid, k):
    value = 0.0
    for i in range(x.shape[0]):
        if weights[i] != 0.0:
            e = _state_error(cost, x, x_ref, i)
            value += 0.5 * weights[i] * e * e
    value += _admissible_penalty(cost, x)
    if cost.proximity_gain != 0.0:
        pi = cost.position_index
        for l in range(obstacles.shape[0]):
            if valid[l]:
                value += cost.proximity_gain * proximity_penalty(
                    cost,
                    x[pi[0]] - obstacles[l, k, 0],
                    x[pi[1]] - obstacles[l, k, 1],
                    x[pi[2]] - obstacles[l, k, 2],
                )
    return value


@inline_kernel
def _state_gradient(cost, weights, x, x_ref, obstacles, valid, k, lx):
    for i in range(x.shape[0]):
        lx[i] = weights[i] * _state_error(cost, x, x_ref, i)
    vi = cost.velocity_index
    pi = cost.position_index
    w = cost.admissible_weight
    vx = x[vi[0]]
    vy = x[vi[1]]
    vz = x[vi[2]]
    speed = np.sqrt(vx * vx + vy * vy)
    over_speed = speed - cost.speed_limit
    if over_speed > 0.0 and speed > 0.0:
        lx[vi[0]] += w * over_speed * vx / speed
        lx[vi[1]] += w * over_speed * vy / speed
    if vz > cost.climb_limit:
        lx[vi[2]] += w * (vz - cost.climb_limit)
    if vz < -cost.descent_limit:
        lx[vi[2]] += w * (vz + cost.descent_limit)
    if x[pi[2]] < cost.altitude_floor:
        lx[pi[2]] += w * (x[pi[2]] - cost.altitude_floor)
    if cost.proximity_gain != 0.0:
        g = cost.proximity_shape
        for l in range(obstacles.shape[0]):
            if not valid[l]:
                continue
            dx = x[pi[0]] - obstacles[l, k, 0]
            dy = x[pi[1]] - obstacles[l, k, 1]
            dz = x[pi[2]] - obstacles[l, k, 2]
            radius = cost.proximity_radius
            if radius > 0.0 and dx * dx + dy * dy + dz * dz >= radius * radius:
                continue
            denominator = g[0] * dx * dx + g[1] * dy * dy + g[2] * dz * dz + cost.proximity_epsilon
            scale = -2.0 * cost.proximity_gain / (denominator * denominator)
            lx[pi[0]] += scale * g[0] * dx
            lx[pi[1]] += scale * g[1] * dy
            lx[pi[2]] += scale * g[2] * dz


@inline_kernel
def stage_cost(cost, x, u, x_ref, u_ref, obstacles, valid, k):
    """``L_k(x, u)`` of eq. (5) at horizon step ``k`` (obstacles (B, N+1, 3) [m])."""
    value = _state_cost(cost, cost.state_weight, x, x_ref, obstacles, valid, k)
    r = cost.input_weight
    for j in range(u.shape[0]):
        e = u[j] - u_ref[j]
        value += 0.5 * r[j] * e * e
    return value


@inline_kernel
def stage_gradient(cost, x, u, x_ref, u_ref, obstacles, valid, k, lx, lu):
    """Write ``dL_k/dx`` into ``lx`` (n,) and ``dL_k/du`` into ``lu`` (m,)."""
    _state_gradient(cost, cost.state_weight, x, x_ref, obstacles, valid, k, lx)
    r = cost.input_weight
    for j in range(u.shape[0]):
        lu[j] = r[j] * (u[j] - u_ref[j])


@inline_kernel
def terminal_cost(cost, x, x_ref, obstacles, valid, k):
    """``F(x_N)`` at the last horizon step ``k = N``."""
    return _state_cost(cost, cost.terminal_weight, x, x_ref, obstacles, valid, k)


@inline_kernel
def terminal_gradient(cost, x, x_ref, obstacles, valid, k, lx):
    """Write ``dF/dx_N`` into ``lx`` (n,)."""
    _state_gradient(cost, cost.terminal_weight, x, x_ref, obstacles, valid, k, lx)


@inline_kernel
def _stage_cost_py(cost, x, u, x_ref, u_ref, obstacles, valid, k):
    return stage_cost(cost, x, u, x_ref, u_ref, obstacles, valid, k)


@inline_kernel
def _stage_gradient_py(cost, x, u, x_ref, u_ref, obstacles, valid, k, lx, lu):
    stage_gradient(cost, x, u, x_ref, u_ref, obstacles, valid, k, lx, lu)


@inline_kernel
def _terminal_cost_py(cost, x, x_ref, obstacles, valid, k):
    return terminal_cost(cost, x, x_ref, obstacles, valid, k)


@inline_kernel
def _terminal_gradient_py(cost, x, x_ref, obstacles, valid, k, lx):
    terminal_gradient(cost, x, x_ref, obstacles, valid, k, lx)


def evaluate_stage(cost: CostParams, x, u, x_ref, u_ref, obstacles, valid, k: int):
    """Python access: ``(L_k, dL/dx (n,), dL/du (m,))`` for tests and analysis."""
    x, u, x_ref, u_ref = (np.ascontiguousarray(a, dtype=float) for a in (x, u, x_ref, u_ref))
    obstacles = np.ascontiguousarray(obstacles, dtype=float)
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    lx = np.empty_like(x)
    lu = np.empty_like(u)
    value = _stage_cost_py(cost, x, u, x_ref, u_ref, obstacles, valid, k)
    _stage_gradient_py(cost, x, u, x_ref, u_ref, obstacles, valid, k, lx, lu)
    return value, lx, lu


def evaluate_terminal(cost: CostParams, x, x_ref, obstacles, valid, k: int):
    """Python access: ``(F, dF/dx (n,))``."""
    x, x_ref = (np.ascontiguousarray(a, dtype=float) for a in (x, x_ref))
    obstacles = np.ascontiguousarray(obstacles, dtype=float)
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    lx = np.empty_like(x)
    value = _terminal_cost_py(cost, x, x_ref, obstacles, valid, k)
    _terminal_gradient_py(cost, x, x_ref, obstacles, valid, k, lx)
    return value, lx


# --- Python side: named weights, validated, turned into a CostParams record ---

from dataclasses import dataclass  # noqa: E402

from .errors import ConfigError  # noqa: E402


@dataclass(frozen=True)
class CostWeights:
    """Named weights of eq. (5) and (8) for one mode of the supervisor.

    Tracking weights are per quantity and are mapped onto the model's states
    through its ``position_index`` / ``velocity_index`` / ``heading_index``.
    ``input`` holds diag R in the model's input order (None: 0.1 each).
    """

    position: tuple[float, float, float] = (1.0, 1.0, 2.0)  # 1/m^2 per step
    velocity: tuple[float, float, float] = (1.0, 1.0, 1.0)  # s^2/m^2
    heading: float = 0.5  # 1/rad^2
    input: tuple[float, ...] | None = (0.5, 0.5, 1.0, 0.5)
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

    def __post_init__(self):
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

    def _scalars(self):
        yield from zip(("position",) * 3, self.position, strict=True)
        yield from zip(("velocity",) * 3, self.velocity, strict=True)
        yield from zip(("proximity_shape",) * 3, self.proximity_shape, strict=True)
        yield from zip(("input",) * len(self.input or ()), self.input or (), strict=True)
        for name in ("heading", "terminal_factor", "speed_limit", "climb_limit",
                     "descent_limit", "altitude_floor", "admissible_weight",
                     "proximity_gain", "proximity_epsilon", "proximity_radius"):
            yield name, getattr(self, name)

    def replace(self, **changes) -> CostWeights:
        """A copy with ``changes`` applied (validated again)."""
        from dataclasses import replace

        return replace(self, **changes)


def build_cost(model, weights: CostWeights) -> CostParams:
    """The compiled-side :class:`CostParams` of ``weights`` for ``model``."""
    n, m = model.n_states, model.n_inputs
    q = np.zeros(n)
    q[list(model.position_index)] = weights.position
    q[list(model.velocity_index)] = weights.velocity
    heading = -1 if model.heading_index is None else int(model.heading_index)
    if heading >= 0:
        q[heading] = weights.heading
    r = np.full(m, 0.1) if weights.input is None else np.asarray(weights.input, dtype=float)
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
    )
