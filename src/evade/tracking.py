"""Bogey tracking: a constant-velocity Kalman filter per bogey (section II.B).

The paper predicts bogeys with eq. (9) from the measured position and velocity
and names a Kalman filter as the refinement "if the dynamic characteristics is
known at least partially in advance". The paper's bogeys fly straight at
constant speed, so the filter here uses the constant-velocity (CV) model with
white-noise acceleration, one independent track per bogey index ``l``.

State ``s = [x, y, z, vx, vy, vz]`` [m, m/s], ENU frame. Over a step ``dt``::

    s' = F s + w,   F = [[I, dt I], [0, I]],
    Q  = cov(w) = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]],   q = accel_noise^2

(the exact discretisation of continuous white acceleration with power spectral
density ``q`` [m^2/s^3] on each axis). Measurement ``z = H s + v``,
``H = [I 0]``, ``R = r^2 I`` with ``r = max(measurement_std, MIN_MEASUREMENT_STD)``.
The update uses the Joseph form, then symmetrises, and inverts the 3x3
innovation covariance explicitly (adjugate over determinant).

Track life-cycle (:func:`update_tracks`, once per control step):

1. every active track is predicted by ``dt``;
2. a detected bogey without an active track starts one at the measurement,
   with zero velocity and standard deviations ``r`` (position),
   ``initial_velocity_std`` (horizontal velocity) and
   ``initial_vertical_velocity_std`` (vertical velocity); a detected bogey with
   an active track gets a Kalman update;
3. a track not detected for more than ``drop_after`` seconds is dropped
   (``active = False``; its arrays keep their last values).

A dropped track always has ``t - last_seen > drop_after``, so a new track never
has a usable earlier measurement of the same bogey: new tracks start with zero
velocity, and the first update (two detections 40 ms apart) already gives a
velocity close to the two-point finite difference.

Bogeys are identified by index (the sensor reports identities, see
:mod:`evade.sensing`); data association is out of scope.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._jit import kernel
from .errors import ConfigError, real_number

__all__ = [
    "MIN_MEASUREMENT_STD",
    "TrackTable",
    "TrackerParams",
    "default_tracker_params",
    "new_track_table",
    "reset_tracks",
    "update_tracks",
    "validate_tracker_params",
]

MIN_MEASUREMENT_STD = 1e-3
"""Floor of the measurement standard deviation in ``R`` [m], so that ``R`` is
invertible (and the filter well conditioned) with a noiseless sensor."""


class TrackerParams(NamedTuple):
    """Parameters of the constant-velocity tracker (a compiled-side record).

    Attributes
    ----------
    accel_noise : float
        Square root of the power spectral density of the white acceleration
        driving the CV model, per axis [m/s^1.5] (``q = accel_noise**2``
        [m^2/s^3]). Read it as an acceleration scale [m/s^2] over 1 s: the
        velocity standard deviation grows by ``accel_noise`` [m/s] per
        ``sqrt(1 s)`` of prediction.
    measurement_std : float
        Position measurement standard deviation per axis used in ``R`` [m];
        floored at :data:`MIN_MEASUREMENT_STD`.
    initial_velocity_std : float
        Velocity standard deviation of a new track [m/s].
    drop_after : float
        A track is dropped after this long without a detection [s].
    initial_vertical_velocity_std : float
        Vertical velocity standard deviation of a new track [m/s]; NaN (the
        default): ``initial_velocity_std``. Aircraft climb and descend far slower
        than they fly, so a smaller vertical prior keeps a young track's vertical
        velocity from following the first two noisy fixes.
    """

    accel_noise: float
    measurement_std: float
    initial_velocity_std: float
    drop_after: float
    initial_vertical_velocity_std: float = math.nan


def default_tracker_params() -> TrackerParams:
    """The default tracker (chosen values; nobody published them for this system).

    Returns
    -------
    TrackerParams
        ``accel_noise = 1.0`` [m/s^1.5]: the paper's bogeys fly straight, but a
        non-cooperative aircraft may turn; 1.0 keeps the filter responsive to a
        gentle manoeuvre while smoothing noise.
        ``measurement_std = 0.05`` [m]: a laser scanner is accurate to a few
        centimetres (the paper's sensors are exact; the floor then applies).
        ``initial_velocity_std = 20.0`` [m/s]: covers the paper's bogey speeds
        (2-30 m/s) at about 1.5 sigma; the first update overrides it anyway.
        ``drop_after = 1.0`` [s]: 25 missed 40 ms frames.
    """
    return TrackerParams(
        accel_noise=1.0, measurement_std=0.05, initial_velocity_std=20.0, drop_after=1.0
    )


def validate_tracker_params(params: TrackerParams) -> TrackerParams:
    """Check a tracker record and return it with every field as a float.

    Raises
    ------
    evade.errors.ConfigError
        If a value is not a finite real number (``drop_after`` may be ``inf``)
        or is negative.
    """
    values = {}
    for name in TrackerParams._fields:
        value = real_number(name, getattr(params, name))
        if name == "initial_vertical_velocity_std" and math.isnan(value):
            values[name] = value  # NaN: initial_velocity_std
            continue
        if math.isnan(value) or value < 0.0:
            raise ConfigError(name, f"must be >= 0, got {value}")
        if math.isinf(value) and name != "drop_after":
            raise ConfigError(name, "must be finite")
        values[name] = value
    return TrackerParams(**values)


class TrackTable(NamedTuple):
    """Preallocated track arrays for ``B`` bogeys (row ``l`` = bogey ``l``).

    Build with :func:`new_track_table`. All arrays are float64 unless noted.

    Attributes
    ----------
    state : ndarray (B, 6)
        Filter state ``[x, y, z, vx, vy, vz]`` [m, m/s] at ``state_time``.
    covariance : ndarray (B, 6, 6)
        Filter covariance [m^2, m^2/s, m^2/s^2].
    active : ndarray (B,) bool
        Whether the track exists.
    last_seen : ndarray (B,)
        Time of the latest detection [s] (NaN before any).
    last_measurement : ndarray (B, 3)
        Latest measured position [m].
    previous_measurement : ndarray (B, 3)
        The measurement before the latest one in the same track [m]; NaN while
        the track has a single detection.
    previous_time : ndarray (B,)
        Time of ``previous_measurement`` [s]; NaN while the track has one detection.
    n_detections : ndarray (B,) int64
        Number of detections in the current track (0 when never tracked).
    state_time : ndarray (B,)
        Time at which ``state`` and ``covariance`` hold [s] (the time of the
        latest :func:`update_tracks` call while active).
    """

    state: np.ndarray
    covariance: np.ndarray
    active: np.ndarray
    last_seen: np.ndarray
    last_measurement: np.ndarray
    previous_measurement: np.ndarray
    previous_time: np.ndarray
    n_detections: np.ndarray
    state_time: np.ndarray


def new_track_table(n_bogeys: int) -> TrackTable:
    """Allocate an empty :class:`TrackTable` for ``n_bogeys`` bogeys (no active track)."""
    n = int(n_bogeys)
    if n < 0:
        raise ConfigError("n_bogeys", f"must be >= 0, got {n_bogeys}")
    table = TrackTable(
        state=np.zeros((n, 6)),
        covariance=np.zeros((n, 6, 6)),
        active=np.zeros(n, dtype=np.bool_),
        last_seen=np.full(n, np.nan),
        last_measurement=np.full((n, 3), np.nan),
        previous_measurement=np.full((n, 3), np.nan),
        previous_time=np.full(n, np.nan),
        n_detections=np.zeros(n, dtype=np.int64),
        state_time=np.full(n, np.nan),
    )
    return table


@kernel
def reset_tracks(table):
    """Drop every track and clear the table in place (start of an encounter)."""
    for l in range(table.active.shape[0]):
        table.active[l] = False
        table.n_detections[l] = 0
        table.last_seen[l] = np.nan
        table.previous_time[l] = np.nan
        table.state_time[l] = np.nan
        for i in range(6):
            table.state[l, i] = 0.0
            for j in range(6):
                table.covariance[l, i, j] = 0.0
        for j in range(3):
            table.last_measurement[l, j] = np.nan
            table.previous_measurement[l, j] = np.nan


@kernel
def _cv_predict(state, cov, dt, q):
    """Predict one CV track in place: ``s = F s``, ``P = F P F^T + Q`` (see module doc)."""
    for j in range(3):
        state[j] += dt * state[j + 3]
    # F P: rows 0..2 += dt * rows 3..5 (rows 3..5 unchanged, so in place is exact)
    for i in range(3):
        for j in range(6):
            cov[i, j] += dt * cov[i + 3, j]
    # (F P) F^T: columns 0..2 += dt * columns 3..5
    for i in range(6):
        for j in range(3):
            cov[i, j] += dt * cov[i, j + 3]
    qpp = q * dt * dt * dt / 3.0
    qpv = q * dt * dt / 2.0
    qvv = q * dt
    for j in range(3):
        cov[j, j] += qpp
        cov[j, j + 3] += qpv
        cov[j + 3, j] += qpv
        cov[j + 3, j + 3] += qvv


@kernel
def _position_update(state, cov, z, r2, gain, work):
    """Kalman update of one CV track with a position measurement, in place.

    Joseph form ``P = (I - K H) P (I - K H)^T + K R K^T`` followed by
    symmetrisation. ``gain`` (6, 3) and ``work`` (6, 6) are scratch arrays.
    """
    # S = H P H^T + R (3x3, symmetric) and its inverse by adjugate / determinant
    s00 = cov[0, 0] + r2
    s11 = cov[1, 1] + r2
    s22 = cov[2, 2] + r2
    s01 = 0.5 * (cov[0, 1] + cov[1, 0])
    s02 = 0.5 * (cov[0, 2] + cov[2, 0])
    s12 = 0.5 * (cov[1, 2] + cov[2, 1])
    c00 = s11 * s22 - s12 * s12
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c11 = s00 * s22 - s02 * s02
    c12 = s01 * s02 - s00 * s12
    c22 = s00 * s11 - s01 * s01
    inv_det = 1.0 / (s00 * c00 + s01 * c01 + s02 * c02)
    i00 = c00 * inv_det
    i01 = c01 * inv_det
    i02 = c02 * inv_det
    i11 = c11 * inv_det
    i12 = c12 * inv_det
    i22 = c22 * inv_det
    # K = P H^T S^-1 (6x3)
    for i in range(6):
        p0 = cov[i, 0]
        p1 = cov[i, 1]
        p2 = cov[i, 2]
        gain[i, 0] = p0 * i00 + p1 * i01 + p2 * i02
        gain[i, 1] = p0 * i01 + p1 * i11 + p2 * i12
        gain[i, 2] = p0 * i02 + p1 * i12 + p2 * i22
    # state += K (z - H s)
    y0 = z[0] - state[0]
    y1 = z[1] - state[1]
    y2 = z[2] - state[2]
    for i in range(6):
        state[i] += gain[i, 0] * y0 + gain[i, 1] * y1 + gain[i, 2] * y2
    # work = (I - K H) P = P - K P[0:3, :]
    for i in range(6):
        for j in range(6):
            work[i, j] = cov[i, j] - (
                gain[i, 0] * cov[0, j] + gain[i, 1] * cov[1, j] + gain[i, 2] * cov[2, j]
            )
    # P = work (I - K H)^T + r2 K K^T;  (work (I-KH)^T)[i, j] = work[i, j] - work[i, 0:3] K[j]
    for i in range(6):
        for j in range(6):
            cov[i, j] = (
                work[i, j]
                - (work[i, 0] * gain[j, 0] + work[i, 1] * gain[j, 1] + work[i, 2] * gain[j, 2])
                + r2 * (gain[i, 0] * gain[j, 0] + gain[i, 1] * gain[j, 1] + gain[i, 2] * gain[j, 2])
            )
    for i in range(6):
        for j in range(i + 1, 6):
            m = 0.5 * (cov[i, j] + cov[j, i])
            cov[i, j] = m
            cov[j, i] = m


@kernel
def update_tracks(params, table, t, dt, detected, measurements):
    """Advance every track to time ``t`` and fold in this step's detections.

    Parameters
    ----------
    params : TrackerParams
    table : TrackTable
        Updated in place.
    t : float
        Current time [s].
    dt : float
        Time since the previous call [s]; active tracks are predicted by ``dt``
        (their ``state_time`` is then ``t``).
    detected : ndarray (B,) bool
        Detections of this step (from :func:`evade.sensing.detect`).
    measurements : ndarray (B, 3)
        Measured positions [m]; rows of undetected bogeys are ignored.

    Notes
    -----
    Allocates two small scratch arrays (6x3 and 6x6) per call, not per bogey.
    """
    q = params.accel_noise * params.accel_noise
    r = max(params.measurement_std, MIN_MEASUREMENT_STD)
    r2 = r * r
    v2 = params.initial_velocity_std * params.initial_velocity_std
    vz2 = v2
    if not np.isnan(params.initial_vertical_velocity_std):
        vz2 = params.initial_vertical_velocity_std * params.initial_vertical_velocity_std
    gain = np.empty((6, 3))
    work = np.empty((6, 6))
    for l in range(table.active.shape[0]):
        if table.active[l]:
            _cv_predict(table.state[l], table.covariance[l], dt, q)
            table.state_time[l] = t
        if detected[l]:
            if table.active[l]:
                _position_update(
                    table.state[l], table.covariance[l], measurements[l], r2, gain, work
                )
                table.previous_time[l] = table.last_seen[l]
                for j in range(3):
                    table.previous_measurement[l, j] = table.last_measurement[l, j]
                table.n_detections[l] += 1
            else:
                table.active[l] = True
                table.state_time[l] = t
                cov = table.covariance[l]
                for i in range(6):
                    for j in range(6):
                        cov[i, j] = 0.0
                for j in range(3):
                    table.state[l, j] = measurements[l, j]
                    table.state[l, j + 3] = 0.0
                    cov[j, j] = r2
                    cov[j + 3, j + 3] = v2 if j < 2 else vz2
                    table.previous_measurement[l, j] = np.nan
                table.previous_time[l] = np.nan
                table.n_detections[l] = 1
            table.last_seen[l] = t
            for j in range(3):
                table.last_measurement[l, j] = measurements[l, j]
        elif table.active[l] and t - table.last_seen[l] > params.drop_after:
            table.active[l] = False
