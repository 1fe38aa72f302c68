"""A fixed-wing aircraft: coordinated-turn planning model (eq. 1) and its point-mass plant.

Everything a fixed-wing host needs to fly through the model interface of
:mod:`evade.vehicles.base`: every parameter in one place
(:class:`FixedWingParameters`, each marked with its source or *chosen*), the
planning model (:class:`FixedWingPlanningModel`: kernels ``step``,
``jacobians``, ``project``, ``vjp``, ``track_velocity``) and the simulation plant
(:class:`FixedWingPlant`: a continuous-time point mass with its own autopilot,
wind and RK4, kernels ``advance``, ``output``, ``lift``).

Conventions. ENU frame of :mod:`evade.frames`, SI units. The bank angle ``phi``
is the roll angle of the FLU body axes (as in the R-50 plant): positive
right-wing-down, so a positive bank turns the aircraft to the right, i.e.
clockwise seen from above, and the course ``chi`` (counter-clockwise from east)
*decreases*: ``dchi/dt = -g tan(phi) / V``.

Planning model
--------------
State ``x`` (7,): ``[x, y, z, vx, vy, vz, phi]`` [m, m/s, rad]: position,
ground velocity (no wind in the planning model, so also the air velocity) and
bank. The horizontal speed ``V = |(vx, vy)|`` and course ``chi`` live in the
velocity; a fixed-wing aircraft has no heading independent of its track
(``heading_index = None``).

Input ``u`` (3,): ``[bank_cmd, speed_cmd, vz_cmd]`` [rad, m/s, m/s]: the
autopilot's roll (bank-hold), speed (autothrottle) and vertical-speed modes.

Each command is followed through a first-order lag whose rate is limited
smoothly: for a channel ``s`` with command ``c``, time constant ``tau`` and
rate limit ``r``, one step of length ``dt`` is::

    s' = s + r dt tanh(alpha (c - s) / (r dt)),     alpha = 1 - exp(-dt / tau)

Small errors follow the exact discretisation of the lag (``tanh(a) ~ a``);
large ones move at most ``r dt`` per step. Since ``|tanh(a)| <= |a|`` and
``alpha <= 1`` the state never overshoots its command, so the input boxes of
eq. (6) bound the states themselves: bank within ``+-max_bank``, horizontal
speed within ``[min_speed, max_speed]`` (the stall margin) and vertical speed
within ``[-max_descent, max_climb]``. The rate limits are the roll rate, the
longitudinal acceleration (``max_acceleration`` speeding up,
``max_deceleration`` slowing down) and the vertical acceleration.

One step (the turn uses the bank at the start of the step; the velocity is
rotated, so a turn keeps the speed exactly; positions by the trapezoidal rule)::

    theta = -dt g tan(phi) / V                       course change this step
    V'    = V + lag_V(speed_cmd - V)
    v_h'  = V' R(theta) v_h / V                      R(theta): rotation by theta
    vz'   = vz + lag_z(vz_cmd - vz)
    phi'  = phi + lag_phi(bank_cmd - phi)
    p'    = p + dt (v + v') / 2

A steady turn at bank ``phi`` therefore has the turn rate ``g tan(phi) / V`` and
the radius ``V^2 / (g tan(phi))`` (to ``O(theta^2)``: the trapezoidal points lie on a
circle of radius ``(V dt / 2) cot(theta / 2)``). The bank limit gives the turn-rate
limit ``g tan(max_bank) / V``.

Plant
-----
:class:`FixedWingPlant`: a 3-DOF point mass in the wind, state (10,)
``[x, y, z, vx, vy, vz, phi, p, n, T]`` [m, m/s, rad, rad/s, 1, m/s^2]: position,
ground velocity, bank, roll rate, load factor and thrust per unit mass.
Air velocity ``w = v - wind``, ``V_a = |w|``, unit ``t = w / V_a``, flight-path
angle ``gamma`` and air course ``chi`` from ``w``::

    dv/dt = (T - D) t + n g l - g e_z,   l = cos(phi) l0 + sin(phi) r
    l0 = (-sin(gamma) cos(chi), -sin(gamma) sin(chi), cos(gamma))   lift at zero bank
    r  = (sin(chi), -cos(chi), 0)                                     right wing
    D  = c_p V_a^2 + c_i (n g)^2 / V_a^2                              parabolic drag polar

The autopilot (inside the plant, continuous time) turns the planning input into
the controls, with second-order responses whose mean delays equal the planning
model's time constants:

1. roll: ``p_cmd = clip(k_phi (clip(bank_cmd) - phi), +-max_roll_rate)``,
   ``dp/dt = (p_cmd - p) / tau_p``, ``dphi/dt = p``;
2. vertical speed (inertial ``vz``): ``a_z = clip(k_z (vz_cmd - vz),
   +-max_vertical_accel)``, load-factor demand ``n_cmd = (g + a_z - (T - D) sin(gamma))
   / (g cos(phi) cos(gamma))`` within ``[n_min, n_max]``, ``dn/dt = (n_cmd - n) / tau_n``;
3. speed (horizontal *air* speed ``V_h``; the autothrottle does not know the wind):
   ``a_s = clip(k_V (speed_cmd - V_h), -max_deceleration, max_acceleration)``,
   ``T_cmd = clip(D + g sin(gamma) + a_s, 0, T_max)``, ``dT/dt = (T_cmd - T) / tau_T``.

Deliberate differences from the planning model: second-order responses,
hard limits instead of smooth ones, the thrust limit and the drag polar
(climb and acceleration performance depend on speed and load factor), the
load-factor limit, the turn rate ``g tan(phi) / V_a`` from the air speed, and wind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..errors import ConfigError, real_number
from ..frames import FEET_PER_MINUTE, GRAVITY, KNOT
from .base import (
    Plant,
    VehicleModel,
    register_continuous_dynamics,
    register_planning_model,
    register_plant,
)
from .integrators import rk4_advance


@dataclass(frozen=True)
class FixedWingParameters:
    """Physical parameters of a fixed-wing aircraft [SI units], each with its source.

    The defaults describe a generic twin turboprop (regional / business class)
    flying below 10,000 ft, the traffic of terminal-area encounters. Values
    marked *chosen* were picked as plausible for that class; nobody published
    them for this system.
    """

    min_speed: float = 58.5  # m/s, chosen: 1.3 x a clean stall speed of 45 m/s (87 kt)
    # (1.3 V_S is the classic reference-speed margin above the stall)
    max_speed: float = 250.0 * KNOT  # m/s (128.6), 14 CFR 91.117(a): 250 kt below 10,000 ft
    cruise_speed: float = 110.0  # m/s, chosen (214 kt): a terminal-area / low-altitude cruise
    max_bank: float = np.radians(30.0)  # rad, chosen: a usual autopilot bank limit (25-30 deg)
    bank_time_constant: float = 1.0  # s, chosen: roll-in lag of the bank-hold mode
    max_roll_rate: float = np.radians(10.0)  # rad/s, chosen
    speed_time_constant: float = 10.0  # s, chosen: autothrottle speed-mode lag
    max_acceleration: float = 1.0  # m/s^2, chosen: speeding up, thrust-limited
    max_deceleration: float = 1.0  # m/s^2, chosen: slowing down at idle
    max_climb_rate: float = 2000.0 * FEET_PER_MINUTE  # m/s (10.2), chosen
    max_descent_rate: float = 2500.0 * FEET_PER_MINUTE  # m/s (12.7), chosen
    climb_time_constant: float = 2.0  # s, chosen: vertical-speed mode lag
    max_vertical_accel: float = 0.25 * GRAVITY  # m/s^2, the 0.25 g of the TCAS II RA
    # pilot-response model (FAA, "Introduction to TCAS II Version 7.1"; Bendix/King CAS 67A guide)
    # plant only
    max_lift_to_drag: float = 14.0  # 1, chosen: (L/D)_max of the class
    min_drag_speed: float = 75.0  # m/s, chosen: speed of (L/D)_max (1.5 V_S)
    max_thrust: float = 2.3  # m/s^2, chosen: static thrust per unit mass (0.23 g)
    thrust_time_constant: float = 1.5  # s, chosen: engine / propeller-governor lag
    roll_mode_time_constant: float = 0.3  # s, chosen: roll-subsidence mode
    load_factor_time_constant: float = 0.5  # s, chosen: short-period / pitch response
    min_load_factor: float = 0.0  # 1, chosen: no negative-g manoeuvring with passengers
    max_load_factor: float = 2.5  # 1, 14 CFR 25.337(b): positive limit manoeuvring load factor

    @property
    def max_turn_rate(self) -> float:
        """Turn rate at the bank limit and cruise speed, g tan(max_bank) / V [rad/s]."""
        return GRAVITY * np.tan(self.max_bank) / self.cruise_speed

    @property
    def parasite_drag(self) -> float:
        """``c_p`` [1/m] of the drag polar: half of the minimum drag at ``min_drag_speed``."""
        return GRAVITY / (2.0 * self.max_lift_to_drag * self.min_drag_speed**2)

    @property
    def induced_drag(self) -> float:
        """``c_i`` [m] of the drag polar: equal parasite and induced drag at ``min_drag_speed``."""
        return self.parasite_drag * self.min_drag_speed**4 / GRAVITY**2


FIXED_WING = FixedWingParameters()
"""The default fixed-wing aircraft (a twin turboprop below 10,000 ft)."""


# ----------------------------------------------------------------------------------------
# planning model


class FixedWingPlanningParams(NamedTuple):
    """Compiled-side parameters of :class:`FixedWingPlanningModel` (SI units)."""

    dt: float  # s, MPC sample time
    gravity: float  # m/s^2
    alpha_bank: float  # 1, small-signal lag factor per step of the bank
    alpha_speed: float  # 1, of the horizontal speed
    alpha_climb: float  # 1, of the vertical speed
    bank_step: float  # rad, largest bank change per step (max_roll_rate dt)
    accel_step: float  # m/s, largest speed gain per step (max_acceleration dt)
    decel_step: float  # m/s, largest speed loss per step (max_deceleration dt)
    climb_step: float  # m/s, largest vertical-speed change per step (max_vertical_accel dt)
    max_bank: float  # rad
    min_speed: float  # m/s
    max_speed: float  # m/s
    max_climb: float  # m/s
    max_descent: float  # m/s (positive number)
    min_turn_speed: float  # m/s, numerical floor of V in the turn rate (far below min_speed)


@kernel
def _limited_lag(alpha, limit, error):
    """Smoothly rate-limited lag increment ``limit tanh(alpha error / limit)`` and its
    derivative with respect to ``error``."""
    s = math.tanh(alpha * error / limit)
    return limit * s, alpha * (1.0 - s * s)


@kernel
def _speed_lag(p, error):
    """The speed channel's increment and derivative (acceleration or deceleration limit)."""
    limit = p.accel_step if error >= 0.0 else p.decel_step
    return _limited_lag(p.alpha_speed, limit, error)


@kernel
def _horizontal(p, x, u):
    """The horizontal velocity update and its partial derivatives (shared by the kernels).

    Returns ``(vx', vy', J (2, 2) = dv_h'/dv_h, j_bank (2,) = dv_h'/dphi,
    j_speed (2,) = dv_h'/dspeed_cmd)``.
    """
    vx = x[3]
    vy = x[4]
    speed = math.sqrt(vx * vx + vy * vy)
    if speed > 1e-9:
        tx = vx / speed
        ty = vy / speed
        inv = 1.0 / speed
    else:  # no direction: take east, and no derivative of the direction
        tx = 1.0
        ty = 0.0
        inv = 0.0
    turn_speed = speed
    dturn = 1.0
    if speed < p.min_turn_speed:
        turn_speed = p.min_turn_speed
        dturn = 0.0
    tan_phi = math.tan(x[6])
    theta = -p.dt * p.gravity * tan_phi / turn_speed
    dtheta_dspeed = p.dt * p.gravity * tan_phi / (turn_speed * turn_speed) * dturn
    dtheta_dphi = -p.dt * p.gravity * (1.0 + tan_phi * tan_phi) / turn_speed
    increment, slope = _speed_lag(p, u[1] - speed)
    new_speed = speed + increment
    c = math.cos(theta)
    s = math.sin(theta)
    rtx = c * tx - s * ty  # R t
    rty = s * tx + c * ty
    drx = -s * tx - c * ty  # R' t
    dry = c * tx - s * ty
    out_x = new_speed * rtx
    out_y = new_speed * rty
    J = np.empty((2, 2))
    # d(V' R t)/dv = R t dV'/dV t^T + V' R' t dtheta/dV t^T + V' R (I - t t^T) / V
    dspeed = 1.0 - slope
    for a in range(2):
        rt = rtx if a == 0 else rty
        dr = drx if a == 0 else dry
        radial = rt * dspeed + new_speed * dr * dtheta_dspeed
        J[a, 0] = radial * tx
        J[a, 1] = radial * ty
    # R (I - t t^T) = R n n^T with n = (-ty, tx): R n = (-c ty - s tx, -s ty + c tx) = R' t
    k = new_speed * inv
    J[0, 0] += k * drx * (-ty)
    J[0, 1] += k * drx * tx
    J[1, 0] += k * dry * (-ty)
    J[1, 1] += k * dry * tx
    j_bank = np.empty(2)
    j_bank[0] = new_speed * drx * dtheta_dphi
    j_bank[1] = new_speed * dry * dtheta_dphi
    j_speed = np.empty(2)
    j_speed[0] = rtx * slope
    j_speed[1] = rty * slope
    return out_x, out_y, J, j_bank, j_speed


@kernel
def fixed_wing_step(p, x, u, out):
    """Eq. (1): ``out = f(x, u)`` (7,) for the fixed-wing planning model (module doc)."""
    vx_new, vy_new, _, _, _ = _horizontal(p, x, u)
    dvz, _ = _limited_lag(p.alpha_climb, p.climb_step, u[2] - x[5])
    dphi, _ = _limited_lag(p.alpha_bank, p.bank_step, u[0] - x[6])
    vz_new = x[5] + dvz
    half = 0.5 * p.dt
    out[0] = x[0] + half * (x[3] + vx_new)
    out[1] = x[1] + half * (x[4] + vy_new)
    out[2] = x[2] + half * (x[5] + vz_new)
    out[3] = vx_new
    out[4] = vy_new
    out[5] = vz_new
    out[6] = x[6] + dphi


@kernel
def fixed_wing_jacobians(p, x, u, A, B):
    """``A = df/dx`` (7, 7) and ``B = df/du`` (7, 3) of :func:`fixed_wing_step`."""
    _, _, J, j_bank, j_speed = _horizontal(p, x, u)
    _, slope_z = _limited_lag(p.alpha_climb, p.climb_step, u[2] - x[5])
    _, slope_phi = _limited_lag(p.alpha_bank, p.bank_step, u[0] - x[6])
    A[:, :] = 0.0
    B[:, :] = 0.0
    half = 0.5 * p.dt
    for i in range(3):
        A[i, i] = 1.0
    for a in range(2):
        for b in range(2):
            A[3 + a, 3 + b] = J[a, b]
            A[a, 3 + b] = half * J[a, b]
        A[a, 3 + a] += half
        A[3 + a, 6] = j_bank[a]
        A[a, 6] = half * j_bank[a]
        B[3 + a, 1] = j_speed[a]
        B[a, 1] = half * j_speed[a]
    A[5, 5] = 1.0 - slope_z
    A[2, 5] = half * (2.0 - slope_z)
    B[5, 2] = slope_z
    B[2, 2] = half * slope_z
    A[6, 6] = 1.0 - slope_phi
    B[6, 0] = slope_phi


@kernel
def fixed_wing_vjp(p, x, u, lam, gx, gu):
    """``gx = A^T lam`` (7,), ``gu = B^T lam`` (3,) using the sparsity of the Jacobians."""
    _, _, J, j_bank, j_speed = _horizontal(p, x, u)
    _, slope_z = _limited_lag(p.alpha_climb, p.climb_step, u[2] - x[5])
    _, slope_phi = _limited_lag(p.alpha_bank, p.bank_step, u[0] - x[6])
    half = 0.5 * p.dt
    # the horizontal velocity feeds both its own rows and the position rows (trapezoid)
    m0 = lam[3] + half * lam[0]
    m1 = lam[4] + half * lam[1]
    mz = lam[5] + half * lam[2]
    gx[0] = lam[0]
    gx[1] = lam[1]
    gx[2] = lam[2]
    gx[3] = half * lam[0] + J[0, 0] * m0 + J[1, 0] * m1
    gx[4] = half * lam[1] + J[0, 1] * m0 + J[1, 1] * m1
    gx[5] = half * lam[2] + (1.0 - slope_z) * mz
    gx[6] = j_bank[0] * m0 + j_bank[1] * m1 + (1.0 - slope_phi) * lam[6]
    gu[0] = slope_phi * lam[6]
    gu[1] = j_speed[0] * m0 + j_speed[1] * m1
    gu[2] = slope_z * mz


@kernel
def fixed_wing_project(p, u):
    """Eq. (6): each command onto its box (bank, the speed envelope, climb / descent)."""
    u[0] = min(max(u[0], -p.max_bank), p.max_bank)
    u[1] = min(max(u[1], p.min_speed), p.max_speed)
    u[2] = min(max(u[2], -p.max_descent), p.max_climb)


COURSE_GAIN = 0.5  # 1/s, chosen: course error to turn-rate demand of track_velocity
# (with the 1 s bank lag the course loop is damped at about 0.7: K tau = 1 / (4 zeta^2))
MIN_TRACK_SPEED = 1.0  # m/s: below it track_velocity holds the course


@kernel
def fixed_wing_track_velocity(p, x, v, u):
    """Input (3,) steering toward the velocity ``v`` (3,) [m/s] (before saturation): the
    speed command is ``|v_h|``, the climb command ``v_z``, and the bank that gives the
    turn rate ``COURSE_GAIN`` times the course error (``tan(bank) = -rate V / g``)."""
    desired = math.sqrt(v[0] * v[0] + v[1] * v[1])
    speed = math.sqrt(x[3] * x[3] + x[4] * x[4])
    u[1] = desired
    u[2] = v[2]
    u[0] = 0.0
    if desired > MIN_TRACK_SPEED and speed > MIN_TRACK_SPEED:
        error = math.atan2(v[1], v[0]) - math.atan2(x[4], x[3])
        while error >= math.pi:
            error -= 2.0 * math.pi
        while error < -math.pi:
            error += 2.0 * math.pi
        u[0] = math.atan(-COURSE_GAIN * error * speed / p.gravity)


@kernel
def fixed_wing_add_horizontal_accel(p, x, ax, ay, u):
    """Add a world-frame horizontal acceleration demand ``(ax, ay)`` [m/s^2] to the input
    ``u`` (3,) in place (before saturation): its lateral part as bank
    (``tan(d bank) = -a_left / g``, a push to the right banks right), its along-track
    part as a speed-command change of ``a_along speed_time_constant`` (the lag's
    small-signal gain). For callers that think in horizontal accelerations (the
    tie-break seed, potential fields)."""
    vx = x[3]
    vy = x[4]
    speed = math.sqrt(vx * vx + vy * vy)
    if speed < MIN_TRACK_SPEED:
        return
    tx = vx / speed
    ty = vy / speed
    along = ax * tx + ay * ty
    left = -ax * ty + ay * tx
    u[0] += math.atan(-left / p.gravity)
    time_constant = -p.dt / math.log(1.0 - p.alpha_speed)
    u[1] += along * time_constant


register_planning_model(
    FixedWingPlanningParams,
    step=fixed_wing_step,
    jacobians=fixed_wing_jacobians,
    project=fixed_wing_project,
    vjp=fixed_wing_vjp,
    track_velocity=fixed_wing_track_velocity,
    add_horizontal_accel=fixed_wing_add_horizontal_accel,
)


MIN_TURN_SPEED = 1.0  # m/s, numerical floor of V in the planning turn rate


def _positive(name: str, value) -> float:
    value = real_number(name, value)
    if not (np.isfinite(value) and value > 0.0):
        raise ConfigError(name, f"must be a positive finite number, got {value}")
    return value


def validate_fixed_wing(vehicle: FixedWingParameters) -> FixedWingParameters:
    """Check a :class:`FixedWingParameters` record; a bad field raises :class:`ConfigError`."""
    for name in ("min_speed", "max_speed", "cruise_speed", "max_bank", "bank_time_constant",
                 "max_roll_rate", "speed_time_constant", "max_acceleration",
                 "max_deceleration", "max_climb_rate", "max_descent_rate",
                 "climb_time_constant", "max_vertical_accel", "max_lift_to_drag",
                 "min_drag_speed", "max_thrust", "thrust_time_constant",
                 "roll_mode_time_constant", "load_factor_time_constant", "max_load_factor"):
        _positive(name, getattr(vehicle, name))
    if not vehicle.min_speed < vehicle.max_speed:
        raise ConfigError("min_speed", f"must be below max_speed ({vehicle.max_speed} m/s)")
    if not vehicle.min_speed <= vehicle.cruise_speed <= vehicle.max_speed:
        raise ConfigError("cruise_speed", "must lie within [min_speed, max_speed]")
    if not vehicle.max_bank < np.radians(80.0):
        raise ConfigError("max_bank", "must be below 80 deg")
    if not 0.0 <= vehicle.min_load_factor < 1.0 < vehicle.max_load_factor:
        raise ConfigError("max_load_factor", "need 0 <= min_load_factor < 1 < max_load_factor")
    for lag, inner in (("bank_time_constant", "roll_mode_time_constant"),
                       ("climb_time_constant", "load_factor_time_constant"),
                       ("speed_time_constant", "thrust_time_constant")):
        if not getattr(vehicle, lag) > getattr(vehicle, inner):
            raise ConfigError(lag, f"must exceed {inner} (the plant's inner lag: the "
                                   f"autopilot loop would be poorly damped)")
    return vehicle


@dataclass(frozen=True)
class FixedWingPlanningModel(VehicleModel):
    """Fixed-wing planning model (eq. 1; module doc) for a sample time ``dt`` [s].

    Parameters
    ----------
    dt : float
        MPC sample time [s]. A 100 m/s aircraft needs tens of seconds of
        preview, so steps of 0.25-1 s are the intended use (see
        :mod:`evade.vehicles.presets`).
    vehicle : FixedWingParameters
    """

    dt: float = 0.5
    vehicle: FixedWingParameters = field(default=FIXED_WING)

    state_names = ("x", "y", "z", "vx", "vy", "vz", "bank")
    state_units = ("m", "m", "m", "m/s", "m/s", "m/s", "rad")
    input_names = ("bank_cmd", "speed_cmd", "vz_cmd")
    input_units = ("rad", "m/s", "m/s")
    position_index = (0, 1, 2)
    velocity_index = (3, 4, 5)
    heading_index = None  # the nose follows the track: no independent heading state
    # The inputs are path-frame autopilot modes, not world-frame accelerations. The pair
    # names the lateral (bank) and along-track (speed) inputs; a caller holding a world
    # horizontal acceleration (the tie-break's right-turn seed) must convert it with
    # fixed_wing_add_horizontal_accel: a push to the right is a right bank.
    accel_inputs = (0, 1)
    input_frame = "path"  # the rotorcraft's accel_inputs are world-frame ("world")
    climb_input = 2  # vz_cmd
    input_groups = (0, 1, 2)  # three independent boxes (eq. 6)
    # R of eq. (5) per supervisor mode (chosen, Bryson-style 1 / acceptable^2: NORMAL bank
    # 0.1 rad, speed 2 m/s, vz 1 m/s; EVASION bank 0.5 rad, speed 10 m/s, vz 5 m/s)
    input_weights = {"normal": (100.0, 0.25, 1.0), "evasion": (4.0, 0.01, 0.04)}
    # Q and R of the LQR gain of eq. (7) (chosen, Bryson-style per control period:
    # position 20 m, velocity 2 m/s, bank 0.2 rad; bank_cmd 0.3 rad, speed 5 m/s, vz 3 m/s)
    tracking_state_weights = (1.0 / 400, 1.0 / 400, 1.0 / 400, 0.25, 0.25, 0.25, 25.0)
    tracking_input_weights = (1.0 / 0.09, 1.0 / 25.0, 1.0 / 9.0)

    def __post_init__(self):
        _positive("dt", self.dt)
        validate_fixed_wing(self.vehicle)

    @property
    def params(self) -> FixedWingPlanningParams:
        v = self.vehicle
        dt = float(self.dt)
        return FixedWingPlanningParams(
            dt=dt,
            gravity=float(GRAVITY),
            alpha_bank=float(1.0 - np.exp(-dt / v.bank_time_constant)),
            alpha_speed=float(1.0 - np.exp(-dt / v.speed_time_constant)),
            alpha_climb=float(1.0 - np.exp(-dt / v.climb_time_constant)),
            bank_step=float(v.max_roll_rate * dt),
            accel_step=float(v.max_acceleration * dt),
            decel_step=float(v.max_deceleration * dt),
            climb_step=float(v.max_vertical_accel * dt),
            max_bank=float(v.max_bank),
            min_speed=float(v.min_speed),
            max_speed=float(v.max_speed),
            max_climb=float(v.max_climb_rate),
            max_descent=float(v.max_descent_rate),
            min_turn_speed=float(MIN_TURN_SPEED),
        )

    @property
    def u_min(self) -> np.ndarray:
        v = self.vehicle
        return np.array([-v.max_bank, v.min_speed, -v.max_descent_rate])

    @property
    def u_max(self) -> np.ndarray:
        v = self.vehicle
        return np.array([v.max_bank, v.max_speed, v.max_climb_rate])

    def turn_rate(self, speed: float, bank: float) -> float:
        """Course rate [rad/s] of a steady coordinated turn at ``speed`` [m/s] and ``bank``
        [rad] (negative: a right turn for a positive bank)."""
        return float(-GRAVITY * np.tan(bank) / speed)

    def trim(self, position, velocity, heading: float | None = None):
        """Steady straight flight at ``velocity`` (3,) [m/s] from ``position`` (3,) [m].

        Returns ``(x (7,), u (3,))`` with ``u = [0, |v_h|, v_z]``. ``heading`` is
        accepted for interface compatibility and must be None or the course.

        Raises
        ------
        ConfigError
            If the horizontal speed is outside ``[min_speed, max_speed]`` or the
            vertical speed outside ``[-max_descent_rate, max_climb_rate]`` (no
            steady flight there).
        """
        position = np.asarray(position, dtype=float).reshape(3)
        velocity = np.asarray(velocity, dtype=float).reshape(3)
        v = self.vehicle
        speed = float(np.hypot(velocity[0], velocity[1]))
        tolerance = 1e-9 * v.max_speed
        if not v.min_speed - tolerance <= speed <= v.max_speed + tolerance:
            raise ConfigError("velocity", f"horizontal speed {speed:.2f} m/s is outside the "
                                          f"flight envelope [{v.min_speed:.1f}, "
                                          f"{v.max_speed:.1f}] m/s")
        if not -v.max_descent_rate <= velocity[2] <= v.max_climb_rate:
            raise ConfigError("velocity", f"vertical speed {velocity[2]:.2f} m/s is outside "
                                          f"[-{v.max_descent_rate:.1f}, "
                                          f"{v.max_climb_rate:.1f}] m/s")
        if heading is not None and speed > 0 and abs(
                (heading - np.arctan2(velocity[1], velocity[0]) + np.pi) % (2 * np.pi)
                - np.pi) > 1e-6:
            raise ConfigError("heading", "a fixed-wing aircraft flies along its course")
        x = np.concatenate([position, velocity, [0.0]])
        u = np.array([0.0, speed, velocity[2]])
        return x, u

    def casadi_step(self, x, u):
        """Eq. (1) written with CasADi symbols (for the IPOPT reference)."""
        import casadi as ca

        p = self.params

        def lag(alpha, limit, error):
            return limit * ca.tanh(alpha * error / limit)

        speed = ca.sqrt(x[3] ** 2 + x[4] ** 2 + 1e-12)
        tx = x[3] / speed
        ty = x[4] / speed
        theta = -p.dt * p.gravity * ca.tan(x[6]) / ca.fmax(speed, p.min_turn_speed)
        error = u[1] - speed
        limit = ca.if_else(error >= 0, p.accel_step, p.decel_step)
        new_speed = speed + lag(p.alpha_speed, limit, error)
        vx = new_speed * (ca.cos(theta) * tx - ca.sin(theta) * ty)
        vy = new_speed * (ca.sin(theta) * tx + ca.cos(theta) * ty)
        vz = x[5] + lag(p.alpha_climb, p.climb_step, u[2] - x[5])
        half = 0.5 * p.dt
        return ca.vertcat(
            x[0] + half * (x[3] + vx),
            x[1] + half * (x[4] + vy),
            x[2] + half * (x[5] + vz),
            vx,
            vy,
            vz,
            x[6] + lag(p.alpha_bank, p.bank_step, u[0] - x[6]),
        )

    def casadi_input_constraints(self, u):
        """Admissible inputs as ``(expression, lower, upper)`` rows for IPOPT."""
        p = self.params
        return [
            (u[0], -p.max_bank, p.max_bank),
            (u[1], p.min_speed, p.max_speed),
            (u[2], -p.max_descent, p.max_climb),
        ]


# ----------------------------------------------------------------------------------------
# plant

FIXED_WING_STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "bank", "roll_rate",
                          "load_factor", "thrust")
FIXED_WING_STATE_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad/s", "1", "m/s^2")
MIN_AIR_SPEED = 1.0  # m/s, numerical floor of the air speed in the plant
MIN_LIFT_COSINE = 0.1  # 1, floor of cos(phi) cos(gamma) in the load-factor demand


class FixedWingPlantParams(NamedTuple):
    """Compiled-side parameters of :class:`FixedWingPlant` (SI units)."""

    dt_control: float  # s, control period (one advance)
    substeps: int  # 1, RK4 substeps per control period
    gravity: float  # m/s^2
    parasite_drag: float  # 1/m, c_p
    induced_drag: float  # m, c_i
    max_thrust: float  # m/s^2
    thrust_lag: float  # s, tau_T
    k_speed: float  # 1/s, autothrottle gain on the horizontal air-speed error
    max_acceleration: float  # m/s^2, autothrottle acceleration limit
    max_deceleration: float  # m/s^2
    max_bank: float  # rad, the autopilot's bank limit
    k_bank: float  # 1/s, bank error to roll-rate demand
    max_roll_rate: float  # rad/s
    roll_lag: float  # s, tau_p
    k_climb: float  # 1/s, vertical-speed error to vertical-acceleration demand
    max_vertical_accel: float  # m/s^2
    load_factor_lag: float  # s, tau_n
    min_load_factor: float  # 1
    max_load_factor: float  # 1


@kernel
def _air_frame(w0, w1, w2):
    """Air speed, and the sines / cosines of the flight-path angle and the air course."""
    speed_h = math.sqrt(w0 * w0 + w1 * w1)
    speed = math.sqrt(speed_h * speed_h + w2 * w2)
    if speed < MIN_AIR_SPEED:
        speed = MIN_AIR_SPEED
    if speed_h > 1e-9:
        cchi = w0 / speed_h
        schi = w1 / speed_h
    else:
        cchi = 1.0
        schi = 0.0
    return speed, speed_h, w2 / speed, speed_h / speed, cchi, schi


@kernel
def _drag(p, speed, load_factor):
    """Drag per unit mass [m/s^2] of the parabolic polar."""
    lift = load_factor * p.gravity
    return p.parasite_drag * speed * speed + p.induced_drag * lift * lift / (speed * speed)


@inline_kernel
def fixed_wing_derivative(p, x, u, wind, xdot):
    """``xdot[:] = dx/dt`` (10,) of the fixed-wing plant with its autopilot (module doc).

    ``x`` (10,) plant state, ``u`` (3,) planning input [rad, m/s, m/s], ``wind`` (3,) [m/s].
    """
    w0 = x[3] - wind[0]
    w1 = x[4] - wind[1]
    w2 = x[5] - wind[2]
    speed, speed_h, sgam, cgam, cchi, schi = _air_frame(w0, w1, w2)
    phi = x[6]
    roll_rate = x[7]
    load = x[8]
    thrust = x[9]
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    drag = _drag(p, speed, load)
    along = (thrust - drag) / speed  # (T - D) t = along * w
    lift = load * p.gravity
    # lift direction: cos(phi) l0 + sin(phi) r
    l0 = -sgam * cchi * cphi + sphi * schi
    l1 = -sgam * schi * cphi - sphi * cchi
    l2 = cgam * cphi
    xdot[0] = x[3]
    xdot[1] = x[4]
    xdot[2] = x[5]
    xdot[3] = along * w0 + lift * l0
    xdot[4] = along * w1 + lift * l1
    xdot[5] = along * w2 + lift * l2 - p.gravity

    # autopilot: roll
    bank_cmd = min(max(u[0], -p.max_bank), p.max_bank)
    rate_cmd = min(max(p.k_bank * (bank_cmd - phi), -p.max_roll_rate), p.max_roll_rate)
    xdot[6] = roll_rate
    xdot[7] = (rate_cmd - roll_rate) / p.roll_lag
    # vertical speed through the load factor
    a_z = min(max(p.k_climb * (u[2] - x[5]), -p.max_vertical_accel), p.max_vertical_accel)
    lift_cosine = max(cphi * cgam, MIN_LIFT_COSINE)
    load_cmd = (p.gravity + a_z - (thrust - drag) * sgam) / (p.gravity * lift_cosine)
    load_cmd = min(max(load_cmd, p.min_load_factor), p.max_load_factor)
    xdot[8] = (load_cmd - load) / p.load_factor_lag
    # autothrottle on the horizontal air speed
    a_s = min(max(p.k_speed * (u[1] - speed_h), -p.max_deceleration), p.max_acceleration)
    thrust_cmd = min(max(drag + p.gravity * sgam + a_s, 0.0), p.max_thrust)
    xdot[9] = (thrust_cmd - thrust) / p.thrust_lag


@kernel
def fixed_wing_advance(p, x, u, wind, out):
    """One control period ``p.dt_control`` of RK4 in ``p.substeps`` substeps."""
    rk4_advance(p, x, u, wind, p.dt_control, p.substeps, out)


@kernel
def fixed_wing_output(p, x, y):
    """Planning coordinates (7,) ``[x, y, z, vx, vy, vz, bank]`` of the plant state (10,)."""
    for i in range(7):
        y[i] = x[i]


@kernel
def fixed_wing_lift(p, y, x):
    """Trim plant state (10,) consistent with the planning state ``y`` (7,), still air:
    zero roll rate, the load factor ``cos(gamma) / cos(phi)`` of a coordinated turn that
    holds the flight-path angle, and the thrust that holds the speed (thrust-limited)."""
    for i in range(7):
        x[i] = y[i]
    speed, _, sgam, cgam, _, _ = _air_frame(y[3], y[4], y[5])
    load = cgam / max(math.cos(y[6]), MIN_LIFT_COSINE)
    load = min(max(load, p.min_load_factor), p.max_load_factor)
    x[7] = 0.0
    x[8] = load
    x[9] = min(max(_drag(p, speed, load) + p.gravity * sgam, 0.0), p.max_thrust)


register_continuous_dynamics(FixedWingPlantParams, derivative=fixed_wing_derivative)
register_plant(FixedWingPlantParams, advance=fixed_wing_advance, output=fixed_wing_output,
               lift=fixed_wing_lift)


def fixed_wing_plant_params(vehicle: FixedWingParameters = FIXED_WING,
                            dt_control: float = 0.5, substeps: int = 10
                            ) -> FixedWingPlantParams:
    """Build the :class:`FixedWingPlantParams` of ``vehicle``.

    The autopilot gains give each channel the planning model's mean delay: a loop
    ``k (c - s)`` closed around an inner lag ``tau_inner`` (roll mode, load factor,
    thrust) has the response ``k / (tau_inner s^2 + s + k)``, of mean delay ``1 / k``, so
    ``k = 1 / tau_planning`` (damping ``1 / (2 sqrt(k tau_inner))``: 0.91 roll, 1.0
    vertical, 1.29 speed with the defaults).
    """
    validate_fixed_wing(vehicle)
    _positive("dt_control", dt_control)
    if int(substeps) < 1:
        raise ConfigError("substeps", f"must be >= 1, got {substeps}")
    v = vehicle
    return FixedWingPlantParams(
        dt_control=float(dt_control),
        substeps=int(substeps),
        gravity=float(GRAVITY),
        parasite_drag=float(v.parasite_drag),
        induced_drag=float(v.induced_drag),
        max_thrust=float(v.max_thrust),
        thrust_lag=float(v.thrust_time_constant),
        k_speed=float(1.0 / v.speed_time_constant),
        max_acceleration=float(v.max_acceleration),
        max_deceleration=float(v.max_deceleration),
        max_bank=float(v.max_bank),
        k_bank=float(1.0 / v.bank_time_constant),
        max_roll_rate=float(v.max_roll_rate),
        roll_lag=float(v.roll_mode_time_constant),
        k_climb=float(1.0 / v.climb_time_constant),
        max_vertical_accel=float(v.max_vertical_accel),
        load_factor_lag=float(v.load_factor_time_constant),
        min_load_factor=float(v.min_load_factor),
        max_load_factor=float(v.max_load_factor),
    )


@dataclass(frozen=True)
class FixedWingPlant(Plant):
    """The fixed-wing simulation plant (module doc), paired with ``planning``.

    One :meth:`advance` is one control period ``planning.dt`` [s] (or
    ``dt_control`` if given), integrated by RK4 in ``substeps`` substeps.
    """

    planning: FixedWingPlanningModel = field(default_factory=FixedWingPlanningModel)
    substeps: int = 10
    dt_control: float | None = None
    params: FixedWingPlantParams = field(init=False, repr=False, compare=False)

    n_states = 10
    state_names = FIXED_WING_STATE_NAMES
    state_units = FIXED_WING_STATE_UNITS

    def __post_init__(self):
        dt = self.planning.dt if self.dt_control is None else self.dt_control
        object.__setattr__(self, "params", fixed_wing_plant_params(
            self.planning.vehicle, dt_control=dt, substeps=self.substeps))

    @property
    def vehicle(self) -> FixedWingParameters:
        return self.planning.vehicle

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.params.dt_control
