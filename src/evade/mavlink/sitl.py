"""``evade sitl``: a simulated autopilot peer that serves evade's R-50 plant over MAVLink.

:class:`SimulatedAutopilot` flies the scenario's host with the project's plant
(:class:`evade.vehicles.plant.R50Plant`, or the matched plant: ``Plant.advance``, one
control period per :meth:`SimulatedAutopilot.step`) and speaks the part of the
ArduCopter dialect the companion uses. It is a test and demonstration peer, not a model
of ArduPilot's controllers; what it does is documented here.

**Frame and mission.** Its local NED frame is the scenario's ENU frame (NED = north,
east, down of it), with the EKF origin and home at the scenario's origin on the ground,
placed at the geodetic ``origin`` (default: ArduPilot SITL's default location, CMAC,
-35.363262, 149.165237, 584 m MSL). The mission is the scenario's route: item 0 is
home, item ``i + 1`` the route's waypoint ``i`` (``MAV_CMD_NAV_WAYPOINT``,
``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT``), served over the mission protocol
(``MISSION_REQUEST_LIST`` / ``MISSION_REQUEST_INT`` -> ``MISSION_COUNT`` /
``MISSION_ITEM_INT``). The vehicle starts airborne and armed at waypoint 0, at cruise
speed along the first leg, in AUTO toward item 2.

**Modes and controllers** (``custom_mode`` of ArduCopter; all gains chosen):

* AUTO (3): flies the leg from its *origin* to the current item's waypoint: the target
  is the nearest point of the leg and the leg's direction at cruise speed (slowing at
  1 m/s^2 toward the final waypoint); a waypoint within ``acceptance_radius_m`` or
  passed is reached and the next leg starts from it. Entering AUTO, or
  ``MISSION_SET_CURRENT`` in AUTO, restarts the leg from the vehicle's position (as
  ArduPilot does from its stopping point).
* GUIDED (4): tracks ``SET_POSITION_TARGET_LOCAL_NED`` (``MAV_FRAME_LOCAL_NED`` only;
  the fields whose type-mask bits are clear; force setpoints rejected), the target
  moved on between messages by its own velocity and acceleration (at most 0.5 s). On
  entering GUIDED, and when no setpoint has come for ``guided_timeout_s``, it holds
  position (ArduCopter's behaviour: the vehicle then hovers).
* LOITER (5): holds position.
* AVOID_ADSB (19), the SITL's own avoidance, entered from AUTO (never from GUIDED,
  where a companion is in control: one authority at a time) on a ``COLLISION`` with
  threat level HIGH from a component of its own system (the companion in
  ``autopilot`` authority) and action ASCEND_OR_DESCEND (climb at
  ``avoid_climb_m_s`` holding the horizontal position) or HOVER (hold); it resumes the
  previous mode ``avoid_recovery_s`` after the last HIGH report (ArduPilot's
  ``AVOID_ADSB`` with the climb action and the "resume" recovery).

The position controller of every mode: horizontal ``a_cmd = a_target + k_v (v_target
- v) + k_p (p_target - p) + c_d |v| v`` (the drag feed-forward of the plant's own
drag), vertical ``vz_cmd = vz_target + k_z (z_target - z)``, yaw ``r_cmd = k_psi
wrap(psi_target - psi)``, each within the vehicle's limits; ``k_p = 1 1/s^2``,
``k_v = 1.8 1/s``, ``k_z = 1 1/s``, ``k_psi = 1.5 1/s``.

**Telemetry.** HEARTBEAT 1 Hz (``MAV_TYPE_HELICOPTER``, ``MAV_AUTOPILOT_ARDUPILOTMEGA``,
armed); ``LOCAL_POSITION_NED`` and ``ATTITUDE`` at ``telemetry_hz`` (25 Hz);
``GLOBAL_POSITION_INT`` at ``global_hz`` (5 Hz); ``MISSION_CURRENT`` 1 Hz and on
change; ``GPS_GLOBAL_ORIGIN`` and ``HOME_POSITION`` on request
(``MAV_CMD_REQUEST_MESSAGE``); ``COMMAND_ACK`` to every command.

**Traffic.** Each bogey of the scenario is sent as ``ADSB_VEHICLE`` at ``adsb_hz``
(1 Hz, the bogeys staggered by 0.2 s) from its truth table (``build_loop(scenario)
.traffic.truth``): ICAO address ``0xE0AD00 + l``, callsign ``BOGEY<l>``, geometric
altitude, course, speeds, the SIMULATED flag; with ``traffic_range_m`` only within that
range of the vehicle.

**Truth.** The SITL knows both aircraft exactly: the minimum 3-D separation in
continuous time (within each period, :func:`evade.sim.separation.segment_min_distance`)
is sent as ``NAMED_VALUE_FLOAT`` ``EV_MINSEP`` [m] every second and at the end, where
``EV_END`` (value 1) and a STATUSTEXT follow; this is how ``evade mavlink`` reports
``min_separation_m`` and ``collision`` against the SITL.

**Start.** With ``wait_for_companion`` the world stays at t = 0 (telemetry flowing)
until a component of its system sends a HEARTBEAT with ``MAV_STATE_ACTIVE`` (the
companion is ready); the run then lasts the scenario's ``duration_s``.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..errors import ConfigError
from ..frames import geodetic_from_enu, wrap_angle
from ..traffic.tracks import GeodeticOrigin
from . import convert
from .link import (
    COPTER_MODE_AUTO,
    COPTER_MODE_AVOID_ADSB,
    COPTER_MODE_GUIDED,
    COPTER_MODE_LOITER,
    COPTER_MODE_NAMES,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_GET_HOME_POSITION,
    MAV_CMD_NAV_WAYPOINT,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_COLLISION_ACTION_ASCEND_OR_DESCEND,
    MAV_COLLISION_ACTION_HOVER,
    MAV_COLLISION_THREAT_LEVEL_HIGH,
    MAV_COMP_ID_AUTOPILOT1,
    MAV_MISSION_TYPE_MISSION,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_MODE_FLAG_STABILIZE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_INFO,
    MAV_STATE_ACTIVE,
    MAV_TYPE_HELICOPTER,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MSG_ID_GPS_GLOBAL_ORIGIN,
    MSG_ID_HOME_POSITION,
    Link,
)
from .realtime import Tick

logger = logging.getLogger("evade.mavlink.sitl")

DEFAULT_ORIGIN = GeodeticOrigin(lat_deg=-35.363262, lon_deg=149.165237, alt_m=584.0)
"""ArduPilot SITL's default location (Canberra Model Aircraft Club), MSL height."""

BOGEY_ICAO_BASE = 0xE0AD00
GUIDED_MODES = (COPTER_MODE_AUTO, COPTER_MODE_GUIDED, COPTER_MODE_LOITER)
_POSITION_GAIN = 1.0  # 1/s^2
_VELOCITY_GAIN = 1.8  # 1/s
_ALTITUDE_GAIN = 1.0  # 1/s
_HEADING_GAIN = 1.5  # 1/s
_FINAL_DECELERATION = 1.0  # m/s^2 toward the final waypoint
_SETPOINT_EXTRAPOLATION = 0.5  # s


MIN_RATE_HZ = 0.01
MAX_RATE_HZ = 400.0
"""Bounds of the SITL's message rates [Hz]. 400 Hz is ArduCopter's main loop rate
(``SCHED_LOOP_RATE``), faster than any stream an autopilot sends (ArduPilot's ``SRn_``
stream rates stop at 50 Hz); the SITL sends a message at most once per control period in
any case (25 Hz at the default 40 ms). 0.01 Hz is one message every 100 s."""


@dataclass(frozen=True)
class SitlSettings:
    """Settings of the simulated autopilot (module doc); times in s, rates in Hz."""

    system_id: int = 1
    component_id: int = MAV_COMP_ID_AUTOPILOT1
    origin: GeodeticOrigin = DEFAULT_ORIGIN
    telemetry_hz: float = 25.0
    global_hz: float = 5.0
    adsb_hz: float = 1.0
    acceptance_radius_m: float = 2.0
    guided_timeout_s: float = 3.0
    avoid_climb_m_s: float = 3.0
    avoid_recovery_s: float = 2.0
    wait_for_companion: bool = True
    traffic_range_m: float | None = None
    max_messages: int = 64

    def validated(self) -> SitlSettings:
        for name in ("system_id", "component_id"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 1 <= value <= 255:
                raise ConfigError(name, f"must be an integer in 1..255, got {value!r}")
        for name in ("telemetry_hz", "global_hz", "adsb_hz"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and
                                               MIN_RATE_HZ <= value <= MAX_RATE_HZ):
                raise ConfigError(name, f"must be a rate from {MIN_RATE_HZ:g} to "
                                        f"{MAX_RATE_HZ:g} Hz (at most an autopilot's main "
                                        f"loop rate), got {value!r}")
        for name in ("acceptance_radius_m", "guided_timeout_s", "avoid_climb_m_s",
                     "avoid_recovery_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(name, f"must be a positive number, got {value!r}")
        if self.traffic_range_m is not None and not self.traffic_range_m > 0:
            raise ConfigError("traffic_range_m", "must be positive")
        if not isinstance(self.max_messages, int) or self.max_messages < 1:
            raise ConfigError("max_messages", "must be an integer >= 1")
        return self


def _every(rate_hz: float, dt: float) -> int:
    """Periods between two messages sent at ``rate_hz`` (at least 1)."""
    return max(int(round(1.0 / (rate_hz * dt))), 1)


class SimulatedAutopilot:
    """The simulated autopilot (module doc); one control period per :meth:`step`.

    Parameters
    ----------
    scenario : evade.sim.Scenario, the host (route, cruise), its plant and the bogeys
    link : evade.mavlink.link.Link with the SITL's ids
    settings : SitlSettings
    """

    def __init__(self, scenario, link: Link, settings: SitlSettings | None = None):
        from ..sim.simulator import build_loop
        from ..vehicles.plant import MatchedPlant, R50Plant

        if scenario.hosts:
            raise ConfigError("hosts", "the SITL serves one vehicle (the scenario's host)")
        self.settings = (settings or SitlSettings()).validated()
        s = self.settings
        if link.system_id != s.system_id or link.component_id != s.component_id:
            raise ConfigError("link", "the link's ids differ from the settings'")
        self.scenario = scenario
        self.link = link
        self.codec = link.codec
        loop = build_loop(scenario)
        self.model = loop.model
        self.dt = float(scenario.planner.dt)
        if scenario.plant.kind == "matched":
            self.plant = MatchedPlant(planning=self.model)
        else:
            self.plant = R50Plant(planning=self.model, substeps=scenario.plant.substeps)
        self.wind = np.asarray(scenario.plant.wind, dtype=float)
        self.truth = loop.traffic.truth  # (S+1, B, 6)
        self.n_steps = loop.settings.n_steps
        self.route = np.asarray(loop.hosts[0].course.route, dtype=float)
        self.cruise = float(scenario.host.cruise_speed)
        self.collision_radius = float(scenario.collision_radius)
        p = self.model.params
        self.max_accel = float(p.max_accel)
        self.max_climb = float(p.max_climb)
        self.max_descent = float(p.max_descent)
        self.max_yaw_rate = float(p.max_yaw_rate)
        self.drag = float(p.drag)
        self.x = np.asarray(loop.hosts[0].plant_state, dtype=float).copy()
        self.y = self.plant.output(self.x)
        # mission: 0 home, 1.. the route's waypoints
        self.mission = [np.zeros(3)] + [w for w in self.route]
        self.current = 2
        self.leg_origin = self.route[0].copy()
        self.mode = COPTER_MODE_AUTO
        self.mode_before_avoid = COPTER_MODE_AUTO
        self.hold = self.y[:3].copy()
        self.setpoint = None  # (fields dict, sim time received)
        self.last_high = -math.inf
        self.avoid_action = MAV_COLLISION_ACTION_ASCEND_OR_DESCEND
        self.k = 0
        self.started = not s.wait_for_companion
        self.periods = 0
        self.done = False
        self.end_sent = 0
        self.counters: Counter = Counter()
        self.events: list[tuple[float, str]] = []
        self.min_separation = math.inf
        self.min_separation_time: float | None = None
        self._every_telemetry = _every(s.telemetry_hz, self.dt)
        self._every_global = _every(s.global_hz, self.dt)
        self._every_adsb = _every(s.adsb_hz, self.dt)
        self._every_second = _every(1.0, self.dt)
        self.companion_seen = False
        # per-period truth (preallocated for the whole run)
        S = self.n_steps
        self.record = {
            "time_s": np.full(S + 1, np.nan), "position_m": np.full((S + 1, 3), np.nan),
            "velocity_m_s": np.full((S + 1, 3), np.nan), "mode": np.full(S + 1, -1, np.int16),
            "mission_current": np.full(S + 1, -1, np.int16),
            "setpoint_age_s": np.full(S + 1, np.nan),
            "separation_m": np.full((S + 1, self.truth.shape[1]), np.nan),
        }
        self._record(0)

    # ------------------------------------------------------------------------------------
    # helpers

    @property
    def time(self) -> float:
        """Simulated time since the start [s]."""
        return self.k * self.dt

    def _boot_ms(self) -> int:
        return int(self.periods * self.dt * 1e3) & 0xFFFFFFFF

    def _set_mode(self, mode: int, why: str) -> None:
        if mode == self.mode:
            return
        if mode == COPTER_MODE_AUTO:
            self.leg_origin = self.y[:3].copy()
        if mode in (COPTER_MODE_GUIDED, COPTER_MODE_LOITER, COPTER_MODE_AVOID_ADSB):
            self.hold = self.y[:3].copy()
        if mode == COPTER_MODE_GUIDED:
            self.setpoint = None
        self.mode = mode
        self.events.append((self.time, f"mode {COPTER_MODE_NAMES.get(mode, mode)} ({why})"))
        logger.info("t=%.2f s mode %s (%s)", self.time, COPTER_MODE_NAMES.get(mode, mode), why)

    def _for_me(self, message) -> bool:
        s = self.settings
        ok = message.target_system == s.system_id and message.target_component in (
            0, s.component_id)
        if not ok:
            self.counters["rx_not_for_me"] += 1
        return ok

    def _ack(self, received, command: int, result: int) -> None:
        system, component = received.source
        self.link.send(self.codec.command_ack_encode(command, result, 0, 0, system, component))

    def _geodetic(self, position):
        o = self.settings.origin
        return geodetic_from_enu(np.asarray(position, dtype=float), o.lat_deg, o.lon_deg,
                                 o.alt_m)

    # ------------------------------------------------------------------------------------
    # input

    def _handle(self, received) -> None:
        message = received.message
        kind = received.type
        s = self.settings
        system, component = received.source
        if kind == "HEARTBEAT":
            if system == s.system_id and message.type == MAV_TYPE_ONBOARD_CONTROLLER:
                self.companion_seen = True
                if message.system_status == MAV_STATE_ACTIVE and not self.started:
                    self.started = True
                    self.events.append((self.time, "companion ready: clock started"))
            return
        if kind == "COMMAND_LONG":
            if not self._for_me(message):
                return
            self._command(received)
        elif kind == "SET_MODE":
            if message.target_system != s.system_id:
                self.counters["rx_not_for_me"] += 1
                return
            if message.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and \
                    int(message.custom_mode) in GUIDED_MODES:
                self._set_mode(int(message.custom_mode), "SET_MODE")
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if not self._for_me(message):
                return
            self._on_setpoint(message)
        elif kind == "MISSION_REQUEST_LIST":
            if self._for_me(message):
                self.link.send(self.codec.mission_count_encode(
                    system, component, len(self.mission), MAV_MISSION_TYPE_MISSION))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if self._for_me(message):
                self._send_item(int(message.seq), system, component)
        elif kind == "MISSION_SET_CURRENT":
            if not self._for_me(message):
                return
            seq = int(message.seq)
            if 1 <= seq < len(self.mission):
                self.current = seq
                if self.mode == COPTER_MODE_AUTO:
                    self.leg_origin = self.y[:3].copy()
                self.events.append((self.time, f"mission current {seq}"))
                self._send_mission_current()
            else:
                self.counters["mission_set_current_invalid"] += 1
        elif kind == "COLLISION":
            if system != s.system_id:
                self.counters["collision_foreign"] += 1
                return
            self.counters["collision_received"] += 1
            if message.threat_level == MAV_COLLISION_THREAT_LEVEL_HIGH and message.action in (
                    MAV_COLLISION_ACTION_ASCEND_OR_DESCEND, MAV_COLLISION_ACTION_HOVER):
                self.last_high = self.time
                if self.mode == COPTER_MODE_AUTO:  # in GUIDED someone else is in control
                    self.mode_before_avoid = self.mode
                    self.avoid_action = int(message.action)
                    self._set_mode(COPTER_MODE_AVOID_ADSB, "COLLISION HIGH")
        elif kind in ("MISSION_ACK", "STATUSTEXT"):
            pass
        else:
            self.counters[f"rx_ignored:{kind}"] += 1

    def _command(self, received) -> None:
        message = received.message
        command = int(message.command)
        if command == MAV_CMD_DO_SET_MODE:
            mode = int(message.param2)
            if int(message.param1) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and mode in GUIDED_MODES:
                self._set_mode(mode, "DO_SET_MODE")
                self._ack(received, command, MAV_RESULT_ACCEPTED)
            else:
                self._ack(received, command, MAV_RESULT_DENIED)
        elif command in (MAV_CMD_REQUEST_MESSAGE, MAV_CMD_GET_HOME_POSITION):
            wanted = MSG_ID_HOME_POSITION if command == MAV_CMD_GET_HOME_POSITION else \
                int(message.param1)
            if wanted == MSG_ID_GPS_GLOBAL_ORIGIN:
                self._ack(received, command, MAV_RESULT_ACCEPTED)
                self._send_origin()
            elif wanted == MSG_ID_HOME_POSITION:
                self._ack(received, command, MAV_RESULT_ACCEPTED)
                self._send_home()
            else:
                self._ack(received, command, MAV_RESULT_UNSUPPORTED)
        else:
            self._ack(received, command, MAV_RESULT_UNSUPPORTED)

    def _on_setpoint(self, message) -> None:
        if message.coordinate_frame != convert.MAV_FRAME_LOCAL_NED:
            self.counters["setpoint_frame_unsupported"] += 1
            return
        mask = int(message.type_mask)
        if mask & convert.TYPEMASK_FORCE_SET:
            self.counters["setpoint_force_unsupported"] += 1
            return
        fields = ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw")
        if not all(math.isfinite(getattr(message, f)) for f in fields):
            self.counters["setpoint_not_finite"] += 1
            return
        if self.mode != COPTER_MODE_GUIDED:
            self.counters["setpoint_ignored_not_guided"] += 1
            return
        use = {
            "position": not mask & (convert.TYPEMASK_X_IGNORE | convert.TYPEMASK_Y_IGNORE
                                    | convert.TYPEMASK_Z_IGNORE),
            "velocity": not mask & (convert.TYPEMASK_VX_IGNORE | convert.TYPEMASK_VY_IGNORE
                                    | convert.TYPEMASK_VZ_IGNORE),
            "acceleration": not mask & (convert.TYPEMASK_AX_IGNORE | convert.TYPEMASK_AY_IGNORE
                                        | convert.TYPEMASK_AZ_IGNORE),
            "yaw": not mask & convert.TYPEMASK_YAW_IGNORE,
        }
        target = {
            "position": convert.enu_from_ned3(message.x, message.y, message.z)
            if use["position"] else None,
            "velocity": convert.enu_from_ned3(message.vx, message.vy, message.vz)
            if use["velocity"] else np.zeros(3),
            "acceleration": convert.enu_from_ned3(message.afx, message.afy, message.afz)
            if use["acceleration"] else np.zeros(3),
            "heading": convert.heading_from_yaw_ned(message.yaw) if use["yaw"] else None,
        }
        self.setpoint = (target, self.time)
        self.counters["setpoints_received"] += 1

    # ------------------------------------------------------------------------------------
    # output

    def _send_item(self, seq: int, system: int, component: int) -> None:
        if not 0 <= seq < len(self.mission):
            self.counters["mission_request_invalid"] += 1
            return
        point = self.mission[seq]
        lat, lon, _ = self._geodetic(point)
        frame = convert.MAV_FRAME_GLOBAL_INT if seq == 0 else \
            convert.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        z = self.settings.origin.alt_m if seq == 0 else float(point[2])
        self.link.send(self.codec.mission_item_int_encode(
            system, component, seq, frame, MAV_CMD_NAV_WAYPOINT, int(seq == self.current), 1,
            0.0, 0.0, 0.0, 0.0, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), z,
            MAV_MISSION_TYPE_MISSION))

    def _send_origin(self) -> None:
        o = self.settings.origin
        self.link.send(self.codec.gps_global_origin_encode(
            int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)), int(round(o.alt_m * 1e3))))

    def _send_home(self) -> None:
        o = self.settings.origin
        self.link.send(self.codec.home_position_encode(
            int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)), int(round(o.alt_m * 1e3)),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0))

    def _send_mission_current(self) -> None:
        self.link.send(self.codec.mission_current_encode(self.current, len(self.mission) - 1))

    def _telemetry(self) -> None:
        c = self.codec
        p = self.periods
        if p % self._every_second == 0:
            base = (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_SAFETY_ARMED
                    | MAV_MODE_FLAG_GUIDED_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED)
            self.link.send(c.heartbeat_encode(MAV_TYPE_HELICOPTER, MAV_AUTOPILOT_ARDUPILOTMEGA,
                                              base, self.mode, MAV_STATE_ACTIVE, 3))
            self._send_mission_current()
            if self.started and math.isfinite(self.min_separation):
                self._send_min_separation()
        position, velocity = self.y[:3], self.y[3:6]
        if p % self._every_telemetry == 0:
            self.link.send(c.local_position_ned_encode(
                self._boot_ms(), *convert.ned3_from_enu(position),
                *convert.ned3_from_enu(velocity)))
            roll, pitch, yaw = convert.attitude_from_plant_euler(self.x[6], self.x[7], self.x[8]) \
                if self.x.shape[0] >= 12 else (0.0, 0.0, convert.yaw_ned_from_heading(self.y[8]))
            rates = (self.x[9], -self.x[10], -self.x[11]) if self.x.shape[0] >= 12 else (0, 0, 0)
            self.link.send(c.attitude_encode(self._boot_ms(), roll, pitch, yaw,
                                             *[float(r) for r in rates]))
        if p % self._every_global == 0:
            lat, lon, alt = self._geodetic(position)
            north, east, down = convert.ned3_from_enu(velocity)
            yaw = convert.yaw_ned_from_heading(self.y[8])
            heading = int(round(math.degrees(yaw) * 100)) % 36000
            self.link.send(c.global_position_int_encode(
                self._boot_ms(), int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                int(round(float(alt) * 1e3)),
                int(round((float(alt) - self.settings.origin.alt_m) * 1e3)),
                int(round(north * 100)), int(round(east * 100)), int(round(down * 100)), heading))
        if self.started:
            self._traffic()

    def _traffic(self) -> None:
        s = self.settings
        for l in range(self.truth.shape[1]):
            phase = int(round(0.2 * l / self.dt)) % self._every_adsb
            if (self.k - phase) % self._every_adsb != 0:
                continue
            row = self.truth[min(self.k, self.truth.shape[0] - 1), l]
            if s.traffic_range_m is not None and \
                    np.linalg.norm(row[:3] - self.y[:3]) > s.traffic_range_m:
                continue
            f = convert.adsb_fields_from_enu(row[:3], row[3:6], s.origin)
            flags = (convert.ADSB_FLAGS_VALID_COORDS | convert.ADSB_FLAGS_VALID_ALTITUDE
                     | convert.ADSB_FLAGS_VALID_HEADING | convert.ADSB_FLAGS_VALID_VELOCITY
                     | 16 | convert.ADSB_FLAGS_SIMULATED)
            self.link.send(self.codec.adsb_vehicle_encode(
                BOGEY_ICAO_BASE + l, f["lat"], f["lon"], convert.ADSB_ALTITUDE_TYPE_GEOMETRIC,
                f["altitude"], f["heading"], f["hor_velocity"], f["ver_velocity"],
                f"BOGEY{l}".encode(), 14, 0, flags, 1200))
            self.counters["adsb_sent"] += 1

    def _send_min_separation(self) -> None:
        self.link.send(self.codec.named_value_float_encode(self._boot_ms(), b"EV_MINSEP",
                                                           float(self.min_separation)))

    # ------------------------------------------------------------------------------------
    # control

    def _targets(self):
        """``(p_target or None, v_target, a_target, heading or None, vz_override or None)``."""
        p = self.y[:3]
        if self.mode == COPTER_MODE_AUTO:
            return self._auto_targets(p)
        if self.mode == COPTER_MODE_GUIDED:
            if self.setpoint is not None and self.time - self.setpoint[1] <= \
                    self.settings.guided_timeout_s:
                target, received = self.setpoint
                tau = min(self.time - received, _SETPOINT_EXTRAPOLATION)
                v = target["velocity"] + target["acceleration"] * tau
                position = None if target["position"] is None else (
                    target["position"] + target["velocity"] * tau
                    + 0.5 * target["acceleration"] * tau * tau)
                return position, v, target["acceleration"], target["heading"], None
            if self.setpoint is not None:  # timed out: hold where it is now
                self.hold = p.copy()
                self.setpoint = None
                self.counters["guided_timeouts"] += 1
            return self.hold, np.zeros(3), np.zeros(3), None, None
        if self.mode == COPTER_MODE_AVOID_ADSB:
            climb = self.settings.avoid_climb_m_s if \
                self.avoid_action == MAV_COLLISION_ACTION_ASCEND_OR_DESCEND else None
            return self.hold, np.zeros(3), np.zeros(3), None, climb
        return self.hold, np.zeros(3), np.zeros(3), None, None

    def _auto_targets(self, p):
        s = self.settings
        while True:
            target = self.mission[self.current]
            leg = target - self.leg_origin
            length = float(np.linalg.norm(leg))
            direction = leg / length if length > 1e-6 else np.zeros(3)
            along = float((p - self.leg_origin) @ direction) if length > 1e-6 else 0.0
            along = min(max(along, 0.0), length)
            final = self.current == len(self.mission) - 1
            reached = np.linalg.norm(target - p) < s.acceptance_radius_m or (
                length > 1e-6 and (p - self.leg_origin) @ direction >= length)
            if reached and not final:
                self.leg_origin = target.copy()
                self.current += 1
                self.events.append((self.time, f"waypoint reached, current {self.current}"))
                self._send_mission_current()
                continue
            break
        remaining = length - along
        speed = self.cruise
        if final:
            speed = min(speed, math.sqrt(2.0 * _FINAL_DECELERATION * max(remaining, 0.0)))
        heading = math.atan2(direction[1], direction[0]) if np.hypot(*direction[:2]) > 0.1 \
            else None
        return self.leg_origin + along * direction, speed * direction, np.zeros(3), heading, None

    def _command_inputs(self) -> np.ndarray:
        """The plant input ``[ax_cmd, ay_cmd, vz_cmd, yaw_rate_cmd]`` of the position
        controller (module doc)."""
        p_t, v_t, a_t, heading, climb = self._targets()
        p, v = self.y[:3], self.y[3:6]
        a = a_t[:2] + _VELOCITY_GAIN * (v_t[:2] - v[:2])
        if p_t is not None:
            a = a + _POSITION_GAIN * (p_t[:2] - p[:2])
        a = a + self.drag * math.hypot(v[0], v[1]) * v[:2]
        norm = float(np.linalg.norm(a))
        if norm > self.max_accel:
            a *= self.max_accel / norm
        if climb is not None:
            vz = climb
        else:
            vz = v_t[2] + (_ALTITUDE_GAIN * (p_t[2] - p[2]) if p_t is not None else 0.0)
        vz = min(max(vz, -self.max_descent), self.max_climb)
        psi = self.y[8]
        rate = 0.0 if heading is None else _HEADING_GAIN * float(wrap_angle(heading - psi))
        rate = min(max(rate, -self.max_yaw_rate), self.max_yaw_rate)
        return np.array([a[0], a[1], vz, rate])

    # ------------------------------------------------------------------------------------
    # the period

    def step(self, tick: Tick | None = None) -> bool:
        """Fly one control period (module doc); True once the run has ended."""
        for received in self.link.poll(self.settings.max_messages):
            self._handle(received)
        if self.done:
            if self.end_sent < 3:
                self._send_end()
            return True
        if self.started:
            if self.mode == COPTER_MODE_AVOID_ADSB and \
                    self.time - self.last_high > self.settings.avoid_recovery_s:
                self._set_mode(self.mode_before_avoid, "threat cleared")
            u = self._command_inputs()
            before = self.y[:3].copy()
            self.x = self.plant.advance(self.x, u, self.wind)
            self.y = self.plant.output(self.x)
            self._separation(before, self.k)
            self.k += 1
            self._record(self.k)
            if self.k >= self.n_steps:
                self.done = True
                self.events.append((self.time, "end of the scenario"))
        self._telemetry()
        self.periods += 1
        if self.done:
            self._send_end()
        return self.done

    def _separation(self, before, k: int) -> None:
        from ..sim.separation import segment_min_distance

        after = self.y[:3]
        for l in range(self.truth.shape[1]):
            b0 = self.truth[k, l, :3]
            b1 = self.truth[min(k + 1, self.truth.shape[0] - 1), l, :3]
            r0, r1 = b0 - before, b1 - after
            d = float(segment_min_distance(r0[0], r0[1], r0[2], r1[0], r1[1], r1[2]))
            if d < self.min_separation:
                self.min_separation = d
                self.min_separation_time = (k + 0.5) * self.dt

    def _record(self, k: int) -> None:
        if k >= self.record["time_s"].shape[0]:
            return
        r = self.record
        r["time_s"][k] = k * self.dt
        r["position_m"][k] = self.y[:3]
        r["velocity_m_s"][k] = self.y[3:6]
        r["mode"][k] = self.mode
        r["mission_current"][k] = self.current
        if self.mode == COPTER_MODE_GUIDED:
            r["setpoint_age_s"][k] = np.inf if self.setpoint is None else \
                self.time - self.setpoint[1]
        if self.truth.shape[1]:
            r["separation_m"][k] = np.linalg.norm(
                self.truth[min(k, self.truth.shape[0] - 1), :, :3] - self.y[:3], axis=1)

    def _send_end(self) -> None:
        if math.isfinite(self.min_separation):
            self._send_min_separation()
        self.link.send(self.codec.named_value_float_encode(self._boot_ms(), b"EV_END", 1.0))
        if self.end_sent == 0:
            text = f"evade-sitl: end, min separation {self.min_separation:.1f} m"
            self.link.send(self.codec.statustext_encode(MAV_SEVERITY_INFO, text.encode()[:50]))
        self.end_sent += 1

    # ------------------------------------------------------------------------------------
    # the result

    def summary(self) -> dict:
        """Truth of the run (the ``--json`` of ``evade sitl``)."""
        minimum = self.min_separation if math.isfinite(self.min_separation) else None
        return {
            "scenario": self.scenario.name,
            "flown_s": self.time,
            "min_separation_m": minimum,
            "time_of_min_separation_s": self.min_separation_time,
            "collision": None if minimum is None else minimum < self.collision_radius,
            "mode": COPTER_MODE_NAMES.get(self.mode, self.mode),
            "mission_current": self.current,
            "events": [{"time_s": t, "event": e} for t, e in self.events],
            "counters": {**dict(self.link.counters), **dict(self.counters)},
            "origin": asdict(self.settings.origin),
        }

    def truth_table(self):
        """The per-period truth as a ``pyarrow.Table`` (positions in the ENU frame)."""
        import pyarrow as pa

        r = self.record
        n = self.k + 1
        columns = {"time_s": r["time_s"][:n]}
        for a, axis in enumerate("xyz"):
            columns[f"{axis}_m"] = r["position_m"][:n, a]
        for a, axis in enumerate("xyz"):
            columns[f"v{axis}_m_s"] = r["velocity_m_s"][:n, a]
        columns["mode"] = r["mode"][:n]
        columns["mission_current"] = r["mission_current"][:n]
        columns["setpoint_age_s"] = r["setpoint_age_s"][:n]
        for l in range(r["separation_m"].shape[1]):
            columns[f"separation_{l}_m"] = r["separation_m"][:n, l]
        return pa.table(columns)


def with_origin(settings: SitlSettings, origin: GeodeticOrigin | None) -> SitlSettings:
    """``settings`` with ``origin`` (unchanged when None)."""
    return settings if origin is None else replace(settings, origin=origin)
