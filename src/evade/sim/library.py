"""The built-in scenarios: the paper's encounters (Fig. 3-6), by name.

Every encounter exists with the 50 m laser profile (plain name) and with the
100 m vision profile (suffix ``-vision``). The bogey starts well outside the
sensor's range; the run lasts until 20 s after the unavoided closest approach.
"""

from __future__ import annotations

from ..errors import ConfigError, close_key_hint
from .scenario import Scenario, scenario_from_dict

_CRUISE = 3.0  # m/s, paper
_ALTITUDE = 10.0  # m AGL, paper


def _encounter(name, description, speed, angle=0.0, horizon=100, profile="laser"):
    import math

    sensor_range = 50.0 if profile == "laser" else 100.0
    start_range = sensor_range + 40.0
    # closing speed of the unavoided geometry, for the duration
    a = math.radians(angle)
    closing = math.hypot(_CRUISE + speed * math.cos(a), speed * math.sin(a))
    duration = min(start_range / max(closing, 0.5) + 20.0, 120.0)
    return {
        "name": name, "description": description, "duration_s": round(duration, 2),
        "host": {"cruise_speed": _CRUISE, "altitude": _ALTITUDE, "course_deg": 90.0,
                 "route_length": 600.0},
        "bogeys": [{"speed": speed, "incident_angle_deg": angle, "offset_m": 0.0,
                    "start_range_m": start_range}],
        "sensor": {"profile": profile},
        "planner": {"horizon": horizon, "dt": 0.04},
    }


def _catalogue() -> dict[str, dict]:
    entries = {}
    for profile, suffix in (("laser", ""), ("vision", "-vision")):
        label = "50 m laser" if profile == "laser" else "100 m vision"
        entries["head-on" + suffix] = _encounter(
            "head-on" + suffix, f"Fig. 3: head-on, bogey 10 m/s, N = 100, {label}", 10.0,
            profile=profile)
        entries["short-horizon" + suffix] = _encounter(
            "short-horizon" + suffix, f"Fig. 4: head-on, bogey 10 m/s, N = 20, {label}", 10.0,
            horizon=20, profile=profile)
        for speed in (2, 5, 15, 30):
            entries[f"approach-{speed}{suffix}"] = _encounter(
                f"approach-{speed}{suffix}", f"Fig. 5: head-on, bogey {speed} m/s, {label}",
                float(speed), profile=profile)
        for angle in (45, 90, 135, 180):
            entries[f"angle-{angle}{suffix}"] = _encounter(
                f"angle-{angle}{suffix}",
                f"Fig. 6: incident angle {angle} deg, bogey 10 m/s, {label}", 10.0,
                angle=float(angle), profile=profile)
    return entries


def _three_bogeys(profile="laser"):
    """Three bogeys from different directions and altitudes, closest approaches 8-10 s."""
    suffix = "" if profile == "laser" else "-vision"
    return {
        "name": "three-bogeys" + suffix,
        "description": "3 bogeys: head-on 10 m/s, 60 deg left 8 m/s (+3 m), "
                       f"-120 deg 6 m/s (-2 m), within 2 s; {profile}",
        "duration_s": 30.0,
        "host": {"cruise_speed": _CRUISE, "altitude": _ALTITUDE, "course_deg": 90.0,
                 "route_length": 600.0},
        "bogeys": [
            {"speed": 10.0, "incident_angle_deg": 0.0, "start_range_m": 104.0},
            {"speed": 8.0, "incident_angle_deg": 60.0, "vertical_offset_m": 3.0,
             "start_range_m": 88.7},
            {"speed": 6.0, "incident_angle_deg": -120.0, "vertical_offset_m": -2.0,
             "start_range_m": 52.0},
        ],
        "sensor": {"profile": profile},
    }


def _two_uav(mode):
    """The flight test of Fig. 7-8: two UAVs head-on, both evading, horizontal plane only."""
    suffix = "" if mode == "decentralized" else "-centralized"
    link = "" if mode == "decentralized" else ", plans sent with 0.2 s latency and 10 % loss"
    return {
        "name": "two-uav" + suffix,
        "description": f"Fig. 7-8: two UAVs head-on, both running the algorithm, {mode}, "
                       f"horizontal evasion only{link}",
        "duration_s": 40.0,
        "host": {"cruise_speed": _CRUISE, "altitude": _ALTITUDE, "course_deg": 90.0,
                 "route_length": 200.0},
        "hosts": [{"cruise_speed": _CRUISE, "altitude": _ALTITUDE, "course_deg": 270.0,
                   "start_xy": (100.0, 0.0), "route_length": 200.0}],
        "coordination": ({"mode": "decentralized"} if mode == "decentralized" else
                         {"mode": "centralized", "latency_s": 0.2, "loss_probability": 0.1}),
        "planner": {"horizontal_only": True},
    }


def _converging(count, mode):
    """``count`` UAVs on a circle, all heading for its centre (a "super-N" conflict)."""
    import math

    suffix = "" if mode == "decentralized" else "-centralized"
    radius = 60.0
    specs = []
    for i in range(count):
        bearing = 2.0 * math.pi * i / count  # position angle, counter-clockwise from east
        x, y = radius * math.cos(bearing), radius * math.sin(bearing)
        course = (90.0 - math.degrees(bearing + math.pi)) % 360.0  # aviation course to centre
        specs.append({"cruise_speed": _CRUISE, "altitude": _ALTITUDE, "course_deg": course,
                      "start_xy": (round(x, 6), round(y, 6)), "route_length": 2 * radius})
    return {
        "name": f"converging-{count}{suffix}",
        "description": f"{count} UAVs converging on one point from a 60 m circle, {mode}",
        "duration_s": 50.0,
        "host": specs[0],
        "hosts": specs[1:],
        "coordination": {"mode": mode},
    }


def _terrain(profile="laser"):
    """A route over a hill and past a tower, with a head-on bogey flying above the hill."""
    suffix = "" if profile == "laser" else "-vision"
    return {
        "name": "terrain-buildings" + suffix,
        "description": "route over a 14 m hill and past a 6 m-radius tower and a block, "
                       f"head-on bogey 10 m/s 6 m higher; {profile}",
        "duration_s": 55.0,
        "host": {"cruise_speed": _CRUISE, "altitude": _ALTITUDE, "course_deg": 90.0,
                 "route_length": 200.0},
        "terrain": {"hills": [(45.0, 0.0, 14.0, 12.0), (110.0, -30.0, 8.0, 15.0)]},
        "buildings": [
            {"kind": "cylinder", "center": (95.0, 2.0), "radius": 6.0, "height": 40.0},
            {"kind": "box", "center": (130.0, -9.0), "half_size": (5.0, 4.0), "height": 25.0},
        ],
        "bogeys": [{"speed": 10.0, "vertical_offset_m": 6.0, "start_range_m": 150.0}],
        "sensor": {"profile": profile},
    }


BUILTIN = _catalogue()
BUILTIN["terrain-buildings"] = _terrain()
BUILTIN["terrain-buildings-vision"] = _terrain("vision")
for _mode in ("decentralized", "centralized"):
    _entry = _two_uav(_mode)
    BUILTIN[_entry["name"]] = _entry
    _entry = _converging(4, _mode)
    BUILTIN[_entry["name"]] = _entry
BUILTIN["three-bogeys"] = _three_bogeys()
BUILTIN["three-bogeys-vision"] = _three_bogeys("vision")


def builtin_names() -> list[str]:
    """Names of the built-in scenarios."""
    return list(BUILTIN)


def builtin_scenario(name: str) -> Scenario:
    """The built-in scenario ``name`` (ConfigError if unknown)."""
    if name not in BUILTIN:
        hint = close_key_hint(name, BUILTIN, list_known=False)
        raise ConfigError("scenario", f"unknown scenario {name!r}{hint}; see `evade scenarios`")
    return scenario_from_dict(BUILTIN[name])
