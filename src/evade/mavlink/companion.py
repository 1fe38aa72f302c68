"""The companion: evade's own blocks flying the avoidance on an autopilot, over MAVLink.

One :class:`Companion` per vehicle. Every control period (the scenario's ``dt``,
40 ms) :meth:`Companion.step`

1. reads at most ``max_messages`` frames (:meth:`evade.mavlink.link.Link.poll`) and
   validates each one (:mod:`evade.mavlink.convert`): own state from
   ``LOCAL_POSITION_NED`` (or, when that is stale, ``GLOBAL_POSITION_INT``) and
   ``ATTITUDE``; traffic from ``ADSB_VEHICLE`` (newest report per ICAO address, at
   most ``max_aircraft`` aircraft: :mod:`evade.mavlink.adsb`); the autopilot's mode
   from its ``HEARTBEAT``; the origin, home and mission at start
   (:mod:`evade.mavlink.mission`; with fewer than two usable waypoints, or no answer,
   the scenario's route, with a STATUSTEXT);
2. feeds the planner's host record (built by :func:`evade.sim.simulator.build_loop`
   from the scenario: vehicle, strategy, planner, supervisor): ``host.y`` from the
   measured state extrapolated to the period's start, and each new ADS-B report as a
   time-stamped detection of its slot, extrapolated with its reported velocity to the
   period's start; the tracker is driven one period at a time (periods skipped by an
   overrun are flown without detections), and a new track takes its first velocity
   from the ADS-B report;
3. calls the compiled blocks :func:`evade.sim.loop.perceive` (tracks, predictions) and
   :func:`evade.sim.loop.decide` (course reference, supervisor of Fig. 2, strategy) and
   reads the plan ``host.U``, ``host.work.X``, ``host.mode_state`` and the report;
4. acts according to its *authority* and phase (below) and reports each threat with a
   ``COLLISION`` message;
5. sends its ``HEARTBEAT`` (1 Hz, ``MAV_TYPE_ONBOARD_CONTROLLER``, component 191 of the
   vehicle's system) and records the period (Parquet, :mod:`evade.mavlink.logs`).

**Authority** (one at a time, a setting):

* ``companion``: the companion flies the evasion itself. Phases: ``MONITOR`` (the
  autopilot flies its mission in AUTO; the planner runs alongside) -> ``AVOID`` when
  the supervisor is in EVASION for a *closing* threat (``DO_SET_MODE`` GUIDED, then a
  ``SET_POSITION_TARGET_LOCAL_NED`` every period: position, velocity and acceleration
  of the plan one period ahead, ``MAV_FRAME_LOCAL_NED``, type mask 2048) -> ``REJOIN``
  when the supervisor is back in NORMAL (the plan flies back onto the route) ->
  ``HANDBACK`` once rejoined (``MISSION_SET_CURRENT`` to the waypoint ahead, then
  ``DO_SET_MODE`` AUTO; setpoints continue until the HEARTBEAT shows AUTO) ->
  ``MONITOR``. The rules that exclude the known recovery faults are in
  :mod:`evade.mavlink.handback`. The companion takes control only from AUTO (in any
  other mode the pilot or the autopilot is in charge), and a mode change it did not
  ask for while it commands is a pilot override: it stops at once and does not take
  control again until the conflict is over.
* ``autopilot``: the companion never sends setpoints, modes or mission commands; it
  only reports each threat with ``COLLISION`` (threat level HIGH with the action
  ``autopilot_action``), for the autopilot's own avoidance to act on. (PX4 publishes a
  received COLLISION as a collision report; stock ArduPilot's AP_Avoidance acts on its
  own ADS-B data and takes no action on a received COLLISION: with it this setting is
  *report only*. ``evade sitl`` acts on it: :mod:`evade.mavlink.sitl`.)

**Threats** (:mod:`evade.mavlink.threats`). For each tracked aircraft the prediction
is compared with the original course ahead (``host.x_ref``: the conflict if the vehicle
did not evade). HIGH: the
aircraft is closing (its range decreases), its closest approach to the course lies
ahead in the horizon and below the caution radius sigma_c; LOW: the same below
2 sigma_c; NONE otherwise. A COLLISION goes out for a threat when its level changes
and every second while it is LOW or HIGH (``time_to_minimum_delta`` [s],
``horizontal_minimum_delta`` and ``altitude_minimum_delta`` [m] at that closest
approach).

**Fallback.** Stale own state (older than ``state_max_age_s``), stale traffic (a
threat being avoided without a report for ``traffic_max_age_s``), missed deadlines
(``miss_limit`` periods in a row whose solve ended after ``deadline_s`` from the
period's scheduled start; a late setpoint is never sent), a lost link (no autopilot
HEARTBEAT for ``heartbeat_timeout_s``) or a refused mode change stop commanding at
once: a ``STATUSTEXT`` says why, the mission is resumed (``MISSION_SET_CURRENT`` to
the waypoint ahead and AUTO, repeated until the HEARTBEAT confirms it; not after a
pilot override), and the companion takes control again only after the data have been
healthy for ``recover_hold_s``. Every fallback is counted by reason and logged.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import asdict, dataclass, replace
from enum import IntEnum

import numpy as np

from ..errors import ConfigError
from ..traffic.tracks import GeodeticOrigin
from . import convert
from .adsb import TrafficTable, newest_per_address
from .handback import rejoined, resume_waypoint
from .link import (
    COPTER_MODE_AUTO,
    COPTER_MODE_GUIDED,
    COPTER_MODE_NAMES,
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_COLLISION_ACTION_ASCEND_OR_DESCEND,
    MAV_COLLISION_ACTION_HOVER,
    MAV_COLLISION_ACTION_MOVE_HORIZONTALLY,
    MAV_COLLISION_ACTION_NONE,
    MAV_COLLISION_ACTION_REPORT,
    MAV_COLLISION_SRC_ADSB,
    MAV_COLLISION_THREAT_LEVEL_HIGH,
    MAV_COLLISION_THREAT_LEVEL_NONE,
    MAV_COMP_ID_ADSB,
    MAV_COMP_ID_AUTOPILOT1,
    MAV_COMP_ID_ONBOARD_COMPUTER,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
    MAV_STATE_ACTIVE,
    MAV_STATE_STANDBY,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MSG_ID_GPS_GLOBAL_ORIGIN,
    MSG_ID_HOME_POSITION,
    Link,
)
from .mission import MissionDownload
from .realtime import Tick
from .threats import Threat, assess_threats

logger = logging.getLogger("evade.mavlink")

AUTHORITIES = ("companion", "autopilot")
AUTOPILOT_ACTIONS = {"climb": MAV_COLLISION_ACTION_ASCEND_OR_DESCEND,
                     "hover": MAV_COLLISION_ACTION_HOVER,
                     "report": MAV_COLLISION_ACTION_REPORT}


class Phase(IntEnum):
    """What the companion is doing (module doc)."""

    STARTING = 0  # waiting for the autopilot, origin, route or a fresh own state
    MONITOR = 1  # the autopilot flies its mission; the planner runs alongside
    AVOID = 2  # the companion flies the evasion (GUIDED setpoints)
    REJOIN = 3  # conflict over: the companion flies back onto the route
    HANDBACK = 4  # mission resumed; setpoints continue until AUTO is confirmed


COMMANDING = (Phase.AVOID, Phase.REJOIN, Phase.HANDBACK)


class Fallback(IntEnum):
    """Why the companion stopped commanding (module doc)."""

    NONE = 0
    STALE_STATE = 1
    STALE_TRAFFIC = 2
    DEADLINE = 3
    LINK_LOST = 4
    PILOT_OVERRIDE = 5
    COMMAND_REFUSED = 6


FALLBACK_TEXT = {Fallback.STALE_STATE: "stale own state", Fallback.STALE_TRAFFIC:
                 "stale traffic", Fallback.DEADLINE: "missed deadlines", Fallback.LINK_LOST:
                 "autopilot link lost", Fallback.PILOT_OVERRIDE: "pilot override",
                 Fallback.COMMAND_REFUSED: "mode change refused"}


MAX_AGES = (
    ("state_max_age_s", 10.0, "own state extrapolated further is a guess: 30 m off at "
                              "3 m/s; the link is lost after 3 s"),
    ("traffic_max_age_s", 60.0, "a traffic report that old is kilometres off; ArduPilot "
                                "drops an ADS-B vehicle after 5 s"),
)
"""Upper bounds of the staleness limits [s] (the lower bound of each is > 0)."""

INTEGER_RANGES = (
    ("max_messages", 1, 10_000, "bounds a period's reading: 10,000 frames take far longer "
                                "to parse than a 40 ms period"),
    ("max_aircraft", 2, 64, "the planner's intruder tables; the scenario files' bound on "
                            "bogeys"),
)
"""Integer settings and their bounds (inclusive)."""


@dataclass(frozen=True)
class CompanionSettings:
    """Settings of the companion (module doc); times in s, distances in m.

    ``system_id`` defaults to ``target_system`` (a companion is a component of the
    vehicle's system); ``deadline_s`` to three quarters of the period; ``origin`` (the
    geodetic origin of the local frame) to the autopilot's; ``route_source``
    ``"mission"`` downloads the autopilot's mission, ``"scenario"`` flies the
    scenario's route with waypoint ``i`` as mission item ``i + 1``.
    """

    authority: str = "companion"
    target_system: int = 1
    target_component: int = MAV_COMP_ID_AUTOPILOT1
    system_id: int | None = None
    component_id: int = MAV_COMP_ID_ONBOARD_COMPUTER
    deadline_s: float | None = None
    miss_limit: int = 3
    state_max_age_s: float = 0.3
    traffic_max_age_s: float = 3.0
    heartbeat_timeout_s: float = 3.0
    max_messages: int = 64
    max_aircraft: int = 8
    traffic_range_m: float = 3000.0
    origin: GeodeticOrigin | None = None
    route_source: str = "mission"
    setpoint_lead: int = 1
    rejoin_tolerance_m: float = 1.0
    rejoin_timeout_s: float = 30.0
    resume_lead_m: float = 5.0
    recover_hold_s: float = 1.0
    autopilot_action: str = "climb"
    command_retry_s: float = 0.5
    own_icao: int | None = None
    startup_timeout_s: float = 3.0

    def validated(self, period: float) -> CompanionSettings:
        """A copy with the defaults filled in; :class:`ConfigError` naming a bad field."""
        if self.authority not in AUTHORITIES:
            raise ConfigError("authority", f"must be one of {', '.join(AUTHORITIES)}, got "
                                           f"{self.authority!r}")
        if self.autopilot_action not in AUTOPILOT_ACTIONS:
            raise ConfigError("autopilot_action", f"must be one of "
                                                  f"{', '.join(AUTOPILOT_ACTIONS)}")
        if self.route_source not in ("mission", "scenario"):
            raise ConfigError("route_source", "must be 'mission' or 'scenario'")
        for name in ("target_system", "component_id"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 1 <= value <= 255:
                raise ConfigError(name, f"must be an integer in 1..255, got {value!r}")
        if not isinstance(self.target_component, int) or not 0 <= self.target_component <= 255:
            raise ConfigError("target_component", "must be an integer in 0..255")
        system_id = self.target_system if self.system_id is None else self.system_id
        if not isinstance(system_id, int) or not 1 <= system_id <= 255:
            raise ConfigError("system_id", f"must be an integer in 1..255, got {system_id!r}")
        deadline = 0.75 * period if self.deadline_s is None else self.deadline_s
        positive = {"deadline_s": deadline, "state_max_age_s": self.state_max_age_s,
                    "traffic_max_age_s": self.traffic_max_age_s,
                    "heartbeat_timeout_s": self.heartbeat_timeout_s,
                    "traffic_range_m": self.traffic_range_m,
                    "rejoin_tolerance_m": self.rejoin_tolerance_m,
                    "rejoin_timeout_s": self.rejoin_timeout_s,
                    "command_retry_s": self.command_retry_s,
                    "startup_timeout_s": self.startup_timeout_s}
        for name, value in positive.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(name, f"must be a positive number, got {value!r}")
        for name in ("resume_lead_m", "recover_hold_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(name, f"must be a number >= 0, got {value!r}")
        if deadline > period:
            raise ConfigError("deadline_s", f"must not exceed the period ({period} s)")
        for name, high, why in MAX_AGES:
            value = getattr(self, name)
            if value > high:
                raise ConfigError(name, f"must be at most {high:g} s ({why}), got {value!r}")
        for name, low in (("miss_limit", 1), ("setpoint_lead", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(name, f"must be an integer >= {low}, got {value!r}")
        for name, low, high, why in INTEGER_RANGES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or \
                    not low <= value <= high:
                raise ConfigError(name, f"must be an integer from {low} to {high} ({why}), "
                                        f"got {value!r}")
        return replace(self, system_id=system_id, deadline_s=float(deadline))


@dataclass
class _Handback:
    """One takeover and its hand-back, for the summary."""

    takeover_at_s: float
    threat: str
    cpa_at_s: float | None = None
    cpa_range_m: float = math.inf
    handback_at_s: float | None = None
    resume_seq: int | None = None
    ended_by: str | None = None


STEP_COLUMNS = (
    ("time_s", np.float64), ("period", np.int64), ("phase", np.int8), ("mode", np.int8),
    ("critical", np.bool_), ("alert", np.int8), ("autopilot_mode", np.int16),
    ("x_m", np.float64), ("y_m", np.float64), ("z_m", np.float64), ("vx_m_s", np.float64),
    ("vy_m_s", np.float64), ("vz_m_s", np.float64), ("psi_rad", np.float64),
    ("state_age_s", np.float64), ("tracked", np.int16), ("threat_level", np.int8),
    ("nearest_range_m", np.float64), ("predicted_separation_m", np.float64),
    ("plan_separation_m", np.float64), ("setpoint_sent", np.bool_),
    ("sp_x_m", np.float64), ("sp_y_m", np.float64), ("sp_z_m", np.float64),
    ("sp_vx_m_s", np.float64), ("sp_vy_m_s", np.float64), ("sp_vz_m_s", np.float64),
    ("sp_ax_m_s2", np.float64), ("sp_ay_m_s2", np.float64), ("sp_az_m_s2", np.float64),
    ("sp_psi_rad", np.float64), ("compute_s", np.float64), ("lateness_s", np.float64),
    ("deadline_missed", np.bool_), ("fallback", np.int8), ("rx_messages", np.int32),
    ("rx_rejected", np.int32), ("solve_time_s", np.float64), ("iterations", np.int32),
)
"""Columns of the companion's per-period Parquet record (units in the names; positions,
velocities and setpoints in the project's ENU frame; the tlog holds the NED messages)."""


def companion_records(scenario, n_intruders: int):
    """The compiled records of one host flying ``scenario`` with ``n_intruders`` track
    slots: ``(loop, strategy, host)``.

    :func:`evade.sim.simulator.build_loop` gives the vehicle, guidance, supervisor,
    tracker, settings and the strategy's name; its track table is sized by the
    scenario's bogeys, so the host state, strategy record and memory are rebuilt here
    with ``n_intruders`` slots for the ADS-B traffic (the scenario's bogeys are not
    flown by the companion).
    """
    from ..optim.kernels import make_workspace
    from ..optim.solver import input_groups, input_scale
    from ..sim.loop import make_host_state
    from ..sim.simulator import build_loop
    from ..strategies import StrategySetup, get_strategy
    from ..tracking import new_track_table

    if scenario.hosts:
        raise ConfigError("hosts", "the companion flies one vehicle (the scenario's host)")
    loop = build_loop(scenario.with_changes(bogeys=[], duration_s=min(scenario.duration_s, 1.0)))
    model = loop.model
    N = scenario.planner.horizon
    n, m = model.n_states, model.n_inputs
    spec = get_strategy(loop.strategy)
    setup = StrategySetup(scenario=scenario, host=0, model=model, costs=loop.mode_costs[0],
                          supervisor=loop.supervisor, solver=loop.guidances[0].solver,
                          n_intruders=n_intruders, horizon=N, dt=float(scenario.planner.dt))
    base = loop.hosts[0]
    host = make_host_state(
        plant_state=base.plant_state, n_states=n, n_inputs=m, horizon=N, course=base.course,
        table=new_track_table(n_intruders), work=make_workspace(n, m, N, input_scale(model),
                                                       input_groups(model)),
        memory=spec.memory(setup), n_intruders=n_intruders,
        cooperative=np.zeros(n_intruders, dtype=np.bool_), latency_steps=0,
        warm_start=base.U)
    return loop, spec.build(setup), host


def _reset_slot(host, slot: int) -> None:
    """Forget the track and the strategy memory of ``slot`` (a different aircraft)."""
    table = host.table
    table.active[slot] = False
    table.n_detections[slot] = 0
    table.last_seen[slot] = np.nan
    table.previous_time[slot] = np.nan
    table.state_time[slot] = np.nan
    table.state[slot] = 0.0
    table.covariance[slot] = 0.0
    table.last_measurement[slot] = np.nan
    table.previous_measurement[slot] = np.nan
    host.valid[slot] = False
    slots = host.detected.shape[0]
    for value in host.memory:
        if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == slots:
            value[slot] = 0


class Companion:
    """The companion's logic, one control period per :meth:`step` (module doc).

    Parameters
    ----------
    scenario : evade.sim.Scenario, the vehicle, strategy, planner, supervisor, route
    link : evade.mavlink.link.Link, with this companion's ids
    settings : CompanionSettings
    clock : callable () -> float [s], monotonic (the link's clock)
    step_log : evade.mavlink.logs.StepLog or None
    """

    VELOCITY_STD = 1.0  # m/s, 1-sigma of an ADS-B velocity seeding a new track

    def __init__(self, scenario, link: Link, settings: CompanionSettings | None = None,
                 clock=None, step_log=None):
        from ..sim.loop import decide, perceive

        self.scenario = scenario
        self.dt = float(scenario.planner.dt)
        self.settings = (settings or CompanionSettings()).validated(self.dt)
        s = self.settings
        if link.system_id != s.system_id or link.component_id != s.component_id:
            raise ConfigError("link", "the link's ids differ from the settings' "
                                      f"({link.system_id}/{link.component_id} vs "
                                      f"{s.system_id}/{s.component_id})")
        self.link = link
        self.codec = link.codec
        self.clock = clock or link.clock
        self.step_log = step_log
        self._perceive, self._decide = perceive, decide
        self.loop, self.strategy, self.host = companion_records(scenario, s.max_aircraft)
        self.tracker = self.loop.tracker._replace(drop_after=float(s.traffic_max_age_s))
        self.vehicle = self.loop.vehicles[0]
        self.guidance = self.loop.guidances[0]
        self.model = self.loop.model
        self.pi = list(self.model.position_index)
        self.vi = list(self.model.velocity_index)
        self.cruise = float(scenario.host.cruise_speed)
        self.caution = float(scenario.supervisor.caution_radius)
        self.traffic = TrafficTable(s.max_aircraft, s.traffic_max_age_s, s.traffic_range_m,
                                    own_icao=s.own_icao)
        self.counters: Counter = Counter()
        self.fallbacks: Counter = Counter()
        self.phase = Phase.STARTING
        self.started_at: float | None = None
        # autopilot
        self.heartbeat_time = -math.inf
        self.autopilot_mode: int | None = None
        self.mission_current: int | None = None
        # own state: (reading, receive time)
        self.local = None
        self.global_fix = None
        self.attitude = None
        self.origin = s.origin
        self.origin_source = "given" if s.origin is not None else None
        self.home_up: float | None = None
        self._origin_requests = 0
        self._last_origin_request = -math.inf
        self._startup_at: float | None = None
        # route
        self.route: np.ndarray | None = None
        self.vertex_seq: list[int] = []
        self.mission = MissionDownload(link, s.target_system, s.target_component,
                                       s.command_retry_s)
        self.route_source: str | None = None
        # planning bookkeeping
        self._planning = False  # the host record holds a current plan
        self._last_index = -1
        self._new_reports: list = []
        # authority
        self._mode_request: tuple[int, float, int] | None = None  # (mode, last sent, tries)
        self._guided_confirmed = False
        self._inhibit_until_normal = False
        self._healthy_since: float | None = None
        self._consecutive_misses = 0
        self.deadline_misses = 0
        self.missed_last = False
        self.setpoints_sent = 0
        self.takeovers: list[_Handback] = []
        self._rejoin_since: float | None = None
        self._threat_icaos: set[int] = set()
        self._collision_sent: dict[int, tuple[int, float]] = {}
        self._last_heartbeat_sent = -math.inf
        self._was_ready = False
        self._stale_reported = False
        self._miss_reported = -math.inf
        self._fallback_now = 0
        # what the simulated autopilot reports (NAMED_VALUE_FLOAT, evade sitl only)
        self.sitl_min_separation: float | None = None
        self.sitl_ended = False
        self.threats: dict[int, Threat] = {}
        self.last_setpoint = None

    # ------------------------------------------------------------------------------------
    # start-up

    def warm_up(self) -> None:
        """Compile (or load from the cache) the blocks on a scratch host, before any
        period is timed."""
        from ..course import course_reference
        from ..optim.kernels import rollout_cost

        _, _, scratch = companion_records(self.scenario, self.settings.max_aircraft)
        scratch.y[:] = scratch.x0
        scratch.position[:] = scratch.y[self.pi]
        heading = -1 if self.model.heading_index is None else int(self.model.heading_index)
        course_reference(scratch.course, scratch.position, self.dt, tuple(self.pi), heading,
                         scratch.x_ref, scratch.u_ref)
        rollout_cost(self.vehicle.planning, self.guidance.normal, scratch.y, scratch.U,
                     scratch.x_ref, scratch.u_ref, scratch.predicted, scratch.valid,
                     scratch.last_plan)
        self._perceive(self.tracker, self.loop.supervisor, self.loop.settings.prediction_mode,
                       scratch, 0.0, self.dt)
        self._decide(self.loop.settings, self.loop.supervisor, self.strategy, self.guidance,
                     self.vehicle, scratch, 0)

    def _t(self, now: float) -> float:
        return now - self.started_at if self.started_at is not None else 0.0

    def _send(self, message) -> None:
        self.link.send(message)

    def _statustext(self, severity: int, text: str) -> None:
        text = text[:50]
        self._send(self.codec.statustext_encode(severity, text.encode("ascii",
                                                                             "replace")))
        logger.log(logging.WARNING if severity <= MAV_SEVERITY_WARNING else logging.INFO,
                   "STATUSTEXT %s", text)

    def _command(self, command: int, *params) -> None:
        values = list(params) + [0.0] * (7 - len(params))
        s = self.settings
        self.link.counters[f"tx_COMMAND_LONG:{command}"] += 1
        self._send(self.codec.command_long_encode(
            s.target_system, s.target_component, command, 0, *[float(v) for v in values]))

    def _startup(self, now: float) -> None:
        s = self.settings
        if self._startup_at is None and now - self.heartbeat_time < s.heartbeat_timeout_s:
            self._startup_at = now
        if self._startup_at is None:
            return
        waited = now - self._startup_at
        if self.origin is None and now - self._last_origin_request >= 1.0:
            if waited < s.startup_timeout_s:
                self._command(MAV_CMD_REQUEST_MESSAGE, MSG_ID_GPS_GLOBAL_ORIGIN)
                self._command(MAV_CMD_REQUEST_MESSAGE, MSG_ID_HOME_POSITION)
                self._last_origin_request = now
        if self.origin is None and waited >= s.startup_timeout_s:
            self._origin_from_fix()
        if self.home_up is None:
            if self.origin is not None and self.origin_source == "given" and \
                    now - self._last_origin_request >= 1.0 and waited < s.startup_timeout_s:
                self._command(MAV_CMD_REQUEST_MESSAGE, MSG_ID_HOME_POSITION)
                self._last_origin_request = now
            if waited >= s.startup_timeout_s:
                self.home_up = 0.0  # no HOME_POSITION: home at the origin
        if self.route is None:
            if s.route_source == "scenario":
                self._set_route(np.asarray(self.host.course.route, dtype=float),
                                list(range(1, self.host.course.route.shape[0] + 1)), "scenario")
            elif self.origin is not None and self.home_up is not None:
                self._mission_step(now)

    def _origin_from_fix(self) -> None:
        if self.global_fix is None or self.local is None:
            return
        fix, t_fix = self.global_fix
        local, t_local = self.local
        if abs(t_fix - t_local) > 0.2:
            return
        self.origin = convert.origin_from_fix(fix, local.position)
        self.origin_source = "derived from a fix"
        logger.info("origin derived from a fix: %s", self.origin)

    def _mission_step(self, now: float) -> None:
        d = self.mission
        if not d.finished:
            d.step(now)
            if not d.finished:
                return
        if self.route is not None:
            return
        route = d.route(self.origin, self.home_up or 0.0) if d.state == "done" else None
        if route is not None:
            self._set_route(*route, "mission")
            return
        self._statustext(MAV_SEVERITY_WARNING, "evade: no usable mission, using the "
                                               "scenario route")
        self._set_route(np.asarray(self.host.course.route, dtype=float),
                        list(range(1, self.host.course.route.shape[0] + 1)),
                        "scenario (no usable mission)")

    def _set_route(self, route, seqs, source: str) -> None:
        from ..course import make_course

        self.route = np.ascontiguousarray(route, dtype=float)
        self.vertex_seq = list(seqs)
        self.route_source = source
        self.host = self.host._replace(course=make_course(self.model, self.route, self.cruise))
        scenario_route = np.asarray(self.loop.hosts[0].course.route)
        if source == "mission" and self.route.shape == scenario_route.shape:
            gap = float(np.max(np.linalg.norm(self.route - scenario_route, axis=1)))
            if gap > 1.0:
                logger.warning("the mission differs from the scenario's route by %.1f m", gap)
        logger.info("route from the %s: %d waypoints (items %s)", source, len(seqs), seqs)

    # ------------------------------------------------------------------------------------
    # input

    def _trusted(self, source, kind) -> bool:
        s = self.settings
        system, component = source
        if system != s.target_system:
            return False
        if s.target_component in (0, component):
            return True
        return kind == "ADSB_VEHICLE" and component == MAV_COMP_ID_ADSB

    def _reject(self, kind: str, reason: str) -> None:
        self.counters["rx_rejected"] += 1
        self.link.counters[f"rx_rejected:{kind}"] += 1
        self.link.events.event(f"rx_rejected:{kind}", reason)

    def _handle(self, received, adsb: list, now: float) -> None:
        message = received.message
        kind = received.type
        if not self._trusted(received.source, kind):
            if kind == "HEARTBEAT" and received.source[0] == self.settings.target_system:
                return  # another component of this vehicle (a camera, this companion's peer)
            self.counters["rx_foreign"] += 1
            self.link.counters[f"rx_foreign:{kind}"] += 1
            if kind != "HEARTBEAT":  # other systems' heartbeats (a GCS) are normal
                self.link.events.event("rx_foreign_source", f"{kind} from system "
                                       f"{received.source[0]} component {received.source[1]}")
            return
        target_system = getattr(message, "target_system", None)
        if target_system not in (None, 0, self.settings.system_id):
            self.link.counters["rx_not_for_us"] += 1
            return
        t = received.time
        if kind == "HEARTBEAT":
            if message.autopilot == MAV_AUTOPILOT_INVALID:
                return
            self.heartbeat_time = t
            self.autopilot_mode = int(message.custom_mode) if \
                message.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
        elif kind == "LOCAL_POSITION_NED":
            value, bad = convert.read_local_position(message)
            if bad:
                return self._reject(kind, bad)
            self.local = (value, t)
        elif kind == "ATTITUDE":
            value, bad = convert.read_attitude(message)
            if bad:
                return self._reject(kind, bad)
            self.attitude = (value, t)
        elif kind == "GLOBAL_POSITION_INT":
            value, bad = convert.read_global_position(message)
            if bad:
                return self._reject(kind, bad)
            self.global_fix = (value, t)
        elif kind == "ADSB_VEHICLE":
            value, bad = convert.read_adsb_fields(message)
            if bad:
                return self._reject(kind, bad)
            adsb.append((value, t))
        elif kind == "GPS_GLOBAL_ORIGIN":
            value, bad = convert.read_origin(message)
            if bad:
                return self._reject(kind, bad)
            if self.origin is None:
                self.origin = value
                self.origin_source = "GPS_GLOBAL_ORIGIN"
        elif kind == "HOME_POSITION":
            if not all(math.isfinite(v) for v in (message.x, message.y, message.z)) or \
                    abs(message.z) > convert.MAX_LOCAL_POSITION_M:
                return self._reject(kind, "x, y, z: not finite or out of range")
            if self.home_up is None:
                self.home_up = -float(message.z)
        elif kind == "MISSION_COUNT":
            self.mission.on_count(message, now)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self.mission.on_item(message, now)
        elif kind == "MISSION_CURRENT":
            self.mission_current = int(message.seq)
        elif kind == "COMMAND_ACK":
            self._on_command_ack(message, now)
        elif kind == "NAMED_VALUE_FLOAT":
            name = message.name.decode("ascii", "replace") if isinstance(message.name, bytes) \
                else str(message.name)
            name = name.strip("\x00 ")
            if name == "EV_MINSEP" and math.isfinite(message.value):
                self.sitl_min_separation = float(message.value)
            elif name == "EV_END":
                self.sitl_ended = True
        elif kind == "STATUSTEXT":
            text = message.text.decode("ascii", "replace") if isinstance(message.text, bytes) \
                else str(message.text)
            logger.info("autopilot: %s", text.strip("\x00"))
        else:
            self.link.counters[f"rx_ignored:{kind}"] += 1

    def _on_command_ack(self, message, now) -> None:
        if message.command != MAV_CMD_DO_SET_MODE or self._mode_request is None:
            return
        if message.result != MAV_RESULT_ACCEPTED:
            mode = self._mode_request[0]
            name = COPTER_MODE_NAMES.get(mode, mode)
            self.link.events.event("mode_refused", f"DO_SET_MODE {name} refused (result "
                                                   f"{message.result})")
            if mode == COPTER_MODE_GUIDED and self.phase in COMMANDING:
                self._fallback(Fallback.COMMAND_REFUSED, now)

    # ------------------------------------------------------------------------------------
    # own state and traffic into the host record

    def _own_state(self, now: float):
        """(position (3,), velocity (3,), attitude, age [s]) or None."""
        s = self.settings
        if self.attitude is None:
            return None
        source = None
        if self.local is not None and now - self.local[1] <= s.state_max_age_s:
            source = (self.local[0].position, self.local[0].velocity, self.local[1])
        elif self.global_fix is not None and self.origin is not None:
            fix, t = self.global_fix
            p = np.asarray(convert.enu_from_geodetic(fix.lat_deg, fix.lon_deg, fix.alt_m,
                                                     self.origin.lat_deg, self.origin.lon_deg,
                                                     self.origin.alt_m), dtype=float)
            source = (p, convert.enu_from_ned3(*fix.velocity_ned), t)
        elif self.local is not None:
            source = (self.local[0].position, self.local[0].velocity, self.local[1])
        if source is None:
            return None
        age = max(now - source[2], now - self.attitude[1])
        return source[0], source[1], self.attitude[0], age, source[2]

    def _set_measured(self, own, start: float) -> None:
        position, velocity, attitude, _, t_rx = own
        lead = min(max(start - t_rx, 0.0), 0.2)
        p = position + velocity * lead
        ax, ay = convert.tilt_acceleration(attitude.roll, attitude.pitch, attitude.yaw)
        y = self.host.y
        y[self.pi] = p
        y[self.vi] = velocity
        y[6], y[7] = ax, ay
        if self.model.heading_index is not None:
            y[int(self.model.heading_index)] = attitude.yaw
        self.host.position[:] = p

    def _place_traffic(self, adsb: list, start: float) -> list:
        """Assign this period's ADS-B reports to slots; returns the assignments."""
        if self.origin is None or not adsb:
            return []
        newest = newest_per_address(adsb)
        reports = convert.traffic_in_frame([f for f, _ in newest], self.origin)
        return self.traffic.offer(list(zip(reports, [t for _, t in newest], strict=True)),
                                  self.host.position)

    def _initial_plan(self, k: int) -> None:
        """The previous plan when planning (re)starts: the course-following inputs rolled
        out from the measured state (as :func:`evade.sim.loop.begin` does)."""
        from ..course import course_reference
        from ..optim.kernels import rollout_cost

        host = self.host
        heading = -1 if self.model.heading_index is None else int(self.model.heading_index)
        course_reference(host.course, host.position, self.dt, tuple(self.pi), heading,
                         host.x_ref, host.u_ref)
        host.U[:, :] = host.u_ref
        host.valid[:] = False
        rollout_cost(self.vehicle.planning, self.guidance.normal, host.y, host.U, host.x_ref,
                     host.u_ref, host.predicted, host.valid, host.last_plan)
        host.last_plan_step[0] = k
        host.mode_state[:] = 0.0

    def _track(self, tick: Tick, assignments: list, now: float) -> None:
        """Drive the tracker to this period (module doc, step 2)."""
        from ..prediction import predict_bogeys

        host = self.host
        k = tick.index
        mode = self.loop.settings.prediction_mode
        skipped = k - self._last_index - 1 if self._last_index >= 0 else 0
        host.detected[:] = False
        if skipped > 0:
            # periods not flown (an overrun): move the tracks on without detections (the
            # constant-velocity prediction is exact over any interval; the predictions of
            # this call are overwritten below)
            self._perceive(self.tracker, self.loop.supervisor, mode, host, (k - 1) * self.dt,
                           skipped * self.dt)
        for slot in self.traffic.expire(now):
            _reset_slot(host, slot)
        seeds = []
        for a in assignments:
            if a.new:
                _reset_slot(host, a.slot)
            lead = min(max(tick.started - a.time, 0.0), 1.0)
            velocity = a.report.velocity
            host.measurements[a.slot] = a.report.position + (
                velocity * lead if velocity is not None else 0.0)
            host.detected[a.slot] = True
            if velocity is not None:
                seeds.append((a.slot, velocity))
        self._perceive(self.tracker, self.loop.supervisor, mode, host, k * self.dt, self.dt)
        seeded = False
        for slot, velocity in seeds:
            table = host.table
            if table.active[slot] and table.n_detections[slot] == 1:
                table.state[slot, 3:6] = velocity
                table.covariance[slot, 3:6, :] = 0.0
                table.covariance[slot, :, 3:6] = 0.0
                table.covariance[slot, 3:6, 3:6] = np.eye(3) * self.VELOCITY_STD ** 2
                seeded = True
        if seeded:
            predict_bogeys(mode, host.table, k * self.dt, self.dt, host.U.shape[0],
                           host.predicted, host.valid)
        self._last_index = k

    # ------------------------------------------------------------------------------------
    # threats

    def _collision_action(self, level: int) -> int:
        s = self.settings
        if level == MAV_COLLISION_THREAT_LEVEL_NONE:
            return MAV_COLLISION_ACTION_NONE
        if s.authority == "autopilot":
            if level == MAV_COLLISION_THREAT_LEVEL_HIGH:
                return AUTOPILOT_ACTIONS[s.autopilot_action]
            return MAV_COLLISION_ACTION_REPORT
        if self.phase in (Phase.AVOID, Phase.REJOIN):
            # the plan's own manoeuvre: its largest offset from the course, lateral or not
            offset = self.host.work.X[:, self.pi] - self.host.x_ref[:, self.pi]
            lateral = float(np.max(np.linalg.norm(offset[:, :2], axis=1)))
            vertical = float(np.max(np.abs(offset[:, 2])))
            return (MAV_COLLISION_ACTION_MOVE_HORIZONTALLY if lateral >= vertical
                    else MAV_COLLISION_ACTION_ASCEND_OR_DESCEND)
        return MAV_COLLISION_ACTION_REPORT

    def _report_threats(self, now: float) -> None:
        for icao, threat in self.threats.items():
            previous = self._collision_sent.get(icao)
            changed = previous is None or previous[0] != threat.level
            due = previous is not None and now - previous[1] >= 1.0
            if (changed and (previous is not None or threat.level > 0)) or \
                    (due and threat.level > 0):
                self._send(self.codec.collision_encode(
                    MAV_COLLISION_SRC_ADSB, icao, self._collision_action(threat.level),
                    threat.level, threat.time_to_closest, threat.vertical, threat.horizontal))
                self._collision_sent[icao] = (threat.level, now)
        for icao in [i for i in self._collision_sent if i not in self.threats]:
            level, _ = self._collision_sent.pop(icao)
            if level > 0:  # the aircraft is gone: clear its report
                self._send(self.codec.collision_encode(
                    MAV_COLLISION_SRC_ADSB, icao, MAV_COLLISION_ACTION_NONE,
                    MAV_COLLISION_THREAT_LEVEL_NONE, 0.0, 0.0, 0.0))

    # ------------------------------------------------------------------------------------
    # authority

    def _request_mode(self, mode: int, now: float) -> None:
        self._command(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
        self._mode_request = (mode, now, 1)

    def _service_mode_request(self, now: float) -> None:
        if self._mode_request is None:
            return
        mode, sent, tries = self._mode_request
        if self.autopilot_mode == mode:
            self._mode_request = None
            if mode == COPTER_MODE_GUIDED:
                self._guided_confirmed = True
            return
        if now - sent >= self.settings.command_retry_s:
            if tries >= 20:
                self.link.events.event("mode_unconfirmed", f"mode {mode} not confirmed")
                self._mode_request = None
                return
            self._command(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
            self._mode_request = (mode, now, tries + 1)

    def _resume_mission(self, now: float) -> int | None:
        """MISSION_SET_CURRENT to the waypoint ahead and AUTO; the resumed item."""
        if self.route is None:
            return None
        vertex = resume_waypoint(self.route, self.host.position, self.settings.resume_lead_m)
        seq = self.vertex_seq[vertex]
        s = self.settings
        self._send(self.codec.mission_set_current_encode(s.target_system,
                                                                s.target_component, seq))
        self._request_mode(COPTER_MODE_AUTO, now)
        return seq

    def _fallback(self, reason: Fallback, now: float) -> None:
        """Stop commanding (module doc: fallback)."""
        self.fallbacks[reason.name.lower()] += 1
        self._fallback_now = int(reason)
        self.link.events.event("fallback", FALLBACK_TEXT[reason])
        commanding = self.phase in COMMANDING
        self._statustext(MAV_SEVERITY_WARNING, f"evade: {FALLBACK_TEXT[reason]}, "
                         + ("back to mission" if commanding and reason not in (
                             Fallback.PILOT_OVERRIDE,) else "not commanding"))
        if commanding:
            seq = None
            self._mode_request = None
            in_guided = self._guided_confirmed or self.autopilot_mode == COPTER_MODE_GUIDED
            if reason != Fallback.PILOT_OVERRIDE and in_guided:
                seq = self._resume_mission(now)
            if self.takeovers and self.takeovers[-1].ended_by is None:
                record = self.takeovers[-1]
                record.ended_by = f"fallback: {FALLBACK_TEXT[reason]}"
                record.handback_at_s = self._t(now)
                record.resume_seq = seq
            self.phase = Phase.MONITOR
        self._healthy_since = None
        if reason in (Fallback.PILOT_OVERRIDE, Fallback.COMMAND_REFUSED):
            self._inhibit_until_normal = True
        self._guided_confirmed = False
        self._threat_icaos.clear()

    def _check_commanding(self, now: float, own) -> bool:
        """The fallback checks while commanding; True while commanding may continue."""
        s = self.settings
        if now - self.heartbeat_time > s.heartbeat_timeout_s:
            self._fallback(Fallback.LINK_LOST, now)
            return False
        if own is None or own[3] > s.state_max_age_s:
            self._fallback(Fallback.STALE_STATE, now)
            return False
        for icao in self._threat_icaos if self.phase == Phase.AVOID else ():
            slot = self.traffic.slot_of(icao)
            if slot is None or now - self.traffic.last_time[slot] > s.traffic_max_age_s:
                self._fallback(Fallback.STALE_TRAFFIC, now)
                return False
        if self._consecutive_misses >= s.miss_limit:
            self._fallback(Fallback.DEADLINE, now)
            return False
        # the modes the autopilot may be in while the companion commands: GUIDED, and AUTO
        # while the switch to GUIDED is pending or once the hand-back asked for it; any
        # other mode was chosen by the pilot (or the autopilot's failsafe): do not fight it
        mode = self.autopilot_mode
        allowed = {COPTER_MODE_GUIDED}
        if not self._guided_confirmed or self.phase == Phase.HANDBACK:
            allowed.add(COPTER_MODE_AUTO)
        if mode not in allowed:
            self._fallback(Fallback.PILOT_OVERRIDE, now)
            return False
        return True

    def _healthy(self, now: float, own) -> bool:
        s = self.settings
        ok = (own is not None and own[3] <= s.state_max_age_s
              and now - self.heartbeat_time <= s.heartbeat_timeout_s
              and self._consecutive_misses == 0)
        if not ok:
            self._healthy_since = None
            return False
        if self._healthy_since is None:
            self._healthy_since = now
        return now - self._healthy_since >= s.recover_hold_s

    def _authority(self, now: float, own, solved: bool) -> None:
        s = self.settings
        evading = self.host.mode_state[0] == 1.0
        if not evading:
            self._inhibit_until_normal = False
        high = [t for t in self.threats.values()
                if t.level == MAV_COLLISION_THREAT_LEVEL_HIGH]
        if self.phase in COMMANDING and not self._check_commanding(now, own):
            return
        if not solved:
            return
        if self.phase == Phase.MONITOR:
            healthy = self._healthy(now, own)
            if (s.authority == "companion" and evading and high and healthy
                    and not self._inhibit_until_normal
                    and self.autopilot_mode == COPTER_MODE_AUTO):
                self._take_over(now, high)
        elif self.phase == Phase.AVOID:
            self._threat_icaos.update(t.icao for t in high)
            if not evading:
                self.phase = Phase.REJOIN
                self._rejoin_since = now
        elif self.phase == Phase.REJOIN:
            if evading and high:
                self.phase = Phase.AVOID
                self._threat_icaos.update(t.icao for t in high)
            elif rejoined(self.route, self.host.position, self.host.y[self.vi], self.cruise,
                          s.rejoin_tolerance_m) or now - self._rejoin_since >= s.rejoin_timeout_s:
                self._hand_back(now)
        elif self.phase == Phase.HANDBACK:
            if evading and high:
                self.phase = Phase.AVOID
                self._threat_icaos.update(t.icao for t in high)
                self._request_mode(COPTER_MODE_GUIDED, now)
            elif self._mode_request is None:
                confirmed = self.autopilot_mode == COPTER_MODE_AUTO
                self.phase = Phase.MONITOR
                self._guided_confirmed = False
                record = self.takeovers[-1]
                record.handback_at_s = self._t(now)
                record.ended_by = "hand-back" if confirmed else "hand-back unconfirmed"
                self._statustext(MAV_SEVERITY_NOTICE if confirmed else MAV_SEVERITY_WARNING,
                                 f"evade: mission resumed at item {record.resume_seq}"
                                 if confirmed else "evade: AUTO not confirmed, stopped")

    def _take_over(self, now: float, high: list[Threat]) -> None:
        threat = min(high, key=lambda t: t.range)
        label = self.traffic.callsign[threat.slot] or f"{threat.icao:06X}"
        self.phase = Phase.AVOID
        self._threat_icaos = {t.icao for t in high}
        self._guided_confirmed = False
        self.takeovers.append(_Handback(takeover_at_s=self._t(now), threat=label))
        self._request_mode(COPTER_MODE_GUIDED, now)
        self._statustext(MAV_SEVERITY_NOTICE, f"evade: avoiding {label}")

    def _hand_back(self, now: float) -> None:
        self.phase = Phase.HANDBACK
        seq = self._resume_mission(now)
        self.takeovers[-1].resume_seq = seq
        self._threat_icaos.clear()

    def _send_setpoint(self) -> None:
        X = self.host.work.X
        heading = None if self.model.heading_index is None else int(self.model.heading_index)
        sp = convert.setpoint_from_plan(X, self.pi, self.vi, heading, self.dt,
                                        self.settings.setpoint_lead)
        s = self.settings
        boot_ms = int(self._t(self.clock()) * 1e3) & 0xFFFFFFFF
        self._send(self.codec.set_position_target_local_ned_encode(
            boot_ms, s.target_system, s.target_component, sp.frame, sp.type_mask,
            *sp.position, *sp.velocity, *sp.acceleration, sp.yaw, 0.0))
        self.setpoints_sent += 1
        self.last_setpoint = sp

    def _heartbeat(self, now: float, ready: bool) -> None:
        if now - self._last_heartbeat_sent < 1.0 and ready == self._was_ready:
            return
        status = MAV_STATE_ACTIVE if ready else MAV_STATE_STANDBY
        self._send(self.codec.heartbeat_encode(MAV_TYPE_ONBOARD_CONTROLLER,
                                                      MAV_AUTOPILOT_INVALID, 0, 0, status, 3))
        self._last_heartbeat_sent = now

    # ------------------------------------------------------------------------------------
    # the period

    def step(self, tick: Tick) -> None:
        """Fly one control period (module doc)."""
        now = self.clock()
        if self.started_at is None:
            self.started_at = tick.scheduled
        s = self.settings
        self.missed_last = False
        self._fallback_now = 0
        rejected_before = self.counters["rx_rejected"]
        adsb: list = []
        for received in self.link.poll(s.max_messages):
            self._handle(received, adsb, now)
        self._startup(now)
        self._service_mode_request(now)
        own = self._own_state(now)
        fresh = own is not None and own[3] <= s.state_max_age_s
        linked = now - self.heartbeat_time <= s.heartbeat_timeout_s
        ready = (self.origin is not None and self.route is not None and fresh and linked)
        if own is not None:
            self._set_measured(own, tick.started)
        assignments = self._place_traffic(adsb, tick.started)
        solved = False
        if self.origin is not None:
            self._track(tick, assignments, now)
        if ready:
            if self.phase == Phase.STARTING:
                self.phase = Phase.MONITOR
            if not self._planning:
                self._initial_plan(tick.index)
                self._planning = True
            self._decide(self.loop.settings, self.loop.supervisor, self.strategy,
                         self.guidance, self.vehicle, self.host, tick.index)
            solved = True
            self.missed_last = self.clock() - tick.scheduled > s.deadline_s
            if self.missed_last:
                self.deadline_misses += 1
                self._consecutive_misses += 1
                self.link.events.event("deadline_missed", f"period {tick.index}: "
                                       f"{(self.clock() - tick.scheduled) * 1e3:.1f} ms")
                if self.phase not in COMMANDING and now - self._miss_reported > 10.0:
                    self._statustext(MAV_SEVERITY_WARNING, "evade: deadline missed")
                    self._miss_reported = now
            else:
                self._consecutive_misses = 0
            self.threats = assess_threats(self.host, self.traffic.icao, self.pi, self.vi,
                                          self.dt, self.caution)
            self._stale_reported = False
        else:
            self._planning = False  # re-plan from the measurement when ready again
            self.threats = {}
            if self._was_ready and not self._stale_reported:
                self._statustext(MAV_SEVERITY_WARNING, "evade: own state or link stale, "
                                                       "not commanding")
                self._stale_reported = True
        self._authority(now, own, solved)
        sent = False
        if self.phase in COMMANDING and solved and not self.missed_last:
            self._send_setpoint()
            sent = True
        if solved:
            self._report_threats(now)
            self._cpa_bookkeeping(now)
        self._heartbeat(now, ready)
        self._was_ready = ready
        if self.step_log is not None:
            self._log(tick, now, own, sent, rejected_before)

    def _cpa_bookkeeping(self, now: float) -> None:
        if not self.takeovers or self.takeovers[-1].ended_by is not None:
            return
        record = self.takeovers[-1]
        for threat in self.threats.values():
            if threat.range < record.cpa_range_m:
                record.cpa_range_m = threat.range
                record.cpa_at_s = self._t(now)

    def _log(self, tick: Tick, now: float, own, sent: bool, rejected_before: int) -> None:
        host = self.host
        y = host.y
        sp = {}
        if sent and self.last_setpoint is not None:
            sp_ = self.last_setpoint
            p = convert.enu_from_ned3(*sp_.position)
            v = convert.enu_from_ned3(*sp_.velocity)
            a = convert.enu_from_ned3(*sp_.acceleration)
            sp = {"sp_x_m": p[0], "sp_y_m": p[1], "sp_z_m": p[2], "sp_vx_m_s": v[0],
                  "sp_vy_m_s": v[1], "sp_vz_m_s": v[2], "sp_ax_m_s2": a[0], "sp_ay_m_s2": a[1],
                  "sp_az_m_s2": a[2], "sp_psi_rad": convert.heading_from_yaw_ned(sp_.yaw)}
        ranges = [t.range for t in self.threats.values()]
        self.step_log.append(
            time_s=self._t(tick.scheduled), period=tick.index, phase=int(self.phase),
            mode=int(host.mode_state[0]), critical=bool(host.mode_state[1] == 1.0),
            alert=int(host.report[0]), autopilot_mode=-1 if self.autopilot_mode is None
            else self.autopilot_mode, x_m=y[self.pi[0]], y_m=y[self.pi[1]], z_m=y[self.pi[2]],
            vx_m_s=y[self.vi[0]], vy_m_s=y[self.vi[1]], vz_m_s=y[self.vi[2]],
            psi_rad=y[8] if y.shape[0] > 8 else np.nan,
            state_age_s=own[3] if own is not None else np.nan, tracked=self.traffic.tracked,
            threat_level=max([t.level for t in self.threats.values()], default=0),
            nearest_range_m=min(ranges) if ranges else np.nan,
            predicted_separation_m=host.period[0], plan_separation_m=host.period[1],
            setpoint_sent=sent, compute_s=self.clock() - tick.started,
            lateness_s=tick.started - tick.scheduled, deadline_missed=self.missed_last,
            fallback=self._fallback_now, rx_messages=self.link.last_poll_messages,
            rx_rejected=self.counters["rx_rejected"] - rejected_before,
            solve_time_s=host.report[5], iterations=int(host.report[2]), **sp)

    # ------------------------------------------------------------------------------------
    # the result

    def summary(self) -> dict:
        """What the run did (the ``--json`` of ``evade mavlink``; module doc)."""
        collision = None
        if self.sitl_min_separation is not None:
            collision = self.sitl_min_separation < float(self.scenario.collision_radius)
        handbacks = []
        for record in self.takeovers:
            entry = asdict(record)
            entry["cpa_range_m"] = None if not math.isfinite(record.cpa_range_m) \
                else record.cpa_range_m
            entry["handback_s"] = (record.handback_at_s - record.cpa_at_s
                                   if record.handback_at_s is not None
                                   and record.cpa_at_s is not None else None)
            handbacks.append(entry)
        first = next((h for h in handbacks if h["ended_by"] == "hand-back"), None)
        return {
            "scenario": self.scenario.name,
            "authority": self.settings.authority,
            "min_separation_m": self.sitl_min_separation,
            "collision": collision,
            "deadline_misses": self.deadline_misses,
            "setpoints_sent": self.setpoints_sent,
            "handback_s": first["handback_s"] if first else None,
            "takeovers": len(self.takeovers),
            "handbacks": handbacks,
            "fallbacks": dict(self.fallbacks),
            "phase": self.phase.name,
            "autopilot_heard": math.isfinite(self.heartbeat_time),
            "origin": None if self.origin is None else asdict(self.origin),
            "origin_source": self.origin_source,
            "route_source": getattr(self, "route_source", None),
            "route_items": self.vertex_seq,
            "tracked_aircraft": self.traffic.tracked,
            "counters": {**dict(self.link.counters), **dict(self.traffic.counters),
                         **dict(self.counters)},
        }
