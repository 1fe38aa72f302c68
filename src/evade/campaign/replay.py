"""Replays of recorded encounters: DAIDALUS ``.daa`` / ``.xyz`` files flown by our vehicle.

A traffic file records an encounter: the ownship (the first aircraft named) and
one or more intruders, time-stamped. A *replay* keeps the intruders on their
recorded tracks and replaces the ownship by the project's vehicle, whose course
is the recorded ownship track *time-parameterised*: the reference at run time
``t`` is where the recorded ownship was at ``t``, with its velocity
(:func:`evade.course.track_course`), so the vehicle flies the track at the
recorded speed. Each file is flown twice from the same start, with avoidance on
(the scenario's strategy) and off (strategy ``none``: the vehicle flies the
recorded track), and judged as campaigns judge (NMAC, loss of well clear, the
protected volume, minimum separation, deviation; :mod:`evade.campaign.daa_metrics`).

How a file becomes a scenario (:func:`prepare_replay`)
-----------------------------------------------------
* **Frame.** A geodetic file maps to ENU about ``(lat, lon)`` of the ownship's
  first fix at height 0 (so ``z`` is the file's altitude above its datum; no
  terrain is modelled); that origin is the scenario's ``origin`` (a later
  ``.daa`` export lands at the same place). A Euclidean ``.xyz`` file is used
  as it is.
* **Time.** Run time 0 is the latest first sample of any aircraft, and the run
  ends at the earliest last sample (every aircraft is recorded throughout),
  rounded down to whole control periods (at most 3600 s).
* **Tracks.** The host's ``track`` and every intruder's ``recorded`` motion
  read the same file (``cubic`` interpolation, :mod:`evade.traffic.recorded`),
  with ``time_offset_s`` = the record time of run time 0.
* **Vehicle and sensor.** By default :func:`evade.vehicles.presets.profile_for_speed`
  picks the vehicle class from the ownship's recorded horizontal speeds (the
  slowest class whose envelope holds them), with its sensor, planner,
  supervisor and cost settings (``VehicleProfile.scenario_overrides``; at manned
  speeds the long look-ahead). When the scenario schema of this build cannot
  fly that class (no ``host.vehicle``) or that sensor (no ``sensor.profile =
  "adsb"``), the replay falls back to the R-50 with its own settings and the
  ``vision`` sensor with the wanted sensor's range (ADS-B: 10 NM), and
  :attr:`ReplayEncounter.notice` says so. ``vehicle`` / ``sensor`` /
  ``sensor_range`` override the choice.
* **Judged at the file's scale.** The NMAC and well-clear cylinders follow the
  vehicle class the speeds call for: ``snmac`` / ``f3442`` for the R-50 class,
  ``nmac`` (500 ft / 100 ft) / ``do365`` at manned scale; the planner's
  protected volume is the flown vehicle's (``snmac`` for the R-50, ``nmac``
  for the manned classes).
* **Deterministic.** The solver's wall-clock budget is off
  (``planner.time_budget_ms = 0``) and the run flies on through a collision,
  as in campaigns.

**The file's own closest approach** (``recorded_min_separation_m``): every track
at the union of the recorded sample times inside the run (each through its
interpolant, which passes through its samples), in continuous time between
samples (:func:`evade.sim.separation.continuous_separation`). The same on the
control-period grid (``recorded_interpolated_min_separation_m``) is what the
unequipped replay's intruders and reference actually fly; their difference is
the interpolation error (0 for straight tracks sampled in step).

A directory of files is a campaign (:class:`ReplaySource` for
:func:`evade.campaign.runner.run_campaign`): one encounter per file, in file
name order, with the campaign's rows, aggregates and risk ratios.

:func:`encounter_tracks` / :func:`export_daa` write any flown encounter
(``SimulationResult``) as a ``.daa`` file: the ownship (host 0) first, then
every other host and bogey, at every control period (or every ``every``-th,
the last always kept), geodetic about the scenario's ``origin`` or
:data:`DEFAULT_ORIGIN`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..traffic.tracks import GeodeticOrigin, Track, TrafficRecord

DEFAULT_ORIGIN = GeodeticOrigin(lat_deg=37.4, lon_deg=-122.05, alt_m=0.0)
"""Geodetic origin of a scenario without ``origin`` when exported to ``.daa`` (chosen: the
origin of the packaged example, :data:`evade.traffic.example.EXAMPLE_ORIGIN`; height 0, so
the file's altitude is the scenario's ``z``)."""

TRAFFIC_SUFFIXES = (".daa", ".xyz")
MAX_REPLAY_S = 3600.0  # s, the longest scenario
INTERPOLATION = "cubic"
MANNED_NMAC = "nmac"
MANNED_WELL_CLEAR = "do365"
SMALL_NMAC = "snmac"
SMALL_WELL_CLEAR = "f3442"
MOTION_KIND = "recorded"
FLOOR_MARGIN_M = 5.0  # m, the altitude floor stays this far below the recorded ownship


@dataclass(frozen=True)
class ReplayEncounter:
    """A traffic file made into a scenario (module doc).

    Attributes
    ----------
    path : Path, the file
    record : TrafficRecord, the file in the replay's frame
    scenario : Scenario, the equipped flight (``with_changes(avoidance=False)`` or
        strategy ``none``: the unequipped one)
    start_s : float, record time of run time 0 [s]
    vehicle : str, the vehicle profile flown
    wanted_vehicle : str, the profile the speeds call for (``profile_for_speed``)
    sensor : str, the sensor profile flown
    sensor_range_m : float, its range [m]
    ownship_speed_m_s : (min, max) horizontal speed of the recorded ownship [m/s]
    nmac, well_clear : ProtectedVolume, the judging cylinders
    recorded : dict, the file's own closest approach (``recorded_*`` keys, module doc)
    notice : str, one line saying what is flown and why
    """

    path: Path
    record: TrafficRecord
    scenario: object
    start_s: float
    vehicle: str
    wanted_vehicle: str
    sensor: str
    sensor_range_m: float
    ownship_speed_m_s: tuple[float, float]
    nmac: object
    well_clear: object
    recorded: dict = field(default_factory=dict)
    notice: str = ""

    @property
    def intruders(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.record.intruders)

    def parameters(self) -> dict:
        """The row parameters of this encounter in a replay campaign."""
        low, high = self.ownship_speed_m_s
        return {"file": self.path.name, "ownship": self.record.ownship,
                "n_bogeys": len(self.record.intruders), "vehicle": self.vehicle,
                "wanted_vehicle": self.wanted_vehicle, "sensor_profile": self.sensor,
                "sensor_range_m": float(self.sensor_range_m), "ownship_speed_min": low,
                "ownship_speed_max": high, "duration_s": float(self.scenario.duration_s),
                "record_start_s": float(self.start_s), "motion_kind": MOTION_KIND,
                "profile": self.scenario.profile,
                **{k: self.recorded.get(k) for k in RECORDED_KINDS}}


RECORDED_KINDS = {
    "recorded_min_separation_m": "float", "recorded_time_of_min_separation_s": "float",
    "recorded_horizontal_at_min_m": "float", "recorded_vertical_at_min_m": "float",
    "recorded_interpolated_min_separation_m": "float", "recorded_nmac": "bool",
    "recorded_lowc": "bool",
}
"""The ``recorded_*`` columns of a replay row (the file's own, unmitigated encounter)."""

REPLAY_PARAMETER_KINDS = {
    "file": "str", "ownship": "str", "n_bogeys": "int", "vehicle": "str",
    "wanted_vehicle": "str", "sensor_profile": "str", "sensor_range_m": "float",
    "ownship_speed_min": "float", "ownship_speed_max": "float", "duration_s": "float",
    "record_start_s": "float", "motion_kind": "str", "profile": "str", **RECORDED_KINDS,
}
"""Parameter columns of a replay campaign row (:class:`ReplaySource`)."""


# ----------------------------------------------------------------------------- reading


def read_replay_record(path) -> tuple[TrafficRecord, GeodeticOrigin | None]:
    """The traffic file ``path`` in the replay frame (module doc) and its origin.

    Raises
    ------
    ConfigError
        one line: a missing or unreadable file, a malformed one (the reader's
        message, naming the line and column), or a file without an intruder.
    """
    from ..traffic.daa import read_traffic_file

    path = Path(path)
    if path.suffix.lower() not in TRAFFIC_SUFFIXES:
        raise ConfigError(str(path), "a replay reads a .daa or .xyz traffic file")
    record = read_traffic_file(path)
    origin = None
    if record.origin is not None:  # geodetic: about the first fix, at height 0
        origin = GeodeticOrigin(record.origin.lat_deg, record.origin.lon_deg, 0.0)
        record = read_traffic_file(path, origin=origin)
    if not record.intruders:
        raise ConfigError(str(path), f"has only the ownship {record.ownship!r}: a replay "
                                     "needs at least one intruder")
    return record, origin


def common_span(record: TrafficRecord) -> tuple[float, float]:
    """The record times [s] during which every aircraft of ``record`` is recorded."""
    start = max(float(t.time[0]) for t in record.tracks)
    end = min(float(t.time[-1]) for t in record.tracks)
    if not end > start:
        raise ConfigError(record.source, f"its aircraft are never recorded together (latest "
                                         f"first sample {start!r} s, earliest last "
                                         f"{end!r} s)")
    return start, end


def ownship_speeds(record: TrafficRecord, start: float, end: float) -> tuple[float, float]:
    """(min, max) recorded horizontal ground speed [m/s] of the ownship in [start, end]."""
    own = record.tracks[0]
    inside = (own.time >= start - 1e-9) & (own.time <= end + 1e-9)
    velocity = own.velocity[inside] if np.any(inside) else own.velocity
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    return float(speed.min()), float(speed.max())


def recorded_separation(record: TrafficRecord, start: float, end: float, *,
                        nmac=None, well_clear=None, dt: float | None = None) -> dict:
    """The file's own closest approach between the recorded ownship and its intruders.

    Parameters
    ----------
    record : TrafficRecord
    start, end : float, the record times [s] of the run (:func:`common_span`)
    nmac, well_clear : ProtectedVolume or name, optional, cylinders to test
    dt : float, optional, also on the grid ``start + k dt`` (the replay's control
        periods): ``recorded_interpolated_min_separation_m``

    Returns
    -------
    dict
        ``recorded_min_separation_m``, ``recorded_time_of_min_separation_s``
        (run time: record time - ``start``), ``recorded_horizontal_at_min_m``,
        ``recorded_vertical_at_min_m``, ``recorded_interpolated_min_separation_m``
        (None without ``dt``), ``recorded_nmac`` / ``recorded_lowc`` (None without
        the cylinder).
    """
    from ..sim.separation import continuous_separation, cylinder_entry
    from ..traffic.recorded import RecordedTrajectory
    from ..volumes import protected_volume

    trajectories = [RecordedTrajectory.from_track(t, interpolation=INTERPOLATION,
                                                  field=record.source)
                    for t in record.tracks]
    samples = np.unique(np.concatenate([t.time for t in record.tracks]))
    samples = samples[(samples >= start) & (samples <= end)]
    samples = np.unique(np.concatenate([[start], samples, [end]]))

    def positions(times):
        states = [tr.states(times, record.source)[:, :3] for tr in trajectories]
        return states[0], np.stack(states[1:], axis=1)

    own, intruders = positions(samples)
    found = continuous_separation(samples - start, own, intruders)
    out = {"recorded_min_separation_m": found["min_separation_m"],
           "recorded_time_of_min_separation_s": found["time_of_min_separation_s"],
           "recorded_horizontal_at_min_m": found["horizontal_separation_at_min_m"],
           "recorded_vertical_at_min_m": found["vertical_separation_at_min_m"],
           "recorded_interpolated_min_separation_m": None,
           "recorded_nmac": None, "recorded_lowc": None}
    if dt is not None:
        count = int(math.floor((end - start) / float(dt) + 1e-9))
        grid = start + np.arange(count + 1) * float(dt)
        own_g, intruders_g = positions(grid)
        out["recorded_interpolated_min_separation_m"] = continuous_separation(
            grid - start, own_g, intruders_g)["min_separation_m"]
    for key, volume in (("recorded_nmac", nmac), ("recorded_lowc", well_clear)):
        if volume is not None:
            volume = protected_volume(volume)
            out[key] = bool(cylinder_entry(samples, own, intruders, volume.horizontal_m,
                                           volume.vertical_m)[0])
    return out


# ----------------------------------------------------------------------------- scenario


def _set(data: dict, dotted: str, value) -> None:
    target = data
    parts = dotted.split(".")
    for part in parts[:-1]:
        target = target.setdefault(part, {})
    target[parts[-1]] = value


def _rejected(error: ConfigError, *prefixes: str) -> bool:
    return any(str(error.field).startswith(p) for p in prefixes)


def _validated(data: dict):
    from ..sim.scenario import scenario_from_dict

    return scenario_from_dict(data)


def prepare_replay(path, *, vehicle: str | None = None, sensor: str | None = None,
                   sensor_range: float | None = None, strategy: str = "mpc",
                   profile: str | None = None, seed: int = 0, nmac=None,
                   well_clear=None) -> ReplayEncounter:
    """Read a traffic file and make it a replay scenario (module doc).

    Parameters
    ----------
    path : str or Path, a ``.daa`` or ``.xyz`` file
    vehicle : str, optional, a vehicle profile (``r50``, ``light-helicopter``,
        ``fixed-wing``); default :func:`~evade.vehicles.presets.profile_for_speed`
    sensor : str, optional, a sensor profile (``laser``, ``vision``, ``adsb``);
        default the vehicle's
    sensor_range : float, optional, the sensor's range [m]
    strategy : str, the avoidance strategy of the equipped flight
    profile : str, optional, the behaviour profile (``daa``, ``paper``)
    seed : int, the scenario's seed (sensor noise and detection draws)
    nmac, well_clear : optional, the judging cylinders (names of
        :data:`evade.volumes.VOLUMES`, ``"H,V"`` in m); default by scale

    Returns
    -------
    ReplayEncounter

    Raises
    ------
    ConfigError
        one line naming the file or the option.
    """
    from ..sensing import sensor_profile
    from ..vehicles.presets import profile_for_speed, vehicle_profile
    from ..volumes import protected_volume

    path = Path(path).expanduser().resolve()
    record, origin = read_replay_record(path)
    start, end = common_span(record)
    low, high = ownship_speeds(record, start, end)
    wanted = profile_for_speed(high, low) if vehicle is None else vehicle_profile(vehicle)
    manned = wanted.name != "r50"
    nmac = protected_volume(nmac if nmac is not None else
                            (MANNED_NMAC if manned else SMALL_NMAC), "nmac")
    well_clear = protected_volume(well_clear if well_clear is not None else
                                  (MANNED_WELL_CLEAR if manned else SMALL_WELL_CLEAR),
                                  "well_clear")
    wanted_sensor = (sensor or wanted.sensor).strip().lower()
    wanted_range = (float(sensor_range) if sensor_range is not None
                    else sensor_profile(wanted_sensor).max_range)
    if not (math.isfinite(wanted_range) and wanted_range > 0):
        raise ConfigError("sensor_range", "must be a finite range > 0 m")

    def build(flown, sensor_name, sensor_m, with_vehicle):
        dt = float(flown.planner["dt"])
        span = min(end - start, MAX_REPLAY_S)
        steps = int(math.floor(span / dt + 1e-9))
        if steps < 2:
            raise ConfigError(str(path), f"its aircraft are recorded together for "
                                         f"{end - start:.3g} s, less than two control "
                                         f"periods ({dt:g} s)")
        o = None if origin is None else [origin.lat_deg, origin.lon_deg, origin.alt_m]
        own = record.tracks[0]
        z0 = float(np.interp(start, own.time, own.position[:, 2]))

        def recorded(name):
            return {"path": str(path), "aircraft": name, "time_offset_s": start,
                    "interpolation": INTERPOLATION, "origin": o}

        data = {"name": path.name,
                "description": f"replay of {path.name}: {record.ownship} replaced, "
                               f"{len(record.intruders)} recorded intruder(s)",
                "duration_s": steps * dt, "seed": int(seed), "stop_at_collision": False,
                "strategy": strategy, "origin": o,
                "host": {"cruise_speed": max(0.5 * (low + high), 0.1), "altitude": z0,
                         "track": recorded(record.ownship)},
                "bogeys": [{"motion": [{"kind": "recorded", **recorded(t.name)}]}
                           for t in record.intruders],
                "volume": SMALL_NMAC if flown.name == "r50" else MANNED_NMAC}
        if profile is not None:
            data["profile"] = profile
        if with_vehicle:
            data["host"]["vehicle"] = flown.name
            for key, value in flown.scenario_overrides().items():
                _set(data, key, value)
        # the altitude floor of S(x) below the recorded track (which the pilot flew)
        floor = float(flown.cost_weights("normal").altitude_floor)
        lowest = float(np.min(own.position[:, 2])) - FLOOR_MARGIN_M
        if lowest < floor:
            _set(data, "normal_weights.altitude_floor", lowest)
            _set(data, "evasion_weights.altitude_floor", lowest)
        _set(data, "sensor.profile", sensor_name)
        if sensor_m is not None:
            _set(data, "sensor.max_range", float(sensor_m))
        _set(data, "planner.time_budget_ms", 0.0)  # deterministic (module doc)
        return _validated(data)

    # what to fly: the wanted vehicle and sensor, else what this build's schema can fly
    fallback_sensor = wanted_sensor if wanted_sensor in ("laser", "vision") else "vision"
    r50 = vehicle_profile("r50")
    range_override = float(sensor_range) if sensor_range is not None else None
    candidates = [(wanted, wanted_sensor, range_override),
                  (wanted, fallback_sensor, wanted_range),
                  (r50, fallback_sensor, wanted_range)]
    reasons, scenario = [], None
    for flown, flown_sensor, sensor_m in candidates:
        if reasons and "vehicle" in reasons[-1] and flown.name != "r50":
            continue
        try:
            scenario = build(flown, flown_sensor, sensor_m, flown.name != "r50")
            break
        except ConfigError as error:
            if _rejected(error, "host.vehicle"):
                reasons.append(f"vehicle {flown.name!r} is not in this build's scenario "
                               "schema (host.vehicle)")
            elif _rejected(error, "sensor.profile"):
                reasons.append(f"sensor {flown_sensor!r} is not in this build's scenario "
                               "schema (sensor.profile)")
            else:
                raise
    if scenario is None:  # pragma: no cover - the R-50 with laser or vision always validates
        raise ConfigError(str(path), "; ".join(reasons))
    sensor_m = (scenario.sensor.max_range if scenario.sensor.max_range is not None
                else sensor_profile(scenario.sensor.profile).max_range)
    recorded_cpa = recorded_separation(record, start, end, nmac=nmac, well_clear=well_clear,
                                       dt=float(scenario.planner.dt))
    chosen = "given" if vehicle is not None else "profile_for_speed"
    notice = (f"evade replay: {path.name}: ownship {low:.1f}-{high:.1f} m/s -> vehicle "
              f"{wanted.name} ({chosen}), sensor {wanted_sensor}")
    if flown.name != wanted.name or flown_sensor != wanted_sensor:
        notice += (f"; {', '.join(reasons)}: flying {flown.name} with {flown_sensor} "
                   f"({sensor_m:g} m)")
        if not flown.covers(high):
            notice += f", which cannot hold {high:.1f} m/s (the replay lags the track)"
    notice += f"; judged at {nmac.name} / {well_clear.name}"
    return ReplayEncounter(path=path, record=record, scenario=scenario, start_s=start,
                           vehicle=flown.name, wanted_vehicle=wanted.name,
                           sensor=scenario.sensor.profile, sensor_range_m=float(sensor_m),
                           ownship_speed_m_s=(low, high), nmac=nmac, well_clear=well_clear,
                           recorded=recorded_cpa, notice=notice)


# ----------------------------------------------------------------------------- flying


@dataclass
class ReplayResult:
    """Both flights of a replay and their metrics.

    Attributes
    ----------
    encounter : ReplayEncounter
    on, off : SimulationResult, avoidance on (the scenario's strategy) and off
    metrics_on, metrics_off : dict, :func:`~evade.campaign.daa_metrics.encounter_metrics`
        plus ``volume_entered`` (the scenario's protected volume)
    """

    encounter: ReplayEncounter
    on: object
    off: object
    metrics_on: dict
    metrics_off: dict

    def summary(self) -> dict:
        """The replay's JSON report (``evade replay FILE --json``)."""
        e = self.encounter
        recorded = e.recorded

        def side(metrics: dict) -> dict:
            return {
                "min_separation_m": metrics["min_separation_m"],
                "time_of_min_separation_s": metrics["time_of_min_separation_s"],
                "horizontal_separation_at_min_m": metrics["horizontal_separation_at_min_m"],
                "vertical_separation_at_min_m": metrics["vertical_separation_at_min_m"],
                "nmac": metrics["nmac"], "loss_of_well_clear": metrics["lowc"],
                "volume_entered": metrics["volume_entered"],
                "collision": metrics["collision"],
                "max_deviation_m": metrics["max_deviation_m"],
                "rms_deviation_m": metrics["rms_deviation_m"],
                "rejoined": metrics["rejoined"], "rejoin_time_s": metrics["rejoin_time_s"],
                "evasion_activations": metrics["evasion_activations"],
                "steps": metrics["steps"], "end_reason": metrics["end_reason"],
                "recorded_min_separation_m": recorded["recorded_min_separation_m"],
            }

        from ..volumes import protected_volume

        return {
            "file": str(e.path), "ownship": e.record.ownship, "intruders": list(e.intruders),
            "vehicle": e.vehicle, "wanted_vehicle": e.wanted_vehicle, "sensor": e.sensor,
            "sensor_range_m": e.sensor_range_m, "strategy": e.scenario.strategy,
            "profile": e.scenario.profile, "duration_s": e.scenario.duration_s,
            "record_start_s": e.start_s, "ownship_speed_m_s": list(e.ownship_speed_m_s),
            "nmac_threshold": e.nmac.to_dict(), "well_clear_threshold": e.well_clear.to_dict(),
            "volume": protected_volume(e.scenario.volume).to_dict(),
            **recorded, "notice": e.notice,
            "on": side(self.metrics_on), "off": side(self.metrics_off),
        }


def flight_metrics(result, nmac, well_clear) -> dict:
    """:func:`~evade.campaign.daa_metrics.encounter_metrics` of one flight plus
    ``volume_entered``: whether an intruder entered the scenario's protected volume."""
    from ..sim.separation import cylinder_entry
    from ..volumes import protected_volume
    from .daa_metrics import encounter_metrics

    metrics = encounter_metrics(result, nmac, well_clear)
    volume = protected_volume(result.scenario.volume)
    metrics["volume_entered"] = bool(cylinder_entry(
        result.time, result.host_position, result.bogey_position, volume.horizontal_m,
        volume.vertical_m)[0])
    return metrics


def fly_replay(encounter: ReplayEncounter, *, record_plans: bool = False) -> ReplayResult:
    """Fly ``encounter`` with avoidance on and off from the same start (module doc)."""
    from ..sim import simulate
    from .runner import flown_scenario

    on = simulate(flown_scenario(encounter.scenario, None), record_plans=record_plans)
    off = simulate(flown_scenario(encounter.scenario, "none"), record_plans=False)
    return ReplayResult(encounter, on, off,
                        flight_metrics(on, encounter.nmac, encounter.well_clear),
                        flight_metrics(off, encounter.nmac, encounter.well_clear))


def replay_file(path, **options) -> ReplayResult:
    """:func:`prepare_replay` then :func:`fly_replay` (options of :func:`prepare_replay`)."""
    return fly_replay(prepare_replay(path, **options))


# ----------------------------------------------------------------------------- directories


def traffic_files(directory) -> list[Path]:
    """The ``.daa`` and ``.xyz`` files of ``directory`` (not recursive), by name.

    Raises
    ------
    ConfigError
        if it is not a directory or holds no such file.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise ConfigError(str(directory), "not a directory")
    files = sorted(p for p in directory.iterdir()
                   if p.suffix.lower() in TRAFFIC_SUFFIXES and p.is_file())
    if not files:
        raise ConfigError(str(directory), "holds no .daa or .xyz traffic file")
    return files


class ReplaySource:
    """The files of a directory as campaign encounters (:func:`run_campaign`'s ``source``).

    Encounter ``i`` is the ``i``-th file by name (``n`` = the number of files),
    prepared with the options of :func:`prepare_replay` (each file picks its own
    vehicle from its speeds unless ``vehicle`` is given) and flown with the seed
    ``encounter_seed(seed, i)``. The judging cylinders are one for the whole
    campaign: the manned ones if any file is at manned scale (module doc),
    unless given; :attr:`nmac` and :attr:`well_clear` hold them for
    ``run_campaign``.
    """

    def __init__(self, directory, *, vehicle: str | None = None, sensor: str | None = None,
                 sensor_range: float | None = None, strategy: str = "mpc",
                 profile: str | None = None, nmac=None, well_clear=None):
        from ..volumes import protected_volume

        self.directory = Path(directory).expanduser().resolve()
        self.files = traffic_files(self.directory)
        options = dict(vehicle=vehicle, sensor=sensor, sensor_range=sensor_range,
                       strategy=strategy, profile=profile)
        first = [prepare_replay(f, **options, nmac=nmac, well_clear=well_clear)
                 for f in self.files]
        manned = any(e.wanted_vehicle != "r50" for e in first)
        self.nmac = protected_volume(nmac if nmac is not None else
                                     (MANNED_NMAC if manned else SMALL_NMAC), "nmac")
        self.well_clear = protected_volume(well_clear if well_clear is not None else
                                           (MANNED_WELL_CLEAR if manned else
                                            SMALL_WELL_CLEAR), "well_clear")
        self.encounters = [e if (e.nmac == self.nmac and e.well_clear == self.well_clear)
                           else prepare_replay(e.path, **options, nmac=self.nmac,
                                               well_clear=self.well_clear) for e in first]
        self._by_name = {e.scenario.name: e for e in self.encounters}
        self.options = {k: v for k, v in options.items()}
        self.profile = profile
        self.max_bogeys = max(len(e.record.intruders) for e in self.encounters)
        self.min_bogeys = min(len(e.record.intruders) for e in self.encounters)

    def __len__(self) -> int:
        return len(self.encounters)

    def scenario(self, seed: int, index: int):
        """Encounter ``index`` (the ``index``-th file) of campaign ``seed``."""
        from .distribution import encounter_seed

        if not 0 <= int(index) < len(self.encounters):
            raise ConfigError("n", f"{self.directory} has {len(self.encounters)} traffic "
                                   f"files; no encounter {index}")
        return self.encounters[int(index)].scenario.with_changes(
            seed=encounter_seed(seed, int(index)))

    def encounter(self, scenario) -> ReplayEncounter:
        """The :class:`ReplayEncounter` a scenario of this source came from."""
        return self._by_name[scenario.name]

    def parameter_kinds(self) -> dict[str, str]:
        return dict(REPLAY_PARAMETER_KINDS)

    def parameters(self, scenario) -> dict:
        return self.encounter(scenario).parameters()

    def record(self) -> dict:
        return {"replay": {"directory": str(self.directory),
                           "files": [f.name for f in self.files],
                           **{k: v for k, v in self.options.items()},
                           "nmac": self.nmac.to_dict(),
                           "well_clear": self.well_clear.to_dict()}}


def replay_directory(directory, *, out_path, seed: int = 0, workers: int | None = None,
                     resume: bool = False, overwrite: bool = False, progress: bool = True,
                     n_bootstrap: int = 2000, **options):
    """Fly every traffic file of ``directory`` as a campaign (:class:`ReplaySource`).

    ``out_path``: the Parquet results file; ``options``: those of
    :class:`ReplaySource`. Returns ``(CampaignResult, ReplaySource)``.
    """
    from .runner import run_campaign

    source = ReplaySource(directory, **options)
    strategy = options.get("strategy") or "mpc"
    result = run_campaign(None, len(source), int(seed), out_path=out_path, workers=workers,
                          resume=resume, overwrite=overwrite, progress=progress,
                          nmac=source.nmac, well_clear=source.well_clear,
                          n_bootstrap=n_bootstrap, source=source,
                          runs=(("_on", strategy), ("_off", "none")))
    return result, source


# ----------------------------------------------------------------------------- export


def encounter_tracks(result, *, every: int = 1, names=None) -> list[Track]:
    """The aircraft of a flown encounter as tracks: host 0 first, then its intruders.

    Parameters
    ----------
    result : SimulationResult
    every : int, keep every ``every``-th control period (the last one always)
    names : sequence of str, optional, the aircraft names (default ``ownship``,
        ``host1`` ..., ``bogey0`` ...)

    Returns
    -------
    list of Track
        positions [m] and velocities [m/s] in the scenario's ENU frame: the
        hosts' measured (true) states, the bogeys' truth table.
    """
    from ..sim.simulator import build_loop

    every = int(every)
    if every < 1:
        raise ConfigError("every", "must be an integer >= 1")
    time = np.asarray(result.time, dtype=float)
    picks = np.arange(0, time.size, every)
    if picks[-1] != time.size - 1:
        picks = np.append(picks, time.size - 1)
    hosts = result.hosts or [result]
    n_bogeys = len(result.scenario.bogeys)
    truth = build_loop(result.scenario).traffic.truth[: time.size]
    positions = [np.asarray(h.host_position) for h in hosts]
    velocities = [np.asarray(h.host_velocity) for h in hosts]
    for b in range(n_bogeys):
        positions.append(np.asarray(result.bogey_position)[:, len(hosts) - 1 + b])
        velocities.append(truth[:, b, 3:6])
    default = (["ownship"] + [f"host{h}" for h in range(1, len(hosts))]
               + [f"bogey{b}" for b in range(n_bogeys)])
    names = list(default if names is None else names)
    if len(names) != len(positions):
        raise ConfigError("names", f"needs {len(positions)} names, got {len(names)}")
    return [Track(name, time[picks], p[picks], v[picks])
            for name, p, v in zip(names, positions, velocities, strict=True)]


def scenario_origin(scenario) -> GeodeticOrigin:
    """The geodetic origin of ``scenario``'s ENU frame: its ``origin``, else
    :data:`DEFAULT_ORIGIN`."""
    origin = getattr(scenario, "origin", None)
    return DEFAULT_ORIGIN if origin is None else GeodeticOrigin(*map(float, origin))


def export_daa(result, path, *, every: int = 1, origin: GeodeticOrigin | None = None,
               units: str = "aviation") -> Path:
    """Write a flown encounter as a geodetic DAIDALUS ``.daa`` file.

    Parameters
    ----------
    result : SimulationResult
    path : str or Path
    every : int, keep every ``every``-th control period (the last always)
    origin : GeodeticOrigin, optional, default :func:`scenario_origin`
    units : ``"aviation"`` (ft, knot, fpm) or ``"si"``

    Returns
    -------
    Path
        The file. ``read_traffic_file(path, origin=origin)`` gives back the
        positions to far below 1e-6 m (tested).
    """
    from ..traffic.daa import write_daa

    origin = scenario_origin(result.scenario) if origin is None else origin
    return write_daa(path, encounter_tracks(result, every=every), origin, units=units)
