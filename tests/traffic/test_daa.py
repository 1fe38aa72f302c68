"""DAIDALUS .daa / .xyz files: layouts, every unit, separators, round trips and defects."""

import os

import numpy as np
import pytest

from evade.errors import ConfigError
from evade.frames import FEET, FEET_PER_MINUTE, KNOT, NAUTICAL_MILE, enu_from_geodetic
from evade.traffic.daa import (
    format_traffic_text,
    parse_traffic_text,
    read_traffic_file,
    write_daa,
    write_xyz,
)
from evade.traffic.example import (
    CLOSEST_APPROACH_S,
    EXAMPLE_ORIGIN,
    EXAMPLE_PATH,
    MISS_DISTANCE_M,
    crossing_tracks,
    example_crossing_text,
)
from evade.traffic.tracks import GeodeticOrigin, Track
from evade.traffic.units import ANGLE, LENGTH, SPEED, TIME, UNITS

# the layout of DAIDALUS' Scenarios/H1.daa (head-on, 200 kt ownship, 600 kt intruder)
H1 = """NAME lat lon alt trk gs vs time
[none] [deg] [deg] [ft] [deg] [knot] [fpm] [s]
Ownship, 33.81494, -117.0, 17000.0, 0.0, 200.0, 0.0, 0.0
Intruder, 34.557537, -117.002841, 17000.0, 180.0, 600.0, 0.0, 0.0
Ownship, 33.815867, -117.0, 17000.0, 0.0, 200.0, 0.0, 1.0
Intruder, 34.554754, -117.002841, 17000.0, 180.0, 600.0, 0.0, 1.0
Ownship, 33.816795, -117.0, 17000.0, 0.0, 200.0, 0.0, 2.0
Intruder, 34.551972, -117.002841, 17000.0, 180.0, 600.0, 0.0, 2.0
"""

# the layout of DAA-Displays' scenario files: fixed decimals, "name ," and a trailing space
DISPLAYS = "".join(row + " \n" for row in [
    "NAME     lat          lon           alt          trk         gs           vs      time",
    "[none]   [deg]        [deg]         [ft]         [deg]       [knot]       [fpm]      [s]",
    "ownship, 36.99915309, -76.89696661, 6479.579434, 268.881717, 161.438548, -41.458044, 0.000",
    "a63ed4 , 37.08184920, -77.00055849, 6530.567547, 180.445232, 164.785925, -23.895297, 0.000",
    "ownship, 36.99913851, -76.89790198, 6478.888466, 268.881717, 161.438548, -41.458044, 1.000",
    "a63ed4 , 37.08108656, -77.00056591, 6530.169292, 180.445232, 164.785925, -23.895297, 1.000",
    "ownship, 36.99912393, -76.89883735, 6478.197499, 268.881717, 161.438548, -41.458044, 12.000",
    "a63ed4 , 37.08032392, -77.00057333, 6529.771038, 180.445232, 164.785925, -23.895297, 12.000",
])


def _same(a, b, atol=0.0):
    assert a.names == b.names and a.ownship == b.ownship
    for x, y in zip(a.tracks, b.tracks, strict=True):
        np.testing.assert_allclose(x.time, y.time, rtol=0, atol=atol)
        np.testing.assert_allclose(x.position, y.position, rtol=0, atol=atol)
        np.testing.assert_allclose(x.velocity, y.velocity, rtol=0, atol=atol)


def test_a_daidalus_geodetic_file():
    record = parse_traffic_text(H1)
    assert record.ownship == "Ownship" and record.names == ("Ownship", "Intruder")
    assert record.origin == GeodeticOrigin(33.81494, -117.0, 17000.0 * FEET)
    ownship, intruder = record.tracks
    np.testing.assert_array_equal(ownship.time, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(ownship.position[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(ownship.velocity[0], [0.0, 200 * KNOT, 0.0], atol=1e-9)
    expected = enu_from_geodetic([34.557537, 34.554754, 34.551972], -117.002841,
                                 17000.0 * FEET, 33.81494, -117.0, 17000.0 * FEET)
    np.testing.assert_allclose(intruder.position, expected, atol=1e-9)
    assert intruder.position[0, 1] == pytest.approx(82_438.0, abs=1.0)
    # the intruder's velocity is south at 600 kt where it is, rotated into the origin's frame
    np.testing.assert_allclose(np.linalg.norm(intruder.velocity, axis=1), 600 * KNOT)
    assert intruder.velocity[0, 1] < -0.999 * 600 * KNOT


def test_aircraft_may_interleave_in_any_order_with_bare_units():
    # the layout of DAIDALUS' scenarios/MultiAircraft.daa: "unitless", [kn], times in ms
    text = """NAME, lat, lon, alt, trk, gs, vs, time
unitless, [deg], [deg], [ft], [deg], [kn], [fpm], [ms]
AC0, 28.496391, -80.529481, 3993.524610, 296.116791, 169.827524, 44.488483, 46000.0
AC1, 28.547346, -80.716940, 4000.018784, 107.350647, 200.000093, 0.004717, 46000.0
AC1, 28.547052, -80.715877, 4000.018859, 107.350647, 200.000092, 0.004356, 47000.0
AC0, 28.496733, -80.530344, 3994.231476, 292.619934, 169.822964, 40.558194, 47000.0
"""
    record = parse_traffic_text(text)
    assert record.ownship == "AC0"
    np.testing.assert_array_equal(record.track("AC1").time, [46.0, 47.0])
    speed = np.hypot(200.000093 * KNOT, 0.004717 * FEET_PER_MINUTE)
    assert np.linalg.norm(record.track("AC1").velocity[0]) == pytest.approx(speed, rel=1e-12)


def test_comments_parameters_and_repeated_names():
    text = """# a comment line
filetype = history
horizontalAccuracy = 1 [m]
NAME sx sy sz vx vy vz time   # header
[none] [m] [m] [m] [m/s] [m/s] [m/s] [s]

own, 0, 0, 100, 10, 0, 0, 0
", 10, 0, 100, 10, 0, 0, 1   # same aircraft
other, 500, 0, 100, -10, 0, 0, 0
"""
    record = parse_traffic_text(text)
    assert record.origin is None
    np.testing.assert_array_equal(record.track("own").position[:, 0], [0.0, 10.0])
    assert record.names == ("own", "other")


# ----------------------------------------------------------------------------- units

def _unit_cases():
    return [(name, dim, factor) for name, (dim, factor) in UNITS.items()
            if dim in (ANGLE, LENGTH, SPEED, TIME)]


def test_the_units_table_has_every_unit_of_the_brief_and_daidalus_spellings():
    for name in ("deg", "rad", "ft", "m", "nmi", "NM", "knot", "kn", "kts", "m/s", "fpm",
                 "ft/min", "ft/s", "s", "ms"):
        assert name in UNITS
    assert UNITS["nmi"] == (LENGTH, NAUTICAL_MILE) and UNITS["kts"] == (SPEED, KNOT)
    assert UNITS["fpm"] == (SPEED, FEET_PER_MINUTE) and UNITS["ft"] == (LENGTH, FEET)
    assert UNITS["ft/s"] == (SPEED, FEET) and UNITS["deg"][1] == pytest.approx(np.pi / 180)


@pytest.mark.parametrize("unit, dimension, factor", _unit_cases())
def test_every_unit_is_parsed(unit, dimension, factor):
    units = {"len": "m", "speed": "m/s", "angle": "rad", "time": "s"}
    units[{LENGTH: "len", SPEED: "speed", ANGLE: "angle", TIME: "time"}[dimension]] = unit
    text = (f"NAME sx sy sz trk gs vs time\n"
            f"[none] [{units['len']}] [{units['len']}] [{units['len']}] [{units['angle']}] "
            f"[{units['speed']}] [{units['speed']}] [{units['time']}]\n"
            "A, 2.0, -3.0, 0.5, 0.25, 4.0, -1.5, 7.0\n")
    track = parse_traffic_text(text).tracks[0]
    scale = {k: UNITS[v][1] for k, v in units.items()}
    np.testing.assert_allclose(track.position[0], np.array([2.0, -3.0, 0.5]) * scale["len"],
                               rtol=1e-15)
    trk, gs = 0.25 * scale["angle"], 4.0 * scale["speed"]
    np.testing.assert_allclose(track.velocity[0], [gs * np.sin(trk), gs * np.cos(trk),
                                                   -1.5 * scale["speed"]], rtol=1e-14)
    assert track.time[0] == pytest.approx(7.0 * scale["time"], rel=1e-15)


def test_vx_vy_vz_are_east_north_up_at_the_aircraft_also_in_geodetic_files():
    _sin30, _cos30 = float(np.sin(np.radians(30.0))), float(np.cos(np.radians(30.0)))
    polar = """NAME lat lon alt trk gs vs time
[none] [deg] [deg] [ft] [deg] [knot] [fpm] [s]
own, 45.0, 7.0, 3000, 0, 0, 0, 0
B, 45.3, 7.4, 4000, 30.0, 120.0, -500.0, 0
"""
    cartesian = f"""NAME lat lon alt vx vy vz time
[none] [deg] [deg] [ft] [knot] [knot] [fpm] [s]
own, 45.0, 7.0, 3000, 0, 0, 0, 0
B, 45.3, 7.4, 4000, {_sin30 * 120!r}, {_cos30 * 120!r}, -500, 0
"""
    _same(parse_traffic_text(polar), parse_traffic_text(cartesian), atol=1e-12)


# ----------------------------------------------------------------------------- separators

@pytest.mark.parametrize("separator", [", ", ",", " ", "\t", " ; ", " ,  ", ", \t"])
def test_commas_and_or_spaces_separate_fields(separator):
    text = H1.replace(", ", separator)
    _same(parse_traffic_text(text), parse_traffic_text(H1))


def test_the_daa_displays_layout_reads():
    record = parse_traffic_text(DISPLAYS)
    assert record.names == ("ownship", "a63ed4")
    np.testing.assert_array_equal(record.track("a63ed4").time, [0.0, 1.0, 12.0])


def test_a_missing_separator_before_the_time_column():
    # the writer dropped the comma before the time: "-41.4580440.000"; every row has it
    glued = DISPLAYS.replace(", 0.000 ", "0.000 ").replace(", 1.000 ", "1.000 ") \
                    .replace(", 12.000 ", "12.000 ")
    assert "-41.4580440.000" in glued and "-23.89529712.000" in glued
    _same(parse_traffic_text(glued), parse_traffic_text(DISPLAYS))
    # only some rows glued: the well-formed rows give the number of decimals
    partly = DISPLAYS.replace("-41.458044, 1.000", "-41.4580441.000")
    _same(parse_traffic_text(partly), parse_traffic_text(DISPLAYS))
    # a space instead of the comma is just another separator
    spaced = DISPLAYS.replace(", 1.000", " 1.000")
    _same(parse_traffic_text(spaced), parse_traffic_text(DISPLAYS))
    # brackets of the units line that touch
    touching = DISPLAYS.replace("[fpm]      [s]", "[fpm][s]")
    _same(parse_traffic_text(touching), parse_traffic_text(DISPLAYS))


def test_a_glued_field_that_cannot_be_split_is_an_error():
    # integers glued: "-257" + "0" -> "-2570" carries no decimal point to cut at
    text = """NAME, lat, lon, alt, vx, vy, vz, time
unitless, [deg], [deg], [ft], [knot], [knot], [fpm], [s]
Ownship, 45.00810945, 45.02698644, 4656, -163.0, -73.2, -2570
"""
    with pytest.raises(ConfigError) as error:
        parse_traffic_text(text, source="c.daa")
    assert error.value.field == "c.daa line 3"
    assert "7 fields for 8 columns" in error.value.reason


# ----------------------------------------------------------------------------- round trips

def _random_tracks(seed, n_aircraft=3, extent=30e3):
    rng = np.random.default_rng(seed)
    tracks = []
    for a in range(n_aircraft):
        time = np.cumsum(rng.uniform(0.2, 1.5, size=40)) + (rng.uniform(0, 3) if a else 0.0)
        position = rng.uniform([-extent, -extent, 50.0], [extent, extent, 6000.0], size=(40, 3))
        velocity = rng.uniform([-150, -150, -15], [150, 150, 15], size=(40, 3))
        tracks.append(Track(f"AC{a}" if a else "own", time, position, velocity))
    return tracks


@pytest.mark.parametrize("lat0", [-45.0, 0.0, 37.4, 65.0, 80.0])
@pytest.mark.parametrize("units, velocity", [("aviation", "vxyz"), ("si", "trkgsvs")])
def test_geodetic_round_trip_to_a_micrometre(tmp_path, lat0, units, velocity):
    origin = GeodeticOrigin(lat0, 12.3, 250.0)
    tracks = _random_tracks(int(lat0) + 100)
    path = write_daa(tmp_path / "out.daa", tracks, origin, units=units, velocity=velocity)
    record = read_traffic_file(path, origin=origin)
    assert record.origin == origin and record.ownship == "own"
    assert sorted(record.names) == sorted(t.name for t in tracks)
    for written in tracks:  # intruders come in order of first appearance in the file
        read = record.track(written.name)
        np.testing.assert_array_equal(read.time, written.time)
        np.testing.assert_allclose(read.position, written.position, rtol=0, atol=1e-6)
        np.testing.assert_allclose(read.velocity, written.velocity, rtol=0, atol=1e-9)
    # by default the frame is about the ownship's first fix; the geometry is unchanged
    default = read_traffic_file(path)
    np.testing.assert_allclose(default.tracks[0].position[0], 0.0, atol=1e-6)
    assert default.origin.alt_m != origin.alt_m


@pytest.mark.parametrize("units", ["aviation", "si"])
def test_euclidean_round_trip_to_a_micrometre(tmp_path, units):
    tracks = _random_tracks(7)
    path = write_xyz(tmp_path / "out.xyz", tracks, units=units)
    record = read_traffic_file(path)
    assert record.origin is None
    for written in tracks:
        read = record.track(written.name)
        np.testing.assert_allclose(read.position, written.position, rtol=0, atol=1e-6)
        np.testing.assert_allclose(read.velocity, written.velocity, rtol=0, atol=1e-12)
    with pytest.raises(ConfigError, match="Euclidean"):
        read_traffic_file(path, origin=EXAMPLE_ORIGIN)


def test_the_writer_refuses_names_that_would_not_read_back():
    track = _random_tracks(1, n_aircraft=1)[0]
    for name in ("two words", "a,b", "x#1", ""):
        with pytest.raises(ConfigError, match="separator"):
            format_traffic_text([Track(name, track.time, track.position, track.velocity)])
    with pytest.raises(ConfigError, match="unique"):
        format_traffic_text([track, track])
    with pytest.raises(ConfigError, match="origin"):
        write_daa("unused.daa", [track], None)
    late = Track("late", track.time + 1.0, track.position, track.velocity)
    with pytest.raises(ConfigError, match="earliest first sample"):
        format_traffic_text([late, Track("early", track.time, track.position, track.velocity)])


# ----------------------------------------------------------------------------- defects

HEADER = "NAME lat lon alt trk gs vs time\n[none] [deg] [deg] [ft] [deg] [knot] [fpm] [s]\n"
ROW = "own, 45.0, 7.0, 3000.0, 90.0, 120.0, 0.0, {t}\n"


@pytest.mark.parametrize("text, where, reason", [
    (HEADER + ROW.format(t=0) + "own, 45.0, 7.0, 3000.0, 90.0, 120.0, 0.0, 1.0, 5\n",
     "line 4", "9 fields for 8 columns"),
    (HEADER + "own, 45.0, 7.0, 3000.0, 90.0, 120.0, 0.0\n", "line 3", "7 fields for 8 columns"),
    (HEADER + "own, 45.0, 7.0, 3k, 90.0, 120.0, 0.0, 0.0\n", "line 3 column 4 (alt)",
     "not a number"),
    (HEADER + "own, nan, 7.0, 3000, 90.0, 120.0, 0.0, 0.0\n", "line 3 column 2 (lat)", "finite"),
    (HEADER + "own, 45.0, 7.0, 3000, 90.0, inf, 0.0, 0.0\n", "line 3 column 6 (gs)", "finite"),
    (HEADER + ROW.format(t=0) + "B, 45.1, 7.0, 3000.0, 90.0, 120.0, 0.0, 0\n"
     + ROW.format(t=2) + ROW.format(t=1), "line 6 column 8 (time)", "does not increase"),
    (HEADER + ROW.format(t=0) + ROW.format(t=0), "line 4 column 8 (time)", "does not increase"),
    ("NAME lat lon alt trk gs vs time\n" + ROW.format(t=0), "line 2", "missing units line"),
    (HEADER.replace("[ft]", "[furlong]") + ROW.format(t=0), "line 2 column 4 (alt)",
     "unknown unit 'furlong'"),
    (HEADER.replace("[knot]", "[ft]") + ROW.format(t=0), "line 2 column 6 (gs)",
     "not a unit of speed"),
    (HEADER.replace("[deg] [knot]", "[knot]") + ROW.format(t=0), "line 2",
     "7 units for 8 columns"),
    (HEADER.replace("trk", "track_angle") + ROW.format(t=0), "line 1 column 5",
     "unknown column 'track_angle'"),
    (HEADER.replace("trk", "gs") + ROW.format(t=0), "line 1 column 6", "appears twice"),
    (HEADER.replace(" alt", " heading") + ROW.format(t=0), "line 1", "missing column(s) alt"),
    (HEADER.replace("lon", "sy") + ROW.format(t=0), "line 1", "mixes geodetic"),
    (HEADER.replace(" vs", " vz") + ROW.format(t=0), "line 1", "mixes trk gs vs and vx vy vz"),
    (HEADER.replace("NAME", "callsign") + ROW.format(t=0), "line 1 column 1", "unknown column"),
    (HEADER.replace(" time", " clock") + ROW.format(t=0), "line 1 column 8", "clock"),
    (HEADER + "own, 95.0, 7.0, 3000.0, 90.0, 120.0, 0.0, 0.0\n", "line 3 column 2 (lat)",
     "latitude"),
    (HEADER + "own, 45.0, 7.0, 3000.0, 90.0, -120.0, 0.0, 0.0\n", "line 3 column 6 (gs)",
     "negative ground speed"),
    (HEADER + '", 45.0, 7.0, 3000.0, 90.0, 120.0, 0.0, 0.0\n', "line 3 column 1 (name)",
     "previous name"),
    ("", "", "no header line"),
    ("NAME lat lon alt trk gs vs time\n", "", "no units line"),
    (HEADER, "", "no data rows"),
])
def test_a_malformed_file_is_one_line_naming_the_line_and_column(text, where, reason):
    with pytest.raises(ConfigError) as error:
        parse_traffic_text(text, source="enc.daa")
    assert error.value.field == f"enc.daa {where}".strip()
    assert reason in error.value.reason
    assert "\n" not in str(error.value)


def test_ignored_daidalus_columns_are_accepted():
    # the layout of DAIDALUS' MULTI.daa: alerter and sensor-uncertainty columns
    text = ("NAME lat lon alt trk gs vs time alerter s_EW_std s_NS_std s_EN_std sz_std v_EW_std "
            "v_NS_std v_EN_std vz_std\n[none] [deg] [deg] [ft] [deg] [knot] [fpm] [s] [none] "
            "[nmi] [nmi] [nmi] [ft] [knot] [knot] [knot] [fpm]\n"
            "AC0, 28.496391, -80.529481, 3993.524610, 296.116791, 169.827524, 44.488483, "
            "46.000000, 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0\n")
    assert parse_traffic_text(text).names == ("AC0",)


def test_traffic_files_are_read_only_when_regular_and_small(tmp_path):
    fifo = tmp_path / "pipe.daa"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):
        read_traffic_file(fifo)
    path = tmp_path / "h1.daa"
    path.write_text(H1)
    with pytest.raises(ConfigError, match="100-byte limit"):
        read_traffic_file(path, max_bytes=100)
    path.write_bytes(b"NAME lat\n\xff\xfe\n")
    with pytest.raises(ConfigError) as error:
        read_traffic_file(path)
    assert error.value.field.endswith("line 2") and "UTF-8" in error.value.reason


# ----------------------------------------------------------------------------- the example

def test_the_packaged_example_is_the_documented_crossing():
    packaged = read_traffic_file(EXAMPLE_PATH, origin=EXAMPLE_ORIGIN)
    regenerated = parse_traffic_text(example_crossing_text(), origin=EXAMPLE_ORIGIN)
    # the file is what the generator writes, to the last bits of the geodetic trigonometry:
    # those differ between CPUs (numpy's SIMD sin/cos), 1 ulp of a longitude being 1.6e-9 m
    _same(packaged, regenerated, atol=1e-7)
    for track, read in zip(crossing_tracks(), packaged.tracks, strict=True):
        np.testing.assert_allclose(read.position, track.position, rtol=0, atol=1e-6)
        np.testing.assert_allclose(read.velocity, track.velocity, rtol=0, atol=1e-9)
    ownship, intruder = packaged.tracks
    distance = np.linalg.norm(ownship.position - intruder.position, axis=1)
    k = int(np.argmin(distance))
    assert ownship.time[k] == CLOSEST_APPROACH_S
    assert distance[k] == pytest.approx(MISS_DISTANCE_M, abs=1e-6)
    assert np.linalg.norm(ownship.velocity[0]) == pytest.approx(60.0)
    assert np.linalg.norm(intruder.velocity[0]) == pytest.approx(50.0)
