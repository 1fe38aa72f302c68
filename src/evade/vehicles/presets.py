"""Named vehicle profiles: the vehicle, its models and the settings that suit its scale.

Three profiles, from the paper's UAV to manned-traffic scale:

``r50``
    The paper's Yamaha R-50-class helicopter (:data:`evade.vehicles.r50.R50`),
    3 m/s cruise, the 50 m laser, N = 100 x 40 ms (4 s of preview).
``light-helicopter``
    A light utility turbine helicopter (Bell 206 class, :data:`LIGHT_HELICOPTER`),
    flown by the R-50 planning model and plant with its own limits (no new kernels),
    40-62 m/s, ADS-B, N = 160 x 0.25 s (40 s of preview).
``fixed-wing``
    A twin turboprop below 10,000 ft (:data:`evade.vehicles.fixed_wing.FIXED_WING`),
    58.5-128.6 m/s, ADS-B, N = 120 x 0.5 s (60 s of preview).

Each profile carries, besides its models, the scenario settings that fit its
scale (``planner``, ``supervisor``, ``normal_weights``, ``evasion_weights``,
``sensor``, ``tracker``; :meth:`VehicleProfile.scenario_overrides` gives them as
dotted scenario fields). Every value is marked with its source or *chosen*.

Scaling of the manned profiles (chosen). Lengths scale with the NMAC radius
``L = 500 ft = 152.4 m`` (``G = I / L^2`` in eq. 8, so ``epsilon = 1`` means a
separation of one NMAC radius halves the peak penalty), speeds with the cruise
speed ``V``: the R-50's weights written per unit of these scales, e.g. the
EVASION position weight ``5 / L^2`` (0.05 1/m^2 at the R-50's 10 m scale) and
velocity weight ``1.8 / V^2`` (0.2 s^2/m^2 at 3 m/s). The supervisor's radii are
the manned DAA volumes: caution at the DO-365 well-clear horizontal distance
(4000 ft, 1219 m), safety at the NMAC radius.

Preview. A head-on 100 m/s pair closes at 200 m/s; at the fixed-wing's 30 deg
bank limit a lateral miss of one NMAC radius takes about 10 s (bank lag, then
``0.5 g tan(30 deg) t^2``), a loss of well clear is predicted about 6 s before
the NMAC volume is reached, and the alert must come while the planner still sees
the intruder: 60 s (12 km at 200 m/s closing, inside the ADS-B range) is the
chosen preview. The first-order solver handles N = 120 steps of 0.5 s: on a
head-on encounter 40 s away, cold-started, it converges in 60-90 iterations
(7-27 ms) to within about 1 % of IPOPT's cost (measured; see the report of
issue 7).

EVASION (chosen, measured). With the R-50's weights merely rescaled (position
``(5, 5, 20) / L^2``, ``w_P = 2000``) the planner stopped trading course-keeping
for separation long before the NMAC radius: head-on with the ``daa`` profile and
the ``nmac`` cylinder (152.4 m / 30.5 m), the fixed-wing at 100 m/s against an
80 m/s intruder from 6 km passed at 38.5 m (45 m of deviation) and the
helicopter at 50 m/s against 60 m/s from 4 km at 54.9 m, although both can
escape by far more (a 10 m/s climb for 30 s is 300 m; the escape oracle puts the
helicopter's best constant escape 2.8 km clear). The proximity gain
``EVASION_PROXIMITY_GAIN = 1e5`` and an isotropic position weight
``1 / L^2`` pass them at 240.5 m (243.8 m of deviation) and 268.2 m (269.4 m):
outside the NMAC cylinder with about 1.6 radii, horizontally (the cost stays
isotropic, so the planner does not prefer the 30.5 m vertical escape; a
volume-shaped G would). A longer alert time (40 s instead of the ``daa``
profile's 8 s) changes nothing here: the 1219 m caution radius already alerts
at the first ADS-B track.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ..errors import ConfigError, unknown_name
from ..frames import FEET, FEET_PER_MINUTE
from .fixed_wing import FIXED_WING, FixedWingPlanningModel, FixedWingPlant
from .planning import RotorcraftPlanningModel
from .plant import R50Plant
from .r50 import R50, R50Parameters

__all__ = [
    "LIGHT_HELICOPTER",
    "NMAC_HEIGHT",
    "NMAC_RADIUS",
    "VEHICLE_PROFILES",
    "WELL_CLEAR_RADIUS",
    "VehicleProfile",
    "profile_for_speed",
    "vehicle_profile",
]

NMAC_RADIUS = 500.0 * FEET  # m (152.4), NMAC horizontal radius (TCAS MOPS; DO-365)
NMAC_HEIGHT = 100.0 * FEET  # m (30.5), NMAC half-height
WELL_CLEAR_RADIUS = 4000.0 * FEET  # m (1219.2), DO-365 well-clear horizontal distance (0.66 nmi)

LIGHT_HELICOPTER = R50Parameters(
    rotor_diameter=10.16,  # m, Bell 206 spec pages (aeroexpo.online / flyelite.com)
    payload=400.0,  # kg, chosen (five seats; unused by the dynamics)
    mass=1406.0,  # kg, Bell 206 max take-off weight, 3,100 lb (same pages; unused)
    max_tilt=np.radians(30.0),  # rad, chosen: the usual 30 deg manoeuvring bank
    max_speed=222.0 / 3.6,  # m/s (61.7), Bell 206 maximum speed 222 km/h (same pages)
    drag_limited_speed=70.0,  # m/s, chosen: full tilt against drag (about Vne, 130 kt)
    max_climb_rate=1300.0 * FEET_PER_MINUTE,  # m/s (6.6), chosen: class-typical climb
    max_descent_rate=1500.0 * FEET_PER_MINUTE,  # m/s (7.6), chosen
    max_yaw_rate=np.radians(30.0),  # rad/s, chosen
    accel_time_constant=0.8,  # s, chosen: attitude-to-acceleration lag of a 1.4 t machine
    climb_time_constant=1.5,  # s, chosen: collective / vertical-speed lag
    rotor_lag=0.10,  # s, chosen: teetering-rotor flapping lag
    # Effective inertias, chosen: the R-50 plant's rotor moment stiffness is a shared
    # constant (plant.ROTOR_MOMENT_STIFFNESS, 1000 N m/rad), and these give the cyclic
    # authority M_a = 40 1/s^2 (pitch) and L_b = 100 1/s^2 (roll). They are not the
    # airframe's physical inertias (of the order of 10^3 kg m^2).
    inertia=(10.0, 25.0, 20.0),
    thrust_time_constant=0.3,  # s, chosen: engine / collective thrust lag
    vertical_drag=0.4,  # 1/s, chosen: vertical (inflow) damping per unit mass
)
"""A light utility turbine helicopter (Bell 206 class) for the R-50 models."""


@dataclass(frozen=True)
class VehicleProfile:
    """A named vehicle with its models and the settings that suit its scale.

    Attributes
    ----------
    name, description : str
    kind : str
        ``"rotorcraft"`` (R-50 planning model and plant) or ``"fixed-wing"``.
    vehicle : R50Parameters or FixedWingParameters
        The physical parameters (every value with its source or "chosen").
    min_speed, max_speed : float
        Horizontal speeds [m/s] the vehicle can hold (its flight envelope).
    cruise_speed : float
        A typical cruise [m/s].
    planner, supervisor, normal_weights, evasion_weights, tracker : Mapping
        Scenario settings (field names of the scenario's sections and of
        :class:`evade.cost.CostWeights` / :class:`evade.tracking.TrackerParams`).
    sensor : str
        The sensor profile that suits the vehicle (:data:`evade.sensing.PROFILES`).
    plant_substeps : int
        RK4 substeps per control period of the plant.
    """

    name: str
    description: str
    kind: str
    vehicle: object
    min_speed: float
    max_speed: float
    cruise_speed: float
    planner: Mapping[str, object]
    supervisor: Mapping[str, float]
    normal_weights: Mapping[str, object]
    evasion_weights: Mapping[str, object]
    sensor: str
    tracker: Mapping[str, float]
    plant_substeps: int = 10
    sources: tuple[str, ...] = field(default=())

    def covers(self, speed: float) -> bool:
        """Whether the horizontal ``speed`` [m/s] is inside the flight envelope."""
        return self.min_speed <= float(speed) <= self.max_speed

    def planning_model(self, dt: float | None = None):
        """The planning model (eq. 1) with sample time ``dt`` [s] (default: the preset's)."""
        dt = float(self.planner["dt"] if dt is None else dt)
        if self.kind == "fixed-wing":
            return FixedWingPlanningModel(dt=dt, vehicle=self.vehicle)
        return RotorcraftPlanningModel(dt=dt, vehicle=self.vehicle)

    def plant(self, planning=None, substeps: int | None = None):
        """The simulation plant paired with ``planning`` (default: :meth:`planning_model`)."""
        planning = self.planning_model() if planning is None else planning
        substeps = self.plant_substeps if substeps is None else int(substeps)
        if self.kind == "fixed-wing":
            return FixedWingPlant(planning=planning, substeps=substeps)
        return R50Plant(planning=planning, substeps=substeps, vehicle=self.vehicle)

    def cost_weights(self, mode: str):
        """The :class:`evade.cost.CostWeights` of the supervisor mode ``"normal"`` or
        ``"evasion"``: the package defaults with this profile's values."""
        from ..supervisor import EVASION_WEIGHTS, NORMAL_WEIGHTS

        if mode == "normal":
            return NORMAL_WEIGHTS.replace(**self.normal_weights)
        if mode == "evasion":
            return EVASION_WEIGHTS.replace(**self.evasion_weights)
        raise ConfigError("mode", f"must be 'normal' or 'evasion', got {mode!r}")

    def scenario_overrides(self) -> dict:
        """The profile's settings as dotted scenario fields (``{"planner.dt": 0.5, ...}``)."""
        out = {"sensor.profile": self.sensor, "plant.substeps": self.plant_substeps}
        for section in ("planner", "supervisor", "normal_weights", "evasion_weights"):
            for key, value in getattr(self, section).items():
                out[f"{section}.{key}"] = value
        return out


def _frozen(**values) -> Mapping:
    return MappingProxyType(dict(values))


MANNED_SPHERE_WEIGHT = 0.0
"""The manned profiles fly without the ``daa`` profile's collision sphere
(``planner.sphere_weight``): it is there because the sNMAC's 4.57 m half-height lies
inside a small UAS's 5 m collision sphere, so a climb that clears the cylinder can still
collide. The manned NMAC cylinder is 30.5 m high, and clearing it clears any collision;
with the sphere, the light helicopter's packaged crossing (`evade replay`) deviated 552 m
instead of 255 m."""
MANNED_INFLATION = 1.0
"""Sigmas of prediction uncertainty the manned profiles add to the volume: the ``daa``
value they were tuned with (the small-UAS ``daa`` profile now adds 0.25). ADS-B's
position uncertainty (NACp 9: 12 m per axis) is what the inflation is for; at 0.25 the
light helicopter's packaged crossing climbed 75 m and was not back on its track by the
end of the file (at 1: back 43.8 s after the closest approach)."""

EVASION_PROXIMITY_GAIN = 1.0e5
"""w_P of the manned profiles' EVASION cost (chosen, module doc "EVASION"; was 2000)."""
EVASION_POSITION_WEIGHT = 1.0
"""EVASION position weight of the manned profiles, per L^2, on every axis (chosen, module
doc "EVASION"; was 5, 5, 20)."""


def _manned_weights(speed: float, vehicle, *, evasion: bool) -> Mapping:
    """Cost weights of a manned-scale vehicle (module doc: the R-50's, per unit of the
    NMAC radius and of the cruise speed)."""
    L = NMAC_RADIUS
    common = dict(speed_limit=float(vehicle.max_speed), climb_limit=float(vehicle.max_climb_rate),
                  descent_limit=float(vehicle.max_descent_rate),
                  altitude_floor=150.0,  # m AGL, chosen (about 500 ft, 14 CFR 91.119(c))
                  proximity_shape=(1.0 / L**2,) * 3, proximity_epsilon=1.0,
                  terminal_factor=10.0)
    if evasion:  # tuned on head-ons against the NMAC cylinder (module doc, "EVASION")
        return _frozen(position=(EVASION_POSITION_WEIGHT / L**2,) * 3,
                       velocity=(1.8 / speed**2,) * 3, heading=0.2,
                       proximity_gain=EVASION_PROXIMITY_GAIN, **common)
    return _frozen(position=(100.0 / L**2, 100.0 / L**2, 200.0 / L**2),
                   velocity=(9.0 / speed**2,) * 3, heading=0.5, proximity_gain=0.0, **common)


def _manned_supervisor(tie_tolerance: float, tie_offset: float, hold: float,
                       standoff: bool) -> Mapping:
    return _frozen(
        caution_radius=WELL_CLEAR_RADIUS,  # m, sigma_c: DO-365 well-clear distance
        safety_radius=NMAC_RADIUS,  # m, sigma_a: the NMAC radius
        release_margin=150.0,  # m, chosen
        release_hold=hold,  # s, chosen
        critical_gain_factor=3.0,  # the package default
        tie_tolerance=tie_tolerance,  # m, chosen: a lateral miss counted as a tie
        tie_accel=3.0,  # m/s^2, chosen: right-turn seed (17 deg of bank for the fixed-wing)
        tie_offset=tie_offset,  # m, chosen: leftward displacement of a tied prediction
        standoff_progress=0.3 if standoff else 0.0,  # a fixed-wing cannot stand off
        standoff_offset=50.0 if standoff else 0.0,  # m, chosen
    )


# ADS-B tracker settings (chosen from the study in tests/test_sensing_adsb.py and the
# report of issue 7): 1 Hz reports of NACp 9 (12 m per axis), manoeuvring manned traffic.
ADSB_TRACKER = _frozen(
    accel_noise=4.0,  # m/s^1.5: consistent (NEES ~ 3) in a standard-rate turn at 100 m/s
    measurement_std=12.3,  # m, the NACp 9 per-axis standard deviation
    initial_velocity_std=150.0,  # m/s: up to 250 kt plus the host's own speed
    drop_after=3.5,  # s: three missed 1 Hz reports plus the latency
)

_R50_PROFILE = VehicleProfile(
    name="r50",
    description="the paper's Yamaha R-50-class rotorcraft UAV (3 m/s cruise)",
    kind="rotorcraft",
    vehicle=R50,
    min_speed=0.0,
    max_speed=float(R50.max_speed),
    cruise_speed=3.0,  # m/s, the paper
    planner=_frozen(horizon=100, dt=0.04),  # the paper: N = 100, 40 ms
    supervisor=_frozen(),  # the package defaults (sigma_c 50 m, sigma_a 10 m, the paper)
    normal_weights=_frozen(),
    evasion_weights=_frozen(),
    sensor="laser",
    tracker=_frozen(),  # the package defaults
    plant_substeps=10,
)

_HELICOPTER_PROFILE = VehicleProfile(
    name="light-helicopter",
    description="a light utility turbine helicopter (Bell 206 class), 40-62 m/s",
    kind="rotorcraft",
    vehicle=LIGHT_HELICOPTER,
    min_speed=0.0,
    max_speed=float(LIGHT_HELICOPTER.max_speed),
    cruise_speed=50.0,  # m/s, chosen (97 kt)
    # 40 s of preview: closing at 150 m/s with a 100 m/s intruder, 6 km (chosen)
    planner=_frozen(horizon=160, dt=0.25, max_iterations=100, time_budget_ms=50.0,
                    sphere_weight=MANNED_SPHERE_WEIGHT, inflation=MANNED_INFLATION),
    supervisor=_manned_supervisor(tie_tolerance=20.0, tie_offset=40.0, hold=3.0,
                                  standoff=True),
    normal_weights=_manned_weights(50.0, LIGHT_HELICOPTER, evasion=False),
    evasion_weights=_manned_weights(50.0, LIGHT_HELICOPTER, evasion=True),
    sensor="adsb",
    tracker=ADSB_TRACKER,
    plant_substeps=10,  # 25 ms RK4 steps: the attitude loop is stable and converged
    sources=("Bell 206 specifications (aeroexpo.online, flyelite.com)",),
)

_FIXED_WING_PROFILE = VehicleProfile(
    name="fixed-wing",
    description="a twin turboprop below 10,000 ft, 58.5-128.6 m/s",
    kind="fixed-wing",
    vehicle=FIXED_WING,
    min_speed=float(FIXED_WING.min_speed),
    max_speed=float(FIXED_WING.max_speed),
    cruise_speed=float(FIXED_WING.cruise_speed),
    # 60 s of preview (module doc); the control period is the planning step
    planner=_frozen(horizon=120, dt=0.5, max_iterations=100, time_budget_ms=100.0,
                    sphere_weight=MANNED_SPHERE_WEIGHT, inflation=MANNED_INFLATION),
    supervisor=_manned_supervisor(tie_tolerance=30.0, tie_offset=60.0, hold=5.0,
                                  standoff=False),
    normal_weights=_manned_weights(float(FIXED_WING.cruise_speed), FIXED_WING, evasion=False),
    evasion_weights=_manned_weights(float(FIXED_WING.cruise_speed), FIXED_WING, evasion=True),
    sensor="adsb",
    tracker=ADSB_TRACKER,
    plant_substeps=10,  # 50 ms RK4 steps
    sources=("14 CFR 91.117(a)", "14 CFR 25.337(b)", "FAA, Introduction to TCAS II v7.1"),
)

VEHICLE_PROFILES: Mapping[str, VehicleProfile] = MappingProxyType({
    p.name: p for p in (_R50_PROFILE, _HELICOPTER_PROFILE, _FIXED_WING_PROFILE)})
"""The named profiles, slowest first."""


def vehicle_profile(name: str) -> VehicleProfile:
    """The profile named ``name`` (case-insensitive; ``_`` and ``-`` alike).

    Raises
    ------
    ConfigError
        For an unknown name.
    """
    key = str(name).strip().lower().replace("_", "-")
    if key not in VEHICLE_PROFILES:
        raise ConfigError("vehicle", unknown_name("vehicle profile", name, VEHICLE_PROFILES))
    return VEHICLE_PROFILES[key]


def profile_for_speed(max_speed: float, min_speed: float | None = None) -> VehicleProfile:
    """The slowest profile whose envelope holds the horizontal speeds of a track.

    Parameters
    ----------
    max_speed : float
        Largest horizontal speed of the track to fly [m/s].
    min_speed : float, optional
        Smallest one [m/s] (default ``max_speed``): a fixed-wing aircraft cannot
        fly slower than its stall margin.

    Returns
    -------
    VehicleProfile
        The first of ``r50``, ``light-helicopter``, ``fixed-wing`` that covers
        both speeds.

    Raises
    ------
    ConfigError
        If the speeds are not finite and non-negative, or no profile covers them.
    """
    top = float(max_speed)
    low = top if min_speed is None else float(min_speed)
    if not (np.isfinite(top) and np.isfinite(low) and 0.0 <= low <= top):
        raise ConfigError("speed", f"need finite speeds 0 <= min <= max, got {low}, {top}")
    for profile in VEHICLE_PROFILES.values():
        if profile.covers(low) and profile.covers(top):
            return profile
    envelopes = ", ".join(f"{p.name} {p.min_speed:.1f}-{p.max_speed:.1f}"
                          for p in VEHICLE_PROFILES.values())
    raise ConfigError("speed", f"no vehicle profile flies {low:.1f}-{top:.1f} m/s "
                               f"(envelopes in m/s: {envelopes})")
