"""Build the closed loop from a :class:`Scenario`, fly it, return a result object."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from ..control import cached_tracking_gain
from ..cost import build_cost
from ..course import load_track, make_course, straight_route, track_course
from ..errors import ConfigError
from ..frames import heading_from_compass_deg
from ..optim.kernels import STATUS_TIME_BUDGET, make_workspace
from ..optim.solver import default_settings, input_groups, input_scale, resolve_solver
from ..prediction import PREDICT_EQ9, PREDICT_KALMAN
from ..profiles import resolve as resolve_profile
from ..sensing import sensor_profile
from ..supervisor import (
    MODE_NAMES,
    ModeCosts,
    default_supervisor_params,
)
from ..tracking import default_tracker_params, new_track_table
from ..vehicles.plant import MatchedPlant
from .loop import (
    END_COLLISION,
    END_REASONS,
    STATUS_DONE,
    STATUS_END,
    Guidance,
    LoopSettings,
    Traffic,
    Vehicle,
    begin,
    fly,
    host_ref,
    make_host_state,
    make_world,
    step_period,
)
from .metrics import compute_metrics
from .recording import (
    SERIES,
    Recorder,
    allocate_recorder,
    dimensions,
    host_view,
    recorder_ref,
    step_table,
)
from .scenario import Scenario
from .validation import check_arguments, check_bogeys, check_hosts, check_memory


def bogey_initial_states(scenario: Scenario, host_start, course_heading: float):
    """Start positions (B, 3) [m] and velocities (B, 3) [m/s] of the scenario's bogeys.

    The unavoided host flies its course at cruise speed; each bogey is placed so
    that, unavoided, it would pass at ``offset_m`` (horizontal, + = host's left)
    and ``vertical_offset_m`` from the host, ``start_range_m`` away at t = 0.
    """
    host_start = np.asarray(host_start, dtype=float)
    course = np.array([math.cos(course_heading), math.sin(course_heading), 0.0])
    left = np.array([-course[1], course[0], 0.0])
    host_velocity = scenario.host.cruise_speed * course
    starts, velocities = [], []
    for bogey in scenario.bogeys:
        if bogey.recorded:  # the record decides; the table builder ignores these
            starts.append(np.zeros(3))
            velocities.append(np.zeros(3))
            continue
        angle = math.radians(bogey.incident_angle_deg)
        reverse = -course
        direction = np.array([
            math.cos(angle) * reverse[0] - math.sin(angle) * reverse[1],
            math.sin(angle) * reverse[0] + math.cos(angle) * reverse[1],
            0.0,
        ])
        velocity = bogey.speed * direction
        relative = velocity - host_velocity
        closing = float(np.linalg.norm(relative))
        if closing < 1e-9:
            # no relative motion: the bogey simply sits at its offset ahead
            unit = course
        else:
            unit = relative / closing
        # horizontal miss vector perpendicular to the relative velocity, then height
        perpendicular = np.array([-unit[1], unit[0], 0.0])
        if float(perpendicular @ left) < 0:
            perpendicular = -perpendicular
        miss = bogey.offset_m * perpendicular + np.array([0.0, 0.0, bogey.vertical_offset_m])
        along = math.sqrt(bogey.start_range_m**2 - float(miss @ miss))
        relative_start = miss - along * unit
        starts.append(host_start + relative_start)
        velocities.append(velocity)
    shape = (len(starts), 3)
    return (np.array(starts, dtype=float).reshape(shape),
            np.array(velocities, dtype=float).reshape(shape))


class SimulationResult:
    """Time series and metrics of one closed-loop run (one host's view).

    Every series of :data:`evade.sim.recording.SERIES` is an attribute, trimmed
    to the steps flown (``time`` (S+1,), ``command`` (S, m), ...); the plan
    series (``plans``, ``plan_inputs``, ``plan_start``, ``plan_reference``,
    ``predicted``) are None unless plans were recorded. Derived, in the
    project frame: ``host_position`` / ``host_velocity`` (S+1, 3) [m, m/s] (truth),
    ``bogey_position`` (S+1, I, 3) [m], the host's intruders (the other hosts,
    then the bogeys), and ``route`` (W, 3) [m]. ``hosts`` lists every host's
    result of a fleet (host 0 first).
    """

    def __init__(self, scenario, metrics, series: dict, *, model, route, host_position,
                 host_velocity, intruder_position, record_plans: bool, strategy: str):
        self.scenario = scenario
        self.metrics = metrics
        self.series = series
        self.model = model
        self.route = route
        self.host_position = host_position
        self.host_velocity = host_velocity
        self.bogey_position = intruder_position
        self.record_plans = record_plans
        self.strategy = strategy
        self.hosts: list = []
        self.extra: dict = {}

    def __getattr__(self, name):
        series = self.__dict__.get("series")
        if series is None or name not in series:
            raise AttributeError(name)
        if name in _PLAN_SERIES and not self.__dict__.get("record_plans"):
            return None
        return series[name]

    @property
    def mode_names(self) -> list[str]:
        return [MODE_NAMES[int(m)] for m in self.mode]

    def without_plans(self) -> SimulationResult:
        """A shallow copy that shows no recorded plans (figures draw none)."""
        import copy

        bare = copy.copy(self)
        bare.record_plans = False
        return bare

    def to_table(self):
        """The per-period series as a ``pyarrow.Table`` (one row per control period;
        columns from :func:`evade.sim.recording.step_table`)."""
        arrays = dict(self.series)
        arrays["bogey_position"] = self.bogey_position
        return step_table(arrays, self.model, MODE_NAMES)

    def to_dataframe(self):
        """The time series as a pandas DataFrame."""
        return self.to_table().to_pandas()


_PLAN_SERIES = frozenset({"plans", "plan_inputs", "plan_start", "plan_reference", "predicted"})


def terrain_array(scenario: Scenario) -> np.ndarray:
    """The scenario's hills as the (K, 4) array of :class:`evade.cost.CostParams`."""
    return np.asarray(scenario.terrain.hills, dtype=float).reshape(-1, 4)


def buildings_array(scenario: Scenario) -> np.ndarray:
    """The scenario's buildings as the (M, 7) array of :class:`evade.cost.CostParams`."""
    return np.asarray([b.as_row() for b in scenario.buildings], dtype=float).reshape(-1, 7)


def ground_height(hills, x, y):
    """Ground height [m] at arrays ``x``, ``y`` [m] (numpy twin of the compiled kernel)."""
    x = np.asarray(x, dtype=float)
    h = np.zeros_like(x)
    for hx, hy, height, width in np.asarray(hills, dtype=float).reshape(-1, 4):
        h += height * np.exp(-0.5 * ((x - hx) ** 2 + (np.asarray(y) - hy) ** 2) / width**2)
    return h


def building_clearance(buildings, positions):
    """Distance [m] from positions (..., 3) to the nearest building (inf with none)."""
    positions = np.asarray(positions, dtype=float)
    best = np.full(positions.shape[:-1], np.inf)
    for kind, cx, cy, base, a, b, height in np.asarray(buildings, dtype=float).reshape(-1, 7):
        rx, ry, z = positions[..., 0] - cx, positions[..., 1] - cy, positions[..., 2]
        dz = np.maximum(base - z, 0) + np.minimum(base + height - z, 0)
        if kind == 0.0:
            dx = np.maximum(np.abs(rx) - a, 0)
            dy = np.maximum(np.abs(ry) - b, 0)
            d = np.sqrt(dx**2 + dy**2 + dz**2)
        else:
            d = np.hypot(np.maximum(np.hypot(rx, ry) - a, 0), dz)
        best = np.minimum(best, d)
    return best


MIN_BOGEY_CLEARANCE = 1.0  # m: a bogey whose path comes nearer the ground is rejected


def _check_bogeys_clear_terrain(scenario, truth) -> None:
    """ConfigError naming the bogey whose true path comes within 1 m of the ground
    (flat or hilly) at any sample."""
    hills = terrain_array(scenario)
    for l in range(truth.shape[1]):
        track = truth[:, l, :3]
        clearance = track[:, 2] - ground_height(hills, track[:, 0], track[:, 1])
        low = float(clearance.min())
        if low < MIN_BOGEY_CLEARANCE:
            k = int(np.argmin(clearance))
            raise ConfigError(f"bogeys.{l}", f"its path comes {low:.1f} m from the ground at "
                              f"t = {k * scenario.planner.dt:.2f} s (it must stay "
                              f"{MIN_BOGEY_CLEARANCE:g} m above it); raise vertical_offset_m "
                              "or the host's altitude")


def bogey_truth(scenario: Scenario, starts, velocities, n_steps: int) -> np.ndarray:
    """(S+1, B, 6) true positions [m] and velocities [m/s] of the bogeys at every sample,
    from their initial states and motions (:func:`evade.traffic.motion.truth_table`)."""
    from ..traffic.motion import truth_table

    times = np.arange(n_steps + 1) * float(scenario.planner.dt)
    return truth_table(starts, velocities, [b.motion for b in scenario.bogeys], times)


def _course(host, hills=None):
    """Route (W, 3) [m] and initial course heading [rad] of one host.

    A straight leg starts ``altitude`` above the ground at its start point.
    """
    if host.waypoints is not None:
        route = np.asarray(host.waypoints, dtype=float)
        first_leg = route[1] - route[0]
        heading = math.atan2(first_leg[1], first_leg[0])
        return route, heading
    heading = float(heading_from_compass_deg(host.course_deg))
    ground = 0.0 if hills is None else float(ground_height(hills, *host.start_xy))
    start = [host.start_xy[0], host.start_xy[1], host.altitude + ground]
    return straight_route(start, heading, host.route_length), heading


# --- host.track: time-parameterised courses (evade.course.track_course) ---------------
def _timed_courses(models, host_specs, planner, n_steps: int) -> list:
    """The timed :class:`~evade.course.Course` of every host flying a recorded ``track``
    (None for a host on a leg or waypoints); ``models``: each host's planning model."""
    out = []
    for h, (spec, model) in enumerate(zip(host_specs, models, strict=True)):
        if spec.track is None:
            out.append(None)
            continue
        field = "host.track" if h == 0 else f"hosts.{h - 1}.track"
        out.append(track_course(model, load_track(spec.track, field), dt=planner.dt,
                                n_steps=max(n_steps, 1), horizon=planner.horizon, field=field))
    return out


def _track_velocity(model, course) -> np.ndarray:
    """The velocity (3,) [m/s] at the start of a timed course."""
    return np.asarray(course.timed_states[0, list(model.velocity_index)], dtype=float)


def _track_start(model, course):
    """Route (W, 3) [m] and initial course heading [rad] of a timed course."""
    velocity = _track_velocity(model, course)
    if math.hypot(velocity[0], velocity[1]) > 1e-9:
        heading = math.atan2(velocity[1], velocity[0])
    else:
        leg = course.route[1] - course.route[0]
        heading = math.atan2(leg[1], leg[0])
    return course.route, heading
# --- end host.track -------------------------------------------------------------------


@dataclass
class Loop:
    """Everything the compiled loop needs for one run (built by :func:`build_loop`)."""

    settings: LoopSettings
    vehicles: tuple
    guidances: tuple
    strategies: tuple
    supervisor: object
    sensor: object
    tracker: object
    wind: np.ndarray
    traffic: Traffic
    hosts: tuple  # HostState of each host (what Python reads)
    world: object
    rec: Recorder
    model: object  # planning model of host 0
    strategy: str
    record_plans: bool
    mode_costs: tuple  # ModeCosts of each host

    @cached_property
    def host_refs(self) -> tuple:
        """The :class:`~evade.sim.loop.HostRef` of each host: the same arrays, as the
        kernels get them."""
        return tuple(host_ref(host) for host in self.hosts)

    @cached_property
    def rec_ref(self):
        """The :class:`~evade.sim.recording.RecorderRef` of ``rec`` (the same arrays)."""
        return recorder_ref(self.rec)

    def kernel_args(self) -> tuple:
        """The positional arguments of :func:`evade.sim.loop.fly`."""
        return (self.settings, self.vehicles, self.guidances, self.strategies, self.supervisor,
                self.sensor, self.tracker, self.wind, self.traffic, self.host_refs,
                self.world, self.rec_ref)

    @property
    def costs(self):
        """The mode cost records of host 0 (:class:`ModeCosts`)."""
        return self.mode_costs[0]


def _host_vehicle(scenario: Scenario, spec):
    """The planning model and plant of one host (its ``vehicle`` profile)."""
    from ..vehicles.presets import vehicle_profile

    profile = vehicle_profile(spec.vehicle)
    model = profile.planning_model(dt=scenario.planner.dt)
    if scenario.plant.kind == "matched":
        return profile, model, MatchedPlant(planning=model)
    return profile, model, profile.plant(model, substeps=scenario.plant.substeps)


def _mode_costs(scenario: Scenario, vehicle_profile, model, behaviour, hills, buildings):
    """The NORMAL, EVASION and critical cost records of eq. (5) for one vehicle."""
    planner = scenario.planner
    radius = planner.proximity_radius if planner.proximity == "within" else 0.0
    grown = behaviour["grown"]
    normal = vehicle_profile.cost_weights("normal").replace(
        proximity_radius=radius, **scenario.normal_weights.overrides())
    shaped = {}
    if behaviour["volume_shaped"]:
        shaped = dict(volume_extent=(grown.horizontal_m, grown.vertical_m),
                      volume_power=float(behaviour["volume_power"]),
                      inflation=float(behaviour["inflation"]),
                      sphere_weight=float(behaviour["sphere_weight"]))
    evasion = vehicle_profile.cost_weights("evasion")
    position = dict(vehicle_profile.evasion_weights).get("position",
                                                         tuple(behaviour["evasion_position"]))
    evasion = evasion.replace(**{"proximity_radius": radius, "position": tuple(position),
                                 **shaped, **scenario.evasion_weights.overrides()})
    critical = evasion.replace(
        proximity_gain=evasion.proximity_gain * float(behaviour["critical_gain_factor"]))
    return ModeCosts(*(build_cost(model, w, hills=hills, buildings=buildings)
                       for w in (normal, evasion, critical)))


def _supervisor_params(scenario: Scenario, model, behaviour, costs):
    """The mode supervisor's thresholds (Fig. 2) and the profile's rules."""
    sup = scenario.supervisor
    rules = {}
    if behaviour["volume_shaped"]:
        grown = behaviour["grown"]
        rules = dict(volume_radius=grown.horizontal_m, volume_height=grown.vertical_m,
                     inflation=float(behaviour["inflation"]),
                     alert_time=float(behaviour["alert_time_s"]),
                     vertical_tie=1.0 if behaviour["vertical_tie"] else 0.0,
                     tie_vertical_offset=float(behaviour["tie_vertical_offset"]),
                     tie_climb=float(behaviour["tie_climb"]),
                     climb_input=float(-1 if model.climb_input is None else model.climb_input),
                     altitude_floor=float(costs.evasion.altitude_floor),
                     settle_detections=float(behaviour["settle_detections"]),
                     settle_velocity_std=float(behaviour["settle_velocity_std"]),
                     tie_release=float(behaviour["tie_release_m"]),
                     escape_directions=float(behaviour["escape_directions"]),
                     keep_escape_sense=1.0 if behaviour["keep_escape_sense"] else 0.0)
    return default_supervisor_params(
        caution_radius=sup.caution_radius, safety_radius=sup.safety_radius,
        release_margin=sup.release_margin, release_hold=sup.release_hold,
        critical_gain_factor=float(behaviour["critical_gain_factor"]),
        tie_tolerance=sup.tie_tolerance, tie_accel=sup.tie_accel, tie_offset=sup.tie_offset,
        standoff_progress=sup.standoff_progress, standoff_offset=sup.standoff_offset, **rules)


def _sensing(scenario: Scenario):
    """The sensor and tracker records (the ADS-B profile brings the tracker that suits it)."""
    spec = scenario.sensor
    overrides = {"detection_probability": spec.detection_probability}
    if spec.max_range is not None:
        overrides["max_range"] = spec.max_range
    tracker = default_tracker_params()._replace(drop_after=float(spec.track_drop_after_s))
    if spec.profile == "adsb":
        from ..sensing import adsb_sensor, nacp_horizontal_std
        from ..vehicles.presets import ADSB_TRACKER

        nacp = 9 if spec.nacp is None else spec.nacp
        sensor = adsb_sensor(nacp, latency=spec.latency_s,
                             update_period=1.0 if spec.update_period_s is None
                             else spec.update_period_s,
                             max_range=overrides.get("max_range", adsb_sensor().max_range),
                             detection_probability=spec.detection_probability)
        tracker = tracker._replace(**{**dict(ADSB_TRACKER),
                                      "measurement_std": nacp_horizontal_std(nacp)})
        if "track_drop_after_s" in spec.model_fields_set:
            tracker = tracker._replace(drop_after=float(spec.track_drop_after_s))
        return sensor, tracker
    for name in ("nacp", "latency_s", "update_period_s"):
        if getattr(spec, name) is not None:
            raise ConfigError(f"sensor.{name}", "applies to the adsb profile only")
    sensor = sensor_profile(spec.profile, noise_std=spec.noise_std, **overrides)
    if spec.noise_std > 0:
        tracker = tracker._replace(measurement_std=spec.noise_std)
    return sensor, tracker


def check_flyable(scenario: Scenario) -> None:
    """Raise the :class:`~evade.errors.ConfigError` that a flight of ``scenario`` would
    raise for a physically impossible set-up (a host above its admissible speed or below
    the ground, a bogey beyond its limits, a run beyond the memory budget:
    :mod:`evade.sim.validation`), so that a campaign or a sweep of such flights is refused
    before it starts. Builds the loop once (about 2 ms) and drops it."""
    build_loop(scenario)


def build_loop(scenario: Scenario, record_plans: bool = False) -> Loop:
    """Everything :func:`evade.sim.loop.fly` needs, from a validated scenario.

    Host 0 is ``scenario.host``; ``scenario.hosts`` follow, each with its own vehicle
    (``host.vehicle``), costs and eq. (7) gain (designed at its own trim). The bogeys'
    geometry is relative to host 0.
    """
    from ..sensing import new_truth_history
    from ..strategies import StrategySetup, get_strategy

    check_arguments(scenario, record_plans)
    record_plans = bool(record_plans)
    planner = scenario.planner
    host_specs = [scenario.host, *scenario.hosts]
    hills, buildings = terrain_array(scenario), buildings_array(scenario)
    host_vehicles = [_host_vehicle(scenario, spec_h) for spec_h in host_specs]
    n_steps = int(round(scenario.duration_s / planner.dt))
    timed = _timed_courses([model for _, model, _ in host_vehicles], host_specs, planner,
                           n_steps)  # host.track, else None
    routes, headings = zip(*(_course(h, hills) if c is None else _track_start(v[1], c)
                             for h, c, v in zip(host_specs, timed, host_vehicles, strict=True)),
                           strict=True)
    check_hosts(scenario, [model for _, model, _ in host_vehicles], host_vehicles[0][2],
                routes, hills, buildings)
    check_memory(scenario, host_vehicles[0][1], host_vehicles[0][2], n_steps, record_plans)
    behaviour = resolve_profile(scenario)
    sensor, tracker = _sensing(scenario)
    if behaviour["track_vertical_velocity_std"] is not None:
        tracker = tracker._replace(
            initial_vertical_velocity_std=float(behaviour["track_vertical_velocity_std"]))
    starts, velocities = bogey_initial_states(scenario, routes[0][0], headings[0])
    truth = bogey_truth(scenario, starts, velocities, n_steps)
    check_bogeys(scenario, routes, truth)
    _check_bogeys_clear_terrain(scenario, truth)
    N = planner.horizon
    coordination = scenario.coordination
    strategy_name = scenario.strategy if scenario.avoidance else "none"
    spec = get_strategy(strategy_name)
    settings = LoopSettings(
        dt=float(planner.dt), n_steps=n_steps,
        prediction_mode=PREDICT_KALMAN if planner.prediction == "kalman" else PREDICT_EQ9,
        plan_from_plan=planner.plan_from == "plan", reset_distance=2.0,
        reference_from_plan=behaviour["reference_from"] == "plan",
        collision_radius=float(scenario.collision_radius), seed=int(scenario.seed),
        stop_at_destination=True, avoidance=bool(spec.uses_supervisor),
        stop_at_collision=bool(scenario.stop_at_collision),
        centralized=coordination.mode == "centralized",
        latency_steps=int(round(coordination.latency_s / planner.dt)),
        loss_probability=float(coordination.loss_probability))
    solver = default_settings(max_iterations=planner.max_iterations,
                              tolerance=planner.tolerance,
                              cost_tolerance=planner.cost_tolerance,
                              time_budget=planner.time_budget_ms * 1e-3,
                              preconditioner=resolve_solver(
                                  planner.solver, planner.preconditioner, N)[1])
    H, B = len(host_specs), len(scenario.bogeys)
    I = H - 1 + B
    vehicles, guidances, strategies, hosts, all_costs = [], [], [], [], []
    supervisor = None
    for h, (spec_h, route, (profile_h, model, plant)) in enumerate(
            zip(host_specs, routes, host_vehicles, strict=True)):
        costs = _mode_costs(scenario, profile_h, model, behaviour, hills, buildings)
        if supervisor is None:  # one supervisor for the fleet (host 0's model and floor)
            supervisor = _supervisor_params(scenario, model, behaviour, costs)
        if timed[h] is None:
            direction = (route[1] - route[0]) / np.linalg.norm(route[1] - route[0])
            y0, u0 = model.trim(route[0], spec_h.cruise_speed * direction)
            start_velocity = spec_h.cruise_speed * direction
        else:  # on the track, at its velocity
            y0, u0 = timed[h].timed_states[0].copy(), timed[h].timed_inputs[0].copy()
            start_velocity = _track_velocity(model, timed[h])
        gain = cached_tracking_gain(plant, start_velocity, route[0])
        planning = model.params
        if planner.horizontal_only:
            planning = planning._replace(max_climb=0.0, max_descent=0.0)
        heading = -1 if model.heading_index is None else int(model.heading_index)
        vehicle = Vehicle(planning=planning, saturation=model.params, plant=plant.params,
                          gain=np.ascontiguousarray(gain),
                          position_index=tuple(model.position_index),
                          velocity_index=tuple(model.velocity_index),
                          heading_index=heading, accel_inputs=tuple(model.accel_inputs))
        setup = StrategySetup(scenario=scenario, host=h, model=model, costs=costs,
                              supervisor=supervisor, solver=solver, n_intruders=I,
                              horizon=N, dt=float(planner.dt))
        cooperative = np.zeros(I, dtype=np.bool_)
        cooperative[:H - 1] = True  # the other hosts run the same strategy
        n, m = model.n_states, model.n_inputs
        vehicles.append(vehicle)
        all_costs.append(costs)
        guidances.append(Guidance(normal=costs.normal, solver=solver))
        strategies.append(spec.build(setup))
        hosts.append(make_host_state(
            plant_state=plant.lift(y0), n_states=n, n_inputs=m, horizon=N,
            course=(make_course(model, route, spec_h.cruise_speed) if timed[h] is None
                    else timed[h]),
            table=new_track_table(I), work=make_workspace(n, m, N, input_scale(model),
                                                       input_groups(model)),
            memory=spec.memory(setup), n_intruders=I, cooperative=cooperative,
            latency_steps=settings.latency_steps, warm_start=np.tile(u0, (N, 1)),
            history=new_truth_history(I, sensor, float(planner.dt))))
        if h == 0:
            first_model, first_plant = model, plant
    sizes = dimensions(hosts=H, steps=n_steps, intruders=I, bogeys=B, horizon=N,
                       states=first_model.n_states, inputs=first_model.n_inputs,
                       plant_states=first_plant.n_states, record_plans=record_plans)
    return Loop(settings=settings, vehicles=tuple(vehicles), guidances=tuple(guidances),
                strategies=tuple(strategies), supervisor=supervisor, sensor=sensor,
                tracker=tracker, wind=np.asarray(scenario.plant.wind, dtype=float),
                traffic=Traffic(truth=np.ascontiguousarray(truth)),
                hosts=tuple(hosts), world=make_world(H, B), rec=allocate_recorder(sizes),
                model=first_model, strategy=strategy_name, record_plans=record_plans,
                mode_costs=tuple(all_costs))


def _results(scenario: Scenario, loop: Loop, steps: int, end: int) -> SimulationResult:
    """Host 0's result (with every host's in ``.hosts``) from a flown loop."""
    rec = loop.rec
    model = loop.model
    S = int(steps)
    H = rec.measured.shape[0]
    pi = list(model.position_index)
    vi = list(model.velocity_index)
    hosts_xyz = rec.measured[:, :S + 1][:, :, pi]
    bogeys_xyz = rec.bogey_position[:S + 1]
    wall = rec.step_time[:S]
    hills = loop.guidances[0].normal.hills
    buildings = loop.guidances[0].normal.buildings
    results = []
    for h in range(H):
        others = [hosts_xyz[o] for o in range(H) if o != h]
        intruders = np.concatenate(
            [np.stack(others, axis=1), bogeys_xyz], axis=1) if others else bogeys_xyz
        series = host_view(rec, h, S)
        metrics = compute_metrics(
            series["time"], hosts_xyz[h], intruders, series["course_deviation"],
            series["command"], series["mode"], series["tie_break"], series["solve_time"],
            series["iterations"], wall, scenario.collision_radius, END_REASONS[int(end)],
            scenario.planner.dt, plan_separation=series["plan_separation"],
            alert=series["alert"])
        metrics = replace(
            metrics,
            terrain_clearance_m=float(np.min(hosts_xyz[h][:, 2] - ground_height(
                hills, hosts_xyz[h][:, 0], hosts_xyz[h][:, 1]))),
            obstacle_clearance_m=float(np.min(building_clearance(buildings, hosts_xyz[h]))),
            strategy_us_mean=float(np.mean(series["strategy_time"]) * 1e6) if S else math.nan,
            deadline_misses=int(np.count_nonzero(series["solver_status"] == STATUS_TIME_BUDGET)),
            fallbacks=int(np.count_nonzero(series["fallback"])))
        results.append(SimulationResult(
            scenario, metrics, series, model=model, route=loop.hosts[h].course.route,
            host_position=hosts_xyz[h], host_velocity=rec.measured[h, :S + 1][:, vi],
            intruder_position=intruders, record_plans=loop.record_plans,
            strategy=loop.strategy))
    first = results[0]
    first.hosts = results
    return first


def simulate(scenario: Scenario, record_plans: bool = False) -> SimulationResult:
    """Fly ``scenario`` in closed loop (Fig. 1) and return host 0's result.

    With several hosts, ``result.hosts`` holds one result per host (host 0
    first); each host's ``bogey_position`` and ``separation`` are those of its
    intruders (the other hosts, then the bogeys).
    """
    loop = build_loop(scenario, record_plans)
    steps, end = fly(*loop.kernel_args())
    return _results(scenario, loop, steps, end)


class Simulation:
    """The closed loop one period at a time, for users who drive it themselves.

    In the manner of Gymnasium: ``reset(seed)`` starts the run and returns the
    first observation; each ``step()`` flies one control period for every host
    (sense, perceive, decide, control, plant: the same compiled blocks as
    :func:`simulate`) and returns ``(observation, record, terminated, truncated,
    info)``; ``result()`` gives the :class:`SimulationResult` of the periods
    flown so far. The observation holds the truth and each host's view of it
    (all arrays are copies, SI units, project frame):

    ``time`` [s]; ``host_position`` / ``host_velocity`` (H, 3); ``intruder_position``
    / ``intruder_velocity`` (B, 3) of the bogeys; ``mode`` (H,); ``tracked`` (H, I);
    ``predicted`` (H, I, N+1, 5): x, y, z [m] and the 1-sigma horizontal and vertical
    spreads [m] of each prediction; ``plan`` (H, N+1, 3) planned positions.

    The record is this period's row of every per-period series of host 0 (and
    ``hosts``: one per host). ``terminated`` is a collision that ends the run,
    ``truncated`` the time limit or the destination. numba's random generator is
    per thread, so interleaving two Simulations in one thread interleaves their
    sensor noise; run them in separate threads or processes.
    """

    def __init__(self, scenario: Scenario, record_plans: bool = False):
        self.scenario = scenario
        self.record_plans = record_plans
        self.loop: Loop | None = None
        self.k = 0

    def reset(self, seed: int | None = None) -> dict:
        """Start (or restart) the run; ``seed`` overrides the scenario's. Returns the
        first observation."""
        scenario = self.scenario if seed is None else self.scenario.with_changes(seed=seed)
        self.scenario = scenario
        self.loop = build_loop(scenario, self.record_plans)
        begin(self.loop.settings, self.loop.vehicles, self.loop.guidances,
              self.loop.traffic, self.loop.host_refs, self.loop.world, self.loop.rec_ref)
        self.k = 0
        return self.observation()

    def observation(self) -> dict:
        """The current observation (class doc)."""
        if self.loop is None:
            raise ConfigError("simulation", "call reset() first")
        loop = self.loop
        model = loop.model
        pi, vi = list(model.position_index), list(model.velocity_index)
        H = len(loop.hosts)
        return {
            "time": self.k * loop.settings.dt,
            "host_position": np.array([h.y[pi] for h in loop.hosts]),
            "host_velocity": np.array([h.y[vi] for h in loop.hosts]),
            "intruder_position": loop.world.positions[H:].copy(),
            "intruder_velocity": loop.world.velocities[H:].copy(),
            "mode": np.array([int(h.mode_state[0]) for h in loop.hosts]),
            "tracked": np.array([h.valid.copy() for h in loop.hosts]),
            "predicted": np.array([h.predicted.copy() for h in loop.hosts]),
            "plan": np.array([h.work.X[:, pi].copy() for h in loop.hosts]),
        }

    def step(self):
        """Fly one control period; returns ``(observation, record, terminated, truncated,
        info)`` (class doc)."""
        if self.loop is None:
            raise ConfigError("simulation", "call reset() first")
        loop = self.loop
        if loop.world.status[STATUS_DONE] or self.k >= loop.settings.n_steps:
            raise ConfigError("simulation", "the run has ended; call reset()")
        k = self.k
        done = bool(step_period(*loop.kernel_args(), k))
        self.k = k + 1
        record = {h: {name: values[k] for name, values in host_view(loop.rec, h, k + 1).items()
                      if name in _PERIOD_SERIES and len(values) > k}
                  for h in range(len(loop.hosts))}
        end = int(loop.world.status[STATUS_END])
        terminated = done and end == END_COLLISION
        truncated = done and not terminated
        info = {"end_reason": END_REASONS[end] if done else None, "period": k}
        return self.observation(), {**record[0], "hosts": record}, terminated, truncated, info

    def result(self) -> SimulationResult:
        """The result of the periods flown so far."""
        if self.loop is None:
            raise ConfigError("simulation", "call reset() first")
        return _results(self.scenario, self.loop, self.k, int(self.loop.world.status[1]))


_PERIOD_SERIES = frozenset(s.name for s in SERIES if s.dims[:2] == ("H", "S"))
