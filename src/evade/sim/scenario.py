"""Scenario files: the validated description of one encounter.

A scenario is a TOML file (or a dict) checked by pydantic: unknown keys,
missing fields, NaN, negative speeds and impossible bounds are rejected with a
one-line :class:`~evade.errors.ConfigError` naming the field. Types are strict
(no bool as a number, no string as a number or a bool, no float as an integer)
and every value, list and string has a limit (the ``MAX_*`` / ``MIN_*``
constants below; the README's "Bad input" gives the reason for each). What
needs the vehicle or the geometry (a host underground, two vehicles at one
point, a cruise speed the vehicle cannot hold) is checked when the run is built,
by :mod:`evade.sim.validation`.

Geometry of a bogey (all at the start of the run, host at the route start):

* ``speed`` [m/s] along a straight line at constant altitude;
* ``incident_angle_deg``: 0 is head-on; the bogey's velocity is the reverse of
  the host's course rotated counter-clockwise by this angle (90: it crosses from
  the host's left; 180: it overtakes from behind);
* ``offset_m``: horizontal miss distance at the unavoided closest approach,
  positive when the bogey would pass on the host's left;
* ``vertical_offset_m``: the bogey's altitude above the host's;
* ``start_range_m``: the 3-D distance between the two at t = 0.

Angles in files are degrees; the host ``course_deg`` is an aviation course
(clockwise from north), converted to the ENU frame of :mod:`evade.frames`.
Bogey geometry is relative to the first host (``host``); ``hosts`` adds UAVs
that run the same algorithm (``coordination`` says how they plan), ``terrain``
and ``buildings`` describe the environment.
"""

from __future__ import annotations

import copy
import math
import numbers
import os
import re
import tomllib
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    model_validator,
)
from pydantic_core import PydanticCustomError

from ..errors import ConfigError, close_key_hint, known_keys
from ..traffic.motion import MOTION_KINDS, MotionSequence

# --- limits (README, "Bad input"): far beyond any real encounter, but they bound the
# memory and time of a run and keep every product of two values finite
MAX_MAGNITUDE = 1e9
"""Largest magnitude of any real-valued field, in its unit (squares and products stay finite)."""
MAX_DISTANCE = 1e6
"""Largest coordinate, length or distance [m] (1000 km, far beyond a local tangent plane)."""
MIN_DT, MAX_DT = 1e-3, 1.0
"""Range of the control period ``planner.dt`` [s]."""
MAX_DURATION_S = 3600.0
"""Longest run [s]."""
MAX_STEPS = 1_000_000
"""Most control periods in one run (``duration_s / planner.dt``)."""
MAX_HORIZON = 2000
"""Longest MPC horizon N [steps]."""
MAX_BOGEYS = 64
"""Most bogeys in one scenario."""
MAX_HOSTS = 16
"""Most UAVs running the algorithm (``host`` and ``hosts``)."""
MAX_WAYPOINTS = 10_000
"""Most waypoints of one host's route."""
MIN_LEG_M = 0.1
"""Shortest leg of a waypoint route [m] (a shorter one has no direction)."""
MAX_HILLS = 1000
MAX_BUILDINGS = 1000
"""Most hills and buildings (each is evaluated at every step of every solve)."""
MIN_HILL_WIDTH_M = 1.0
"""Narrowest hill [m] (a narrower Gaussian's slope overflows)."""
MIN_EPSILON_M2 = 1e-3
"""Smallest proximity / obstacle epsilon [m^2] (eq. 8 divides by it at zero distance)."""
MAX_NAME_CHARS = 200
"""Longest ``name`` (it becomes a folder name; file systems allow 255 bytes)."""
MAX_DESCRIPTION_CHARS = 10_000
"""Longest ``description``."""

MAX_SEED = 2**63 - 1
"""Largest seed of a run, an encounter or a campaign (numpy's generators take 64-bit
seeds): the bound of ``Scenario.seed`` and of every seed the command line takes."""


def check_seed(seed, field: str = "seed") -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless ``seed`` is an integer from 0
    to :data:`MAX_SEED`."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or \
            not 0 <= seed <= MAX_SEED:
        raise ConfigError(field, f"must be an integer from 0 to {MAX_SEED} (2**63 - 1), "
                                 f"got {seed!r}")



def _number(value):
    """A finite real number (int or float, numpy's too) but not a bool or a string."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise PydanticCustomError("float_type", "must be a number, got {got}",
                                  {"got": _kind(value)})
    # checked here because pydantic tests the bounds first: NaN would read "should be >= 0"
    # (an int is finite, and a huge one would overflow math.isfinite)
    if not isinstance(value, numbers.Integral) and not math.isfinite(value):
        raise PydanticCustomError("finite_number", "must be a finite number, got {got}",
                                  {"got": _kind(value)})
    return value


def _integer(value):
    """An integer (numpy's too) but not a bool, a float or a string."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise PydanticCustomError("int_type", "must be an integer, got {got}",
                                  {"got": _kind(value)})
    return int(value)


def _flag(value):
    """true or false, nothing else (no 0/1, no "off")."""
    if not isinstance(value, bool | np.bool_):
        raise PydanticCustomError("bool_type", "must be true or false, got {got}",
                                  {"got": _kind(value)})
    return bool(value)


def _kind(value) -> str:
    text = repr(value)
    text = text if len(text) <= 40 else text[:37] + "..."
    return f"{type(value).__name__} {text}"


_Number = BeforeValidator(_number)
Finite = Annotated[float, _Number, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE,
                                         allow_inf_nan=False)]
NonNegative = Annotated[float, _Number, Field(ge=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]
Positive = Annotated[float, _Number, Field(gt=0, le=MAX_MAGNITUDE, allow_inf_nan=False)]
Fraction = Annotated[float, _Number, Field(ge=0, le=1, allow_inf_nan=False)]
Coordinate = Annotated[float, _Number, Field(ge=-MAX_DISTANCE, le=MAX_DISTANCE,
                                             allow_inf_nan=False)]  # m
Length = Annotated[float, _Number, Field(gt=0, le=MAX_DISTANCE, allow_inf_nan=False)]  # m
NonNegativeLength = Annotated[float, _Number, Field(ge=0, le=MAX_DISTANCE,
                                                    allow_inf_nan=False)]  # m
Epsilon = Annotated[float, _Number, Field(ge=MIN_EPSILON_M2, le=MAX_MAGNITUDE,
                                          allow_inf_nan=False)]  # m^2
Flag = Annotated[bool, BeforeValidator(_flag)]


def Integer(ge: int, le: int):  # noqa: N802 - reads as a type in annotations
    """An integer type bounded to ``[ge, le]``."""
    return Annotated[int, BeforeValidator(_integer), Field(ge=ge, le=le)]


def Text(max_length: int):  # noqa: N802
    """A string type of at most ``max_length`` characters."""
    return Annotated[str, Strict(), Field(max_length=max_length)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    def __init__(self, **data):
        # built directly (HostSpec(altitude=...)): the same one-line ConfigError as a file
        try:
            super().__init__(**data)
        except ValidationError as error:
            raise _describe(error, type(self)) from None


# --- host.track (a time-parameterised course: evade.course.track_course) -------------
class TrackSpec(_Strict):
    """A recorded track as the host's course, flown at its recorded speed.

    The reference at run time ``t`` is the track at record time ``t +
    time_offset_s`` (:mod:`evade.course`, "time-parameterised courses"); the
    host starts on the track at t = 0 with the track's velocity. ``path``: a
    ``.daa`` / ``.xyz`` traffic file, a CSV or a Parquet record (the formats of
    a ``recorded`` bogey motion, :mod:`evade.traffic.recorded`); a relative path
    is resolved against the scenario's folder. ``aircraft``: the aircraft of a
    traffic file (default: its ownship, the first aircraft named).
    ``interpolation``: ``cubic``, ``pchip`` or ``hermite``. ``origin``: [lat deg,
    lon deg, alt m] of the scenario's ENU origin for a geodetic record (default,
    for a traffic file, the ownship's first fix).
    """

    path: Annotated[str, Field(min_length=1, max_length=4096)]
    aircraft: Text(MAX_NAME_CHARS) | None = None
    time_offset_s: Finite = 0.0
    interpolation: Literal["cubic", "pchip", "hermite"] = "cubic"
    origin: tuple[Finite, Finite, Finite] | None = None

    @model_validator(mode="after")
    def _origin(self):
        if self.origin is not None and abs(self.origin[0]) > 90.0:
            raise ValueError("origin: latitude must be within +-90 deg")
        return self
# --- end host.track -------------------------------------------------------------------


class HostSpec(_Strict):
    """The ownship (``host``, or one of ``hosts``): its vehicle profile, its speed [m/s] and
    altitude [m], and its route (a straight leg, waypoints in ENU [m], or a recorded
    track). Envelope checks against the vehicle are in :mod:`evade.sim.validation`."""

    vehicle: Text(100) = "r50"  # a vehicle profile (evade.vehicles.presets)
    cruise_speed: Positive = 3.0  # m/s (within the vehicle's envelope: validation.py)
    altitude: Coordinate = 10.0  # m AGL (at least 1 m: validation.py)
    course_deg: Finite = 90.0  # aviation course of the straight leg (90: east)
    route_length: Length = 400.0  # m of the straight leg
    start_xy: tuple[Coordinate, Coordinate] = (0.0, 0.0)  # m ENU, start of the straight leg
    waypoints: Annotated[list[tuple[Coordinate, Coordinate, Coordinate]],
                         Field(max_length=MAX_WAYPOINTS)] | None = None  # ENU [m]; the route
    track: TrackSpec | None = None  # a recorded track flown at its recorded speed (replay)

    @model_validator(mode="after")
    def _route(self):
        if self.waypoints is None:
            return self
        if len(self.waypoints) < 2:
            raise ValueError("waypoints: a route needs at least two waypoints")
        if self.track is not None:
            raise ValueError("track: a host flies waypoints or a recorded track, not both")
        legs = np.diff(np.asarray(self.waypoints, dtype=float), axis=0)
        lengths = np.linalg.norm(legs, axis=1)
        short = np.flatnonzero(lengths < MIN_LEG_M)
        if short.size:
            i = int(short[0])
            raise ValueError(f"waypoints: waypoints {i} and {i + 1} are {lengths[i]:.3g} m "
                             f"apart (a leg needs at least {MIN_LEG_M:g} m: remove duplicates)")
        return self


MAX_BOGEY_SPEED = 1000.0
"""Fastest bogey [m/s] (about Mach 3)."""
BogeySpeed = Annotated[float, _Number, Field(ge=0, le=MAX_BOGEY_SPEED, allow_inf_nan=False)]


class BogeySpec(_Strict):
    """A passive intruder: its geometry relative to the host (module doc) and its motion.

    ``motion`` (:mod:`evade.traffic.motion`) lists segments flown after t = 0
    from the geometry's start (straight by default: ``[]``), or one ``recorded``
    segment that replaces the geometry entirely (``speed`` is then not needed).
    """

    speed: BogeySpeed | None = None  # m/s (required unless the motion is recorded)
    incident_angle_deg: Finite = 0.0
    offset_m: Coordinate = 0.0
    vertical_offset_m: Coordinate = 0.0
    start_range_m: Length = 120.0
    motion: MotionSequence = []

    @property
    def recorded(self) -> bool:
        """The intruder flies a recorded track (its geometry fields are unused)."""
        return any(getattr(m, "kind", None) == "recorded" for m in self.motion)

    @model_validator(mode="after")
    def _reachable(self):
        if self.recorded:
            return self
        if self.speed is None:
            raise ValueError("speed: missing required field (only a recorded motion "
                             "needs none)")
        if math.hypot(self.offset_m, self.vertical_offset_m) >= self.start_range_m:
            raise ValueError("start_range_m: must exceed the offset at closest approach")
        return self


HillWidth = Annotated[float, _Number, Field(ge=MIN_HILL_WIDTH_M, le=MAX_DISTANCE,
                                           allow_inf_nan=False)]  # m


class TerrainSpec(_Strict):
    """Ground elevation: a sum of Gaussian hills [x, y, peak height, width sigma] in m."""

    hills: Annotated[list[tuple[Coordinate, Coordinate, Coordinate, HillWidth]],
                     Field(max_length=MAX_HILLS)] = []


class BuildingSpec(_Strict):
    """A stationary obstacle: an axis-aligned box or a vertical cylinder [m]."""

    kind: Literal["box", "cylinder"] = "box"
    center: tuple[Coordinate, Coordinate]
    base: Coordinate = 0.0
    height: Length
    half_size: tuple[Length, Length] | None = None  # box half-widths (x, y)
    radius: Length | None = None  # cylinder

    @model_validator(mode="after")
    def _shape(self):
        if self.kind == "box" and self.half_size is None:
            raise ValueError("half_size: a box needs its half-widths [a, b]")
        if self.kind == "cylinder" and self.radius is None:
            raise ValueError("radius: a cylinder needs a radius")
        return self

    def as_row(self) -> list[float]:
        """The (7,) row of :class:`evade.cost.CostParams` ``buildings``."""
        if self.kind == "box":
            a, b = self.half_size
            return [0.0, *self.center, self.base, a, b, self.height]
        return [1.0, *self.center, self.base, self.radius, self.radius, self.height]


class SensorSpec(_Strict):
    """The range-limited sensor and the tracker behind it (``sensor``): the profile
    (laser, vision, ADS-B) and what overrides it: range [m], position noise [m],
    detection probability, track drop [s] and the vertical velocity prior of a new track
    [m/s]; for ADS-B also the accuracy category (NACp), latency and report period [s]."""

    profile: Literal["laser", "vision", "adsb"] = "laser"
    nacp: Integer(1, 11) | None = None  # adsb: position accuracy category
    latency_s: Annotated[float, _Number, Field(ge=0, le=10, allow_inf_nan=False)] | None = None
    update_period_s: Annotated[float, _Number, Field(gt=0, le=60, allow_inf_nan=False)] | None = \
        None  # adsb: s between reports (default 1)
    max_range: Length | None = None  # m, overrides the profile
    noise_std: NonNegativeLength = 0.0  # m
    detection_probability: Fraction = 1.0
    track_drop_after_s: Positive = 1.0  # s without a detection before a track is dropped
    # m/s, vertical velocity sigma of a new track (None: the profile's)
    track_vertical_velocity_std: Positive | None = None


class CoordinationSpec(_Strict):
    """How several hosts (``hosts``) plan: each alone, or at one ground station."""

    mode: Literal["decentralized", "centralized"] = "decentralized"
    latency_s: Annotated[float, _Number, Field(ge=0, le=10, allow_inf_nan=False)] = 0.0  # s
    loss_probability: Annotated[float, _Number, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.0


class PlannerSpec(_Strict):
    """The MPC (``planner``): horizon N [steps] and planning step [s], the prediction,
    the solver and its stop rules, and the settings the profile decides unless set here
    (volume margin and shape, uncertainty inflation, collision sphere, escape seeds)."""

    horizon: Integer(2, MAX_HORIZON) = 100
    dt: Annotated[float, _Number, Field(ge=MIN_DT, le=MAX_DT, allow_inf_nan=False)] = 0.04  # s
    prediction: Literal["kalman", "eq9"] = "kalman"
    proximity: Literal["always", "within"] = "always"
    proximity_radius: Length = 20.0  # m, sigma_min when proximity = "within"
    plan_from: Literal["plan", "measured"] = "plan"
    max_iterations: Integer(0, 100_000) = 60
    tolerance: Positive = 1e-3
    cost_tolerance: NonNegative = 1e-5
    time_budget_ms: NonNegative = 10.0
    horizontal_only: Flag = False  # evade in the horizontal plane only (the flight test)
    # the paper's costate method, DDP, or one of them by the horizon (the gradient method
    # with the diagonal preconditioner below evade.optim.solver.AUTO_DDP_FROM steps, DDP
    # from it on)
    solver: Literal["gradient", "ddp", "auto"] = "gradient"
    # the gradient method's metric: the scaled inputs, or a per-step diagonal (the
    # condensed curvature of eq. (5)'s quadratic terms; evade.optim.kernels.diagonal_metric);
    # null (``--set planner.preconditioner=none`` parses to it) is "none"
    preconditioner: Annotated[Literal["none", "diagonal"], BeforeValidator(
        lambda value: "none" if value is None else value)] = "none"
    # the settings the profile decides (None: the profile's value; evade.profiles)
    volume_margin: Annotated[float, _Number, Field(ge=0, le=10, allow_inf_nan=False)] | None = \
        None  # the planner keeps the volume x (1 + margin)
    volume_power: Annotated[float, _Number, Field(ge=1, le=8, allow_inf_nan=False)] | None = \
        None  # 1, or >= 2
    inflation: Annotated[float, _Number, Field(ge=0, le=10, allow_inf_nan=False)] | None = \
        None  # sigmas of prediction uncertainty added
    sphere_weight: Annotated[float, _Number, Field(ge=0, le=100, allow_inf_nan=False)] | \
        None = None  # weight of the collision sphere added to the volume-shaped penalty
    escape_directions: Integer(0, 64) | None = None  # horizontal escape seeds (0: none)
    # the seeds keep the vertical sense they chose through the critical episode
    keep_escape_sense: bool | None = None
    # where the NORMAL course reference starts: the plan's start x0, or the measured position
    reference_from: Literal["plan", "position"] | None = None

    @model_validator(mode="after")
    def _preconditioner_of_the_gradient_method(self):
        if self.preconditioner != "none" and self.solver == "ddp":
            raise ValueError("preconditioner: applies to the gradient solver only (planner."
                             f"solver is {self.solver!r})")
        if self.preconditioner != "none" and self.solver == "auto":
            raise ValueError("preconditioner: must be none with planner.solver auto, which "
                             "chooses it")
        return self


class SupervisorSpec(_Strict):
    """The mode supervisor of Fig. 2 (``supervisor``): the caution and safety radii
    sigma_c and sigma_a [m], the release rule, the critical gain, the head-on tie-break
    and stand-off constants, and the settings the profile decides unless set here (time
    alert [s], vertical tie, when a track counts as settled)."""

    caution_radius: Length = 50.0  # sigma_c [m]
    safety_radius: Length = 10.0  # sigma_a [m]
    release_margin: NonNegativeLength = 5.0
    release_hold: Annotated[float, _Number, Field(ge=0, le=MAX_DURATION_S,
                                                  allow_inf_nan=False)] = 1.0  # s
    # None: the profile's (paper 3, daa 8)
    critical_gain_factor: Annotated[float, _Number, Field(ge=1, le=MAX_MAGNITUDE,
                                                          allow_inf_nan=False)] | None = None
    tie_tolerance: NonNegativeLength = 1.0
    tie_accel: NonNegative = 2.0
    tie_offset: NonNegativeLength = 4.0
    standoff_progress: Fraction = 0.3
    standoff_offset: NonNegativeLength = 10.0
    # the settings the profile decides (None: the profile's value; evade.profiles)
    alert_time_s: Annotated[float, _Number, Field(ge=0, le=MAX_DURATION_S,
                                                  allow_inf_nan=False)] | None = None  # s
    vertical_tie: Flag | None = None  # break a co-altitude tie vertically too
    settle_detections: Integer(0, 10_000) | None = None
    settle_velocity_std: NonNegative | None = None  # m/s
    tie_release_m: NonNegativeLength | None = None  # m

    @model_validator(mode="after")
    def _ordered(self):
        if self.safety_radius >= self.caution_radius:
            raise ValueError("safety_radius: sigma_a must be below caution_radius sigma_c")
        return self


MAX_WIND = 50.0
"""Largest wind component [m/s] (a storm; the plant's integration stays stable)."""
Wind = Annotated[float, _Number, Field(ge=-MAX_WIND, le=MAX_WIND, allow_inf_nan=False)]


class PlantSpec(_Strict):
    """The simulated vehicle (``plant``): the R-50 model or the planning model itself
    (``matched``), a constant wind in ENU [m/s], and RK4 substeps per control period."""

    kind: Literal["r50", "matched"] = "r50"
    wind: tuple[Wind, Wind, Wind] = (0.0, 0.0, 0.0)  # m/s ENU
    substeps: Integer(1, 1000) = 10


class WeightsSpec(_Strict):
    """Overrides of :class:`evade.cost.CostWeights` for one mode (see its fields)."""

    position: tuple[NonNegative, NonNegative, NonNegative] | None = None
    velocity: tuple[NonNegative, NonNegative, NonNegative] | None = None
    heading: NonNegative | None = None
    input: tuple[NonNegative, NonNegative, NonNegative, NonNegative] | None = None
    terminal_factor: NonNegative | None = None
    speed_limit: Positive | None = None
    climb_limit: Positive | None = None
    descent_limit: Positive | None = None
    altitude_floor: Finite | None = None
    admissible_weight: NonNegative | None = None
    proximity_gain: NonNegative | None = None
    proximity_shape: tuple[Positive, Positive, Positive] | None = None
    proximity_epsilon: Epsilon | None = None
    obstacle_gain: NonNegative | None = None
    obstacle_epsilon: Epsilon | None = None

    def overrides(self) -> dict:
        """The fields that are set (not None), as keyword arguments of CostWeights."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


class Scenario(_Strict):
    """One encounter as a scenario file describes it (README, "Scenario files"): the
    hosts, the bogeys, the world (terrain, buildings), the sensor, the planner, the
    supervisor and the plant, with the profile, the strategy and the protected volume.
    SI units throughout; positions in the local ENU frame [m]."""

    name: Text(MAX_NAME_CHARS) = "custom"
    description: Text(MAX_DESCRIPTION_CHARS) = ""
    duration_s: Annotated[float, _Number, Field(gt=0, le=MAX_DURATION_S,
                                                allow_inf_nan=False)] = 30.0
    collision_radius: Length = 5.0  # m
    seed: Integer(0, MAX_SEED) = 0
    avoidance: Flag = True  # False: fly the course without evading (strategy "none")
    strategy: Text(100) = "mpc"  # the avoidance strategy (evade.strategies), when avoidance
    profile: Literal["paper", "daa", "daa-local"] = "daa"  # the behaviour profile (evade.profiles)
    volume: Text(100) | tuple[Length, Length] = "snmac"  # the protected volume (evade.volumes)
    stop_at_collision: Flag = True  # False: fly on through a collision (campaign statistics)
    host: HostSpec = HostSpec()
    # further UAVs running the same algorithm (cooperating)
    hosts: Annotated[list[HostSpec], Field(max_length=MAX_HOSTS - 1)] = []
    coordination: CoordinationSpec = CoordinationSpec()
    bogeys: Annotated[list[BogeySpec], Field(max_length=MAX_BOGEYS)] = []
    terrain: TerrainSpec = TerrainSpec()
    buildings: Annotated[list[BuildingSpec], Field(max_length=MAX_BUILDINGS)] = []
    sensor: SensorSpec = SensorSpec()
    planner: PlannerSpec = PlannerSpec()
    supervisor: SupervisorSpec = SupervisorSpec()
    plant: PlantSpec = PlantSpec()
    normal_weights: WeightsSpec = WeightsSpec()
    evasion_weights: WeightsSpec = WeightsSpec()
    # geodetic [lat deg, lon deg, alt m] of the ENU origin, for .daa export (evade run --daa);
    # None: evade.campaign.replay.DEFAULT_ORIGIN
    origin: tuple[Finite, Finite, Finite] | None = None

    @model_validator(mode="after")
    def _consistent(self):
        from ..strategies import get_strategy

        try:
            get_strategy(self.strategy)
        except ConfigError as error:
            raise ValueError(f"strategy: {error.reason}") from None
        from ..volumes import protected_volume

        protected_volume(self.volume)  # a ConfigError names the field
        from ..vehicles.presets import vehicle_profile

        kinds = set()
        for index, spec in enumerate([self.host, *self.hosts]):
            where = "host" if index == 0 else f"hosts.{index - 1}"
            try:
                kinds.add(vehicle_profile(spec.vehicle).kind)
            except ConfigError as error:
                raise ValueError(f"{where}.vehicle: {error.reason}") from None
        if len(kinds) > 1:
            raise ValueError("hosts: every UAV of a fleet flies the same kind of vehicle "
                             "(the compiled loop carries one vehicle type; parameters may "
                             "differ, e.g. r50 and light-helicopter)")
        if "fixed-wing" in kinds and self.plant.kind == "matched":
            raise ValueError("plant.kind: the matched plant exists for rotorcraft only")
        if self.collision_radius >= self.supervisor.caution_radius:
            raise ValueError("collision_radius: must be below supervisor.caution_radius")
        if self.origin is not None and abs(self.origin[0]) > 90.0:
            raise ValueError("origin: latitude must be within +-90 deg")
        return self

    @model_validator(mode="after")
    def _bounded(self):
        steps = self.duration_s / self.planner.dt
        if steps < 1 - 1e-9:  # the loop flies round(steps) periods: none would be flown
            raise ValueError(f"duration_s: {self.duration_s:g} s is shorter than one control "
                             f"period (planner.dt = {self.planner.dt:g} s)")
        if steps > MAX_STEPS * (1 + 1e-9):
            raise ValueError(f"duration_s: {self.duration_s:g} s at planner.dt = "
                             f"{self.planner.dt:g} s is {steps:.0f} control periods, more "
                             f"than {MAX_STEPS:,}; shorten duration_s or raise planner.dt")
        return self

    def with_changes(self, **changes) -> Scenario:
        """A validated copy with top-level or dotted changes (``"planner.horizon"``;
        numeric indices into lists, ``"bogeys.0.speed"``, and ``*`` for every element;
        :func:`set_path`). Values are in the scenario file's units (SI)."""
        data = self.model_dump()
        for key, value in changes.items():
            set_path(data, key, value)
        return scenario_from_dict(data)


def set_path(data: dict, key: str, value) -> None:
    """Set dotted ``key`` (numeric list indices, ``*`` = every element) in ``data``."""
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ConfigError(key or "set", "empty key")

    def walk(node, depth, where):
        part = parts[depth]
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if part == "*":
                indices = range(len(node))
                if not node:
                    raise ConfigError(key, f"{where or 'list'} is empty")
            else:
                try:
                    index = int(part)
                except ValueError:
                    raise ConfigError(key, f"{where} is a list: use an index or *") from None
                if not -len(node) <= index < len(node):
                    raise ConfigError(key, f"index {index} out of range ({where} has "
                                           f"{len(node)})")
                indices = [index]
            for i in indices:
                if last:
                    node[i] = copy.deepcopy(value)
                else:
                    walk(node[i], depth + 1, f"{where}.{i}")
            return
        if not isinstance(node, dict) or part not in node:
            raise ConfigError(key, "unknown scenario field"
                              + (close_key_hint(part, node) if isinstance(node, dict) else ""))
        if last:
            node[part] = copy.deepcopy(value)
        else:
            child = node[part]
            if child is None or not isinstance(child, (dict, list)):
                raise ConfigError(key, "unknown scenario field")
            walk(child, depth + 1, f"{where}.{part}" if where else part)

    walk(data, 0, "")


def _printable(part) -> str:
    """One part of a field's location as it appears in an error line: a key with control
    characters or of more than 60 characters (an unknown key is echoed) is quoted and cut."""
    text = str(part)
    if len(text) > 60 or not text.isprintable():
        text = repr(text[:57] + "..." if len(text) > 60 else text)
    return text


def _describe(error: ValidationError, model: type[BaseModel]) -> ConfigError:
    errors = error.errors()
    first = errors[0]
    if first["type"].endswith("_type"):
        # a union (volume: a name or [H, V]) reports every member it tried; the wrong-type
        # member's complaint says least about a value of the other member's type
        key = first["loc"][:1]
        first = next((e for e in errors[1:] if e["loc"][:1] == key and
                      not e["type"].endswith("_type")), first)
    loc = list(first["loc"])
    raw_loc = list(loc)
    # a discriminated union (motion segments) adds its tag to the location, and a plain
    # union the member's type ("constrained-str", "tuple[...]"): drop both
    loc = [p for i, p in enumerate(loc)
           if not (p in MOTION_KINDS and i > 0 and isinstance(loc[i - 1], int))
           and not (isinstance(p, str) and i > 0 and not p.isidentifier())]
    location = ".".join(_printable(p) for p in loc) or "scenario"
    message = first["msg"]
    if first["type"] == "extra_forbidden":
        message = "unknown key" + close_key_hint(raw_loc[-1], known_keys(model, raw_loc[:-1]))
    elif first["type"] == "missing":
        message = "missing required field"
    elif first["type"] == "literal_error" and isinstance(first.get("input"), str):
        allowed = re.findall(r"'([^']*)'", str(first.get("ctx", {}).get("expected", "")))
        message += close_key_hint(first["input"], allowed, list_known=False)
    elif message.startswith("Value error, "):
        message = message[len("Value error, "):]
        field, sep, rest = message.partition(": ")
        if sep and " " not in field:
            location = f"{location}.{field}" if location != "scenario" else field
            message = rest
    return ConfigError(location, message)


MAX_SCENARIO_FILE_BYTES = 4 * 1024 * 1024
"""Largest scenario file read [bytes] (4 MiB: 10,000 waypoints take about 0.4 MiB)."""


def scenario_from_dict(data: dict) -> Scenario:
    """Validate ``data`` (a dict as read from a scenario file).

    Parameters
    ----------
    data : dict

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        naming the first bad field (``scenario`` when ``data`` is not a dict).
    """
    if not isinstance(data, dict | Scenario):
        raise ConfigError("scenario", f"must be a dict of scenario fields, got "
                                      f"{type(data).__name__}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as error:
        raise _describe(error, Scenario) from None
    except RecursionError:
        raise ConfigError("scenario", "nested too deeply") from None


def load_scenario(path) -> Scenario:
    """Read and validate a TOML scenario file.

    Parameters
    ----------
    path : str or os.PathLike
        a regular file of at most :data:`MAX_SCENARIO_FILE_BYTES`, UTF-8 (a
        byte-order mark is allowed).

    Returns
    -------
    Scenario
        named after the file's stem unless it sets ``name``.

    Raises
    ------
    ConfigError
        naming the path (missing, not a regular file, too large, not UTF-8, not
        TOML, nested too deeply) or the first bad field.
    """
    from ..traffic.files import read_capped_bytes

    if not isinstance(path, str | os.PathLike) or isinstance(path, bytes):
        raise ConfigError("path", f"must be a file path (str or os.PathLike), got "
                                  f"{type(path).__name__}")
    path = Path(path)
    try:
        raw = read_capped_bytes(path, str(path), MAX_SCENARIO_FILE_BYTES)
    except ConfigError as error:  # the field already names the path
        raise ConfigError(str(path), error.reason.removesuffix(f": {path}")) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = raw[:error.start].count(b"\n") + 1
        raise ConfigError(str(path), f"not UTF-8 text (line {line})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(str(path), f"not valid TOML ({error})") from None
    except RecursionError:
        raise ConfigError(str(path), "not a scenario: nested too deeply") from None
    data.setdefault("name", path.stem)
    _anchor_recorded_paths(data, path.resolve().parent)
    return scenario_from_dict(data)


def _anchor_recorded_paths(data, folder: Path) -> None:
    """Make the relative file paths of recorded motions absolute (relative to ``folder``),
    so the scenario flies the same record wherever it is stored or re-flown from."""
    for bogey in data.get("bogeys", []) if isinstance(data.get("bogeys"), list) else []:
        motion = bogey.get("motion") if isinstance(bogey, dict) else None
        for segment in motion if isinstance(motion, list) else []:
            if isinstance(segment, dict) and segment.get("kind") == "recorded" and isinstance(
                    segment.get("path"), str) and not Path(segment["path"]).is_absolute():
                segment["path"] = str(folder / segment["path"])
    hosts = [data.get("host")] + (data["hosts"] if isinstance(data.get("hosts"), list) else [])
    for host in hosts:  # host.track
        track = host.get("track") if isinstance(host, dict) else None
        if isinstance(track, dict) and isinstance(track.get("path"), str) and not Path(
                track["path"]).is_absolute():
            track["path"] = str(folder / track["path"])
