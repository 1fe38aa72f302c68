"""The planning model: f of eq. (1), the vehicle as the MPC sees it.

An R-50-class rotorcraft at the level the planner needs:

* horizontal acceleration in any direction (rotor-disk tilt), bounded by
  ``g tan(max_tilt)``, reached through a first-order lag;
* quadratic horizontal drag, so speed is bounded by the dynamics as well as by
  the admissible-state penalty S(x);
* vertical speed commanded directly, first-order response, bounded climb and
  descent rates;
* heading independent of the track (a helicopter can fly sideways), driven by
  a bounded yaw-rate command.

State ``x`` (9,): ``[x, y, z, vx, vy, vz, ax, ay, psi]`` [m, m/s, m/s^2, rad],
in the ENU frame of :mod:`evade.frames`.
Input ``u`` (4,): ``[ax_cmd, ay_cmd, vz_cmd, yaw_rate_cmd]`` [m/s^2, m/s, rad/s].

One step of length ``dt`` (explicit Euler for position and velocity, exact
discretisation of the first-order lags)::

    a'   = a + alpha_a (a_cmd - a),          alpha_a = 1 - exp(-dt / tau_a)
    v_h' = v_h + dt (a - c_d |v_h| v_h)
    vz'  = vz + alpha_z (vz_cmd - vz),       alpha_z = 1 - exp(-dt / tau_z)
    p'   = p + dt v
    psi' = psi + dt yaw_rate_cmd
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..errors import ConfigError
from ..frames import wrap_angle
from .base import VehicleModel, register_planning_model
from .r50 import R50, R50Parameters, real_number


class RotorcraftPlanningParams(NamedTuple):
    """Compiled-side parameters of :class:`RotorcraftPlanningModel`."""

    dt: float  # s, MPC sample time
    alpha_accel: float  # 1, lag factor per step of the horizontal acceleration
    alpha_climb: float  # 1, lag factor per step of the vertical speed
    drag: float  # 1/m, quadratic horizontal drag per unit mass
    max_accel: float  # m/s^2, radius of the admissible horizontal acceleration disk
    max_climb: float  # m/s
    max_descent: float  # m/s (positive number)
    max_yaw_rate: float  # rad/s


@inline_kernel
def rotorcraft_step(p, x, u, out):
    """Eq. (1): ``out = f(x, u)`` for the planning rotorcraft (see module doc)."""
    vx = x[3]
    vy = x[4]
    speed = np.sqrt(vx * vx + vy * vy)
    out[0] = x[0] + p.dt * vx
    out[1] = x[1] + p.dt * vy
    out[2] = x[2] + p.dt * x[5]
    out[3] = vx + p.dt * (x[6] - p.drag * speed * vx)
    out[4] = vy + p.dt * (x[7] - p.drag * speed * vy)
    out[5] = x[5] + p.alpha_climb * (u[2] - x[5])
    out[6] = x[6] + p.alpha_accel * (u[0] - x[6])
    out[7] = x[7] + p.alpha_accel * (u[1] - x[7])
    out[8] = x[8] + p.dt * u[3]


@kernel
def rotorcraft_jacobians(p, x, u, A, B):
    """``A = df/dx`` (9, 9) and ``B = df/du`` (9, 4) of :func:`rotorcraft_step`."""
    A[:, :] = 0.0
    B[:, :] = 0.0
    for i in range(9):
        A[i, i] = 1.0
    A[0, 3] = p.dt
    A[1, 4] = p.dt
    A[2, 5] = p.dt
    vx = x[3]
    vy = x[4]
    speed = np.sqrt(vx * vx + vy * vy)
    # d(|v| v)/dv = |v| I + v v^T / |v|  (zero at v = 0)
    inv = 1.0 / speed if speed > 1e-12 else 0.0
    k = p.dt * p.drag
    A[3, 3] -= k * (speed + vx * vx * inv)
    A[3, 4] -= k * (vx * vy * inv)
    A[4, 3] -= k * (vx * vy * inv)
    A[4, 4] -= k * (speed + vy * vy * inv)
    A[3, 6] = p.dt
    A[4, 7] = p.dt
    A[5, 5] = 1.0 - p.alpha_climb
    A[6, 6] = 1.0 - p.alpha_accel
    A[7, 7] = 1.0 - p.alpha_accel
    B[5, 2] = p.alpha_climb
    B[6, 0] = p.alpha_accel
    B[7, 1] = p.alpha_accel
    B[8, 3] = p.dt


@inline_kernel
def rotorcraft_project(p, u):
    """Eq. (6): horizontal acceleration onto its disk, the rest onto their boxes."""
    norm = np.sqrt(u[0] * u[0] + u[1] * u[1])
    if norm > p.max_accel:
        scale = p.max_accel / norm
        u[0] *= scale
        u[1] *= scale
    u[2] = min(max(u[2], -p.max_descent), p.max_climb)
    u[3] = min(max(u[3], -p.max_yaw_rate), p.max_yaw_rate)


@inline_kernel
def rotorcraft_vjp(p, x, u, lam, gx, gu):
    """``gx = A^T lam`` (9,), ``gu = B^T lam`` (4,) using the sparsity of the Jacobians."""
    vx = x[3]
    vy = x[4]
    speed = np.sqrt(vx * vx + vy * vy)
    inv = 1.0 / speed if speed > 1e-12 else 0.0
    k = p.dt * p.drag
    a33 = 1.0 - k * (speed + vx * vx * inv)
    a34 = -k * (vx * vy * inv)
    a44 = 1.0 - k * (speed + vy * vy * inv)
    gx[0] = lam[0]
    gx[1] = lam[1]
    gx[2] = lam[2]
    gx[3] = p.dt * lam[0] + a33 * lam[3] + a34 * lam[4]
    gx[4] = p.dt * lam[1] + a34 * lam[3] + a44 * lam[4]
    gx[5] = p.dt * lam[2] + (1.0 - p.alpha_climb) * lam[5]
    gx[6] = p.dt * lam[3] + (1.0 - p.alpha_accel) * lam[6]
    gx[7] = p.dt * lam[4] + (1.0 - p.alpha_accel) * lam[7]
    gx[8] = lam[8]
    gu[0] = p.alpha_accel * lam[6]
    gu[1] = p.alpha_accel * lam[7]
    gu[2] = p.alpha_climb * lam[5]
    gu[3] = p.dt * lam[8]


VELOCITY_GAIN = 2.0  # 1/s, chosen: horizontal velocity error to acceleration command
HEADING_GAIN = 2.0  # 1/s, chosen: heading error to yaw-rate command
MIN_TRACK_SPEED = 0.5  # m/s: below it the nose holds its heading


@kernel
def rotorcraft_track_velocity(p, x, v, u):
    """Input (4,) steering toward the velocity ``v`` (3,) [m/s]: the drag that ``v`` meets
    plus ``VELOCITY_GAIN`` times the velocity error as horizontal acceleration, ``v_z`` as
    the climb command, and the nose turned toward the track (before saturation)."""
    speed = np.sqrt(v[0] * v[0] + v[1] * v[1])
    u[0] = p.drag * speed * v[0] + VELOCITY_GAIN * (v[0] - x[3])
    u[1] = p.drag * speed * v[1] + VELOCITY_GAIN * (v[1] - x[4])
    u[2] = v[2]
    u[3] = 0.0
    if speed > MIN_TRACK_SPEED:
        error = np.arctan2(v[1], v[0]) - x[8]
        while error >= np.pi:
            error -= 2.0 * np.pi
        while error < -np.pi:
            error += 2.0 * np.pi
        u[3] = HEADING_GAIN * error


@inline_kernel
def rotorcraft_expansion(p, x, u, vx, Vxx, gx, gu, Hxx, Huu, Hux, W):
    """Backward-pass products with the sparsity of A and B (registry kernel ``expansion``).

    Inlined into DDP's backward pass: called there once per step with eleven arrays, a
    separate kernel cost 8 % of the pass.

    ``gx = A^T vx``, ``gu = B^T vx``, ``Hxx = A^T Vxx A``, ``Huu = B^T Vxx B``,
    ``Hux = B^T Vxx A``; ``W`` (9, 9) scratch. A has 17 non-zeros, B has 4.
    """
    rotorcraft_vjp(p, x, u, vx, gx, gu)
    vxv = x[3]
    vyv = x[4]
    speed = np.sqrt(vxv * vxv + vyv * vyv)
    inv = 1.0 / speed if speed > 1e-12 else 0.0
    k = p.dt * p.drag
    a33 = 1.0 - k * (speed + vxv * vxv * inv)
    a34 = -k * (vxv * vyv * inv)
    a44 = 1.0 - k * (speed + vyv * vyv * inv)
    dt = p.dt
    ca = 1.0 - p.alpha_accel
    cz = 1.0 - p.alpha_climb
    for i in range(9):  # W = Vxx A, column by column of A
        W[i, 0] = Vxx[i, 0]
        W[i, 1] = Vxx[i, 1]
        W[i, 2] = Vxx[i, 2]
        W[i, 3] = dt * Vxx[i, 0] + a33 * Vxx[i, 3] + a34 * Vxx[i, 4]
        W[i, 4] = dt * Vxx[i, 1] + a34 * Vxx[i, 3] + a44 * Vxx[i, 4]
        W[i, 5] = dt * Vxx[i, 2] + cz * Vxx[i, 5]
        W[i, 6] = dt * Vxx[i, 3] + ca * Vxx[i, 6]
        W[i, 7] = dt * Vxx[i, 4] + ca * Vxx[i, 7]
        W[i, 8] = Vxx[i, 8]
    for c in range(9):  # Hxx = A^T W, Hux = B^T W
        Hxx[0, c] = W[0, c]
        Hxx[1, c] = W[1, c]
        Hxx[2, c] = W[2, c]
        Hxx[3, c] = dt * W[0, c] + a33 * W[3, c] + a34 * W[4, c]
        Hxx[4, c] = dt * W[1, c] + a34 * W[3, c] + a44 * W[4, c]
        Hxx[5, c] = dt * W[2, c] + cz * W[5, c]
        Hxx[6, c] = dt * W[3, c] + ca * W[6, c]
        Hxx[7, c] = dt * W[4, c] + ca * W[7, c]
        Hxx[8, c] = W[8, c]
        Hux[0, c] = p.alpha_accel * W[6, c]
        Hux[1, c] = p.alpha_accel * W[7, c]
        Hux[2, c] = p.alpha_climb * W[5, c]
        Hux[3, c] = dt * W[8, c]
    # B e_j = c_j e_{r_j}: (ax, ay, vz, r) drive rows (6, 7, 5, 8)
    rows = (6, 7, 5, 8)
    gains = (p.alpha_accel, p.alpha_accel, p.alpha_climb, dt)
    for a in range(4):
        for b in range(4):
            Huu[a, b] = gains[a] * gains[b] * Vxx[rows[a], rows[b]]


@inline_kernel
def rotorcraft_curvature(p, x, u, vx, Hxx, Huu, Hux):
    """Add the Hessian of ``vx^T f`` to ``Hxx`` (registry kernel ``curvature``): only the
    drag ``-k |v_h| v_h`` (``k = dt c_d``) is not affine, so only the horizontal-velocity
    block (states 3, 4) changes; ``Huu`` and ``Hux`` have no term."""
    vxv = x[3]
    vyv = x[4]
    speed = np.sqrt(vxv * vxv + vyv * vyv)
    if speed <= 1e-12:
        return  # at rest the second derivative of |v| v depends on the direction: none
    inv = 1.0 / speed
    inv3 = inv * inv * inv
    k = p.dt * p.drag
    # d2(|v| v_x)/dv2 = (3 vx / s - vx^3 / s^3, vy / s - vx^2 vy / s^3; ., vx / s - vx vy^2 / s^3)
    # and the same for |v| v_y with x and y exchanged
    sxx = vx[3] * (3.0 * vxv * inv - vxv * vxv * vxv * inv3) + \
        vx[4] * (vyv * inv - vyv * vxv * vxv * inv3)
    sxy = vx[3] * (vyv * inv - vxv * vxv * vyv * inv3) + \
        vx[4] * (vxv * inv - vyv * vyv * vxv * inv3)
    syy = vx[3] * (vxv * inv - vxv * vyv * vyv * inv3) + \
        vx[4] * (3.0 * vyv * inv - vyv * vyv * vyv * inv3)
    Hxx[3, 3] -= k * sxx
    Hxx[3, 4] -= k * sxy
    Hxx[4, 3] -= k * sxy
    Hxx[4, 4] -= k * syy


@inline_kernel
def rotorcraft_tangent(p, u, g, P, C):
    """Active constraints of eq. (6) at ``u`` for the gradient ``g`` (registry kernel ``tangent``).

    The acceleration disk ``|a| <= a_max`` is active when ``u`` lies on its rim
    and ``-g`` points outward (``g . n < 0``, ``n`` the outward normal). Its
    tangent is ``t`` (perpendicular to ``n``); its curvature term is
    ``mu (I - n n^T) / |a|`` with the multiplier estimate ``mu = -g . n``, so
    that ``t^T (H + C) t`` is the second derivative of the objective along the
    rim (the retraction is the radial projection). vz and the yaw rate are
    boxes: a component at a bound is fixed when ``-g`` pushes it outward.
    """
    # inlined into DDP's input QP, which calls it two or three times per step
    for a in range(4):
        for b in range(4):
            P[a, b] = 0.0
            C[a, b] = 0.0
    active = False
    norm = np.sqrt(u[0] * u[0] + u[1] * u[1])
    rim = norm >= p.max_accel * (1.0 - 1e-9) and norm > 0.0
    push = 0.0
    nx = 0.0
    ny = 0.0
    if rim:
        nx = u[0] / norm
        ny = u[1] / norm
        push = g[0] * nx + g[1] * ny
    if rim and push < 0.0:
        active = True
        P[0, 0] = 1.0 - nx * nx
        P[0, 1] = -nx * ny
        P[1, 0] = -nx * ny
        P[1, 1] = 1.0 - ny * ny
        curvature = -push / norm
        for a in range(2):
            for b in range(2):
                C[a, b] = curvature * P[a, b]
    else:
        P[0, 0] = 1.0
        P[1, 1] = 1.0
    bounds = ((-p.max_descent, p.max_climb), (-p.max_yaw_rate, p.max_yaw_rate))
    for i in range(2):
        j = 2 + i
        low, high = bounds[i]
        margin = 1e-9 * (high - low)
        if (u[j] <= low + margin and g[j] > 0.0) or (u[j] >= high - margin and g[j] < 0.0):
            active = True
        else:
            P[j, j] = 1.0
    return active


register_planning_model(
    RotorcraftPlanningParams,
    step=rotorcraft_step,
    jacobians=rotorcraft_jacobians,
    project=rotorcraft_project,
    vjp=rotorcraft_vjp,
    track_velocity=rotorcraft_track_velocity,
    expansion=rotorcraft_expansion,
    curvature=rotorcraft_curvature,
    tangent=rotorcraft_tangent,
)


MAX_MODEL_DT = 1.0
"""Longest sample time of the planning model [s] (the schema's ``planner.dt`` limit)."""


MAX_TRIM_POSITION = 1e9
"""Largest coordinate [m] :meth:`RotorcraftPlanningModel.trim` accepts."""
MAX_TRIM_SPEED = 1e4
"""Largest velocity component [m/s] :meth:`RotorcraftPlanningModel.trim` accepts (the
drag it balances grows with its square)."""


def _vector3(field: str, value, limit: float) -> np.ndarray:
    """``value`` as a finite (3,) float array with components within ``limit``, or
    :class:`ConfigError` naming ``field``."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raw = np.asarray(None)
    if raw.dtype.kind not in "iuf":
        raise ConfigError(field, f"must be 3 finite numbers, got {type(value).__name__}")
    if raw.shape != (3,):
        raise ConfigError(field, f"must be 3 finite numbers (shape (3,)), got shape "
                                 f"{raw.shape}")
    array = raw.astype(float)
    if not np.all(np.isfinite(array)):
        raise ConfigError(field, f"must be finite, got {array.tolist()}")
    if np.any(np.abs(array) > limit):
        raise ConfigError(field, f"components must be within +-{limit:g}, got "
                                 f"{array.tolist()}")
    return array


@dataclass(frozen=True)
class RotorcraftPlanningModel(VehicleModel):
    """R-50-class planning model (eq. 1) for a sample time ``dt`` [s]."""

    dt: float = 0.04
    vehicle: R50Parameters = field(default=R50)

    state_names = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "psi")
    state_units = ("m", "m", "m", "m/s", "m/s", "m/s", "m/s^2", "m/s^2", "rad")
    input_names = ("ax_cmd", "ay_cmd", "vz_cmd", "yaw_rate_cmd")
    input_units = ("m/s^2", "m/s^2", "m/s", "rad/s")
    position_index = (0, 1, 2)
    velocity_index = (3, 4, 5)
    heading_index = 8
    accel_inputs = (0, 1)  # ax_cmd, ay_cmd: the tie-break's lateral seed acts on these
    climb_input = 2  # vz_cmd
    input_groups = (0, 0, 1, 2)  # ax_cmd and ay_cmd share the acceleration disk of eq. (6)
    # R of eq. (5) per supervisor mode (chosen; the README's parameter table)
    input_weights = {"normal": (0.5, 0.5, 1.0, 0.5), "evasion": (0.02, 0.02, 0.05, 0.05)}
    # Q and R of the LQR gain of eq. (7) (chosen, Bryson-style; evade.control's doc)
    tracking_state_weights = (4.0, 4.0, 4.0, 1.0, 1.0, 1.0, 0.0625, 0.0625, 25.0)
    tracking_input_weights = (1.0 / 64.0, 1.0 / 64.0, 0.0625, 4.0)

    def __post_init__(self):
        dt = real_number("dt", self.dt)
        if not (math.isfinite(dt) and 0 < dt <= MAX_MODEL_DT):
            raise ConfigError("dt", f"must be a sample time in (0, {MAX_MODEL_DT:g}] s, "
                                    f"got {self.dt!r}")
        object.__setattr__(self, "dt", dt)
        if not isinstance(self.vehicle, R50Parameters):
            raise ConfigError("vehicle", f"must be an R50Parameters, got "
                                         f"{type(self.vehicle).__name__}")

    @property
    def params(self) -> RotorcraftPlanningParams:
        v = self.vehicle
        return RotorcraftPlanningParams(
            dt=float(self.dt),
            alpha_accel=float(1.0 - np.exp(-self.dt / v.accel_time_constant)),
            alpha_climb=float(1.0 - np.exp(-self.dt / v.climb_time_constant)),
            drag=float(v.drag_coefficient),
            max_accel=float(v.max_horizontal_accel),
            max_climb=float(v.max_climb_rate),
            max_descent=float(v.max_descent_rate),
            max_yaw_rate=float(v.max_yaw_rate),
        )

    @property
    def u_min(self) -> np.ndarray:
        v = self.vehicle
        a = v.max_horizontal_accel
        return np.array([-a, -a, -v.max_descent_rate, -v.max_yaw_rate])

    @property
    def u_max(self) -> np.ndarray:
        v = self.vehicle
        a = v.max_horizontal_accel
        return np.array([a, a, v.max_climb_rate, v.max_yaw_rate])

    def trim(self, position, velocity, heading: float | None = None):
        """Steady flight at ``velocity`` (3,) [m/s] from ``position`` (3,) [m].

        Returns ``(x, u)``: the state (9,) and the input (4,) that hold it.
        ``heading`` [rad] defaults to the course (the nose along the track).
        The input is not saturated (above the drag-limited speed it exceeds ``u_max``).

        Raises
        ------
        ConfigError
            naming ``position``, ``velocity`` or ``heading`` if one is not finite, not of
            shape (3,) (or a real number), or beyond :data:`MAX_TRIM_POSITION` /
            :data:`MAX_TRIM_SPEED`.
        """
        position = _vector3("position", position, MAX_TRIM_POSITION)
        velocity = _vector3("velocity", velocity, MAX_TRIM_SPEED)
        if heading is not None:
            heading = real_number("heading", heading)
            if not math.isfinite(heading):
                raise ConfigError("heading", f"must be finite [rad], got {heading!r}")
        if heading is None:
            heading = float(np.arctan2(velocity[1], velocity[0])) if np.hypot(
                velocity[0], velocity[1]) > 1e-9 else 0.0
        drag = self.vehicle.drag_coefficient
        speed = float(np.hypot(velocity[0], velocity[1]))
        a_h = drag * speed * velocity[:2]
        x = np.concatenate([position, velocity, a_h, [float(wrap_angle(heading))]])
        u = np.array([a_h[0], a_h[1], velocity[2], 0.0])
        return x, u

    def casadi_step(self, x, u):
        """Eq. (1) written with CasADi symbols (for the IPOPT reference)."""
        import casadi as ca

        p = self.params
        speed = ca.sqrt(x[3] ** 2 + x[4] ** 2 + 1e-12)
        return ca.vertcat(
            x[0] + p.dt * x[3],
            x[1] + p.dt * x[4],
            x[2] + p.dt * x[5],
            x[3] + p.dt * (x[6] - p.drag * speed * x[3]),
            x[4] + p.dt * (x[7] - p.drag * speed * x[4]),
            x[5] + p.alpha_climb * (u[2] - x[5]),
            x[6] + p.alpha_accel * (u[0] - x[6]),
            x[7] + p.alpha_accel * (u[1] - x[7]),
            x[8] + p.dt * u[3],
        )

    def casadi_input_constraints(self, u):
        """Admissible inputs as ``(expression, lower, upper)`` rows for IPOPT."""
        p = self.params
        return [
            (u[0] ** 2 + u[1] ** 2, -np.inf, p.max_accel**2),
            (u[2], -p.max_descent, p.max_climb),
            (u[3], -p.max_yaw_rate, p.max_yaw_rate),
        ]
