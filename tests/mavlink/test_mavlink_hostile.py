"""Hostile input over UDP loopback, to the companion running in real time.

A test autopilot (a plain UDP socket with its own pymavlink codec) sends a valid
vehicle: HEARTBEAT in AUTO, LOCAL_POSITION_NED and ATTITUDE at 25 Hz of a vehicle flying
the head-on route. On top of it each case sends garbage bytes, truncated frames, frames
with wrong system or component ids, out-of-range fields, or a flood of 10,000
ADSB_VEHICLE messages a second. The companion must never crash nor command; each input
is counted; and each period does bounded work. (No timing is asserted: the machine is
shared; the measured timing is printed.)
"""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

from evade.mavlink import CompanionSettings
from evade.mavlink.convert import adsb_fields_from_enu
from evade.mavlink.link import dialect
from evade.mavlink.run import run_companion
from evade.sim import builtin_scenario
from evade.traffic.tracks import GeodeticOrigin

ORIGIN = GeodeticOrigin(-35.363262, 149.165237, 584.0)
SECONDS = 3.0
MAX_MESSAGES = 64
MAX_AIRCRAFT = 8
mav = dialect()


def _free_port() -> int:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    return port


class TestAutopilot:
    """The valid vehicle, plus ``extra(t, fake)`` every 10 ms (module doc)."""

    __test__ = False

    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.destination = ("127.0.0.1", port)
        self.codecs = {}
        self.sent = 0

    def codec(self, system=1, component=1):
        key = (system, component)
        if key not in self.codecs:
            self.codecs[key] = mav.MAVLink(None, srcSystem=system, srcComponent=component)
        return self.codecs[key]

    def frame(self, message, system=1, component=1) -> bytes:
        return bytes(message.pack(self.codec(system, component)))

    def raw(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.destination)
            self.sent += 1
        except OSError:  # the companion's socket buffer is full, or not yet bound
            pass

    def send(self, message, system=1, component=1) -> None:
        self.raw(self.frame(message, system, component))

    def own_state(self, t: float) -> None:
        c = self.codec()
        self.send(c.local_position_ned_encode(int(t * 1e3), 0.0, 3.0 * t, -10.0, 0.0, 3.0, 0.0))
        self.send(c.attitude_encode(int(t * 1e3), 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0))

    def run(self, stop: threading.Event, extra=None) -> None:
        t0 = time.monotonic()
        tick = 0
        while not stop.is_set():
            t = time.monotonic() - t0
            if tick % 100 == 0:
                self.send(self.codec().heartbeat_encode(4, 3, 1 | 128, 3, 4, 3))  # AUTO
            if tick % 4 == 0:
                self.own_state(t)
            if extra is not None:
                extra(t, self)
            try:
                while self.sock.recv(4096):
                    pass
            except OSError:
                pass
            tick += 1
            time.sleep(max(t0 + tick * 0.01 - time.monotonic(), 0.0))
        self.sock.close()


def _fly(tmp_path, extra=None):
    """Run the companion for SECONDS against the test autopilot; (summary, steps)."""
    port = _free_port()
    autopilot = TestAutopilot(port)
    ready, stop, done = threading.Event(), threading.Event(), threading.Event()
    result = {}
    settings = CompanionSettings(origin=ORIGIN, route_source="scenario",
                                 max_messages=MAX_MESSAGES, max_aircraft=MAX_AIRCRAFT)
    scenario = builtin_scenario("head-on")

    flown = threading.Event()  # SECONDS of flight after the compilation

    def companion():
        try:
            # the duration bounds the whole run (a cold compile included); the flight
            # itself ends SECONDS after the companion is ready (``flown``)
            result["summary"] = run_companion(
                scenario, f"udpin:127.0.0.1:{port}", settings, out_dir=tmp_path,
                duration=300.0 + SECONDS, stop=flown, on_ready=lambda c: ready.set())
        except BaseException as error:  # the test fails on it below
            result["error"] = error
        finally:
            ready.set()
            done.set()

    thread = threading.Thread(target=companion)
    thread.start()
    assert ready.wait(300)
    timer = threading.Timer(SECONDS, flown.set)
    timer.start()
    sender = threading.Thread(target=autopilot.run, args=(stop, extra))
    sender.start()
    assert done.wait(120)
    timer.cancel()
    stop.set()
    sender.join(10)
    thread.join(10)
    assert "error" not in result, repr(result.get("error"))
    summary = result["summary"]
    steps = pq.read_table(tmp_path / "steps.parquet").to_pandas()
    timing = summary["timing"]
    print(f"\n{summary['counters'].get('rx_messages', 0)} messages in {timing['periods']} "
          f"periods; jitter p95 {timing['jitter_ms']['p95']:.2f} ms, max "
          f"{timing['jitter_ms']['max']:.2f} ms; deadline misses {timing['deadline_misses']}; "
          f"skipped {timing['skipped_periods']}; sent by the test autopilot {autopilot.sent}")
    return summary, steps


def _never_commanded(summary):
    counters = summary["counters"]
    assert summary["setpoints_sent"] == 0 and summary["takeovers"] == 0
    assert counters.get("tx_SET_POSITION_TARGET_LOCAL_NED", 0) == 0
    assert counters.get("tx_COMMAND_LONG:176", 0) == 0
    assert counters.get("tx_MISSION_SET_CURRENT", 0) == 0


def _bounded(steps):
    assert steps["rx_messages"].max() <= MAX_MESSAGES
    assert steps["tracked"].max() <= MAX_AIRCRAFT


def _tracked_the_vehicle(steps):
    """The companion flew on the valid vehicle's state all along (it was never replaced by
    hostile input)."""
    ready = steps[steps["phase"] >= 1]
    assert len(ready) > 0.5 * len(steps)
    assert np.all(np.abs(ready["y_m"]) < 1e-6) and np.all(np.abs(ready["z_m"] - 10.0) < 1e-6)
    assert np.all(np.abs(ready["vx_m_s"] - 3.0) < 1e-6)


def _threat(system=1, component=1, **changes):
    """ADS-B of an aircraft closing head-on (60 m ahead at t = 0, 10 m/s)."""

    def extra(t, autopilot):
        if int(t * 100) % 100:
            return
        position = np.array([60.0 - 10.0 * t, 0.0, 10.0])
        f = adsb_fields_from_enu(position, [-10.0, 0.0, 0.0], ORIGIN)
        fields = dict(ICAO_address=0xBAD001, lat=f["lat"], lon=f["lon"], altitude_type=1,
                      altitude=f["altitude"], heading=f["heading"],
                      hor_velocity=f["hor_velocity"], ver_velocity=f["ver_velocity"],
                      callsign=b"SPOOF", emitter_type=1, tslc=0, flags=1 | 2 | 4 | 8,
                      squawk=1200)
        fields.update(changes)
        autopilot.send(autopilot.codec(system, component).adsb_vehicle_encode(
            *fields.values()), system, component)

    return extra


def test_garbage_bytes(tmp_path):
    rng = np.random.default_rng(11)

    def extra(t, autopilot):
        for _ in range(2):
            autopilot.raw(rng.integers(0, 256, int(rng.integers(1, 400))).astype("u1").tobytes())
        autopilot.raw(b"\xfd\x09garbage\xfe\x00" + autopilot.frame(
            autopilot.codec().heartbeat_encode(4, 3, 1 | 128, 3, 4, 3)))

    summary, steps = _fly(tmp_path, extra)
    counters = summary["counters"]
    assert counters["rx_bad_data"] > 100
    _never_commanded(summary)
    _bounded(steps)
    _tracked_the_vehicle(steps)


def test_truncated_frames(tmp_path):
    threat = _threat()

    def extra(t, autopilot):
        c = autopilot.codec()
        spoof = autopilot.frame(c.local_position_ned_encode(0, 500.0, 500.0, -50.0, 9, 9, 9))
        autopilot.raw(spoof[: len(spoof) // 2])
        adsb = []
        threat(t, type("Capture", (), {"codec": autopilot.codec, "send": lambda self, m, s=1,
                                        k=1: adsb.append(autopilot.frame(m, s, k))})())
        for frame in adsb:
            autopilot.raw(frame[:-3])  # a threat, cut short: never tracked

    summary, steps = _fly(tmp_path, extra)
    assert summary["counters"]["rx_truncated"] > 100
    assert summary["tracked_aircraft"] == 0 and steps["tracked"].max() == 0
    _never_commanded(summary)
    _tracked_the_vehicle(steps)


def test_wrong_system_and_component_ids(tmp_path):
    threats = [_threat(system=7), _threat(system=1, component=99)]

    def extra(t, autopilot):
        for threat in threats:
            threat(t, autopilot)
        spoof = autopilot.codec(2, 1).local_position_ned_encode(0, 40.0, 3.0 * t, -10.0, 0,
                                                                  -3.0, 0)
        autopilot.send(spoof, 2, 1)  # another vehicle's state, or a spoofer's

    summary, steps = _fly(tmp_path, extra)
    counters = summary["counters"]
    assert counters["rx_foreign:ADSB_VEHICLE"] > 0 and counters["rx_foreign:LOCAL_POSITION_NED"] > 0
    assert steps["tracked"].max() == 0
    _never_commanded(summary)
    _tracked_the_vehicle(steps)


def test_the_same_threat_from_the_autopilot_is_avoided(tmp_path):
    """The control case of the test above: from the autopilot's own ids the threat is
    tracked and the companion takes control (it streams setpoints and asks for GUIDED)."""
    summary, steps = _fly(tmp_path, _threat())
    assert summary["takeovers"] == 1 and summary["setpoints_sent"] > 0
    assert summary["counters"]["tx_COMMAND_LONG:176"] >= 1
    assert steps["tracked"].max() == 1


def test_out_of_range_fields(tmp_path):
    threat_nan_flags = _threat(flags=0)
    threat_lat = _threat(lat=1_000_000_000)
    threat_fast = _threat(hor_velocity=65535)

    def extra(t, autopilot):
        c = autopilot.codec()
        nan = float("nan")
        autopilot.send(c.local_position_ned_encode(0, nan, 0.0, -10.0, 0.0, 3.0, 0.0))
        autopilot.send(c.local_position_ned_encode(0, 0.0, 1e9, -10.0, 0.0, 3.0, 0.0))
        autopilot.send(c.attitude_encode(0, nan, 0.0, 0.0, 0.0, 0.0, 0.0))
        autopilot.send(c.global_position_int_encode(0, 1_000_000_000, 0, 0, 0, 0, 0, 0, 0))
        autopilot.send(c.home_position_encode(0, 0, 0, nan, 0.0, nan, [1, 0, 0, 0], 0, 0, 0))
        for threat in (threat_nan_flags, threat_lat, threat_fast):
            threat(t, autopilot)

    summary, steps = _fly(tmp_path, extra)
    counters = summary["counters"]
    for kind in ("LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT", "ADSB_VEHICLE",
                 "HOME_POSITION"):
        assert counters[f"rx_rejected:{kind}"] > 0, kind
    assert steps["tracked"].max() == 0
    _never_commanded(summary)
    _tracked_the_vehicle(steps)


def test_a_flood_of_adsb_messages(tmp_path):
    """10,000 ADSB_VEHICLE a second (100 every 10 ms), 5,000 distinct aircraft 1 to 2.5 km
    away, from the autopilot's own ids: at most MAX_MESSAGES frames read per period, at
    most MAX_AIRCRAFT tracked (the nearest), nothing commanded."""
    rng = np.random.default_rng(4)
    autopilot_codec = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    for i in range(5000):
        r, bearing = rng.uniform(1000, 2500), rng.uniform(0, 2 * np.pi)
        f = adsb_fields_from_enu([r * np.cos(bearing), r * np.sin(bearing), 300.0],
                                 [20.0, 0.0, 0.0], ORIGIN)
        frames.append(bytes(autopilot_codec.adsb_vehicle_encode(
            0x100000 + i, f["lat"], f["lon"], 1, f["altitude"], f["heading"],
            f["hor_velocity"], f["ver_velocity"], b"FLOOD", 1, 0, 1 | 2 | 4 | 8, 0
        ).pack(autopilot_codec)))
    state = {"i": 0}

    def extra(t, autopilot):
        i = state["i"]
        for j in range(100):
            autopilot.raw(frames[(i + j) % len(frames)])
        state["i"] = i + 100

    summary, steps = _fly(tmp_path, extra)
    counters = summary["counters"]
    assert counters["rx_budget_reached"] > 10
    # what the bounded reads left behind overflowed the socket, counted by the kernel
    if counters.get("rx_kernel_drops") is not None:
        assert counters["rx_kernel_drops"] > 1000
    considered = counters["adsb_accepted"] + counters["adsb_ignored_capacity"]
    assert considered > 1000 and counters["adsb_ignored_capacity"] > 0
    print(f"flood: {considered} reports considered, {counters['adsb_new_aircraft']} aircraft "
          f"taken, {counters['adsb_evicted']} evicted, {counters['adsb_ignored_capacity']} "
          f"ignored (farther than the tracked ones), {counters.get('rx_kernel_drops')} "
          f"dropped by the kernel; own state fresh in "
          f"{(steps['state_age_s'] <= 0.3).mean():.0%} of the periods")
    _bounded(steps)
    _never_commanded(summary)
    assert summary["timing"]["periods"] > 0


@pytest.fixture(autouse=True)
def _quiet_logs(caplog):
    caplog.set_level("ERROR", logger="evade.mavlink")
