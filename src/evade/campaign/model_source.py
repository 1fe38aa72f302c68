"""Campaign encounters drawn from MIT Lincoln Laboratory's encounter models.

:class:`ModelSource` is an *encounter source* of :func:`evade.campaign.runner.run_campaign`
(like :class:`~evade.campaign.runner.DistributionSource`): encounter ``index`` of
campaign ``seed`` is drawn with ``numpy.random.default_rng(encounter_seed(seed, index))``
(:func:`~evade.campaign.distribution.encounter_seed`) and is a
:class:`~evade.sim.scenario.Scenario` whose one bogey flies an intruder track
sampled from the chosen model (:mod:`evade.campaign.encounter_models`) as a
``recorded`` motion (:mod:`evade.traffic.motion`).

What one encounter is (defaults; every range is a field)
--------------------------------------------------------
=========================  =============================================================
host cruise speed          uniform over {2.0, 2.5, ..., 5.0} m/s (a small multirotor or
                           the paper's R-50; the default campaign's grid)
host altitude              uniform over {10, 20, 30, 60, 90, 120} m AGL (the default
                           campaign's 10/20/30 m and the rest of the 400 ft small-UAS
                           band)
host route                 straight, course 090 (east) from (0, 0): the problem is
                           invariant under rotation and the intruder course is drawn
intruder track             :func:`~evade.campaign.encounter_models.sample_intruder`: the
                           model's networks, its altitude layer conditioned on the host's
                           altitude band, placed so that, unavoided, it passes the
                           straight-flying host at the drawn t_ca, HMD and VMD
t_ca                       uniform [10, 16] s (:data:`CAMPAIGN_MODEL_DISTRIBUTION`)
HMD, VMD                   uniform [0, 30.48] m and [-9.144, 9.144] m (100 ft and 30 ft,
                           twice the sNMAC cylinder: about a quarter of the unequipped
                           encounters are sNMACs)
after t_ca                 10 s flown after the closest approach
duration                   t_ca + 10 s, down to the 40 ms grid (20-26 s, 500-650 steps)
sensor                     the 50 m laser (``sensor``), noise per axis uniform
                           [0, 0.3] m, detection probability uniform [0.85, 1] per period
                           (the default campaign's)
wind                       none (``wind_speed`` = (0, 0)): the model tracks are ground
                           tracks drawn without a wind field, and a host flying in a
                           wind would not follow the straight line the placement assumes
=========================  =============================================================

**Timing.** The intruders are slow (paragliders 9-18 m/s, paramotors 9-23 m/s,
balloons drift 0.5-5 m/s) but the 50 m laser sees them late: at a closing
speed of 15 m/s the host has about 3.3 s between first detection and the
closest approach. A t_ca of at least 10 s starts every intruder whose closing
speed exceeds 5 m/s outside the sensor's range, so detection happens in the
run (not at t = 0) and the tracker has the time it needs before the
alert; slower intruders start inside the range (the start is at least 20 m
from the host) and are seen at once, with 10 s or more to react. t_ca up to
16 s (instead of the 15-25 s of
:data:`~evade.campaign.encounter_models.DEFAULT_MODEL_DISTRIBUTION`) and 10 s
after it keep the runs short -- the first seconds of a fast intruder's run
are flown with nothing in range -- and the model tracks short (21-27 samples),
which the dynamic limits then drop less often. Ten seconds after t_ca cover
the closest approach of an avoided encounter (a few seconds late at most) and
most of the route deviation; rejoin times longer than that are not measured.
The faster models (gliders 15-67 m/s, VFR 31-129 m/s) are flown with the same
timing: the 50 m laser gives them 0.5-2 s of warning, which the results show.

**Ground clearance.** The simulator refuses a bogey that comes within
:data:`~evade.sim.simulator.MIN_BOGEY_CLEARANCE` (1 m) of the ground. The sampler
rejects tracks below 0 AGL; a drawn encounter whose flown track (the cubic
interpolation at the 40 ms steps) comes within 1 m of the ground is redrawn
whole from the same generator (counted in ``model_redraws``: about 1-5 % at
30 m, more at 10 m). This removes a sliver of the VMD range for a host at
10 m (an intruder below 1 m) and tracks that land during the encounter.

Intruder motion as data
-----------------------
The track is the model's placed Euler kinematics (1-s steps,
:func:`~evade.campaign.encounter_models.sample_intruder`), a piecewise-linear
path. It is flown as a ``recorded`` motion through the cubic spline of
:mod:`evade.traffic.recorded`, which passes through every sample and has a
continuous velocity and acceleration (what a tracker sees of a real aircraft).
The samples are that path read every second *on a grid through t_ca*
(run times ``t_ca + k``, integer k, the first at or before 0 and the last at or
after the end of the run; :func:`aligned_samples`), not at the model's own
integer seconds: t_ca is then a knot, so the flown intruder is exactly where
the placement put it at t_ca -- the unequipped flight's horizontal and
vertical separations at t_ca equal the drawn HMD and VMD to rounding (the
unequipped host flies its straight route exactly; tested). Between the knots
the spline cuts the corners of the Euler path by at most a few decimetres on a
10 deg/s turn, so its velocity at t_ca, and hence the time and size of the
flown closest approach, differ slightly from the drawn ones (the row records
the drawn ones; the ``_off`` run measures the flown ones).

A ``recorded`` motion reads its samples from a file. A campaign row must
re-fly by its seed alone, in this process, a local worker or a Dask worker, so:

* when :class:`~evade.traffic.motion.RecordedMotion` accepts inline
  ``samples`` (rows ``[t, x, y, z]``, s and ENU m; :data:`INLINE_SAMPLES`), the
  samples are written into the scenario itself: the row's ``scenario_json``
  is then the whole encounter and needs no file anywhere;
* otherwise the track is written to a content-addressed Parquet file
  ``<track_dir>/<model>-<sha256 of the samples>.parquet`` (columns time, x, y,
  z; float64, so the samples round-trip exactly) before the encounter is
  flown, and the scenario names it by its absolute path. ``evade campaign
  --model`` puts them in ``<out>/tracks``. Local workers and a Dask
  ``LocalCluster`` share the file; remote Dask workers need ``--out`` on a
  shared filesystem. A missing or moved file is re-created from the row
  alone: the scenario's ``description`` records the generator (model,
  encounter seed, both distributions) and :func:`ensure_track_files`
  regenerates the track, checks it against the hash in the file name and
  writes it (:func:`scenario_for_model_encounter` does this for a results
  file).

Row columns (:meth:`ModelSource.parameter_kinds`)
-------------------------------------------------
``model``; the host's ``host_cruise_speed`` [m/s], ``host_altitude`` [m],
``sensor_profile``, ``sensor_noise_std`` [m], ``detection_probability``,
``wind_speed`` [m/s], ``profile``, ``duration_s``, ``horizon``, ``n_bogeys`` (1)
as in the default campaign; every sampled variable of
:class:`~evade.campaign.encounter_models.SampledIntruder` prefixed ``model_``
(``model_t_ca_s``, ``model_hmd_m``, ``model_vmd_m``, ``model_side``,
``model_course_rad``, ``model_layer``, ``model_initial_bin_<var>``,
``model_initial_<var>_<unit>`` in the model's native units, ``model_drift_speed_m_s``
for the balloon, ``model_candidates``, ``model_geometry_draws``,
``model_zero_column_draws``, ``model_start_range_m`` and the unavoided closest
approach ``model_cpa_*``); derived: ``model_intruder_speed_m_s`` and
``model_intruder_vertical_rate_m_s`` (at t_ca), ``model_closing_speed_m_s``
(horizontal ``|v_i - v_o|`` at t_ca), ``model_redraws``, ``model_track_sha256``,
and ``closing_speed`` / ``t_cpa_s`` (the generic names of the default campaign).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import uuid
from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..errors import ConfigError, EvadeError, unknown_name
from ..sim.scenario import check_seed
from .distribution import ROUTE_MARGIN_M, encounter_seed
from .encounter_models import (
    MODEL_NAMES,
    UNITS,
    EncounterModel,
    ModelEncounterDistribution,
    SampledIntruder,
    load_model,
    sample_intruder,
)

GENERATOR = "evade.campaign.model_source"
"""``generator`` of the provenance record in a model encounter's description."""
TRACK_FORMAT_VERSION = 1
"""Part of the hashed content of a track file (bumped if the layout changes)."""
TRACK_COLUMNS = ("time", "x", "y", "z")
DEFAULT_TRACK_DIR = Path(tempfile.gettempdir()) / "evade-model-tracks"
"""Where track files go when no ``track_dir`` is given."""
CAMPAIGN_DT_S = 0.04
"""Control period of the campaign encounters [s] (the scenario default)."""

CAMPAIGN_MODEL_DISTRIBUTION = ModelEncounterDistribution(t_ca_s=(10.0, 16.0), after_ca_s=10.0)
"""The placement of campaign encounters (module doc, "Timing"): t_ca uniform [10, 16] s,
10 s after it; HMD, VMD and the rest as the defaults of
:class:`~evade.campaign.encounter_models.ModelEncounterDistribution`."""

_Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
_NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


def _recorded_motion_fields() -> frozenset:
    from ..traffic.motion import RecordedMotion

    return frozenset(RecordedMotion.model_fields)


INLINE_SAMPLES = "samples" in _recorded_motion_fields()
"""True when a ``recorded`` motion can carry its samples inline (module doc)."""


class ModelHostDistribution(BaseModel):
    """The host and the conditions of a model encounter (module doc; SI units).

    The cruise speed and altitude are drawn from grids so that each eq. (7) tracking
    gain is designed once per machine (:mod:`evade.campaign.runner`).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    cruise_speeds: tuple[_Positive, ...] = (2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0)
    """host cruise speed, uniform over these values [m/s]."""
    altitudes: tuple[_Positive, ...] = (10.0, 20.0, 30.0, 60.0, 90.0, 120.0)
    """host altitude AGL, uniform over these values [m]."""
    sensor: Literal["laser", "vision"] = "laser"
    """sensor profile (50 m laser, 100 m vision)."""
    noise_std: tuple[_NonNegative, _NonNegative] = (0.0, 0.3)
    """sensor position noise per axis, uniform [lo, hi] [m]."""
    detection_probability: tuple[_NonNegative, _NonNegative] = (0.85, 1.0)
    """per period, uniform [lo, hi]."""
    wind_speed: tuple[_NonNegative, _NonNegative] = (0.0, 0.0)
    """constant wind, uniform [lo, hi] [m/s], from a uniform direction."""
    horizon: Annotated[int, Field(ge=2, le=1000)] = 100
    """MPC horizon N."""
    max_redraws: Annotated[int, Field(ge=1, le=10_000)] = 200
    """encounters drawn at most while looking for one that clears the ground."""

    @model_validator(mode="after")
    def _consistent(self):
        for name in ("noise_std", "detection_probability", "wind_speed"):
            lo, hi = getattr(self, name)
            if hi < lo:
                raise ValueError(f"{name}: needs lo <= hi")
        if self.detection_probability[1] > 1.0 or self.detection_probability[0] <= 0.0:
            raise ValueError("detection_probability: must lie in (0, 1]")
        if not self.cruise_speeds:
            raise ValueError("cruise_speeds: needs at least one value")
        if not self.altitudes:
            raise ValueError("altitudes: needs at least one value")
        return self


DEFAULT_HOST = ModelHostDistribution()


class ModelEncounter(NamedTuple):
    """One drawn model encounter (:meth:`ModelSource.draw`).

    Attributes
    ----------
    encounter_seed : int
    cruise_speed : float
        Host cruise speed [m/s].
    altitude : float
        Host altitude AGL [m].
    host_velocity : ndarray, (3,)
        Unavoided host velocity [m/s, ENU].
    intruder : SampledIntruder
        The placed track (1-s samples) and its sampled variables.
    samples : ndarray, (K, 4)
        ``[t, x, y, z]`` rows [s, m ENU] flown as the recorded motion.
    duration_s : float
        Run length [s], a multiple of the 40 ms period, within the track.
    noise_std, detection_probability : float
        Sensor conditions [m], [-].
    wind : tuple of float, (3,)
        [m/s, ENU].
    redraws : int
        Encounters drawn before this one that came within 1 m of the ground.
    """

    encounter_seed: int
    cruise_speed: float
    altitude: float
    host_velocity: np.ndarray
    intruder: SampledIntruder
    samples: np.ndarray
    duration_s: float
    noise_std: float
    detection_probability: float
    wind: tuple
    redraws: int


# ----------------------------------------------------------------------------- track files

def track_digest(samples) -> str:
    """SHA-256 (hex) of a track's samples: the content address of its file.

    Parameters
    ----------
    samples : array, (K, 4)
        ``[t, x, y, z]`` rows [s, m].
    """
    array = np.ascontiguousarray(np.asarray(samples, dtype="<f8"))
    header = f"evade-track v{TRACK_FORMAT_VERSION} {array.shape}".encode()
    return hashlib.sha256(header + array.tobytes()).hexdigest()


def track_file_name(model: str, samples) -> str:
    """``<model>-<first 24 hex digits of the digest>.parquet``."""
    return f"{model}-{track_digest(samples)[:24]}.parquet"


def write_track_file(folder, model: str, samples) -> Path:
    """Write a track's samples to its content-addressed Parquet file (atomically).

    An existing file of that name holds these samples already and is kept.

    Parameters
    ----------
    folder : path-like
        Created if missing.
    model : str
        Model name (the file name's prefix).
    samples : array, (K, 4)
        ``[t, x, y, z]`` rows [s, m ENU].

    Returns
    -------
    Path
        The absolute path of the file.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    samples = np.asarray(samples, dtype=np.float64)
    folder = Path(folder).resolve()
    path = folder / track_file_name(model, samples)
    if path.is_file():
        return path
    folder.mkdir(parents=True, exist_ok=True)
    table = pa.table({name: samples[:, i] for i, name in enumerate(TRACK_COLUMNS)})
    temporary = folder / f".{path.name}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        pq.write_table(table, temporary)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


def read_track_file(path) -> np.ndarray:
    """The ``[t, x, y, z]`` samples (K, 4) of a track file."""
    import pyarrow.parquet as pq

    table = pq.read_table(path, columns=list(TRACK_COLUMNS))
    return np.stack([table.column(name).to_numpy() for name in TRACK_COLUMNS], axis=1)


def recorded_motion(samples, *, track_dir=None, model: str = "track",
                    inline: bool | None = None) -> dict:
    """The ``recorded`` motion segment (a dict) that flies ``samples``.

    Parameters
    ----------
    samples : array, (K, 4)
        ``[t, x, y, z]`` rows [s, m ENU].
    track_dir : path-like, optional
        Folder of the track file (default :data:`DEFAULT_TRACK_DIR`); unused inline.
    model : str
        Prefix of the track file's name.
    inline : bool, optional
        Carry the samples in the segment (default :data:`INLINE_SAMPLES`; True when
        the motion schema lacks ``samples`` raises ConfigError).

    Returns
    -------
    dict
        ``{"kind": "recorded", "samples": [[t, x, y, z], ...]}`` or
        ``{"kind": "recorded", "path": <absolute path>}``, cubic interpolation.
    """
    samples = np.asarray(samples, dtype=np.float64)
    inline = INLINE_SAMPLES if inline is None else bool(inline)
    if inline:
        if "samples" not in _recorded_motion_fields():
            raise ConfigError("inline", "this version of evade.traffic.motion.RecordedMotion "
                                        "has no inline samples")
        return {"kind": "recorded", "samples": samples.tolist(), "interpolation": "cubic"}
    folder = DEFAULT_TRACK_DIR if track_dir is None else track_dir
    return {"kind": "recorded", "path": str(write_track_file(folder, model, samples)),
            "interpolation": "cubic"}


def track_samples(scenario, bogey: int = 0) -> np.ndarray:
    """The ``[t, x, y, z]`` samples (K, 4) of a recorded bogey, inline or from its file."""
    motion = scenario.bogeys[bogey].motion
    if not motion or getattr(motion[0], "kind", None) != "recorded":
        raise ConfigError(f"bogeys.{bogey}.motion", "is not a recorded motion")
    inline = getattr(motion[0], "samples", None)
    if inline is not None:
        return np.asarray(inline, dtype=np.float64)
    from ..traffic.recorded import load_record_samples

    time, position, _, _ = load_record_samples(motion[0].path,
                                               field=f"bogeys.{bogey}.motion.0")
    return np.column_stack([time, position])


def aligned_samples(track_time, track_position, t_ca: float, duration_s: float) -> np.ndarray:
    """A piecewise-linear track read every second on a grid through ``t_ca`` (module doc).

    Parameters
    ----------
    track_time : array, (K,)
        Strictly increasing sample times of the track [s] (K >= 2).
    track_position : array, (K, 3)
        Positions at those times [m, ENU]; straight lines between them.
    t_ca : float
        Time that must be a sample time [s].
    duration_s : float
        End of the run [s]; the samples cover [0, duration_s].

    Returns
    -------
    ndarray, (M, 4)
        ``[t, x, y, z]`` rows at ``t = t_ca + k`` for consecutive integers k, the first
        ``t <= 0``, the last ``t >= duration_s``; positions interpolated linearly, and
        extrapolated along the first or last segment outside the track (at most 1 s).
    """
    track_time = np.asarray(track_time, dtype=np.float64)
    track_position = np.asarray(track_position, dtype=np.float64)
    first = -math.floor(t_ca)  # t_ca + first in (-1, 0]
    if t_ca + first > 0.0:
        first -= 1
    last = math.ceil(duration_s - t_ca - 1e-9)
    time = t_ca + np.arange(first, last + 1, dtype=np.float64)
    time[-first] = t_ca  # exactly (t_ca + 0)
    segment = np.clip(np.searchsorted(track_time, time, side="right") - 1, 0,
                      track_time.size - 2)
    fraction = (time - track_time[segment]) / (track_time[segment + 1] - track_time[segment])
    position = (track_position[segment]
                + fraction[:, None] * (track_position[segment + 1] - track_position[segment]))
    return np.column_stack([time, position])


# ----------------------------------------------------------------------------- the source

def _one_of(rng: np.random.Generator, values) -> float:
    return float(values[int(rng.integers(len(values)))])


class ModelSource:
    """Encounters with an intruder track sampled from an encounter model (module doc).

    Parameters
    ----------
    model_name : str
        One of :data:`~evade.campaign.encounter_models.MODEL_NAMES` (``paraglider``,
        ``paramotor``, ``glider``, ``balloon``, ``skydiving``, ``vfr``).
    profile : str, optional
        Behaviour profile every encounter is flown with (:mod:`evade.profiles`; None:
        the scenario default, ``daa``).
    distribution : ModelEncounterDistribution
        Placement of the track (t_ca, HMD, VMD, course, ...); default
        :data:`CAMPAIGN_MODEL_DISTRIBUTION`.
    host : ModelHostDistribution
        Host and conditions.
    track_dir : path-like, optional
        Folder of the track files when the motion schema has no inline samples
        (default :data:`DEFAULT_TRACK_DIR`).
    inline : bool, optional
        Force inline samples (True) or files (False); default :data:`INLINE_SAMPLES`.

    Raises
    ------
    ConfigError
        An unknown model (field ``model``) or a bad distribution.
    """

    def __init__(self, model_name: str, profile: str | None = None,
                 distribution: ModelEncounterDistribution = CAMPAIGN_MODEL_DISTRIBUTION, *,
                 host: ModelHostDistribution = DEFAULT_HOST, track_dir=None,
                 inline: bool | None = None):
        if not isinstance(model_name, str) or model_name not in MODEL_NAMES:
            raise ConfigError("model", unknown_name("model", model_name, MODEL_NAMES))
        if not isinstance(distribution, ModelEncounterDistribution):
            raise ConfigError("distribution", "must be a ModelEncounterDistribution")
        if not isinstance(host, ModelHostDistribution):
            raise ConfigError("host", "must be a ModelHostDistribution")
        if profile is not None:
            from ..profiles import get_profile

            get_profile(profile)
        self.model_name = model_name
        self.profile = profile
        # not ``distribution``: the runner's warm-up reads ``source.distribution`` as an
        # EncounterDistribution
        self.encounter_distribution = distribution
        self.host = host
        self.track_dir = Path(track_dir) if track_dir is not None else DEFAULT_TRACK_DIR
        self.inline = INLINE_SAMPLES if inline is None else bool(inline)
        if self.inline and not INLINE_SAMPLES:
            raise ConfigError("inline", "this version of evade.traffic.motion.RecordedMotion "
                                        "has no inline samples")
        self.max_bogeys = 1
        self.min_bogeys = 1
        self._drawn: dict[int, ModelEncounter] = {}

    @property
    def model(self) -> EncounterModel:
        """The parsed encounter model."""
        return load_model(self.model_name)

    # ---------------------------------------------------------------- drawing
    def draw(self, seed: int) -> ModelEncounter:
        """Draw the encounter of encounter seed ``seed`` (``default_rng(seed)``).

        The draws happen in a fixed order: host cruise speed, altitude, then the
        intruder (:func:`~evade.campaign.encounter_models.sample_intruder`), redrawn
        with the same generator while its flown track comes within 1 m of the
        ground; then the sensor conditions and the wind from a generator of their own
        (``SeedSequence(seed, spawn_key=(1,))``), as the default campaign does.

        Raises
        ------
        EvadeError
            If ``host.max_redraws`` encounters all come within 1 m of the ground.
        """
        from ..sim.simulator import MIN_BOGEY_CLEARANCE
        from ..traffic.recorded import RecordedTrajectory

        seed = int(seed)
        check_seed(seed)
        cached = self._drawn.get(seed)
        if cached is not None:
            return cached
        rng = np.random.default_rng(seed)
        model = self.model
        host = self.host
        cruise = _one_of(rng, host.cruise_speeds)
        altitude = _one_of(rng, host.altitudes)
        host_position = np.array([0.0, 0.0, altitude])
        host_velocity = np.array([cruise, 0.0, 0.0])  # course 090
        redraws = 0
        while True:
            intruder = sample_intruder(model, rng, host_position, host_velocity,
                                       distribution=self.encounter_distribution)
            t_ca = intruder.variables["t_ca_s"]
            after = self.encounter_distribution.after_ca_s
            steps = math.floor((t_ca + after) / CAMPAIGN_DT_S + 1e-9)
            duration = round(steps * CAMPAIGN_DT_S, 6)
            samples = aligned_samples(intruder.time, intruder.position, t_ca, duration)
            flown = RecordedTrajectory.from_samples(samples[:, 0], samples[:, 1:]).states(
                np.arange(steps + 1) * CAMPAIGN_DT_S)
            if float(flown[:, 2].min()) >= MIN_BOGEY_CLEARANCE:
                break
            redraws += 1
            if redraws >= host.max_redraws:
                raise EvadeError(f"{self.model_name}: seed {seed}: {redraws} encounters all "
                                 f"came within {MIN_BOGEY_CLEARANCE:g} m of the ground")
        conditions = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
        noise = float(conditions.uniform(*host.noise_std))
        detection = float(min(conditions.uniform(*host.detection_probability), 1.0))
        wind_speed = float(conditions.uniform(*host.wind_speed))
        wind_direction = float(conditions.uniform(0.0, 2.0 * math.pi))
        wind = (round(wind_speed * math.cos(wind_direction), 6),
                round(wind_speed * math.sin(wind_direction), 6), 0.0)
        drawn = ModelEncounter(seed, cruise, altitude, host_velocity, intruder, samples,
                               duration, noise, detection, wind, redraws)
        if len(self._drawn) >= 64:  # the runner asks for the row right after the scenario
            self._drawn.clear()
        self._drawn[seed] = drawn
        return drawn

    def provenance(self, seed: int) -> dict:
        """What regenerates encounter seed ``seed`` (stored in the scenario description)."""
        return {"generator": GENERATOR, "version": TRACK_FORMAT_VERSION,
                "model": self.model_name, "encounter_seed": int(seed),
                "distribution": json.loads(self.encounter_distribution.model_dump_json()),
                "host": json.loads(self.host.model_dump_json())}

    def encounter(self, seed: int, name: str | None = None):
        """The scenario of encounter seed ``seed`` (``name`` default ``<model>-<seed>``).

        Returns
        -------
        evade.sim.scenario.Scenario
        """
        from ..sim.scenario import scenario_from_dict

        drawn = self.draw(seed)
        motion = recorded_motion(drawn.samples, track_dir=self.track_dir,
                                 model=self.model_name, inline=self.inline)
        description = (f"{self.model_name} encounter model, encounter seed {drawn.encounter_seed}; "
                       + json.dumps(self.provenance(seed), separators=(",", ":")))
        data = {
            "name": name if name is not None else f"{self.model_name}-{seed}",
            "description": description,
            "duration_s": drawn.duration_s,
            "seed": drawn.encounter_seed,
            "stop_at_collision": False,  # fly on: the unequipped run's true CPA is measured
            "host": {"cruise_speed": drawn.cruise_speed, "altitude": drawn.altitude,
                     "course_deg": 90.0,
                     "route_length": round(drawn.cruise_speed * drawn.duration_s
                                           + ROUTE_MARGIN_M, 1)},
            "bogeys": [{"motion": [motion]}],
            "sensor": {"profile": self.host.sensor, "noise_std": round(drawn.noise_std, 6),
                       "detection_probability": round(drawn.detection_probability, 6)},
            "planner": {"horizon": self.host.horizon, "time_budget_ms": 0.0},
            "plant": {"wind": drawn.wind},
        }
        if self.profile is not None:
            data["profile"] = self.profile
        return scenario_from_dict(data)

    # ---------------------------------------------------------------- the source protocol
    def scenario(self, seed: int, index: int):
        """Encounter ``index`` of campaign ``seed``."""
        return self.encounter(encounter_seed(seed, index), name=f"{self.model_name}-{index}")

    @cached_property
    def _variable_kinds(self) -> dict[str, str]:
        kinds = {"t_ca_s": "float", "hmd_m": "float", "vmd_m": "float", "side": "int",
                 "course_rad": "float", "layer": "int"}
        model = self.model
        for name in model.variables:
            kinds[f"initial_bin_{name}"] = "int"
        for name in model.variables:
            unit = UNITS.get(name)
            key = f"initial_{name}_{unit}" if unit and unit != "index" else f"initial_{name}"
            kinds[key] = "float"
        if not model.has("v"):
            kinds["drift_speed_m_s"] = "float"
        kinds.update({"zero_column_draws": "int", "candidates": "int", "geometry_draws": "int",
                      "cpa_distance_m": "float", "cpa_time_s": "float",
                      "cpa_horizontal_m": "float", "cpa_vertical_m": "float",
                      "start_range_m": "float"})
        return kinds

    def parameter_kinds(self) -> dict[str, str]:
        """Row columns of the sampled parameters (module doc), name -> kind."""
        kinds = {"model": "str", "n_bogeys": "int", "host_cruise_speed": "float",
                 "host_altitude": "float", "sensor_profile": "str",
                 "sensor_noise_std": "float", "detection_probability": "float",
                 "wind_speed": "float", "profile": "str", "duration_s": "float",
                 "horizon": "int"}
        kinds.update({f"model_{key}": kind for key, kind in self._variable_kinds.items()})
        kinds.update({"model_intruder_speed_m_s": "float",
                      "model_intruder_vertical_rate_m_s": "float",
                      "model_closing_speed_m_s": "float", "model_redraws": "int",
                      "model_track_sha256": "str", "closing_speed": "float",
                      "t_cpa_s": "float"})
        return kinds

    def parameters(self, scenario) -> dict:
        """The row's parameter columns of a scenario this source made."""
        drawn = self.draw(scenario.seed)
        variables = drawn.intruder.variables
        t_ca = float(variables["t_ca_s"])
        k = int(np.clip(np.searchsorted(drawn.intruder.time, t_ca, side="right") - 1, 0,
                        drawn.intruder.time.size - 1))
        velocity = drawn.intruder.velocity[k]
        closing = float(np.hypot(*(velocity[:2] - drawn.host_velocity[:2])))
        row = {"model": self.model_name, "n_bogeys": 1,
               "host_cruise_speed": float(scenario.host.cruise_speed),
               "host_altitude": float(scenario.host.altitude),
               "sensor_profile": scenario.sensor.profile,
               "sensor_noise_std": float(scenario.sensor.noise_std),
               "detection_probability": float(scenario.sensor.detection_probability),
               "wind_speed": float(math.hypot(*scenario.plant.wind[:2])),
               "profile": scenario.profile, "duration_s": float(scenario.duration_s),
               "horizon": int(scenario.planner.horizon)}
        for key, kind in self._variable_kinds.items():
            value = variables.get(key)
            row[f"model_{key}"] = (None if value is None else
                                   int(value) if kind == "int" else float(value))
        row.update({"model_intruder_speed_m_s": float(np.hypot(*velocity[:2])),
                    "model_intruder_vertical_rate_m_s": float(velocity[2]),
                    "model_closing_speed_m_s": closing, "model_redraws": int(drawn.redraws),
                    "model_track_sha256": track_digest(drawn.samples),
                    "closing_speed": closing, "t_cpa_s": t_ca})
        return row

    def record(self) -> dict:
        """The campaign's provenance (``<out>.campaign.json``; ``resume`` compares it)."""
        return {"source": "model", "model": self.model_name, "profile": self.profile,
                "model_distribution": json.loads(self.encounter_distribution.model_dump_json()),
                "host": json.loads(self.host.model_dump_json()),
                "track_storage": "inline" if self.inline else "file"}


def make_host_distribution(**fields) -> ModelHostDistribution:
    """A :class:`ModelHostDistribution`, with ConfigError (field: reason) if invalid."""
    try:
        return ModelHostDistribution(**fields)
    except ValidationError as error:
        first = error.errors()[0]
        location = ".".join(str(p) for p in first["loc"]) or "host"
        message = first["msg"]
        if message.startswith("Value error, "):
            field, _, rest = message[len("Value error, "):].partition(": ")
            location, message = (field, rest) if rest else (location, field)
        raise ConfigError(location, message) from None


# ----------------------------------------------------------------------------- re-flying

def model_provenance(scenario) -> dict | None:
    """The provenance record of a model encounter's scenario, or None for another one."""
    head, separator, tail = scenario.description.partition("; {")
    if not separator:
        return None
    try:
        record = json.loads("{" + tail)
    except json.JSONDecodeError:
        return None
    return record if isinstance(record, dict) and record.get("generator") == GENERATOR else None


def source_from_provenance(record: dict, *, track_dir=None) -> ModelSource:
    """The :class:`ModelSource` that made an encounter, from its provenance record."""
    try:
        distribution = ModelEncounterDistribution(**record["distribution"])
        host = ModelHostDistribution(**record["host"])
        model = record["model"]
    except (KeyError, TypeError, ValidationError) as error:
        raise ConfigError("description", f"not a readable model-encounter record ({error})"
                          ) from None
    return ModelSource(model, distribution=distribution, host=host, track_dir=track_dir,
                       inline=False)


def ensure_track_files(scenario, track_dir=None):
    """The scenario with every model-track file present (re-created from the row if needed).

    A file-backed recorded bogey whose file is missing is regenerated from the
    provenance in the scenario's description, checked against the digest in its
    file name (the same samples, bit for bit) and written into its folder, or into
    ``track_dir`` when given (the scenario then names the new path; an existing
    file is copied there). Inline samples and existing files are left alone.

    Parameters
    ----------
    scenario : evade.sim.scenario.Scenario
    track_dir : path-like, optional
        Where the files must be (default: where the scenario says).

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        If a file is missing and the scenario is not a model encounter, or the
        regenerated track differs from the one the row flew (another code version).
    """
    import shutil

    changes = {}
    for b, bogey in enumerate(scenario.bogeys):
        motion = bogey.motion[0] if bogey.motion else None
        path = getattr(motion, "path", None) if getattr(motion, "kind", None) == "recorded" \
            else None
        if path is None:
            continue
        old = Path(path)
        folder = old.parent if track_dir is None else Path(track_dir).resolve()
        target = folder / old.name
        if not target.is_file():
            if old.is_file():
                folder.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(old, target)
            else:
                record = model_provenance(scenario)
                if record is None:
                    raise ConfigError(f"bogeys.{b}.motion.0.path",
                                      f"{path} is missing and the scenario is not a model "
                                      "encounter to regenerate it from")
                source = source_from_provenance(record)
                samples = source.draw(int(record["encounter_seed"])).samples
                if track_file_name(source.model_name, samples) != old.name:
                    raise ConfigError(f"bogeys.{b}.motion.0.path",
                                      f"the regenerated track does not match {old.name} "
                                      "(made by another code version)")
                target = write_track_file(folder, source.model_name, samples)
        if target != old:
            changes[b] = str(target)
    if not changes:
        return scenario
    data = scenario.model_dump()
    for b, new_path in changes.items():
        data["bogeys"][b]["motion"][0]["path"] = new_path
    from ..sim.scenario import scenario_from_dict

    return scenario_from_dict(data)


def scenario_for_model_encounter(parquet_path, seed: int, avoidance: bool = True,
                                 track_dir=None):
    """:func:`~evade.campaign.runner.scenario_for_encounter` for a model campaign, with
    its track file re-created if it is missing (:func:`ensure_track_files`)."""
    from .runner import scenario_for_encounter

    return ensure_track_files(scenario_for_encounter(parquet_path, seed, avoidance=avoidance),
                              track_dir=track_dir)


def sampled_tracks(model_name: str, n: int, seed: int = 0, *,
                   source: ModelSource | None = None) -> list[ModelEncounter]:
    """The drawn encounters ``0 .. n-1`` of campaign ``seed`` (for figures; no file written).

    Returns
    -------
    list of ModelEncounter
    """
    source = source if source is not None else ModelSource(model_name, inline=False)
    return [source.draw(encounter_seed(seed, index)) for index in range(int(n))]
