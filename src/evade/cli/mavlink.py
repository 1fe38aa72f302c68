"""``evade mavlink`` and ``evade sitl``: the on-board companion and its simulated autopilot.

Two terminals fly the head-on avoidance end to end over MAVLink in real time::

    evade sitl --scenario head-on                          # udpout:127.0.0.1:14550
    evade mavlink --connect udpin:127.0.0.1:14550 --json   # the companion

Both follow the conventions of :mod:`evade.cli.common`: bad input is one line on
stderr and exit code 2; ``--json`` prints one JSON object on stdout at exit (the
rest goes to stderr). Ctrl-C (or SIGTERM) ends either with its logs written and its
summary printed, then ``error: interrupted`` and exit code 130. ``evade mavlink
--duration S`` bounds the whole run's wall time, the compilation and the wait for the
autopilot included; when no autopilot HEARTBEAT was heard in that time the run ends
with its summary, one line ``error: no autopilot answered within --duration S: ...``
and exit code 3 (:data:`EXIT_NO_AUTOPILOT`: not bad input, not a flight either).
Without ``--duration`` the companion waits for its autopilot until Ctrl-C (there is no
separate timeout for the first HEARTBEAT: a companion may well boot before its
autopilot). pymavlink is needed (``pip install evade[mavlink]``).
"""

from __future__ import annotations

import logging
import math
import os
import signal
import sys
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from ..errors import ConfigError
from .app import app
from .common import (
    EXIT_INTERRUPTED,
    dumps,
    fmt,
    options_named,
    report,
    reported,
    resolve_scenario,
    safe_name,
)

EXIT_NO_AUTOPILOT = 3
"""``evade mavlink``: the duration ended without a HEARTBEAT from the autopilot."""

MIN_ORIGIN_ALT_M, MAX_ORIGIN_ALT_M = -1000.0, 20000.0
"""Altitudes of ``--origin`` [m MSL]: the range the companion accepts from the autopilot
(:data:`evade.mavlink.convert.MIN_ALTITUDE_M`, ``MAX_ALTITUDE_M``)."""

COMPANION_OPTIONS = {
    "scenario": "--scenario", "authority": "--authority", "miss_limit": "--miss-limit",
    "state_max_age_s": "--state-max-age", "traffic_max_age_s": "--traffic-max-age",
    "max_messages": "--max-messages", "max_aircraft": "--max-aircraft",
    "target_system": "--target-system", "target_component": "--target-component",
    "system_id": "--system-id", "component_id": "--component-id", "route_source": "--route",
    "autopilot_action": "--autopilot-action"}
"""The ``evade mavlink`` option of each :class:`evade.mavlink.CompanionSettings` field
that it sets (``deadline_s`` is checked in ms, as typed)."""

SITL_OPTIONS = {"scenario": "--scenario", "system_id": "--system-id",
                "traffic_range_m": "--traffic-range", "telemetry_hz": "--telemetry-hz"}
"""The ``evade sitl`` option of each :class:`evade.mavlink.SitlSettings` field that it sets."""

_AUTHORITY_HELP = ("companion: evade flies the evasion itself (GUIDED setpoints, then hands "
                   "back to the mission); autopilot: evade only reports COLLISION threats for "
                   "the autopilot's own avoidance and never commands.")


def _origin(text: str | None, field: str = "--origin"):
    if text is None:
        return None
    from ..traffic.tracks import GeodeticOrigin

    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise ConfigError(field, f"{text!r}: expected LAT,LON,ALT (deg, deg, m MSL)") from None
    if not (math.isfinite(lat) and -90 <= lat <= 90 and math.isfinite(lon)
            and -180 <= lon <= 180 and MIN_ORIGIN_ALT_M <= alt <= MAX_ORIGIN_ALT_M):
        raise ConfigError(field, f"{text!r}: latitude in [-90, 90], longitude in "
                                 f"[-180, 180], altitude in [{MIN_ORIGIN_ALT_M:g}, "
                                 f"{MAX_ORIGIN_ALT_M:g}] m MSL")
    return GeodeticOrigin(lat, lon, alt)


def _logging(verbose: bool) -> None:
    logger = logging.getLogger("evade.mavlink")
    if not any(getattr(h, "_evade_cli", False) for h in logger.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
        handler._evade_cli = True
        logger.addHandler(handler)
        logger.propagate = False
        handler.setLevel(logging.INFO if verbose else logging.WARNING)


def _sigterm_as_interrupt() -> None:
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread (tests)
        pass


def _end(code: int, message: str) -> None:
    """Exit with ``code`` after the one line ``error: message``. While a compilation is
    still running in its worker thread (the run ended first), ``os._exit``: tearing the
    interpreter down under LLVM can crash; everything is flushed first."""
    from ..mavlink.run import compiling

    report(message, code)
    if compiling():
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    raise typer.Exit(code)


def _timing_line(timing: dict) -> str:
    j, r = timing["jitter_ms"], timing["response_ms"]
    return (f"{timing['periods']} periods of {fmt(timing['period_ms'], 'ms', 0)}, "
            f"{timing['deadline_misses']} deadline misses ({fmt(timing['deadline_ms'], 'ms', 0)}"
            f"), {timing['skipped_periods']} skipped; jitter p50/p95/max "
            f"{fmt(j['p50'])}/{fmt(j['p95'])}/{fmt(j['max'])} ms; response p95 "
            f"{fmt(r['p95'])} ms")


@app.command("mavlink")
@reported
def mavlink(
    connect: Annotated[str, typer.Option(
        "--connect", help="MAVLink connection: udpin:HOST:PORT, udpout:HOST:PORT, "
        "tcp:HOST:PORT, tcpin:HOST:PORT or a serial device.")] = "udpin:127.0.0.1:14550",
    scenario: Annotated[str, typer.Option(
        "--scenario", help="Built-in scenario or .toml file: the vehicle, strategy, planner "
        "and supervisor settings (and the route, with --route scenario).")] = "head-on",
    authority: Annotated[str, typer.Option("--authority", help=_AUTHORITY_HELP)] = "companion",
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the summary as one JSON object on stdout at exit.")] = False,
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Folder for companion.tlog, steps.parquet, companion.log "
        "(default: out/mavlink/SCENARIO/).", file_okay=False, show_default=False)] = None,
    duration: Annotated[float | None, typer.Option(
        "--duration", help="Stop after this many seconds of wall time, compiling and "
        "waiting for the autopilot included; exit code 3 if no autopilot answered by then "
        "(default: until the simulated autopilot ends its run, or Ctrl-C).",
        show_default=False)] = None,
    deadline_ms: Annotated[float | None, typer.Option(
        "--deadline-ms", help="Deadline of each period's solve after its scheduled start "
        "[ms] (default: 3/4 of the period).", show_default=False)] = None,
    miss_limit: Annotated[int, typer.Option(
        "--miss-limit", help="Consecutive missed deadlines that end commanding.")] = 3,
    state_max_age: Annotated[float, typer.Option(
        "--state-max-age", help="Own state older than this [s] is stale.")] = 0.3,
    traffic_max_age: Annotated[float, typer.Option(
        "--traffic-max-age", help="Traffic older than this [s] is stale.")] = 3.0,
    max_messages: Annotated[int, typer.Option(
        "--max-messages", help="Frames read per period at most.")] = 64,
    max_aircraft: Annotated[int, typer.Option(
        "--max-aircraft", help="Aircraft tracked at most (the nearest are kept).")] = 8,
    target_system: Annotated[int, typer.Option(
        "--target-system", help="The autopilot's system id.")] = 1,
    target_component: Annotated[int, typer.Option(
        "--target-component", help="The autopilot's component id.")] = 1,
    system_id: Annotated[int | None, typer.Option(
        "--system-id", help="This companion's system id (default: the target's).",
        show_default=False)] = None,
    component_id: Annotated[int, typer.Option(
        "--component-id", help="This companion's component id (191: onboard computer).")
    ] = 191,
    origin: Annotated[str | None, typer.Option(
        "--origin", help="Geodetic origin of the local frame LAT,LON,ALT (deg, deg, m MSL; "
        "default: the autopilot's GPS_GLOBAL_ORIGIN).", show_default=False)] = None,
    route: Annotated[str, typer.Option(
        "--route", help="mission: download the autopilot's mission; scenario: the "
        "scenario's route, waypoint i = mission item i+1.")] = "mission",
    autopilot_action: Annotated[str, typer.Option(
        "--autopilot-action", help="With --authority autopilot: the COLLISION action of a "
        "HIGH threat (climb, hover, report).")] = "climb",
    baud: Annotated[int, typer.Option("--baud", help="Serial baud rate (50 .. 4,000,000).")
    ] = 115200,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Log events to stderr.")
    ] = False,
):
    """Fly evade's avoidance on an autopilot over MAVLink, in real time (the companion).

    It reads the autopilot's state (LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE) and
    ADS-B traffic (ADSB_VEHICLE), runs evade's planner every period, reports every threat
    with COLLISION and, with --authority companion, flies the evasion in GUIDED with
    SET_POSITION_TARGET_LOCAL_NED setpoints and hands back to the mission once the
    conflict is over.
    """
    started = time.monotonic()  # --duration counts from here
    from ..mavlink import CompanionSettings
    from ..mavlink.link import check_baud, check_url
    from ..mavlink.run import run_companion

    check_url(connect)
    check_baud(baud)
    with options_named(COMPANION_OPTIONS):
        spec = resolve_scenario(scenario)
        _check_deadline_ms(deadline_ms, float(spec.planner.dt))
        settings = CompanionSettings(
            authority=authority, target_system=target_system,
            target_component=target_component, system_id=system_id,
            component_id=component_id,
            deadline_s=None if deadline_ms is None else deadline_ms * 1e-3,
            miss_limit=miss_limit, state_max_age_s=state_max_age,
            traffic_max_age_s=traffic_max_age, max_messages=max_messages,
            max_aircraft=max_aircraft, origin=_origin(origin), route_source=route,
            autopilot_action=autopilot_action)
        _mavlink_settings_check(settings, spec, duration)
    folder = out if out is not None else Path("out") / "mavlink" / safe_name(spec.name)
    if folder.exists() and not folder.is_dir():
        raise ConfigError("--out", f"{folder} exists and is not a folder")
    _logging(verbose)
    _sigterm_as_interrupt()
    console = Console(stderr=True)
    console.print(f"[bold]evade mavlink[/]: {spec.name}, authority {authority}, {connect}; "
                  "compiling the planner ...")
    summary = run_companion(spec, connect, settings, out_dir=folder, duration=duration,
                            baud=baud, started=started, on_ready=lambda c: console.print(
                                "[dim]running; Ctrl-C to stop[/]"))
    console.print(
        f"takeovers {summary['takeovers']}, setpoints {summary['setpoints_sent']}, "
        f"hand-back {fmt(summary['handback_s'], 's', 1)} after the closest approach, "
        f"fallbacks {summary['fallbacks'] or 'none'}; min separation (SITL truth) "
        f"{fmt(summary['min_separation_m'], 'm')}, collision {fmt(summary['collision'])}")
    console.print(_timing_line(summary["timing"]))
    console.print(f"[dim]wrote[/] {', '.join(Path(p).name for p in summary['files'].values())} "
                  f"[dim]to[/] {folder}/")
    if as_json:
        sys.stdout.write(dumps(summary) + "\n")
        sys.stdout.flush()
    if summary["interrupted"]:
        _end(EXIT_INTERRUPTED, "interrupted")
    if summary["ended_by"] == "duration" and not summary["autopilot_heard"]:
        why = (f"no HEARTBEAT from system {target_system} component {target_component} "
               f"on {connect}" if summary["compiled"] else
               "the planner was still compiling (the first run compiles it, for minutes; "
               "later runs load it from the cache): give a longer --duration")
        _end(EXIT_NO_AUTOPILOT, f"no autopilot answered within --duration {duration:g} s: "
                                f"{why}")


def _check_deadline_ms(deadline_ms: float | None, period_s: float) -> None:
    """``--deadline-ms`` in the unit typed: a positive number of ms within the period."""
    if deadline_ms is None:
        return
    if not (math.isfinite(deadline_ms) and deadline_ms > 0):
        raise ConfigError("--deadline-ms", f"must be a positive number of milliseconds, "
                                           f"got {deadline_ms:g}")
    if deadline_ms > period_s * 1e3:
        raise ConfigError("--deadline-ms", f"must not exceed the control period "
                                           f"({period_s * 1e3:g} ms, the scenario's planner.dt),"
                                           f" got {deadline_ms:g}")


def _mavlink_settings_check(settings, spec, duration) -> None:
    settings.validated(float(spec.planner.dt))
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError("--duration", f"must be a positive number of seconds, got {duration}")


@app.command("sitl")
@reported
def sitl(
    scenario: Annotated[str, typer.Option(
        "--scenario", help="Built-in scenario or .toml file: the host's route (the mission), "
        "plant and bogeys (sent as ADS-B).")] = "head-on",
    connect: Annotated[str, typer.Option(
        "--connect", help="MAVLink connection: udpout:HOST:PORT (to the companion's udpin), "
        "udpin:, tcpin:, tcp: or a serial device.")] = "udpout:127.0.0.1:14550",
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the truth summary as one JSON object on stdout at exit.")
    ] = False,
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Folder for sitl.tlog, truth.parquet, sitl.log (default: "
        "out/sitl/SCENARIO/).", file_okay=False, show_default=False)] = None,
    origin: Annotated[str | None, typer.Option(
        "--origin", help="Geodetic origin LAT,LON,ALT (default: ArduPilot SITL's CMAC, "
        "-35.363262,149.165237,584).", show_default=False)] = None,
    wait: Annotated[bool, typer.Option(
        "--wait/--no-wait", help="Hold the world at t = 0 until the companion is ready "
        "(its HEARTBEAT says ACTIVE).")] = True,
    traffic_range: Annotated[float | None, typer.Option(
        "--traffic-range", help="Send ADS-B only for bogeys within this range [m] (default: "
        "all).", show_default=False)] = None,
    telemetry_hz: Annotated[float, typer.Option(
        "--telemetry-hz", help="Rate of LOCAL_POSITION_NED and ATTITUDE [Hz, 0.01 .. 400; "
        "at most once per control period].")] = 25.0,
    system_id: Annotated[int, typer.Option("--system-id", help="The autopilot's system id.")
    ] = 1,
    baud: Annotated[int, typer.Option("--baud", help="Serial baud rate (50 .. 4,000,000).")
    ] = 115200,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Log events to stderr.")
    ] = False,
):
    """A simulated autopilot: evade's R-50 plant behind a MAVLink endpoint.

    For tests and demos. It flies the scenario's route as a mission, obeys
    GUIDED setpoints, mode changes and MISSION_SET_CURRENT, and sends the
    scenario's bogeys as ADS-B.
    """
    from dataclasses import replace

    from ..mavlink import SitlSettings
    from ..mavlink.link import check_baud, check_url
    from ..mavlink.run import run_sitl

    check_url(connect)
    check_baud(baud)
    with options_named(SITL_OPTIONS):
        spec = resolve_scenario(scenario)
        settings = SitlSettings(system_id=system_id, wait_for_companion=wait,
                                traffic_range_m=traffic_range, telemetry_hz=telemetry_hz)
        given = _origin(origin)
        if given is not None:
            settings = replace(settings, origin=given)
        settings.validated()
    folder = out if out is not None else Path("out") / "sitl" / safe_name(spec.name)
    if folder.exists() and not folder.is_dir():
        raise ConfigError("--out", f"{folder} exists and is not a folder")
    _logging(verbose)
    _sigterm_as_interrupt()
    console = Console(stderr=True)
    console.print(f"[bold]evade sitl[/]: {spec.name} on {connect}"
                  + (", waiting for the companion" if wait else ""))
    summary = run_sitl(spec, connect, settings, out_dir=folder, baud=baud)
    console.print(f"flown {fmt(summary['flown_s'], 's', 1)}; min separation "
                  f"{fmt(summary['min_separation_m'], 'm')} at "
                  f"{fmt(summary['time_of_min_separation_s'], 's')}, collision "
                  f"{fmt(summary['collision'])}; mode {summary['mode']}")
    console.print(_timing_line(summary["timing"]))
    if as_json:
        sys.stdout.write(dumps(summary) + "\n")
        sys.stdout.flush()
    if summary["interrupted"]:
        _end(EXIT_INTERRUPTED, "interrupted")
