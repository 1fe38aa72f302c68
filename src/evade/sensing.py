"""Obstacle sensing, the "sensor" block of the paper's Fig. 1 (section II.B).

A range-limited sensor on the host reports which intruders it sees and a
measured position for each of them. The paper simulates a 50 m laser scanner
and a hypothetical 100 m vision system (section III.A); both are given here as
:data:`LASER` and :data:`VISION`, noiseless and always detecting inside their
range, reporting at every control step, as in the paper. Noise and missed
detections are options for robustness studies. :data:`ADSB` is a cooperative
surveillance profile for manned-scale encounters (below).

Model, per intruder ``l`` and per call:

* detected  iff  ``||eta_l - x_host|| <= max_range`` (the intruder's true position
  now) and ``U < detection_probability`` with ``U ~ Uniform[0, 1)``, and, with an
  ``update_period``, a report is due (below);
* measurement = true position (``latency`` seconds ago, below) + Gaussian noise,
  per horizontal axis of standard deviation ``sqrt(noise_std^2 +
  horizontal_noise_std^2)`` and vertically ``sqrt(noise_std^2 +
  vertical_noise_std^2)``; then, with an ``altitude_quantum`` ``q``, the altitude
  is rounded to the nearest multiple of ``q`` (the encoder's quantisation).

Bogeys are identified by their index ``l = 0 .. B-1``: the sensor reports the
identity of each detection. Data association (deciding which detection belongs
to which track) is out of scope of this package.

Two kernels. :func:`detect` is the instantaneous sensor (a report at every
call, of the current position; it ignores ``update_period`` and ``latency``).
:func:`detect_reports` adds the report timing and the latency; it keeps the
true trajectories of the last few periods in a :class:`TruthHistory` ring
buffer (the loop allocates one per host with :func:`new_truth_history` and
passes it, with the true velocities, at every call). With ``update_period = 0``
and ``latency = 0`` it returns exactly what :func:`detect` returns, bit for bit,
with the same draws.

Report timing (``update_period`` T > 0). Intruder ``l``'s reports arrive at
``t = phase_l + j T`` (``j`` integer) with the documented phase ``phase_l =
update_phase + T frac(l g)``, ``g = 0.618...`` (the golden-ratio sequence: the
intruders' reports are staggered, deterministically, without random draws). A
call at time ``t`` after the previous call at ``t - dt`` delivers intruder
``l``'s report if one arrived in ``(t - dt, t]`` (the newest one if several);
otherwise ``l`` is not detected in that call (the tracker coasts). So the first
call, at ``t0``, delivers a report only if one arrived in ``(t0 - dt, t0]``.

Latency. A report arriving at ``t_a`` describes the intruder at ``t_a - latency``
(the ADS-B "time of applicability"): the position is the true trajectory at that
time, interpolated in the ring buffer by a cubic Hermite spline of the stored
positions and velocities (exact for constant acceleration; within about
``a dt^2 / 8`` [m] otherwise, e.g. 0.02 m for a 3 deg/s turn at 100 m/s and
``dt = 0.5 s``). Before the first stored sample (the start of a run) the trajectory
is extrapolated back along the oldest stored velocity. :func:`detect_reports`
returns each report's age ``t - (t_a - latency)`` [s] and the velocity the report
carries (an ADS-B state vector has one), so that the report can be brought to the
present before the tracker takes it (:func:`extrapolate_reports`).

ADS-B (:data:`ADSB`, :func:`adsb_sensor`). Cooperative surveillance: each aircraft
broadcasts its own GNSS position (1090 MHz extended squitter or UAT). Position
accuracy is given by the navigation accuracy category NACp, a 95 % bound (EPU) on
the horizontal error: NACp 8 < 92.6 m, 9 < 30 m, 10 < 10 m, 11 < 3 m (RTCA DO-242A
table 3.2.11a; ICAO Doc 9871); ``14 CFR 91.227(c)(1)(i)`` requires NACp 8 or better.
For a circular Gaussian error of standard deviation ``sigma`` per axis the 95 %
radius is ``sigma sqrt(-2 ln 0.05) = 2.448 sigma``, so ``sigma = EPU / 2.448``
(NACp 9: 12.3 m, 10: 4.1 m, 11: 1.2 m). The altitude is the barometric pressure
altitude, encoded in 25 ft (7.62 m) steps (DO-260B airborne position message):
an error uniform within +-3.8 m, standard deviation ``25 ft / sqrt(12) = 2.2 m``.
Reports about once a second (airborne position squitters go out twice a second;
chosen: one usable report a second), a latency within the DO-242A state-vector
bound (less than 1.2 s with 95 % confidence if NACp < 10, 0.4 s if NACp >= 10;
chosen: 1.0 s and 0.4 s), and a range of 10 NM, 18.5 km (chosen: DO-242A gives
class A1 equipment 20 NM and the lowest class 10 NM).

Randomness comes from numba's own ``np.random`` generator, which is separate
from NumPy's. Seed it from compiled code with :func:`seed_kernel_rng` at the
start of an encounter to make a run reproducible. Both kernels consume the same
number of draws (one uniform and three normals per intruder, in that order)
whatever the geometry, the parameters and whether a report is due, so two runs
with the same seed see common random numbers even when their sensors differ.

Frame and units: the ENU frame of :mod:`evade.frames`, metres and seconds.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._jit import kernel
from .errors import ConfigError, real_number, unknown_name
from .frames import FEET, NAUTICAL_MILE

__all__ = [
    "ADSB",
    "ADSB_ALTITUDE_QUANTUM",
    "LASER",
    "NACP_EPU",
    "PROFILES",
    "VISION",
    "SensorParams",
    "TruthHistory",
    "adsb_sensor",
    "detect",
    "detect_reports",
    "extrapolate_reports",
    "nacp_horizontal_std",
    "new_truth_history",
    "record_truth",
    "reset_truth_history",
    "seed_kernel_rng",
    "sensor_profile",
    "truth_at",
    "validate_sensor_params",
]


class SensorParams(NamedTuple):
    """Parameters of the obstacle sensor (a compiled-side record; module doc).

    The last six fields have defaults that give the paper's instantaneous sensor,
    so ``SensorParams(max_range, noise_std, detection_probability)`` is that sensor.

    Attributes
    ----------
    max_range : float
        Detection range [m], 3-D distance from the host. ``inf`` = unlimited.
    noise_std : float
        Standard deviation of the isotropic Gaussian position noise, per axis [m].
        ``0`` = exact measurements.
    detection_probability : float
        Probability [1] that an intruder inside the range is detected at one call
        (with an ``update_period``: that a due report is received).
    horizontal_noise_std : float
        Further noise per horizontal axis [m], combined with ``noise_std`` in
        quadrature (the NACp of ADS-B).
    vertical_noise_std : float
        Further vertical noise [m], combined with ``noise_std`` in quadrature.
    altitude_quantum : float
        Step [m] to which the reported altitude is rounded (ADS-B: 25 ft); 0 = none.
    update_period : float
        Time between an intruder's reports [s] (:func:`detect_reports`); 0 = a
        report at every call.
    update_phase : float
        Time of intruder 0's first report [s] (module doc: the phase of intruder l).
    latency : float
        Age of a report when it arrives [s] (:func:`detect_reports`).
    """

    max_range: float
    noise_std: float
    detection_probability: float
    horizontal_noise_std: float = 0.0
    vertical_noise_std: float = 0.0
    altitude_quantum: float = 0.0
    update_period: float = 0.0
    update_phase: float = 0.0
    latency: float = 0.0


LASER = SensorParams(50.0, 0.0, 1.0)
"""The paper's laser scanner: 50 m range, exact, always detects (section III.A)."""

VISION = SensorParams(100.0, 0.0, 1.0)
"""The paper's hypothetical vision system: 100 m range, exact, always detects."""



def validate_sensor_params(params: SensorParams) -> SensorParams:
    """Check a sensor record and return it with every field as a Python float.

    Parameters
    ----------
    params : SensorParams

    Returns
    -------
    SensorParams
        The same values, as floats.

    Raises
    ------
    evade.errors.ConfigError
        If a value is not a real number, is NaN, ``max_range < 0``, a noise,
        the altitude quantum, the update period or phase or the latency is
        negative or infinite, or ``detection_probability`` is outside [0, 1].
    """
    values = {}
    for name in SensorParams._fields:
        value = real_number(name, getattr(params, name))
        if math.isnan(value):
            raise ConfigError(name, "must not be NaN")
        values[name] = value
    if values["max_range"] < 0.0:
        raise ConfigError("max_range", f"must be >= 0 m, got {values['max_range']}")
    for name, unit in (("noise_std", "m"), ("horizontal_noise_std", "m"),
                       ("vertical_noise_std", "m"), ("altitude_quantum", "m"),
                       ("update_period", "s"), ("update_phase", "s"), ("latency", "s")):
        if values[name] < 0.0 or math.isinf(values[name]):
            raise ConfigError(name, f"must be finite and >= 0 {unit}, got {values[name]}")
    p = values["detection_probability"]
    if not 0.0 <= p <= 1.0:
        raise ConfigError("detection_probability", f"must be in [0, 1], got {p}")
    return SensorParams(**values)


NACP_EPU: dict[int, float] = {
    1: 10.0 * NAUTICAL_MILE, 2: 4.0 * NAUTICAL_MILE, 3: 2.0 * NAUTICAL_MILE,
    4: 1.0 * NAUTICAL_MILE, 5: 0.5 * NAUTICAL_MILE, 6: 0.3 * NAUTICAL_MILE,
    7: 0.1 * NAUTICAL_MILE, 8: 0.05 * NAUTICAL_MILE, 9: 30.0, 10: 10.0, 11: 3.0}
"""NACp -> EPU [m], the 95 % horizontal accuracy bound (RTCA DO-242A table 3.2.11a)."""

ADSB_ALTITUDE_QUANTUM = 25.0 * FEET
"""m (7.62): the pressure-altitude step of ADS-B airborne position messages (DO-260B)."""

ADSB_RANGE = 10.0 * NAUTICAL_MILE
"""m (18,520): the ADS-B profile's range (chosen; module doc)."""

_CIRCULAR_95 = math.sqrt(-2.0 * math.log(0.05))  # 95 % radius / per-axis sigma (2.448)


def nacp_horizontal_std(nacp: int) -> float:
    """Per-axis standard deviation [m] of the horizontal error that NACp ``nacp`` implies.

    ``EPU / sqrt(-2 ln 0.05)``: the error is taken circular Gaussian with its 95 %
    radius at the category's bound (a conservative reading: the bound is an upper
    limit). NACp 9: 12.26 m, 10: 4.09 m, 11: 1.23 m.

    Raises
    ------
    ConfigError
        For a NACp outside 1-11 (0 means an unknown accuracy).
    """
    if isinstance(nacp, bool) or not isinstance(nacp, (int, np.integer)) or int(nacp) not in \
            NACP_EPU:
        raise ConfigError("nacp", f"must be an integer 1-11, got {nacp!r}")
    return NACP_EPU[int(nacp)] / _CIRCULAR_95


def adsb_sensor(nacp: int = 9, *, latency: float | None = None, update_period: float = 1.0,
                update_phase: float = 0.0, max_range: float = ADSB_RANGE,
                detection_probability: float = 1.0) -> SensorParams:
    """An ADS-B-like cooperative surveillance profile (module doc), validated.

    Parameters
    ----------
    nacp : int
        Navigation accuracy category for position, 1-11 (default 9, EPU < 30 m).
    latency : float, optional
        Report latency [s]; default 1.0 for NACp < 10 and 0.4 otherwise (within the
        DO-242A bounds, chosen).
    update_period : float
        s between an intruder's reports (default 1.0, chosen).
    update_phase : float
        s, intruder 0's first report (default 0).
    max_range : float
        m (default 10 NM, chosen).
    detection_probability : float
        Probability that a due report is received (default 1).

    Returns
    -------
    SensorParams
    """
    sigma = nacp_horizontal_std(nacp)
    if latency is None:
        latency = 1.0 if int(nacp) < 10 else 0.4
    return validate_sensor_params(SensorParams(
        max_range=max_range, noise_std=0.0, detection_probability=detection_probability,
        horizontal_noise_std=sigma, vertical_noise_std=0.0,
        altitude_quantum=ADSB_ALTITUDE_QUANTUM, update_period=update_period,
        update_phase=update_phase, latency=latency))


ADSB = adsb_sensor()
"""ADS-B-like surveillance: 10 NM, NACp 9 (12.3 m per horizontal axis), 25 ft
altitude steps, a report a second, 1.0 s latency (module doc)."""

PROFILES: dict[str, SensorParams] = {"laser": LASER, "vision": VISION, "adsb": ADSB}
"""Named sensor profiles accepted by :func:`sensor_profile`."""


def sensor_profile(name: str, **overrides: float) -> SensorParams:
    """A named sensor profile, optionally with some fields replaced, validated.

    Parameters
    ----------
    name : str
        ``"laser"`` (50 m), ``"vision"`` (100 m) or ``"adsb"`` (:func:`adsb_sensor`),
        case-insensitive.
    **overrides : float
        Replacement values for fields of :class:`SensorParams`, e.g.
        ``noise_std=0.05`` [m]; for ``"adsb"`` also ``nacp`` (an integer 1-11, which
        sets ``horizontal_noise_std`` and the default ``latency``).

    Returns
    -------
    SensorParams

    Raises
    ------
    evade.errors.ConfigError
        For an unknown profile or field name, or an invalid value.

    Examples
    --------
    >>> sensor_profile("laser", detection_probability=0.9)
    SensorParams(max_range=50.0, noise_std=0.0, detection_probability=0.9)
    """
    key = str(name).strip().lower().replace("_", "-")
    if key == "ads-b":
        key = "adsb"
    if key not in PROFILES:
        raise ConfigError("sensor", unknown_name("profile", name, sorted(PROFILES)))
    base = PROFILES[key]
    if "nacp" in overrides:
        if key != "adsb":
            raise ConfigError("nacp", f"applies to the adsb profile only, not {key!r}")
        base = adsb_sensor(overrides.pop("nacp"))
    for field in overrides:
        if field not in SensorParams._fields:
            known = ", ".join(SensorParams._fields)
            raise ConfigError(field, f"unknown sensor parameter (known: {known})")
    return validate_sensor_params(base._replace(**overrides))


@kernel
def seed_kernel_rng(seed):
    """Seed numba's ``np.random`` generator (used by every kernel) with ``seed`` [int >= 0]."""
    # numba kernels draw from numba's legacy-API generator (one state per thread)
    np.random.seed(seed)  # noqa: NPY002


@kernel
def _measure(params, px, py, pz, n0, n1, n2, measurements, l):
    """Write the measurement of the true position ``(px, py, pz)`` [m] with the standard
    normals ``n0, n1, n2`` into row ``l`` of ``measurements`` (module doc)."""
    horizontal = params.noise_std
    if params.horizontal_noise_std != 0.0:
        horizontal = math.sqrt(params.noise_std * params.noise_std
                               + params.horizontal_noise_std * params.horizontal_noise_std)
    vertical = params.noise_std
    if params.vertical_noise_std != 0.0:
        vertical = math.sqrt(params.noise_std * params.noise_std
                             + params.vertical_noise_std * params.vertical_noise_std)
    measurements[l, 0] = px + horizontal * n0
    measurements[l, 1] = py + horizontal * n1
    z = pz + vertical * n2
    if params.altitude_quantum > 0.0:
        z = params.altitude_quantum * math.floor(z / params.altitude_quantum + 0.5)
    measurements[l, 2] = z


@kernel
def _miss(detected, measurements, l):
    detected[l] = False
    measurements[l, 0] = np.nan
    measurements[l, 1] = np.nan
    measurements[l, 2] = np.nan


@kernel
def detect(params, host_position, bogey_positions, detected, measurements):
    """Range-limited detection of every bogey at one control step (instantaneous sensor).

    Parameters
    ----------
    params : SensorParams
        ``update_period`` and ``latency`` are ignored (use :func:`detect_reports`).
    host_position : ndarray (3,)
        Host position [m], ENU.
    bogey_positions : ndarray (B, 3)
        True bogey positions [m], ENU.
    detected : ndarray (B,) bool, output
        ``True`` where bogey ``l`` is detected.
    measurements : ndarray (B, 3), output
        Measured position [m] of each detected bogey; NaN rows for the others.

    Notes
    -----
    Draws one uniform and three standard normals per bogey on every call,
    whether or not the bogey is in range (see the module docstring).
    """
    r2 = params.max_range * params.max_range
    for l in range(bogey_positions.shape[0]):
        d2 = 0.0
        for j in range(3):
            d = bogey_positions[l, j] - host_position[j]
            d2 += d * d
        u = np.random.random()  # noqa: NPY002 (numba's kernel RNG)
        n0 = np.random.standard_normal()  # noqa: NPY002
        n1 = np.random.standard_normal()  # noqa: NPY002
        n2 = np.random.standard_normal()  # noqa: NPY002
        if d2 <= r2 and u < params.detection_probability:
            detected[l] = True
            _measure(params, bogey_positions[l, 0], bogey_positions[l, 1],
                     bogey_positions[l, 2], n0, n1, n2, measurements, l)
        else:
            _miss(detected, measurements, l)


# --- reports with an update period and a latency ---------------------------------------

GOLDEN_FRACTION = 0.6180339887498949  # frac of the golden ratio: the intruders' phases
_TIME_TOLERANCE = 1e-9  # relative: a report due at t (to rounding) arrives at t


class TruthHistory(NamedTuple):
    """Ring buffer of the intruders' true trajectories over the last periods.

    Build with :func:`new_truth_history`; :func:`detect_reports` stores a sample
    per call. Arrays are float64 unless noted.

    Attributes
    ----------
    time : ndarray (H,)
        Sample times [s].
    position : ndarray (H, B, 3)
        True positions [m].
    velocity : ndarray (H, B, 3)
        True velocities [m/s].
    count : ndarray (1,) int64
        Number of samples stored (at most H).
    head : ndarray (1,) int64
        Slot of the newest sample.
    """

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    count: np.ndarray
    head: np.ndarray


def new_truth_history(n_intruders: int, params: SensorParams, dt: float) -> TruthHistory:
    """An empty :class:`TruthHistory` for ``n_intruders`` with the reach ``params`` needs.

    Parameters
    ----------
    n_intruders : int
    params : SensorParams
        Its ``latency`` [s] sets how far back the buffer must reach.
    dt : float
        Time between calls of :func:`detect_reports` [s] (the control period).

    Returns
    -------
    TruthHistory
        ``ceil(latency / dt) + 3`` slots: a report arrives within the last period
        and describes the trajectory ``latency`` before that.
    """
    n = int(n_intruders)
    if n < 0:
        raise ConfigError("n_intruders", f"must be >= 0, got {n_intruders}")
    dt = real_number("dt", dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ConfigError("dt", f"must be a positive finite time, got {dt}")
    latency = validate_sensor_params(params).latency
    size = int(math.ceil(latency / dt - 1e-9)) + 3
    return TruthHistory(time=np.full(size, np.nan), position=np.zeros((size, n, 3)),
                        velocity=np.zeros((size, n, 3)), count=np.zeros(1, dtype=np.int64),
                        head=np.full(1, -1, dtype=np.int64))


@kernel
def reset_truth_history(history):
    """Empty the buffer in place (start of an encounter)."""
    history.count[0] = 0
    history.head[0] = -1
    for i in range(history.time.shape[0]):
        history.time[i] = np.nan


@kernel
def record_truth(history, t, positions, velocities):
    """Store the true ``positions`` (B, 3) [m] and ``velocities`` (B, 3) [m/s] at time
    ``t`` [s] as the newest sample (a sample at the newest time is overwritten)."""
    size = history.time.shape[0]
    head = history.head[0]
    if head < 0 or not t == history.time[head]:
        head = (head + 1) % size
        history.head[0] = head
        history.count[0] = min(history.count[0] + 1, size)
        history.time[head] = t
    for l in range(positions.shape[0]):
        for a in range(3):
            history.position[head, l, a] = positions[l, a]
            history.velocity[head, l, a] = velocities[l, a]


@kernel
def truth_at(history, l, t, position, velocity):
    """The true position (3,) [m] and velocity (3,) [m/s] of intruder ``l`` at time ``t``.

    Cubic Hermite interpolation between the stored samples around ``t`` (and its
    derivative); the newest sample itself at its time; along the newest (oldest)
    velocity after (before) the stored span. Writes ``position`` and ``velocity``;
    returns ``False`` (outputs untouched) when the buffer is empty.
    """
    count = history.count[0]
    if count == 0:
        return False
    size = history.time.shape[0]
    newer = history.head[0]
    if t >= history.time[newer]:
        tau = t - history.time[newer]
        for a in range(3):
            velocity[a] = history.velocity[newer, l, a]
            position[a] = history.position[newer, l, a] + tau * velocity[a]
        return True
    for _ in range(count - 1):
        older = (newer - 1 + size) % size
        t0 = history.time[older]
        if t >= t0:
            h = history.time[newer] - t0
            s = (t - t0) / h
            h00 = (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s)
            h10 = s * (1.0 - s) * (1.0 - s)
            h01 = s * s * (3.0 - 2.0 * s)
            h11 = s * s * (s - 1.0)
            d00 = 6.0 * s * (s - 1.0) / h  # d/dt of the basis functions
            d10 = (1.0 - s) * (1.0 - 3.0 * s)
            d11 = s * (3.0 * s - 2.0)
            for a in range(3):
                p0 = history.position[older, l, a]
                p1 = history.position[newer, l, a]
                m0 = h * history.velocity[older, l, a]
                m1 = h * history.velocity[newer, l, a]
                position[a] = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
                velocity[a] = d00 * (p0 - p1) + (d10 * m0 + d11 * m1) / h
            return True
        newer = older
    tau = t - history.time[newer]  # before the oldest sample: back along its velocity
    for a in range(3):
        velocity[a] = history.velocity[newer, l, a]
        position[a] = history.position[newer, l, a] + tau * velocity[a]
    return True


@kernel
def _report_arrival(params, l, t, dt):
    """Arrival time [s] of intruder ``l``'s newest report in ``(t - dt, t]``, or NaN."""
    if params.update_period <= 0.0:
        return t
    period = params.update_period
    fraction = l * GOLDEN_FRACTION
    phase = params.update_phase + period * (fraction - math.floor(fraction))
    now = math.floor((t - phase) / period + _TIME_TOLERANCE)
    before = math.floor((t - dt - phase) / period + _TIME_TOLERANCE)
    if now > before:
        return phase + now * period
    return np.nan


@kernel
def detect_reports(params, history, t, dt, host_position, positions, velocities, detected,
                   measurements, ages, reported_velocities):
    """Detection with report timing and latency at one call (module doc).

    Parameters
    ----------
    params : SensorParams
    history : TruthHistory
        Updated in place: the true state at ``t`` is stored first.
    t : float
        Time of this call [s].
    dt : float
        Time since the previous call [s] (the control period).
    host_position : ndarray (3,)
        Host position [m], ENU.
    positions, velocities : ndarray (B, 3)
        True intruder positions [m] and velocities [m/s] at ``t``.
    detected : ndarray (B,) bool, output
        ``True`` where a report of intruder ``l`` is delivered in this call.
    measurements : ndarray (B, 3), output
        The reported position [m] (of the time ``t - ages[l]``); NaN rows for the others.
    ages : ndarray (B,), output
        Age of each report [s] (``t`` minus its time of applicability); NaN for the others.
    reported_velocities : ndarray (B, 3), output
        The velocity [m/s] each report carries (an ADS-B state vector has one): the
        true velocity at the report's time of applicability, without noise (NACv 2,
        < 3 m/s at 95 %, moves a 1 s old report by about a metre); NaN for the others.

    Notes
    -----
    The same draws as :func:`detect` (one uniform and three normals per intruder,
    every call); with ``update_period = latency = 0`` the same ``detected`` and
    ``measurements``, bit for bit.
    """
    record_truth(history, t, positions, velocities)
    r2 = params.max_range * params.max_range
    where = np.empty(3)
    rate = np.empty(3)
    for l in range(positions.shape[0]):
        d2 = 0.0
        for j in range(3):
            d = positions[l, j] - host_position[j]
            d2 += d * d
        u = np.random.random()  # noqa: NPY002 (numba's kernel RNG)
        n0 = np.random.standard_normal()  # noqa: NPY002
        n1 = np.random.standard_normal()  # noqa: NPY002
        n2 = np.random.standard_normal()  # noqa: NPY002
        arrival = _report_arrival(params, l, t, dt)
        if d2 <= r2 and u < params.detection_probability and not math.isnan(arrival):
            valid_time = arrival - params.latency
            if valid_time == t:
                for a in range(3):
                    where[a] = positions[l, a]
                    rate[a] = velocities[l, a]
            else:
                truth_at(history, l, valid_time, where, rate)
            detected[l] = True
            _measure(params, where[0], where[1], where[2], n0, n1, n2, measurements, l)
            ages[l] = t - valid_time
            for a in range(3):
                reported_velocities[l, a] = rate[a]
        else:
            _miss(detected, measurements, l)
            ages[l] = np.nan
            for a in range(3):
                reported_velocities[l, a] = np.nan


@kernel
def extrapolate_reports(detected, measurements, ages, velocities):
    """Advance each delivered report to the present, in place: ``measurements[l] +=
    ages[l] velocities[l]`` for the detected ``l``.

    ``velocities`` (B, 3) [m/s]: the reported velocities of :func:`detect_reports`
    (what an ADS-B receiver does with a state vector). Using a tracker's own velocity
    estimate instead closes a loop through the estimate and rings when a track starts.
    """
    for l in range(detected.shape[0]):
        if detected[l]:
            for a in range(3):
                measurements[l, a] += ages[l] * velocities[l, a]
