"""The one frame used inside ``evade``, and conversions at its edges.

Internal frame: a local East-North-Up (ENU) tangent plane. ``x`` points east,
``y`` north and ``z`` up, in metres; ``z = 0`` is the ground reference (altitude
above ground level when the terrain is flat). Time is in seconds, speed in m/s.

Angles inside the package are radians. Heading ``psi`` (where the nose points)
and course (where the velocity points) are measured counter-clockwise from east
(the mathematical convention of the x-y plane). The aviation convention, clockwise
from north in degrees, is converted only at boundaries by
:func:`compass_deg_from_heading` and :func:`heading_from_compass_deg`.

A NED user converts with :func:`ned_from_enu` / :func:`enu_from_ned`
(north = y, east = x, down = -z). Geodetic positions convert with
:func:`enu_from_geodetic` (a flat-earth tangent plane on the WGS-84 ellipsoid,
accurate to a few centimetres within a few kilometres of the origin).
"""

from __future__ import annotations

import numpy as np

FEET = 0.3048  # m per ft
KNOT = 1852.0 / 3600.0  # m/s per knot
FEET_PER_MINUTE = FEET / 60.0  # m/s per ft/min
NAUTICAL_MILE = 1852.0  # m
GRAVITY = 9.80665  # m/s^2, standard gravity

_WGS84_A = 6378137.0
_WGS84_F = 1.0 / 298.257223563
_WGS84_E2 = _WGS84_F * (2.0 - _WGS84_F)


def wrap_angle(angle):
    """Wrap an angle [rad] (scalar or array) to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def ned_from_enu(enu):
    """Convert ENU vectors (..., 3) [m or m/s] to NED (..., 3)."""
    enu = np.asarray(enu, dtype=float)
    return np.stack([enu[..., 1], enu[..., 0], -enu[..., 2]], axis=-1)


def enu_from_ned(ned):
    """Convert NED vectors (..., 3) [m or m/s] to ENU (..., 3)."""
    ned = np.asarray(ned, dtype=float)
    return np.stack([ned[..., 1], ned[..., 0], -ned[..., 2]], axis=-1)


def compass_deg_from_heading(psi):
    """Aviation heading [deg, clockwise from north, 0..360) from ENU heading [rad]."""
    return (90.0 - np.degrees(psi)) % 360.0


def heading_from_compass_deg(compass_deg):
    """ENU heading [rad, counter-clockwise from east, wrapped] from compass degrees."""
    return wrap_angle(np.radians(90.0 - np.asarray(compass_deg, dtype=float)))


def enu_from_geodetic(lat_deg, lon_deg, alt_m, lat0_deg, lon0_deg, alt0_m=0.0):
    """Local ENU position [m] of geodetic points about an origin.

    Parameters
    ----------
    lat_deg, lon_deg : array_like, geodetic latitude and longitude [deg]
    alt_m : array_like, height [m] (same datum as ``alt0_m``)
    lat0_deg, lon0_deg, alt0_m : origin of the tangent plane [deg, deg, m]

    Returns
    -------
    ndarray (..., 3), east, north, up [m]
    """
    lat0 = np.radians(lat0_deg)
    sin_lat0 = np.sin(lat0)
    meridian = _WGS84_A * (1 - _WGS84_E2) / (1 - _WGS84_E2 * sin_lat0**2) ** 1.5
    prime = _WGS84_A / np.sqrt(1 - _WGS84_E2 * sin_lat0**2)
    north = np.radians(np.asarray(lat_deg, dtype=float) - lat0_deg) * meridian
    east = np.radians(np.asarray(lon_deg, dtype=float) - lon0_deg) * prime * np.cos(lat0)
    up = np.asarray(alt_m, dtype=float) - alt0_m
    return np.stack(np.broadcast_arrays(east, north, up), axis=-1)


def geodetic_from_enu(enu, lat0_deg, lon0_deg, alt0_m=0.0):
    """Inverse of :func:`enu_from_geodetic`: (lat [deg], lon [deg], alt [m])."""
    enu = np.asarray(enu, dtype=float)
    lat0 = np.radians(lat0_deg)
    sin_lat0 = np.sin(lat0)
    meridian = _WGS84_A * (1 - _WGS84_E2) / (1 - _WGS84_E2 * sin_lat0**2) ** 1.5
    prime = _WGS84_A / np.sqrt(1 - _WGS84_E2 * sin_lat0**2)
    lat = lat0_deg + np.degrees(enu[..., 1] / meridian)
    lon = lon0_deg + np.degrees(enu[..., 0] / (prime * np.cos(lat0)))
    return lat, lon, enu[..., 2] + alt0_m
