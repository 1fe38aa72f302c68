"""Frame and unit conversions at the boundaries."""

import numpy as np
import pytest

from evade.frames import (
    FEET,
    KNOT,
    compass_deg_from_heading,
    enu_from_geodetic,
    enu_from_ned,
    geodetic_from_enu,
    heading_from_compass_deg,
    ned_from_enu,
    wrap_angle,
)


def test_ned_enu_round_trip_and_axes():
    enu = np.array([[1.0, 2.0, 3.0], [-4.0, 0.5, -1.0]])
    ned = ned_from_enu(enu)
    np.testing.assert_array_equal(ned[0], [2.0, 1.0, -3.0])  # north = y, east = x, down = -z
    np.testing.assert_array_equal(enu_from_ned(ned), enu)


@pytest.mark.parametrize("compass, heading", [(0.0, np.pi / 2), (90.0, 0.0),
                                              (180.0, -np.pi / 2), (270.0, -np.pi)])
def test_compass_and_enu_headings(compass, heading):
    assert wrap_angle(heading_from_compass_deg(compass)) == pytest.approx(wrap_angle(heading))
    assert compass_deg_from_heading(heading) % 360.0 == pytest.approx(compass % 360.0)


def test_geodetic_round_trip_and_scale():
    lat0, lon0 = 37.8716, -122.2727  # Berkeley
    east_north_up = np.array([[1000.0, -250.0, 12.0], [-30.0, 40.0, 0.0]])
    lat, lon, alt = geodetic_from_enu(east_north_up, lat0, lon0, 5.0)
    back = enu_from_geodetic(lat, lon, alt, lat0, lon0, 5.0)
    np.testing.assert_allclose(back, east_north_up, atol=1e-6)
    # one arc-minute of latitude is about one nautical mile
    north = enu_from_geodetic(lat0 + 1.0 / 60.0, lon0, 0.0, lat0, lon0)[1]
    assert north == pytest.approx(1852.0, rel=3e-3)


def test_units():
    assert 500 * FEET == pytest.approx(152.4)
    assert 100 * KNOT == pytest.approx(51.4444, rel=1e-5)
