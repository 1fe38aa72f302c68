"""Recorded intruder tracks: loading, interpolation, and truth at run times.

A record is a list of time-stamped positions from a file:

* CSV with a header row ``time,x,y,z`` (ENU, m) or ``time,lat,lon,alt`` (deg,
  deg, m above the datum of ``origin``), any column order, ``#`` comments;
* Parquet with the same column names (numeric, no nulls);
* a DAIDALUS ``.daa`` / ``.xyz`` traffic file (:mod:`evade.traffic.daa`), one
  aircraft of it by name.

Run time maps to record time as ``record_time = run_time + time_offset_s``;
the record must cover every run time asked for (an error gives the needed and
the available span). Times must increase strictly; NaN and inf are refused.

**Interpolation.** Positions are interpolated per axis with a scipy piecewise
cubic and velocities are its exact derivative:

``cubic`` (default)
    :class:`scipy.interpolate.CubicSpline`, not-a-knot ends. It passes through
    every sample, is twice continuously differentiable (no jumps in the
    velocity or the acceleration an observer's tracker sees), and for a smooth
    track sampled every ``h`` its position error is O(h^4) and its velocity
    error O(h^3) -- at 1 Hz on a 3 deg/s turn at 60 m/s below 0.1 mm/s inside the
    record and 2 mm/s at its ends (tested).
    Aircraft tracks are smooth, so this is the right default.
``pchip``
    :class:`scipy.interpolate.PchipInterpolator`: monotone per axis, never
    overshoots between samples (useful for tracks with holds or jumps), but
    only once differentiable, and it forces a zero slope wherever an axis has a
    local extremum -- every half turn of a turning aircraft -- so its velocity
    is poor on smooth tracks (0.8 m/s off on the turn above; tested).
``hermite``
    :class:`scipy.interpolate.CubicHermiteSpline` through the file's own
    positions *and velocities* (traffic files only): exact at the samples in
    both, the best choice when the recorded velocities are trustworthy (e.g. a
    re-read export of a simulated encounter).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..frames import enu_from_geodetic
from .daa import read_traffic_file
from .files import MAX_TRAFFIC_FILE_BYTES, read_capped_bytes, read_capped_text
from .tracks import GeodeticOrigin, Track

INTERPOLATIONS = ("cubic", "pchip", "hermite")
_TRAFFIC_SUFFIXES = (".daa", ".xyz")
_CSV_SUFFIXES = (".csv",)
_PARQUET_SUFFIXES = (".parquet", ".pq")
_COVERAGE_SLACK_S = 1e-9  # rounding of k * dt


@dataclass(frozen=True, eq=False)
class RecordedTrajectory:
    """A recorded track made continuous.

    Attributes
    ----------
    time : ndarray (K,), record sample times [s]
    position : ndarray (K, 3), ENU sample positions [m]
    interpolation : str, ``cubic``, ``pchip`` or ``hermite``
    time_offset_s : float, record time minus run time [s]
    source : str, where it came from (path and aircraft), for messages
    """

    time: np.ndarray
    position: np.ndarray
    interpolation: str
    time_offset_s: float
    source: str
    _interpolant: object
    _derivative: object

    @classmethod
    def from_samples(cls, time, position, velocity=None, *, interpolation: str = "cubic",
                     time_offset_s: float = 0.0, source: str = "record",
                     field: str = "record") -> RecordedTrajectory:
        """Interpolate samples.

        Parameters
        ----------
        time : array_like (K,), strictly increasing record times [s], K >= 2
        position : array_like (K, 3), ENU positions [m]
        velocity : array_like (K, 3) or None, ENU velocities [m/s] (``hermite`` only)
        interpolation : ``cubic``, ``pchip`` or ``hermite``
        time_offset_s : float, record time = run time + offset [s]
        source, field : str, for messages

        Returns
        -------
        RecordedTrajectory
        """
        if interpolation not in INTERPOLATIONS:
            raise ConfigError(f"{field}.interpolation", f"must be one of {INTERPOLATIONS}, got "
                                                        f"{interpolation!r}")
        time = np.array(time, dtype=float).reshape(-1)
        position = np.array(position, dtype=float)
        if position.shape != (time.size, 3):
            raise ConfigError(field, f"positions must be ({time.size}, 3), got {position.shape}")
        if time.size < 2:
            raise ConfigError(field, f"{source}: a record needs at least 2 samples, got "
                                     f"{time.size}")
        if not (np.all(np.isfinite(time)) and np.all(np.isfinite(position))):
            raise ConfigError(field, f"{source}: times and positions must be finite")
        if np.any(np.diff(time) <= 0):
            k = int(np.argmax(np.diff(time) <= 0)) + 1
            raise ConfigError(field, f"{source}: times must increase strictly; sample {k} at "
                                     f"{time[k]!r} s follows {time[k - 1]!r} s")
        if not np.isfinite(time_offset_s):
            raise ConfigError(f"{field}.time_offset_s", "must be finite")
        # Imported here: scipy.interpolate costs 0.2 s at start-up, and most runs fly no record.
        from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator

        if interpolation == "cubic":
            interpolant = CubicSpline(time, position, axis=0, bc_type="not-a-knot")
        elif interpolation == "pchip":
            interpolant = PchipInterpolator(time, position, axis=0)
        else:
            if velocity is None:
                raise ConfigError(f"{field}.interpolation", f"{source}: 'hermite' needs "
                                  "recorded velocities (a .daa or .xyz traffic file)")
            velocity = np.array(velocity, dtype=float)
            if velocity.shape != position.shape or not np.all(np.isfinite(velocity)):
                raise ConfigError(field, f"{source}: velocities must be finite, "
                                         f"{position.shape}")
            interpolant = CubicHermiteSpline(time, position, velocity, axis=0)
        for array in (time, position):
            array.setflags(write=False)
        return cls(time, position, interpolation, float(time_offset_s), source, interpolant,
                   interpolant.derivative())

    @classmethod
    def from_track(cls, track: Track, **options) -> RecordedTrajectory:
        """Interpolate a :class:`~evade.traffic.tracks.Track` (its velocities serve ``hermite``)."""
        options.setdefault("source", f"aircraft {track.name!r}")
        return cls.from_samples(track.time, track.position, track.velocity, **options)

    @property
    def record_span(self) -> tuple[float, float]:
        """First and last record time [s]."""
        return float(self.time[0]), float(self.time[-1])

    @property
    def run_span(self) -> tuple[float, float]:
        """The run times the record covers [s] (record span minus the offset)."""
        first, last = self.record_span
        return first - self.time_offset_s, last - self.time_offset_s

    def check_covers(self, first_run_time: float, last_run_time: float,
                     field: str = "record") -> None:
        """:class:`ConfigError` unless run times [first, last] [s] fall inside the record."""
        needed = (first_run_time + self.time_offset_s, last_run_time + self.time_offset_s)
        have = self.record_span
        slack = _COVERAGE_SLACK_S * max(1.0, abs(needed[0]), abs(needed[1]))
        if needed[0] < have[0] - slack or needed[1] > have[1] + slack:
            raise ConfigError(field, f"{self.source} covers record times {have[0]!r} to "
                                     f"{have[1]!r} s; the run needs {needed[0]!r} to "
                                     f"{needed[1]!r} s (run time {first_run_time!r} to "
                                     f"{last_run_time!r} s + time_offset_s "
                                     f"{self.time_offset_s!r})")

    def states(self, run_times, field: str = "record") -> np.ndarray:
        """Position [m] and velocity [m/s] at run times (n,) [s], as (n, 6).

        Raises :class:`ConfigError` if a time falls outside the record.
        """
        run_times = np.asarray(run_times, dtype=float).reshape(-1)
        if run_times.size == 0:
            return np.empty((0, 6))
        self.check_covers(float(run_times.min()), float(run_times.max()), field)
        record_times = np.clip(run_times + self.time_offset_s, self.time[0], self.time[-1])
        out = np.empty((run_times.size, 6))
        out[:, :3] = self._interpolant(record_times)
        out[:, 3:] = self._derivative(record_times)
        return out


def load_recorded_motion(spec, base_dir=None, field: str = "motion.0") -> RecordedTrajectory:
    """The :class:`RecordedTrajectory` of a ``recorded`` motion specification.

    Parameters
    ----------
    spec : evade.traffic.motion.RecordedMotion
    base_dir : str or Path, optional, directory of relative paths (the scenario's)
    field : str, name of the motion in error messages

    Returns
    -------
    RecordedTrajectory
    """
    path = Path(spec.path)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    origin = GeodeticOrigin(*spec.origin) if spec.origin is not None else None
    time, position, velocity, source = load_record_samples(path, aircraft=spec.aircraft,
                                                           origin=origin, field=field)
    return RecordedTrajectory.from_samples(time, position, velocity,
                                           interpolation=spec.interpolation,
                                           time_offset_s=spec.time_offset_s, source=source,
                                           field=field)


def load_record_samples(path, *, aircraft: str | None = None,
                        origin: GeodeticOrigin | None = None, field: str = "record",
                        max_bytes: int = MAX_TRAFFIC_FILE_BYTES):
    """Time-stamped samples of one aircraft from a record file.

    Parameters
    ----------
    path : str or Path, a ``.csv``, ``.parquet`` / ``.pq``, ``.daa`` or ``.xyz`` file
    aircraft : str, optional, the aircraft of a traffic file (default: its only
        intruder); must be None for CSV and Parquet
    origin : GeodeticOrigin, optional, ENU origin for geodetic records (required
        for geodetic CSV/Parquet; a traffic file defaults to its ownship first fix)
    field : str, the motion's name in error messages (``bogeys.0.motion.0``: errors
        name ``.path``, ``.aircraft`` or ``.origin`` under it)
    max_bytes : int, size cap [bytes]

    Returns
    -------
    time (K,) [s], position (K, 3) [m ENU], velocity (K, 3) [m/s] or None, source label
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in _TRAFFIC_SUFFIXES:
        record = read_traffic_file(path, origin=origin, max_bytes=max_bytes)
        if aircraft is None:
            if len(record.intruders) != 1:
                raise ConfigError(f"{field}.aircraft",
                                  f"{path} has {len(record.intruders)} intruders "
                                  f"({', '.join(repr(t.name) for t in record.intruders)}); "
                                  "name one")
            track = record.intruders[0]
        else:
            track = record.track(aircraft, field=f"{field}.aircraft")
        return track.time, track.position, track.velocity, f"{path} aircraft {track.name!r}"
    if aircraft is not None:
        raise ConfigError(f"{field}.aircraft", "only a .daa/.xyz traffic file has named aircraft")
    if suffix in _CSV_SUFFIXES:
        columns = _read_csv(path, f"{field}.path", max_bytes)
    elif suffix in _PARQUET_SUFFIXES:
        columns = _read_parquet(path, f"{field}.path", max_bytes)
    else:
        raise ConfigError(f"{field}.path", f"unknown record format {suffix or '(no suffix)'!r} "
                                           f"of {path}; use .csv, .parquet, .daa or .xyz")
    time = columns["time"]
    if "x" in columns:
        if origin is not None:
            raise ConfigError(f"{field}.origin", f"{path} is in ENU metres (time,x,y,z); an "
                                                 "origin applies to geodetic records only")
        position = np.stack([columns["x"], columns["y"], columns["z"]], axis=-1)
    else:
        if origin is None:
            raise ConfigError(f"{field}.origin",
                              f"{path} is geodetic (lat, lon, alt): give the scenario's ENU "
                              "origin [lat deg, lon deg, alt m]")
        bad = np.flatnonzero(np.abs(columns["lat"]) > 90.0)
        if bad.size:
            raise ConfigError(f"{field}.path", f"{path} sample {int(bad[0])}: latitude beyond "
                                               "+-90 deg")
        position = enu_from_geodetic(columns["lat"], columns["lon"], columns["alt"],
                                     origin.lat_deg, origin.lon_deg, origin.alt_m)
    return time, position, None, str(path)


_EUCLIDEAN = ("time", "x", "y", "z")
_GEODETIC = ("time", "lat", "lon", "alt")


def _columns_layout(names, where) -> tuple[str, ...]:
    """The record columns named in a header; :class:`ConfigError` naming an unknown one."""
    lowered = [name.strip().lower() for name in names]
    wanted = _EUCLIDEAN if "x" in lowered else _GEODETIC
    for column, name in enumerate(lowered, start=1):
        if name not in wanted:
            raise ConfigError(f"{where} column {column}",
                              f"unknown column {names[column - 1]!r}; a record has "
                              f"{','.join(_EUCLIDEAN)} or {','.join(_GEODETIC)}")
        if lowered.count(name) > 1:
            raise ConfigError(f"{where} column {column}", f"column {name!r} appears twice")
    missing = [c for c in wanted if c not in lowered]
    if missing:
        raise ConfigError(where, f"missing column(s) {','.join(missing)}")
    return tuple(lowered)


def _read_csv(path, field, max_bytes):
    text = read_capped_text(path, field, max_bytes)
    source = f"{field} {path}"
    header = None
    values: dict[str, list[float]] = {}
    reader = csv.reader(io.StringIO(text))
    for row in reader:
        number = reader.line_num
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        if header is None:
            header = _columns_layout(row, f"{source} line {number}")
            values = {name: [] for name in header}
            continue
        if len(row) != len(header):
            raise ConfigError(f"{source} line {number}",
                              f"{len(row)} fields for {len(header)} columns")
        for column, (name, token) in enumerate(zip(header, row, strict=True), start=1):
            where = f"{source} line {number} column {column} ({name})"
            try:
                value = float(token)
            except ValueError:
                raise ConfigError(where, f"not a number: {token!r}") from None
            if not np.isfinite(value):
                raise ConfigError(where, f"must be finite, got {token.strip()!r}")
            values[name].append(value)
        times = values["time"]
        if len(times) >= 2 and times[-1] <= times[-2]:
            kind = "repeats" if times[-1] == times[-2] else "goes back from"
            raise ConfigError(f"{source} line {number} column {header.index('time') + 1} (time)",
                              f"time {kind} {times[-2]!r} s to {times[-1]!r} s; times must "
                              "increase strictly")
    if header is None:
        raise ConfigError(source, "no header row (time,x,y,z or time,lat,lon,alt)")
    return {name: np.array(column) for name, column in values.items()}


def _read_parquet(path, field, max_bytes):
    import pyarrow as pa
    import pyarrow.parquet as pq

    content = read_capped_bytes(path, field, max_bytes)
    source = f"{field} {path}"
    try:
        table = pq.read_table(pa.BufferReader(content))
    except (pa.ArrowException, OSError) as error:
        raise ConfigError(source, f"not a readable Parquet file ({error})") from None
    layout = _columns_layout(table.column_names, source)
    columns = {}
    for name in layout:
        column = table.column(name)
        if not (pa.types.is_floating(column.type) or pa.types.is_integer(column.type)):
            raise ConfigError(f"{source} column {name!r}", f"must be numeric, is {column.type}")
        if column.null_count:
            row = int(np.flatnonzero(column.is_null().to_numpy(zero_copy_only=False))[0])
            raise ConfigError(f"{source} row {row} column {name!r}", "is null")
        array = column.to_numpy(zero_copy_only=False).astype(float)
        bad = np.flatnonzero(~np.isfinite(array))
        if bad.size:
            raise ConfigError(f"{source} row {int(bad[0])} column {name!r}",
                              f"must be finite, got {array[bad[0]]!r}")
        columns[name] = array
    steps = np.diff(columns["time"])
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0)) + 1
        kind = "repeats" if steps[k - 1] == 0 else "goes back from"
        raise ConfigError(f"{source} row {k} column 'time'",
                          f"time {kind} {columns['time'][k - 1]!r} s to "
                          f"{columns['time'][k]!r} s; times must increase strictly")
    return columns
