"""Per-encounter detect-and-avoid metrics: separations, collision, NMAC, loss of well clear.

Separations are evaluated in continuous time between the host and every
bogey: the closest approach of the linear relative motion within every control
period (:mod:`evade.sim.separation`), not only at the 40 ms samples; with
several bogeys each minimum is over all of them. The metrics of
:class:`~evade.sim.metrics.RunMetrics` (deviation, rejoin time, evasion-mode
activations, solve times) are carried over unchanged.

NMAC and loss of well clear are *cylinders*: a bogey is inside when, at the
same instant, its horizontal distance is below ``H`` **and** its vertical
distance below ``V`` (``../shared/REFERENCE.md``, "Separation thresholds").
Named threshold sets (:data:`THRESHOLDS`):

=========  ====================  =================  ==========================================
name       horizontal            vertical           source / note
=========  ====================  =================  ==========================================
``nmac``   500 ft (152.4 m)      100 ft (30.48 m)   TCAS MOPS NMAC
``snmac``  50 ft (15.24 m)       15 ft (4.572 m)    small-UAS NMAC (MIT LL, Weinert et al.)
``f3442``  2000 ft (609.6 m)     250 ft (76.2 m)    small-UAS well clear, ASTM F3442
``do365``  0.66 nmi (1222.3 m)   450 ft (137.16 m)  DO-365 DWC; its modified-tau (35 s)
                                                    condition is NOT modelled: a pure
                                                    cylinder, which counts a loss whenever
                                                    the cylinder is entered (conservative)
=========  ====================  =================  ==========================================

Custom thresholds are ``"H,V"`` in metres (:func:`parse_threshold`).

Defaults: NMAC = ``snmac`` and well clear = ``f3442``. The paper's UAVs fly at
3 m/s, 10 m above ground, and see 50 m (laser) or 100 m (vision); the evasion
starts when a bogey is predicted within sigma_c = 50 m. The manned-aviation
500 ft x 100 ft NMAC cylinder reaches three times beyond the sensor range, so
the host cannot even see a bogey before it is inside: nearly every encounter
would be an NMAC with or without avoidance and the risk ratio would measure
nothing. The small-UAS sNMAC is the field's metric at this scale. Well clear
has no small-UAS value closer to this scale than F3442's; it is ~12 times the
laser range, so expect a LoWC ratio near 1 (no system with a 50 m sensor can
stay 2000 ft clear); pass a custom ``H,V`` for a volume the sensor can keep.

Campaign encounters fly on through a collision (``stop_at_collision =
False``), so an unequipped encounter's true closest approach is measured; a run
that stops at a collision ends within the period in which the separation fell
below the collision radius.
"""

from __future__ import annotations

import numpy as np

from ..frames import FEET
from ..sim.separation import continuous_separation, cylinder_entry, volume_margin
from ..volumes import VOLUMES, ProtectedVolume, protected_volume

FOOT = FEET  # m


Threshold = ProtectedVolume
"""A cylinder (:class:`evade.volumes.ProtectedVolume`): the NMAC and well-clear volumes."""

THRESHOLDS: dict[str, ProtectedVolume] = {name: VOLUMES[name]
                                          for name in ("nmac", "snmac", "f3442", "do365")}
"""Named threshold sets (module doc)."""

DEFAULT_NMAC = "snmac"
DEFAULT_WELL_CLEAR = "f3442"


def parse_threshold(spec, field: str = "nmac") -> ProtectedVolume:
    """A cylinder from a name of :data:`evade.volumes.VOLUMES`, ``"H,V"`` [m] or ``(H, V)``
    (:func:`evade.volumes.protected_volume`). Raises :class:`ConfigError` naming ``field``."""
    return protected_volume(spec, field)


def separation_metrics(time, host_position, bogey_position, collision_radius: float,
                       thresholds: dict[str, Threshold] | None = None) -> dict:
    """Separation metrics of one run from its arrays.

    ``time`` (S+1,) [s], ``host_position`` (S+1, 3) and ``bogey_position``
    (S+1, B, 3) [m, ENU, z up]. ``thresholds`` maps a column prefix to a
    cylinder; for each, ``<prefix>`` (bool: inside at any instant),
    ``<prefix>_time_s`` (first instant inside, NaN if never) and
    ``<prefix>_duration_s`` (time with at least one bogey inside) are returned,
    all in continuous time (module doc).

    Returned keys: ``min_separation_m``, ``time_of_min_separation_s``,
    ``horizontal_separation_at_min_m``, ``vertical_separation_at_min_m``,
    ``closest_bogey``, ``min_horizontal_separation_m``,
    ``time_of_min_horizontal_s``, ``vertical_at_min_horizontal_m``,
    ``min_vertical_separation_m``, ``time_of_min_vertical_s``,
    ``horizontal_at_min_vertical_m``, ``collision`` (min 3-D <
    ``collision_radius``) and the threshold keys. Without bogeys the minima
    are inf, the times NaN and every flag False.
    """
    time = np.asarray(time, dtype=float)
    thresholds = thresholds or {}
    out = continuous_separation(time, host_position, bogey_position)
    out["collision"] = bool(out["min_separation_m"] < collision_radius)
    for prefix, threshold in thresholds.items():
        inside, first, duration = cylinder_entry(time, host_position, bogey_position,
                                                 threshold.horizontal_m, threshold.vertical_m)
        out[prefix] = inside
        out[f"{prefix}_time_s"] = first
        out[f"{prefix}_duration_s"] = duration
    return out


def volume_report(result, volume) -> dict:
    """The protected volume in one run, in continuous time (``evade run``'s ``volume``).

    Keys: the volume's ``name``, ``horizontal_m`` and ``vertical_m`` [m]; ``entered``
    (an intruder inside at some instant), ``entry_time_s`` (NaN if never) and
    ``inside_s`` (time with at least one intruder inside) [s]; ``min_margin``, the least
    ``max(rho / R, |dz| / H)`` (< 1 inside; inf without intruders), with its
    ``min_margin_time_s`` [s] and ``min_margin_bogey`` (-1 without intruders).
    """
    volume = protected_volume(volume)
    inside, first, duration = cylinder_entry(result.time, result.host_position,
                                             result.bogey_position, volume.horizontal_m,
                                             volume.vertical_m)
    least = volume_margin(result.time, result.host_position, result.bogey_position,
                          volume.horizontal_m, volume.vertical_m)
    return {"name": volume.name, "horizontal_m": volume.horizontal_m,
            "vertical_m": volume.vertical_m, "entered": bool(inside),
            "entry_time_s": float(first), "inside_s": float(duration),
            "min_margin": least["min_margin"], "min_margin_time_s": least["time_s"],
            "min_margin_bogey": least["bogey"]}


RUN_METRIC_KEYS = (
    "max_deviation_m", "rms_deviation_m", "rejoined", "rejoin_time_s", "control_effort",
    "evasion_activations", "evasion_time_s", "tie_breaks", "solve_ms_median", "solve_ms_p95",
    "solve_ms_max", "iterations_mean", "iterations_max", "realtime_factor", "steps",
    "end_reason", "strategy_us_mean", "deadline_misses", "fallbacks",
)
"""Fields of :class:`~evade.sim.metrics.RunMetrics` carried into the encounter metrics
(``duration_s`` is carried as ``flown_s``)."""

TIMING_METRICS = frozenset({"solve_ms_median", "solve_ms_p95", "solve_ms_max",
                            "realtime_factor", "wall_s", "strategy_us_mean"})
"""Metrics that measure the machine, not the encounter: they differ between two
flights of the same encounter. Every other metric is reproduced exactly."""


def threshold_columns(nmac: Threshold, well_clear: Threshold) -> dict[str, Threshold]:
    """The cylinders evaluated per run: ``nmac``, ``lowc`` and ``within_<name>`` for
    every named set (so a campaign can be re-aggregated at another named threshold)."""
    columns = {"nmac": nmac, "lowc": well_clear}
    columns.update({f"within_{name}": t for name, t in THRESHOLDS.items()})
    return columns


def metric_types(nmac: Threshold | None = None, well_clear: Threshold | None = None) -> dict:
    """Column name -> ``"float" | "int" | "bool" | "str"`` of :func:`encounter_metrics`."""
    types = {
        "min_separation_m": "float", "time_of_min_separation_s": "float",
        "horizontal_separation_at_min_m": "float", "vertical_separation_at_min_m": "float",
        "closest_bogey": "int", "min_horizontal_separation_m": "float",
        "time_of_min_horizontal_s": "float", "vertical_at_min_horizontal_m": "float",
        "min_vertical_separation_m": "float", "time_of_min_vertical_s": "float",
        "horizontal_at_min_vertical_m": "float", "collision": "bool", "nmac_margin": "float",
    }
    for prefix in threshold_columns(nmac or THRESHOLDS[DEFAULT_NMAC],
                                    well_clear or THRESHOLDS[DEFAULT_WELL_CLEAR]):
        types.update({prefix: "bool", f"{prefix}_time_s": "float",
                      f"{prefix}_duration_s": "float"})
    types.update({
        "max_deviation_m": "float", "rms_deviation_m": "float", "rejoined": "bool",
        "rejoin_time_s": "float", "control_effort": "float", "evasion_activations": "int",
        "alerted": "bool", "evasion_time_s": "float", "tie_breaks": "int",
        "solve_ms_median": "float", "solve_ms_p95": "float", "solve_ms_max": "float",
        "iterations_mean": "float", "iterations_max": "int", "realtime_factor": "float",
        "steps": "int", "flown_s": "float", "end_reason": "str", "wall_s": "float",
        "strategy_us_mean": "float", "deadline_misses": "int", "fallbacks": "int",
    })
    return types


def _plain(value):
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def encounter_metrics(result, nmac="snmac", well_clear="f3442") -> dict:
    """Every per-encounter metric of one :class:`~evade.sim.simulator.SimulationResult`.

    :func:`separation_metrics` (with the ``nmac``, ``lowc`` and ``within_<name>``
    cylinders of :func:`threshold_columns`), ``nmac_margin`` (the least cylinder margin
    ``max(rho / R, |dz| / H)`` against the ``nmac`` cylinder in continuous time: < 1
    inside, inf without intruders), the fields :data:`RUN_METRIC_KEYS`
    of ``result.metrics``, ``flown_s`` (flown duration) and ``alerted``
    (at least one evasion-mode activation). Values are plain Python scalars.
    """
    nmac = parse_threshold(nmac, "nmac")
    well_clear = parse_threshold(well_clear, "well_clear")
    out = separation_metrics(result.time, result.host_position, result.bogey_position,
                             result.scenario.collision_radius,
                             threshold_columns(nmac, well_clear))
    # the least cylinder margin, so that efficiency can be judged in the volume's own terms
    out["nmac_margin"] = volume_margin(result.time, result.host_position, result.bogey_position,
                                       nmac.horizontal_m, nmac.vertical_m)["min_margin"]
    run = result.metrics
    for key in RUN_METRIC_KEYS:
        out[key] = getattr(run, key)
    out["flown_s"] = run.duration_s
    out["alerted"] = run.evasion_activations > 0
    return {key: _plain(value) for key, value in out.items()}


ORACLE_METRICS = {
    "oracle_detection_time_s": "float", "oracle_min_separation_m": "float",
    "oracle_escapes_collision": "bool", "oracle_volume_margin": "float",
    "oracle_escapes_volume": "bool", "oracle_unmitigated_separation_m": "float",
}
"""Columns of :func:`oracle_metrics` (one set per encounter: the oracle needs no strategy)."""


def sensor_reach(scenario) -> tuple[float, float]:
    """The scenario's sensor range [m] and report latency [s]: its own settings, else
    its sensor profile's."""
    from ..sensing import sensor_profile

    sensor = scenario.sensor
    profile = sensor_profile(sensor.profile)
    return (sensor.max_range if sensor.max_range is not None else profile.max_range,
            sensor.latency_s if sensor.latency_s is not None else profile.latency)


def oracle_metrics(unequipped, volume, *, reaction_delay_s: float | None = None) -> dict:
    """The escape oracle of one encounter (:mod:`evade.sim.oracle`).

    ``unequipped``: the encounter flown with strategy ``none``
    (:class:`~evade.sim.simulator.SimulationResult`): the host flies its course
    until the intruder first comes within the sensor's range, whose state then
    (planning coordinates) starts the oracle's escape, against the intruder's
    true trajectory from that moment. ``volume``: the protected cylinder. With
    several intruders the host starts at the first detection of any of them and
    learns of each one only once it comes within range of the host's own path
    (:func:`~evade.sim.oracle.sequential_escape_oracle`). With no intruder ever in
    range, another host, or a vehicle other than a rotorcraft, every value is None.

    ``reaction_delay_s`` [s]: None is the closed loop's own: the sensor's report latency
    (0 for the laser and vision profiles), since the planner acts in the period of the
    detection and the planning model already holds the vehicle's response lags. A
    longer delay would let the equipped flight beat its own yardstick.
    """
    from ..sim.oracle import escape_oracle, sequential_escape_oracle
    from ..vehicles.presets import vehicle_profile

    out = dict.fromkeys(ORACLE_METRICS)
    scenario = unequipped.scenario
    intruders = unequipped.bogey_position
    vehicle = vehicle_profile(scenario.host.vehicle)
    if intruders.shape[1] < 1 or scenario.hosts or vehicle.kind != "rotorcraft":
        return out  # the oracle's escape search is written for a single rotorcraft
    sensor_range, latency = sensor_reach(scenario)
    if not np.all(np.isfinite(intruders)):
        return out
    distance = np.linalg.norm(intruders - unequipped.host_position[:, None], axis=2).min(axis=1)
    inside = np.flatnonzero(distance <= sensor_range)
    if inside.size == 0 or inside[0] >= len(distance) - 2:
        return out
    k = int(inside[0])
    volume = protected_volume(volume)
    model = vehicle.planning_model(dt=scenario.planner.dt)
    if reaction_delay_s is None:
        reaction_delay_s = latency
    common = dict(volume=(volume.horizontal_m, volume.vertical_m),
                  collision_radius=scenario.collision_radius, reaction_delay_s=reaction_delay_s)
    if intruders.shape[1] == 1:
        result = escape_oracle(model, unequipped.measured[k], unequipped.time[k:],
                               intruders[k:, 0], **common)
    else:
        result = sequential_escape_oracle(model, unequipped.measured[k], unequipped.time[k:],
                                          intruders[k:], sensor_range, **common)
    out.update({
        "oracle_detection_time_s": float(unequipped.time[k]),
        "oracle_min_separation_m": float(result.best_min_separation_m),
        "oracle_escapes_collision": bool(result.escapes_collision),
        "oracle_volume_margin": float(result.best_volume_margin),
        "oracle_escapes_volume": bool(result.escapes_volume),
        "oracle_unmitigated_separation_m": float(result.unmitigated_min_separation_m),
    })
    return out


def oracle_verdict(equipped, unequipped, volume) -> dict:
    """One encounter judged against its escape oracle, as a campaign row is
    (:func:`evade.campaign.aggregate.oracle_summary`).

    Returns the :data:`ORACLE_METRICS` and ``achieved_min_separation_m`` [m],
    ``collision`` / ``volume_loss`` of the equipped flight, ``verdict`` (one of
    ``"clear"``, ``"avoidable volume loss"``, ``"unavoidable volume loss"``,
    ``"avoidable collision"``, ``"unavoidable collision"``, or ``"not judged"`` when the
    oracle does not apply: several hosts, no intruder ever in range, or a host that is not
    a rotorcraft),
    ``efficiency`` = min(achieved, R) / min(oracle, R) with R the volume's radius and the
    3-D separations, ``achieved_volume_margin`` (the flight's least cylinder margin) and
    ``volume_efficiency`` = min(achieved margin, 1) / min(oracle margin, 1)
    (:func:`volume_efficiency`).
    """
    volume = protected_volume(volume)
    out = oracle_metrics(unequipped, volume)
    flown = separation_metrics(equipped.time, equipped.host_position, equipped.bogey_position,
                               equipped.scenario.collision_radius, {"volume": volume})
    loss, collision = bool(flown["volume"]), bool(flown["collision"])  # continuous time
    achieved = float(flown["min_separation_m"])
    margin = volume_margin(equipped.time, equipped.host_position, equipped.bogey_position,
                           volume.horizontal_m, volume.vertical_m)["min_margin"]
    out.update(achieved_min_separation_m=achieved, collision=collision,
               volume_loss=loss, verdict="not judged", efficiency=None,
               achieved_volume_margin=float(margin), volume_efficiency=None)
    if out["oracle_min_separation_m"] is None:
        return out
    if collision:
        kind = "collision"
        avoidable = out["oracle_escapes_collision"]
    elif loss:
        kind = "volume loss"
        avoidable = out["oracle_escapes_volume"]
    else:
        out["verdict"] = "clear"
        kind = None
    if kind is not None:
        out["verdict"] = f"{'avoidable' if avoidable else 'unavoidable'} {kind}"
    radius = volume.horizontal_m
    best = min(out["oracle_min_separation_m"], radius)
    out["efficiency"] = float(min(achieved, radius) / best) if best > 0 else None
    ratio = volume_efficiency(margin, out["oracle_volume_margin"])
    out["volume_efficiency"] = float(ratio) if np.isfinite(ratio) else None
    return out


def volume_efficiency(achieved_margin, oracle_margin):
    """Efficiency in the protected volume's own terms: min(achieved, 1) / min(oracle, 1)
    of the least cylinder margins ``max(rho / R, |dz| / H)`` (1 is the rim).

    The separation form, min(achieved, R) / min(oracle, R) of the 3-D distances, scores
    an escape that keeps the intruder out of the cylinder vertically (9 m above, inside
    the radius) below 1, and one that passes 16 m to the side, through nothing, at 1.
    In margins every flight that keeps the volume clear scores 1, and a co-altitude
    encounter scores as in the separation form. A flight that beats the oracle (a lower
    bound) scores above 1, as in the separation form. Arrays broadcast; NaN where the oracle's
    margin is not positive or either is missing.
    """
    achieved = np.asarray(achieved_margin, dtype=float)
    best = np.minimum(np.asarray(oracle_margin, dtype=float), 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(best > 0, np.minimum(achieved, 1.0) / best, np.nan)
