"""Simulation plants: the vehicle the tracking law of eq. (7) actually flies.

Two plants implement the plant interface of :mod:`evade.vehicles.base`:

:class:`R50Plant`
    A higher-fidelity R-50-class helicopter (15 states, continuous time,
    integrated by RK4) with its own inner stabilising autopilot. Its input is
    the planning input ``u = [ax_cmd, ay_cmd, vz_cmd, yaw_rate_cmd]``
    [m/s^2, m/s^2, m/s, rad/s], so the planning model of
    :mod:`evade.vehicles.planning` approximates it (deliberately not exactly).
:class:`MatchedPlant`
    The planning model itself (model error zero), for tests and ablations.

R-50 plant state ``x`` (15,), ENU world frame, body axes FLU (x forward,
y left, z up), ZYX Euler angles ``R = Rz(yaw) Ry(pitch) Rx(roll)``::

    [x, y, z,          position [m]
     vx, vy, vz,       velocity [m/s]
     roll, pitch, yaw, Euler angles [rad]
     p, q, r,          body angular rates [rad/s]
     a1, b1,           longitudinal / lateral rotor flapping (TPP tilt) [rad]
     thrust]           rotor thrust per unit mass [m/s^2]

Thrust direction ``R e3 = [c_psi s_theta c_phi + s_psi s_phi,
s_psi s_theta c_phi - c_psi s_phi, c_theta c_phi]``: positive pitch (nose down
in FLU) accelerates forward, positive roll (right side down) to the right.
Flapping signs: ``a1 > 0`` tilts the tip-path plane forward and pitches the
body nose-down (``q > 0``); ``b1 > 0`` tilts it right and rolls right (``p > 0``).

Dynamics (continuous time)::

    dp/dt   = v
    dv/dt   = T R e3 - g e3 - D(v - wind)
              D: horizontal  c_d |v_rel,h| v_rel,h,  vertical  c_v v_rel,z
    Euler kinematics (full, ZYX) from the body rates (p, q, r)
    dp/dt   = L_b b1 - d p + (I_yy - I_zz)/I_xx q r
    dq/dt   = M_a a1 - d q + (I_zz - I_xx)/I_yy p r
    dr/dt   = (r_des - r) / tau_r
    da1/dt  = (a1_cmd - a1) / tau_f,   db1/dt = (b1_cmd - b1) / tau_f
    dT/dt   = (T_des - T) / tau_T

with ``L_b = K_beta / I_xx`` and ``M_a = K_beta / I_yy`` (rotor moment
stiffness over inertia) and ``d`` the quasi-steady rotor + fuselage rate
damping. The thrust acts along the body z axis (the small extra tilt of the
thrust with the tip-path plane is neglected).

Inner autopilot (part of the vehicle, continuous time):

1. Desired specific force ``f_des = [ax_cmd, ay_cmd, g + k_v (vz_cmd - vz) + c_v vz]``
   (the vertical drag compensation uses the ground-referenced ``vz``: the
   autopilot does not know the wind). Its horizontal part is limited to
   ``f_z tan(max_tilt)`` (the tilt limit).
2. Desired attitude in the heading frame ``f_h = Rz(-psi) f_des``:
   ``roll_des = asin(-f_h2 / |f|)``, ``pitch_des = atan2(f_h1, f_h3)``.
3. Cyclic (flapping) commands, PD on the attitude error, saturated at
   ``MAX_FLAP``: ``a1_cmd = k_th (pitch_des - pitch) - k_q q`` (and the same
   for roll with the roll-axis gains).
4. Collective: ``T_des = f_z / (c_theta c_phi)`` (tilt-compensated, so the
   vertical channel is decoupled from the tilt), limited to
   ``[0, MAX_THRUST_TO_WEIGHT g]``.
5. Yaw: ``r_des`` such that the Euler yaw rate equals ``yaw_rate_cmd``.

The PD gains are placed so that each tilt axis (linearised, small angles) has
the closed-loop characteristic polynomial ``(s + sigma)(s^2 + 2 zeta w s + w^2)``
with ``zeta = ATTITUDE_DAMPING_RATIO`` and the *mean delay* ``1/sigma + 2 zeta/w``
equal to ``R50.accel_time_constant``: the horizontal acceleration then follows
a step in ``ax_cmd`` without overshoot, reaching 63 % at about 0.26 s and 95 %
at about 0.56 s (the planning model's first-order lag: 0.25 s and 0.75 s).
The sum of the three poles is fixed at ``1/tau_f + d`` by the plant, which is
why the rate damping ``d`` must be large enough for the target to be reachable
(with ``d = 0`` a well-damped PD loop cannot be faster than about 0.7 s).
Large steps are slower because the flapping command saturates at ``MAX_FLAP``
(a 4 m/s^2 step: 63 % at about 0.31 s). The vertical channel, ``k_v =
1 / R50.climb_time_constant`` behind the thrust lag, has the planning model's
mean delay (0.3 s) and reaches 63 % at about 0.36 s.

Differences from the planning model (deliberate): third-order attitude
response instead of a first-order acceleration lag, a second-order vertical
response, wind, thrust and flapping limits, a tilt limit that depends on the
vertical force, and roll/pitch/yaw coupling through the Euler kinematics and
the gyroscopic terms.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .._jit import inline_kernel, kernel
from ..frames import GRAVITY
from .base import (
    Plant,
    VehicleModel,
    model_step,
    register_continuous_dynamics,
    register_plant,
)
from .integrators import rk4_advance
from .planning import RotorcraftPlanningModel, RotorcraftPlanningParams
from .r50 import R50, R50Parameters

# --- chosen constants (no public source for the R-50; plausible for the class) ---
ROTOR_MOMENT_STIFFNESS = 1000.0  # N m/rad, chosen: hub spring + thrust x hub offset
# (gives M_a = 118 1/s^2 in pitch and L_b = 286 1/s^2 in roll with R50.inertia)
BODY_RATE_DAMPING = 20.0  # 1/s, chosen: quasi-steady rotor + fuselage damping of p and q
MAX_FLAP = 0.35  # rad, chosen: cyclic / flapping travel limit (20 deg)
YAW_RATE_TIME_CONSTANT = 0.10  # s, chosen: tail rotor + heading-hold gyro lag
MAX_THRUST_TO_WEIGHT = 1.6  # 1, chosen: rotor thrust limit over weight
ATTITUDE_DAMPING_RATIO = 0.7  # 1, chosen: damping of the oscillatory attitude-loop pair
MIN_COS_TILT = 0.5  # 1, chosen: floor of c_theta c_phi in the collective tilt compensation

# State names and units of the R-50 plant.
R50_STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw",
                   "p", "q", "r", "a1", "b1", "thrust")
R50_STATE_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad",
                   "rad/s", "rad/s", "rad/s", "rad", "rad", "m/s^2")


class R50PlantParams(NamedTuple):
    """Compiled-side parameters of :class:`R50Plant` (SI units)."""

    dt_control: float  # s, control period (one advance)
    substeps: int  # 1, RK4 substeps per control period
    gravity: float  # m/s^2
    drag: float  # 1/m, quadratic horizontal drag per unit mass (R50.drag_coefficient)
    vertical_drag: float  # 1/s, linear vertical damping per unit mass (R50.vertical_drag)
    max_tilt: float  # rad, tilt limit of the autopilot (R50.max_tilt)
    tan_max_tilt: float  # 1
    max_thrust: float  # m/s^2, thrust-per-mass limit
    k_climb: float  # 1/s, vertical-speed gain of the autopilot (1 / R50.climb_time_constant)
    rotor_lag: float  # s, flapping lag tau_f (R50.rotor_lag)
    thrust_lag: float  # s, thrust lag tau_T (R50.thrust_time_constant)
    yaw_lag: float  # s, yaw-rate lag tau_r
    roll_moment: float  # 1/s^2, L_b = K_beta / I_xx
    pitch_moment: float  # 1/s^2, M_a = K_beta / I_yy
    rate_damping: float  # 1/s, d
    gyro_roll: float  # 1, (I_yy - I_zz) / I_xx
    gyro_pitch: float  # 1, (I_zz - I_xx) / I_yy
    k_roll: float  # rad/rad, roll attitude gain (b1_cmd per roll error)
    k_p: float  # rad/(rad/s), roll-rate gain
    k_pitch: float  # rad/rad, pitch attitude gain (a1_cmd per pitch error)
    k_q: float  # rad/(rad/s), pitch-rate gain
    max_flap: float  # rad, flapping command limit
    min_cos_tilt: float  # 1


@kernel
def _tilt_limited(p, f0, f1, f2):
    """The specific force ``(f0, f1, f2)`` with its horizontal part limited to
    ``max(f2, 0) tan(max_tilt)`` (autopilot tilt limit) [m/s^2]."""
    limit = max(f2, 0.0) * p.tan_max_tilt
    norm_h = math.sqrt(f0 * f0 + f1 * f1)
    if norm_h > limit:
        scale = limit / norm_h if norm_h > 0.0 else 0.0
        f0 *= scale
        f1 *= scale
    return f0, f1, f2


@kernel
def _attitude_from_force(f0, f1, f2, yaw):
    """Autopilot step 2: (roll, pitch) [rad] aligning ``R e3`` with the force."""
    c = math.cos(yaw)
    s = math.sin(yaw)
    h1 = c * f0 + s * f1
    h2 = -s * f0 + c * f1
    norm = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    if norm < 1e-9:
        return 0.0, 0.0
    ratio = min(max(-h2 / norm, -1.0), 1.0)
    return math.asin(ratio), math.atan2(h1, f2)


@kernel
def _clip(value, limit):
    return min(max(value, -limit), limit)


@kernel
def thrust_direction(phi, theta, psi):
    """World direction ``R e3`` of the rotor thrust for ZYX Euler angles [rad]."""
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    sth = math.sin(theta)
    cpsi = math.cos(psi)
    spsi = math.sin(psi)
    return (cpsi * sth * cphi + spsi * sphi, spsi * sth * cphi - cpsi * sphi,
            math.cos(theta) * cphi)


@inline_kernel
def r50_derivative(p, x, u, wind, xdot):
    """``xdot[:] = dx/dt`` (15,) of the R-50 plant with its autopilot (module doc).

    ``x`` (15,) plant state, ``u`` (4,) planning input [m/s^2, m/s^2, m/s, rad/s],
    ``wind`` (3,) [m/s].
    """
    vx = x[3]
    vy = x[4]
    vz = x[5]
    phi = x[6]
    theta = x[7]
    psi = x[8]
    rp = x[9]
    rq = x[10]
    rr = x[11]
    a1 = x[12]
    b1 = x[13]
    thrust = x[14]
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    cth = math.cos(theta)
    sth = math.sin(theta)

    # Translational dynamics.
    e0, e1, e2 = thrust_direction(phi, theta, psi)
    rx = vx - wind[0]
    ry = vy - wind[1]
    rz = vz - wind[2]
    air_h = math.sqrt(rx * rx + ry * ry)
    xdot[0] = vx
    xdot[1] = vy
    xdot[2] = vz
    xdot[3] = thrust * e0 - p.drag * air_h * rx
    xdot[4] = thrust * e1 - p.drag * air_h * ry
    xdot[5] = thrust * e2 - p.gravity - p.vertical_drag * rz

    # Euler kinematics (ZYX).
    tth = sth / cth
    xdot[6] = rp + (rq * sphi + rr * cphi) * tth
    xdot[7] = rq * cphi - rr * sphi
    xdot[8] = (rq * sphi + rr * cphi) / cth

    # Autopilot.
    f0, f1, f2 = _tilt_limited(p, u[0], u[1],
                               p.gravity + p.k_climb * (u[2] - vz) + p.vertical_drag * vz)
    phi_des, theta_des = _attitude_from_force(f0, f1, f2, psi)
    a1_cmd = _clip(p.k_pitch * (theta_des - theta) - p.k_q * rq, p.max_flap)
    b1_cmd = _clip(p.k_roll * (phi_des - phi) - p.k_p * rp, p.max_flap)
    thrust_des = f2 / max(e2, p.min_cos_tilt)
    thrust_des = min(max(thrust_des, 0.0), p.max_thrust)
    r_des = (u[3] * cth - rq * sphi) / cphi

    # Rotational dynamics.
    xdot[9] = p.roll_moment * b1 - p.rate_damping * rp + p.gyro_roll * rq * rr
    xdot[10] = p.pitch_moment * a1 - p.rate_damping * rq + p.gyro_pitch * rp * rr
    xdot[11] = (r_des - rr) / p.yaw_lag
    xdot[12] = (a1_cmd - a1) / p.rotor_lag
    xdot[13] = (b1_cmd - b1) / p.rotor_lag
    xdot[14] = (thrust_des - thrust) / p.thrust_lag


@kernel
def r50_advance(p, x, u, wind, out):
    """One control period ``p.dt_control`` of RK4 in ``p.substeps`` substeps."""
    rk4_advance(p, x, u, wind, p.dt_control, p.substeps, out)


@kernel
def r50_output(p, x, y):
    """Planning coordinates (9,) ``[x, y, z, vx, vy, vz, ax, ay, psi]`` of ``x`` (15,).

    ``ax, ay`` [m/s^2] are the horizontal part of ``thrust R e3``, the tilt
    acceleration before drag (the planning model's acceleration state).
    """
    e0, e1, _ = thrust_direction(x[6], x[7], x[8])
    for i in range(6):
        y[i] = x[i]
    y[6] = x[14] * e0
    y[7] = x[14] * e1
    y[8] = x[8]


@kernel
def r50_lift(p, y, x):
    """Trim plant state (15,) consistent with the planning state ``y`` (9,).

    Attitude from the specific force ``[ax, ay, g + c_v vz]`` (the force that
    holds the vertical speed ``vz``), tilt-limited like the autopilot; zero body
    rates; flapping at its steady value (zero at zero rates and zero attitude
    error); thrust ``|f|``.
    """
    for i in range(6):
        x[i] = y[i]
    f0, f1, f2 = _tilt_limited(p, y[6], y[7], p.gravity + p.vertical_drag * y[5])
    phi, theta = _attitude_from_force(f0, f1, f2, y[8])
    x[6] = phi
    x[7] = theta
    x[8] = y[8]
    x[9] = 0.0
    x[10] = 0.0
    x[11] = 0.0
    x[12] = 0.0
    x[13] = 0.0
    x[14] = min(math.sqrt(f0 * f0 + f1 * f1 + f2 * f2), p.max_thrust)


register_continuous_dynamics(R50PlantParams, derivative=r50_derivative)
register_plant(R50PlantParams, advance=r50_advance, output=r50_output, lift=r50_lift)


def attitude_loop_gains(moment: float, damping: float, rotor_lag: float,
                        mean_delay: float, zeta: float = ATTITUDE_DAMPING_RATIO):
    """PD gains ``(k_att, k_rate)`` of one tilt axis by pole placement.

    The linearised axis ``tau_f a' = a_cmd - a``, ``w' = moment a - damping w``,
    ``angle' = w`` with ``a_cmd = k_att (angle_des - angle) - k_rate w`` gets
    the closed-loop poles ``-sigma`` and ``-zeta w0 +- j w0 sqrt(1 - zeta^2)``
    with ``sigma + 2 zeta w0 = 1/tau_f + damping`` (fixed by the plant) and the
    mean delay ``1/sigma + 2 zeta / w0 = mean_delay`` [s] (the faster of the two
    solutions, so the real pole dominates and the step does not overshoot).
    If ``mean_delay`` is shorter than reachable (``(1 + 2 zeta)^2 / (1/tau_f +
    damping)``, 0.20 s with the defaults), the minimum reachable delay is used
    (``sigma = w0``) and a warning is issued.

    Returns ``(k_att [rad/rad], k_rate [rad s/rad], sigma [1/s], w0 [rad/s])``.
    """
    total = 1.0 / rotor_lag + damping
    # 1/(total - 2 zeta w) + 2 zeta / w = T  <=>  2 zeta T w^2 + (1 - 4 zeta^2 - T total) w
    #                                                + 2 zeta total = 0
    a = 2.0 * zeta * mean_delay
    b = 1.0 - 4.0 * zeta**2 - mean_delay * total
    c = 2.0 * zeta * total
    # The mean delay is convex in w on (0, total / (2 zeta)); its minimum,
    # (1 + 2 zeta)^2 / total, is at sigma = w = total / (1 + 2 zeta).
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        warnings.warn(f"attitude loop: mean delay {mean_delay} s is not reachable with "
                      f"rotor lag {rotor_lag} s and damping {damping} 1/s; using the "
                      f"fastest reachable, {(1.0 + 2.0 * zeta)**2 / total:.3f} s",
                      stacklevel=2)
        w0 = total / (1.0 + 2.0 * zeta)
    else:
        w0 = (-b + math.sqrt(disc)) / (2.0 * a)
    sigma = total - 2.0 * zeta * w0
    if sigma <= 0.0:
        raise ValueError("attitude loop design failed: no stable real pole")
    k_att = rotor_lag * sigma * w0**2 / moment
    k_rate = (rotor_lag * (w0**2 + 2.0 * zeta * w0 * sigma) - damping) / moment
    return k_att, k_rate, sigma, w0


MAX_SUBSTEPS = 1000
"""Most RK4 substeps per control period."""


def _substeps(value) -> int:
    """``value`` as a substep count in [1, :data:`MAX_SUBSTEPS`], or ConfigError."""
    from ..errors import ConfigError

    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise ConfigError("substeps", f"must be an integer, got {type(value).__name__}")
    if not 1 <= int(value) <= MAX_SUBSTEPS:
        raise ConfigError("substeps", f"must be in [1, {MAX_SUBSTEPS}], got {value}")
    return int(value)


def _check_planning(planning) -> None:
    from ..errors import ConfigError

    if not isinstance(planning, VehicleModel):
        raise ConfigError("planning", f"must be a planning model (a VehicleModel such as "
                                      f"RotorcraftPlanningModel), got {type(planning).__name__}")


def r50_plant_params(vehicle: R50Parameters = R50, dt_control: float = 0.04,
                     substeps: int = 10) -> R50PlantParams:
    """Build the :class:`R50PlantParams` of ``vehicle`` and the chosen constants."""
    substeps = _substeps(substeps)
    ixx, iyy, izz = (float(i) for i in vehicle.inertia)
    roll_moment = ROTOR_MOMENT_STIFFNESS / ixx
    pitch_moment = ROTOR_MOMENT_STIFFNESS / iyy
    k_roll, k_p, _, _ = attitude_loop_gains(roll_moment, BODY_RATE_DAMPING,
                                            vehicle.rotor_lag, vehicle.accel_time_constant)
    k_pitch, k_q, _, _ = attitude_loop_gains(pitch_moment, BODY_RATE_DAMPING,
                                             vehicle.rotor_lag, vehicle.accel_time_constant)
    return R50PlantParams(
        dt_control=float(dt_control),
        substeps=int(substeps),
        gravity=float(GRAVITY),
        drag=float(vehicle.drag_coefficient),
        vertical_drag=float(vehicle.vertical_drag),
        max_tilt=float(vehicle.max_tilt),
        tan_max_tilt=float(np.tan(vehicle.max_tilt)),
        max_thrust=float(MAX_THRUST_TO_WEIGHT * GRAVITY),
        k_climb=float(1.0 / vehicle.climb_time_constant),
        rotor_lag=float(vehicle.rotor_lag),
        thrust_lag=float(vehicle.thrust_time_constant),
        yaw_lag=float(YAW_RATE_TIME_CONSTANT),
        roll_moment=float(roll_moment),
        pitch_moment=float(pitch_moment),
        rate_damping=float(BODY_RATE_DAMPING),
        gyro_roll=float((iyy - izz) / ixx),
        gyro_pitch=float((izz - ixx) / iyy),
        k_roll=float(k_roll),
        k_p=float(k_p),
        k_pitch=float(k_pitch),
        k_q=float(k_q),
        max_flap=float(MAX_FLAP),
        min_cos_tilt=float(MIN_COS_TILT),
    )


@dataclass(frozen=True)
class R50Plant(Plant):
    """The R-50-class simulation plant (module doc), paired with ``planning``.

    One :meth:`advance` is one control period ``planning.dt`` [s], integrated
    by RK4 in ``substeps`` substeps (default 10: 4 ms steps in a 40 ms period).
    """

    planning: RotorcraftPlanningModel = field(
        default_factory=lambda: RotorcraftPlanningModel(dt=0.04))
    substeps: int = 10
    vehicle: R50Parameters = field(default=R50)
    params: R50PlantParams = field(init=False, repr=False, compare=False)

    n_states = 15
    state_names = R50_STATE_NAMES
    state_units = R50_STATE_UNITS

    def __post_init__(self):
        from ..errors import ConfigError

        _check_planning(self.planning)
        if not isinstance(self.vehicle, R50Parameters):
            raise ConfigError("vehicle", f"must be an R50Parameters, got "
                                         f"{type(self.vehicle).__name__}")
        object.__setattr__(self, "substeps", _substeps(self.substeps))
        object.__setattr__(self, "params", r50_plant_params(
            self.vehicle, dt_control=self.planning.dt, substeps=self.substeps))

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.params.dt_control


class MatchedPlantParams(NamedTuple):
    """Compiled-side parameters of :class:`MatchedPlant`: the planning parameters."""

    planning: RotorcraftPlanningParams


@kernel
def matched_advance(p, x, u, wind, out):
    """One planning step ``out = f(x, u)`` (eq. 1); the wind is ignored."""
    model_step(p.planning, x, u, out)


@kernel
def matched_output(p, x, y):
    """Identity: the plant state is the planning state."""
    for i in range(x.shape[0]):
        y[i] = x[i]


@kernel
def matched_lift(p, y, x):
    """Identity: the plant state is the planning state."""
    for i in range(y.shape[0]):
        x[i] = y[i]


register_plant(MatchedPlantParams, advance=matched_advance, output=matched_output,
               lift=matched_lift)


@dataclass(frozen=True)
class MatchedPlant(Plant):
    """A plant that *is* the planning model (no model error).

    ``advance`` is one planning step (eq. 1) of length ``planning.dt``;
    ``output`` and ``lift`` are identity copies. The planning model has no wind
    input, so the ``wind`` argument of :meth:`advance` is ignored.
    """

    planning: RotorcraftPlanningModel = field(
        default_factory=lambda: RotorcraftPlanningModel(dt=0.04))
    params: MatchedPlantParams = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        _check_planning(self.planning)
        object.__setattr__(self, "params", MatchedPlantParams(planning=self.planning.params))

    @property
    def n_states(self) -> int:  # type: ignore[override]
        return self.planning.n_states

    @property
    def state_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.planning.state_names

    @property
    def dt(self) -> float:
        """Control period [s] (the planning sample time)."""
        return float(self.planning.dt)
