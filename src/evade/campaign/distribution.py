"""The encounter distribution of a Monte Carlo campaign, reproducible from a seed.

One *encounter* is a :class:`~evade.sim.scenario.Scenario`: the host flies a
straight leg (course 090, i.e. east) at its cruise speed; 1 to 3 bogeys fly
straight lines at constant speed and altitude. :func:`sample_encounter` draws
one from an :class:`EncounterDistribution` with ``numpy.random.default_rng(seed)``;
the same seed always gives the same scenario (on any machine: only numpy's
``Generator`` and arithmetic are involved).

What is sampled (defaults of :class:`EncounterDistribution`)
------------------------------------------------------------
================================  ==========================================================
bogey count                       1, 2 or 3 with probabilities 0.60, 0.25, 0.15
incident angle (each bogey)       uniform over the circle, [-180, 180) deg (0 = head-on,
                                  the convention of :mod:`evade.sim.scenario`)
bogey speed (each bogey)          uniform [2, 20] m/s (the paper flies 2-30 m/s; above
                                  ~20 m/s the 50 m laser leaves < 2 s of warning)
host cruise speed                 uniform over {2.0, 2.5, ..., 5.0} m/s (paper: 3 m/s)
host altitude                     uniform over {10, 20, 30} m AGL (paper: 10 m)
horizontal offset at the          Laplace(0, 8 m) truncated to |h| <= 60 m: most of the
unavoided closest approach        mass near 0, so that many unequipped encounters are
(each bogey, + = host's left)     NMACs; P(|h| < 15.24 m) ~ 0.85
vertical offset at the            Laplace(0, 3 m) truncated to |v| <= 20 m and to a bogey
unavoided closest approach        altitude >= 2 m AGL; P(|v| < 4.57 m) ~ 0.78
time of the unavoided closest     first bogey uniform [8, 20] s; further bogeys the first's
approach t_cpa (each bogey)       t_cpa + uniform [-3, 3] s, at least 4 s ("arriving within
                                  a few seconds of each other")
sensor profile                    one of ``sensors``, uniform (default: the 50 m laser)
sensor noise (per axis)           uniform [0, 0.3] m, isotropic Gaussian (``noise_std``)
detection probability             uniform [0.85, 1] per bogey per period
wind                              speed uniform [0, 4] m/s, direction uniform, constant
duration                          latest t_cpa + 15 s (time to rejoin the course)
================================  ==========================================================

Truncations are done by redrawing (rejection), so the kept values keep the
Laplace shape inside the bounds. A bogey whose start range (below) would be
under ``min_start_range`` = 20 m (twice sigma_a) is redrawn whole (speed,
angle, offsets, t_cpa): with a closing speed near 0 (a bogey overtaking at
almost the host's own velocity) the fixed t_cpa window would otherwise start
the encounter with the bogey already beside the host, even inside the
collision radius. It removes closing speeds below about 20 m / t_cpa
(1-2.5 m/s).

Derived quantities
------------------
* ``start_range_m`` of a bogey is set so that, unavoided, its closest
  approach happens exactly at its t_cpa: the along-track distance (along the
  relative velocity) is ``closing_speed * t_cpa`` and ``start_range =
  hypot(closing * t_cpa, h, v)``. The along-track distance is at least 1 cm
  (the scenario requires start range > miss distance; with
  ``min_start_range = 0`` that floor acts when the bogey almost matches the
  host's velocity). The closing speed is ``|v_bogey - v_host|`` of the
  unavoided geometry.
* ``host.route_length`` = cruise * duration + 100 m, so the run never ends
  at the end of the leg.
* ``planner.time_budget_ms = 0``: the solver's wall-clock budget is switched
  off (it is then bounded by ``planner.max_iterations`` alone). With a budget
  the number of iterations, hence the trajectory, would depend on how loaded
  the machine is (a campaign loads every core) and on which machine flew the
  encounter; without it an encounter is a pure function of its scenario, so a
  row of a campaign is reproduced exactly when the encounter is re-flown
  alone, locally or on a Dask worker. (At the 40 ms period the median solve
  takes well under 1 ms, so the budget does not bind in practice anyway.)
* ``seed`` of the scenario (sensor noise and detection draws) is the
  encounter seed.
* ``stop_at_collision = False``: a run flies on through a collision, so the
  minimum separation of an unequipped encounter is its true closest approach
  (not the first instant below 5 m) and NMACs are judged on the whole flight.

Why a grid for cruise speed and altitude: the tracking law of eq. (7) is
designed per trim (cruise velocity and position) by an output-feedback LQR
solve that costs ~0.17 s, longer than flying an encounter; on a grid the
campaign workers compute each gain once and reuse it (see
:mod:`evade.campaign.runner`). The absolute course is fixed (090): without wind
or terrain the problem is invariant under rotation, and the incident angle
covers every relative direction.

Manoeuvring intruders
---------------------
With ``manoeuvre_share > 0`` (the ``manoeuvring`` distribution: 0.5; the default
0, every bogey straight) each bogey manoeuvres with that probability. The
manoeuvre (chosen ranges, at small-UAV scale: a 10 m/s bogey turning at 20
deg/s flies a 29 m radius):

================================  ==========================================================
kind                              uniform over ``manoeuvre_kinds``: ``turn``, ``climb``
                                  (a climb or descent) or ``turn+climb`` (both at once)
turn rate                         uniform [5, 20] deg/s, left or right with equal odds
vertical speed                    uniform [0.5, 2.5] m/s, up or down with equal odds; a
                                  descent that would reach ``min_bogey_altitude`` climbs
start                             the straight-line t_cpa minus uniform [1, 8] s, not
                                  before 0.5 s (the tracker has seen the bogey fly)
duration                          uniform [2, 10] s (then it flies straight / levels off)
================================  ==========================================================

The geometry above is drawn as for a straight bogey (``start_range_m`` places
its *straight-line* closest approach at t_cpa), so a manoeuvre moves the true
closest approach away from where constant-velocity prediction puts it. The
draws come from a third generator spawned from the seed (key 2), eight per
bogey whatever is kept, so the geometry and conditions of a seed are the
default distribution's and a manoeuvring campaign is paired encounter by
encounter with a straight one. A row records ``motion_kind`` (``straight``,
the kind all manoeuvring bogeys share, or ``mixed``) and ``bogey<j>_motion_kind``.

Encounter seeds
---------------
Encounter ``i`` of a campaign with seed ``s`` has the seed
:func:`encounter_seed` ``(s, i)``: 63 bits of
``numpy.random.SeedSequence(entropy=s, spawn_key=(i,))`` (the ``i``-th child of
``SeedSequence(s)``), so encounters are statistically independent, each can be
generated alone (no need to draw the first ``i - 1``), and extending a campaign
(a larger ``n``) keeps the encounters it already has. The seed is stored in
every results row; :func:`sample_encounter` with it regenerates the encounter.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..errors import ConfigError
from ..sim.scenario import Scenario, check_seed, scenario_from_dict

_PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
_NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]

ROUTE_MARGIN_M = 100.0  # m of leg beyond cruise * duration
MIN_ALONG_TRACK_M = 0.01  # m: the bogey starts at least this far before its closest point
MAX_REDRAWS = 10_000  # rejection sampling guard


class EncounterDistribution(BaseModel):
    """Ranges of the sampled encounter parameters (module doc; SI units, degrees).

    Every field has a documented default; change any of them to define another
    distribution (e.g. ``EncounterDistribution(sensor="vision")``). The whole
    record is stored with a campaign's results, and ``resume`` refuses to
    continue a campaign with a different one.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    bogey_count_probabilities: tuple[_NonNegativeFloat, ...] = (0.60, 0.25, 0.15)
    """P(1 bogey), P(2 bogeys), ...; sums to 1."""
    incident_angle_deg: tuple[float, float] = (-180.0, 180.0)
    """uniform [lo, hi) [deg]; 0 = head-on."""
    bogey_speed: tuple[_NonNegativeFloat, _NonNegativeFloat] = (2.0, 20.0)
    """uniform [lo, hi] [m/s]."""
    cruise_speeds: tuple[_PositiveFloat, ...] = (2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0)
    """host cruise speed, uniform over these values [m/s]."""
    altitudes: tuple[float, ...] = (10.0, 20.0, 30.0)
    """host altitude AGL, uniform over these values [m]."""
    horizontal_offset_scale: _PositiveFloat = 8.0
    """Laplace scale b of the horizontal miss distance [m]."""
    horizontal_offset_max: _PositiveFloat = 60.0
    """truncation |h| <= this [m]."""
    vertical_offset_scale: _PositiveFloat = 3.0
    """Laplace scale b of the vertical miss distance [m]."""
    vertical_offset_max: _PositiveFloat = 20.0
    """truncation |v| <= this [m]."""
    min_bogey_altitude: float = 2.0
    """bogeys fly at least this high AGL [m]."""
    t_cpa: tuple[_PositiveFloat, _PositiveFloat] = (8.0, 20.0)
    """first bogey's time of unavoided closest approach, uniform [lo, hi] [s]."""
    t_cpa_spread: _NonNegativeFloat = 3.0
    """further bogeys: the first's t_cpa + uniform [-spread, spread] [s]."""
    t_cpa_min: _PositiveFloat = 4.0
    """no closest approach earlier than this [s]."""
    after_cpa: _PositiveFloat = 15.0
    """flown after the latest closest approach [s]."""
    min_start_range: _NonNegativeFloat = 20.0
    """a bogey that would start nearer than this [m] is redrawn (module doc)."""
    sensor: Literal["laser", "vision"] = "laser"
    """sensor profile of the host (50 m laser, 100 m vision) when ``sensors`` is empty."""
    sensors: tuple[Literal["laser", "vision"], ...] = ()
    """sensor profiles drawn uniformly per encounter (empty: always ``sensor``)."""
    noise_std: tuple[_NonNegativeFloat, _NonNegativeFloat] = (0.0, 0.3)
    """sensor position noise per axis, uniform [lo, hi] [m]."""
    detection_probability: tuple[_NonNegativeFloat, _NonNegativeFloat] = (0.85, 1.0)
    """per bogey and period, uniform [lo, hi]."""
    wind_speed: tuple[_NonNegativeFloat, _NonNegativeFloat] = (0.0, 4.0)
    """constant wind, uniform [lo, hi] [m/s], from a uniform direction."""
    horizon: Annotated[int, Field(ge=2, le=1000)] = 100
    """MPC horizon N."""
    manoeuvre_share: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = 0.0
    """probability that a bogey manoeuvres (0: every bogey flies straight, the default;
    module doc, "Manoeuvring intruders")."""
    manoeuvre_kinds: tuple[Literal["turn", "climb", "turn+climb"], ...] = (
        "turn", "climb", "turn+climb")
    """manoeuvre of a manoeuvring bogey, uniform over these."""
    turn_rate_deg_s: tuple[_PositiveFloat, _PositiveFloat] = (5.0, 20.0)
    """|course rate| of a turn, uniform [lo, hi] [deg/s]; left or right with equal odds."""
    vertical_rate: tuple[_PositiveFloat, _PositiveFloat] = (0.5, 2.5)
    """|vertical speed| of a climb or descent, uniform [lo, hi] [m/s]; up or down with equal
    odds (down only where it keeps the bogey above ``min_bogey_altitude``)."""
    manoeuvre_lead_s: tuple[_NonNegativeFloat, _NonNegativeFloat] = (1.0, 8.0)
    """the manoeuvre starts this long before the bogey's straight-line t_cpa, uniform
    [lo, hi] [s] (not before t = 0.5 s)."""
    manoeuvre_duration_s: tuple[_PositiveFloat, _PositiveFloat] = (2.0, 10.0)
    """manoeuvre duration, uniform [lo, hi] [s]."""

    @model_validator(mode="after")
    def _consistent(self):
        p = self.bogey_count_probabilities
        if not p or abs(sum(p) - 1.0) > 1e-9:
            raise ValueError("bogey_count_probabilities: must be non-empty and sum to 1")
        for name in ("incident_angle_deg", "bogey_speed", "t_cpa", "noise_std",
                     "detection_probability", "wind_speed", "turn_rate_deg_s",
                     "vertical_rate", "manoeuvre_lead_s", "manoeuvre_duration_s"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
                raise ValueError(f"{name}: needs finite bounds with lo <= hi")
        if self.detection_probability[1] > 1.0 or self.detection_probability[0] <= 0.0:
            raise ValueError("detection_probability: must lie in (0, 1]")
        if self.manoeuvre_share > 0 and not self.manoeuvre_kinds:
            raise ValueError("manoeuvre_kinds: needs at least one kind when "
                             "manoeuvre_share > 0")
        if not self.cruise_speeds:
            raise ValueError("cruise_speeds: needs at least one value")
        if not self.altitudes or not all(math.isfinite(a) for a in self.altitudes):
            raise ValueError("altitudes: needs at least one finite value")
        if self.min_bogey_altitude > min(self.altitudes) + self.vertical_offset_max:
            raise ValueError("min_bogey_altitude: unreachable with these altitudes and "
                             "vertical_offset_max")
        return self

    @property
    def max_bogeys(self) -> int:
        return len(self.bogey_count_probabilities)

    @property
    def min_bogeys(self) -> int:
        """The fewest bogeys an encounter can have (the first count drawn with P > 0)."""
        return 1 + next(j for j, p in enumerate(self.bogey_count_probabilities) if p > 0)


def make_distribution(**fields) -> EncounterDistribution:
    """An :class:`EncounterDistribution`, with ConfigError (field: reason) if invalid."""
    try:
        return EncounterDistribution(**fields)
    except ValidationError as error:
        first = error.errors()[0]
        location = ".".join(str(p) for p in first["loc"]) or "distribution"
        message = first["msg"]
        if message.startswith("Value error, "):
            field, _, rest = message[len("Value error, "):].partition(": ")
            location, message = (field, rest) if rest else (location, field)
        raise ConfigError(location, message) from None


def encounter_seed(campaign_seed: int, index: int) -> int:
    """The seed of encounter ``index`` of campaign ``campaign_seed`` (module doc)."""
    if int(campaign_seed) < 0 or int(index) < 0:
        raise ConfigError("seed", "campaign seed and encounter index must be >= 0")
    sequence = np.random.SeedSequence(entropy=int(campaign_seed), spawn_key=(int(index),))
    return int(sequence.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def closing_speed(cruise_speed: float, bogey_speed: float, incident_angle_deg: float) -> float:
    """|v_bogey - v_host| [m/s] of the unavoided geometry (0 deg = head-on)."""
    a = math.radians(incident_angle_deg)
    return math.hypot(cruise_speed + bogey_speed * math.cos(a), bogey_speed * math.sin(a))


def _truncated_laplace(rng: np.random.Generator, scale: float, lo: float, hi: float) -> float:
    for _ in range(MAX_REDRAWS):
        value = float(rng.laplace(0.0, scale))
        if lo <= value <= hi:
            return value
    return float(min(max(0.0, lo), hi))  # pragma: no cover - bounds always contain 0 here


def sample_encounter(distribution: EncounterDistribution | None = None, seed: int = 0, *,
                     name: str | None = None, profile: str | None = None) -> Scenario:
    """Draw one encounter from ``distribution`` with ``numpy.random.default_rng(seed)``.

    The draws happen in a fixed order (bogey count, cruise speed, altitude, then
    for each bogey: speed, incident angle, horizontal offset, vertical offset,
    t_cpa; then the sensor profile, noise, detection probability and wind, from a
    generator of their own so the geometry of a seed does not depend on them),
    so a seed always gives the same scenario. ``name`` defaults to
    ``encounter-<seed>``; ``profile`` sets the scenario's behaviour profile
    (:mod:`evade.profiles`; it does not change what is drawn).
    """
    d = distribution if distribution is not None else EncounterDistribution()
    seed = int(seed)
    check_seed(seed)
    rng = np.random.default_rng(seed)
    count = int(rng.choice(len(d.bogey_count_probabilities),
                           p=np.asarray(d.bogey_count_probabilities))) + 1
    cruise = float(d.cruise_speeds[int(rng.integers(len(d.cruise_speeds)))])
    altitude = float(d.altitudes[int(rng.integers(len(d.altitudes)))])
    bogeys, t_cpas = [], []
    v_low = max(-d.vertical_offset_max, d.min_bogey_altitude - altitude)
    for j in range(count):
        for _ in range(MAX_REDRAWS):
            speed = float(rng.uniform(*d.bogey_speed))
            lo, hi = d.incident_angle_deg
            angle = float(rng.uniform(lo, hi)) if hi > lo else float(lo)
            offset = _truncated_laplace(rng, d.horizontal_offset_scale,
                                        -d.horizontal_offset_max, d.horizontal_offset_max)
            vertical = _truncated_laplace(rng, d.vertical_offset_scale, v_low,
                                          d.vertical_offset_max)
            if j == 0:
                t_cpa = float(rng.uniform(*d.t_cpa))
            else:
                t_cpa = t_cpas[0] + float(rng.uniform(-d.t_cpa_spread, d.t_cpa_spread))
            t_cpa = max(t_cpa, d.t_cpa_min)
            closing = closing_speed(cruise, speed, angle)
            miss = math.hypot(offset, vertical)
            start_range = math.hypot(max(closing * t_cpa, MIN_ALONG_TRACK_M), miss)
            if start_range >= d.min_start_range:
                break
        t_cpas.append(t_cpa)
        bogeys.append({"speed": speed, "incident_angle_deg": angle, "offset_m": offset,
                       "vertical_offset_m": vertical, "start_range_m": start_range})
    duration = round(max(t_cpas) + d.after_cpa, 2)
    if d.manoeuvre_share > 0:  # a generator of its own: the geometry above is unchanged
        _add_manoeuvres(d, seed, bogeys, t_cpas, altitude, duration)
    label = name if name is not None else f"encounter-{seed}"
    # the conditions: a generator of their own (spawned from the seed), after the geometry
    conditions = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
    sensor = (d.sensors[int(conditions.integers(len(d.sensors)))] if d.sensors
              else d.sensor)
    noise = float(conditions.uniform(*d.noise_std))
    detection = float(min(conditions.uniform(*d.detection_probability), 1.0))
    wind_speed = float(conditions.uniform(*d.wind_speed))
    wind_direction = float(conditions.uniform(0.0, 2.0 * math.pi))
    wind = (round(wind_speed * math.cos(wind_direction), 6),
            round(wind_speed * math.sin(wind_direction), 6), 0.0)
    data = {
        "name": label,
        "description": f"campaign encounter, seed {seed}, {count} bogey(s), {sensor}",
        "duration_s": duration,
        "seed": seed,
        "stop_at_collision": False,  # fly on, so an unavoided encounter's true CPA is measured
        "host": {"cruise_speed": cruise, "altitude": altitude, "course_deg": 90.0,
                 "route_length": round(cruise * duration + ROUTE_MARGIN_M, 1)},
        "bogeys": bogeys,
        "sensor": {"profile": sensor, "noise_std": round(noise, 6),
                   "detection_probability": round(detection, 6)},
        "planner": {"horizon": d.horizon, "time_budget_ms": 0.0},
        "plant": {"wind": wind},
    }
    if profile is not None:
        data["profile"] = profile
    return scenario_from_dict(data)


MIN_MANOEUVRE_START_S = 0.5  # s, a manoeuvre starts after the bogey has been seen flying


def _add_manoeuvres(d: EncounterDistribution, seed: int, bogeys: list, t_cpas: list,
                    altitude: float, duration: float) -> None:
    """Give some of ``bogeys`` a turn and/or climb (module doc); draws from a generator
    spawned from ``seed`` (key 2), a fixed number of draws per bogey."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
    for bogey, t_cpa in zip(bogeys, t_cpas, strict=True):
        draws = rng.uniform(size=8)  # share, kind, rate, sign, vertical, sign, lead, length
        if draws[0] >= d.manoeuvre_share:
            continue
        kind = d.manoeuvre_kinds[min(int(draws[1] * len(d.manoeuvre_kinds)),
                                     len(d.manoeuvre_kinds) - 1)]
        lo, hi = d.manoeuvre_lead_s
        start = max(t_cpa - (lo + (hi - lo) * draws[6]), MIN_MANOEUVRE_START_S)
        lo, hi = d.manoeuvre_duration_s
        length = min(lo + (hi - lo) * draws[7], max(duration - start, 0.1))
        motion = []
        if "turn" in kind:
            lo, hi = d.turn_rate_deg_s
            rate = (lo + (hi - lo) * draws[2]) * (1.0 if draws[3] < 0.5 else -1.0)
            motion.append({"kind": "turn", "start_s": round(start, 3),
                           "turn_rate_deg_s": round(rate, 6), "duration_s": round(length, 3)})
        if "climb" in kind:
            lo, hi = d.vertical_rate
            rate = (lo + (hi - lo) * draws[4]) * (1.0 if draws[5] < 0.5 else -1.0)
            lowest = altitude + bogey["vertical_offset_m"] - abs(rate) * length  # level before
            if rate < 0 and lowest < d.min_bogey_altitude:
                rate = -rate  # a descent would reach the ground: climb instead
            motion.append({"kind": "climb", "start_s": round(start, 3),
                           "vertical_speed_mps": round(rate, 6),
                           "duration_s": round(length, 3)})
        bogey["motion"] = motion


def motion_kind(bogey) -> str:
    """The motion kind of a bogey spec: ``straight``, ``turn``, ``climb``, ``turn+climb``,
    ``recorded`` or the ``+``-joined kinds of its segments."""
    kinds = sorted({m.kind for m in bogey.motion if m.kind != "straight"},
                   key=("turn", "climb", "speed_change", "waypoints", "recorded").index)
    return "+".join(kinds) if kinds else "straight"


def encounter_motion_kind(scenario: Scenario) -> str:
    """The motion kind of an encounter: ``straight`` if every bogey flies straight, the
    one kind all manoeuvring bogeys share, else ``mixed``."""
    kinds = {motion_kind(b) for b in scenario.bogeys} - {"straight"}
    if not kinds:
        return "straight"
    return kinds.pop() if len(kinds) == 1 else "mixed"


def motion_parameter_kinds(max_bogeys: int) -> dict[str, str]:
    """The motion columns of a campaign row (``motion_kind``, ``bogey<j>_motion_kind``)."""
    return {"motion_kind": "str", **{f"bogey{j}_motion_kind": "str" for j in range(max_bogeys)}}


def encounter_parameters(scenario: Scenario, max_bogeys: int = 3) -> dict:
    """The encounter's parameters, flattened (``bogey<j>_*`` padded with None).

    Besides the scenario's own fields, ``bogey<j>_closing_speed`` [m/s] and
    ``bogey<j>_t_cpa_s`` (time of the unavoided closest approach) are derived,
    and ``t_cpa_s`` / ``closing_speed`` are those of the first bogey.
    """
    host = scenario.host
    row = {
        "n_bogeys": len(scenario.bogeys),
        "host_cruise_speed": float(host.cruise_speed),
        "host_altitude": float(host.altitude),
        "sensor_profile": scenario.sensor.profile,
        "sensor_noise_std": float(scenario.sensor.noise_std),
        "detection_probability": float(scenario.sensor.detection_probability),
        "wind_speed": float(math.hypot(*scenario.plant.wind[:2])),
        "profile": scenario.profile,
        "duration_s": float(scenario.duration_s),
        "horizon": int(scenario.planner.horizon),
    }
    for j in range(max(max_bogeys, len(scenario.bogeys))):
        keys = ("speed", "incident_angle_deg", "offset_m", "vertical_offset_m",
                "start_range_m", "closing_speed", "t_cpa_s")
        if j >= len(scenario.bogeys):
            row.update({f"bogey{j}_{k}": None for k in keys})
            continue
        b = scenario.bogeys[j]
        closing = closing_speed(host.cruise_speed, b.speed, b.incident_angle_deg)
        along = math.sqrt(max(b.start_range_m**2 - b.offset_m**2 - b.vertical_offset_m**2,
                              0.0))
        t_cpa = along / closing if closing > 1e-9 else math.inf
        row.update({
            f"bogey{j}_speed": float(b.speed),
            f"bogey{j}_incident_angle_deg": float(b.incident_angle_deg),
            f"bogey{j}_offset_m": float(b.offset_m),
            f"bogey{j}_vertical_offset_m": float(b.vertical_offset_m),
            f"bogey{j}_start_range_m": float(b.start_range_m),
            f"bogey{j}_closing_speed": float(closing),
            f"bogey{j}_t_cpa_s": float(t_cpa),
        })
    row["closing_speed"] = row.get("bogey0_closing_speed")
    row["t_cpa_s"] = row.get("bogey0_t_cpa_s")
    # the motion columns (kept by a schema that lists motion_parameter_kinds)
    row["motion_kind"] = encounter_motion_kind(scenario)
    for j in range(max(max_bogeys, len(scenario.bogeys))):
        row[f"bogey{j}_motion_kind"] = (motion_kind(scenario.bogeys[j])
                                        if j < len(scenario.bogeys) else None)
    return row


HARSH = EncounterDistribution(
    bogey_count_probabilities=(0.4, 0.35, 0.25), bogey_speed=(5.0, 28.0),
    horizontal_offset_scale=12.0, vertical_offset_scale=5.0, vertical_offset_max=25.0,
    t_cpa=(6.0, 20.0), sensors=("laser", "vision"), noise_std=(0.0, 0.5),
    detection_probability=(0.7, 1.0), wind_speed=(0.0, 6.0))
"""The harsher distribution (README, "campaigns"): faster bogeys (5-28 m/s), larger
horizontal (Laplace 12 m) and vertical (Laplace 5 m, up to 25 m) offsets, more than
one bogey more often (40/35/25 %), both sensor profiles (laser or vision), more noise
(0-0.5 m), lower detection probability (0.7-1) and more wind (0-6 m/s)."""

MANOEUVRING = EncounterDistribution(manoeuvre_share=0.5)
"""The default distribution with manoeuvring intruders (module doc, "Manoeuvring
intruders"): each bogey manoeuvres with probability 0.5 (a turn, a climb or descent, or
both at once, with equal odds) starting 1-8 s before its straight-line closest approach,
for 2-10 s, at 5-20 deg/s and 0.5-2.5 m/s. The geometry of a seed is the default
distribution's (the manoeuvres come from a generator of their own), so the two are
paired encounter by encounter."""

DISTRIBUTIONS = {"default": EncounterDistribution(), "harsh": HARSH,
                 "manoeuvring": MANOEUVRING}
"""The named encounter distributions (``evade campaign --distribution NAME``)."""
