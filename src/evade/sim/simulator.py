"""Build the closed loop from a :class:`Scenario`, fly it, return a result object."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..control import cached_tracking_gain
from ..cost import build_cost
from ..course import make_course, straight_route
from ..errors import ConfigError
from ..frames import heading_from_compass_deg
from ..optim.kernels import make_workspace
from ..optim.solver import default_settings, input_scale
from ..prediction import PREDICT_EQ9, PREDICT_KALMAN
from ..sensing import sensor_profile
from ..supervisor import (
    EVASION_WEIGHTS,
    MODE_NAMES,
    NORMAL_WEIGHTS,
    default_supervisor_params,
)
from ..tracking import default_tracker_params, new_track_table
from ..vehicles.planning import RotorcraftPlanningModel
from ..vehicles.plant import MatchedPlant, R50Plant
from .loop import END_REASONS, LoopSettings, ModeCosts, Recorder, Traffic, Vehicle, fly
from .metrics import RunMetrics, compute_metrics
from .scenario import Scenario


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


@dataclass
class SimulationResult:
    """Time series and metrics of one closed-loop run.

    Arrays are trimmed to the steps flown. ``host_position`` (S+1, 3) [m] and
    ``bogey_position`` (S+1, B, 3) [m] are truth; ``plans`` (S, N+1, 3) holds the
    planned positions when recording was asked for.
    """

    scenario: Scenario
    metrics: RunMetrics
    time: np.ndarray
    host_position: np.ndarray
    host_velocity: np.ndarray
    plant_state: np.ndarray
    command: np.ndarray
    planned_input: np.ndarray
    mode: np.ndarray
    critical: np.ndarray
    tie_break: np.ndarray
    predicted_separation: np.ndarray
    plan_separation: np.ndarray
    bogey_position: np.ndarray
    separation: np.ndarray
    detected: np.ndarray
    tracked: np.ndarray
    course_deviation: np.ndarray
    iterations: np.ndarray
    solver_status: np.ndarray
    plan_cost: np.ndarray
    solve_time: np.ndarray
    step_time: np.ndarray
    route: np.ndarray
    plans: np.ndarray | None = None
    plan_inputs: np.ndarray | None = None  # (S, N, m) u* of each plan, when recorded
    plan_start: np.ndarray | None = None  # (S, n) x0 of each plan, when recorded
    plan_reference: np.ndarray | None = None  # (S, N+1, n) x_ref of each plan, when recorded
    predicted: np.ndarray | None = None  # (S, B, N+1, 3) bogey predictions, when recorded
    plan_received: np.ndarray | None = None  # (S,) a plan reached the vehicle (centralized)
    hosts: list = field(default_factory=list, repr=False)  # every host's result (fleets)
    extra: dict = field(default_factory=dict)

    @property
    def mode_names(self) -> list[str]:
        return [MODE_NAMES[int(m)] for m in self.mode]

    def to_table(self):
        """The per-step time series as a ``pyarrow.Table`` (one row per control period)."""
        import pyarrow as pa

        S = len(self.solve_time)
        columns = {
            "time_s": self.time[:S],
            "x_m": self.host_position[:S, 0], "y_m": self.host_position[:S, 1],
            "z_m": self.host_position[:S, 2],
            "vx_m_s": self.host_velocity[:S, 0], "vy_m_s": self.host_velocity[:S, 1],
            "vz_m_s": self.host_velocity[:S, 2],
            "mode": np.array(self.mode_names[:S]),
            "critical": self.critical, "tie_break": self.tie_break,
            "predicted_separation_m": self.predicted_separation,
            "plan_separation_m": self.plan_separation,
            "course_deviation_m": self.course_deviation[:S],
            "iterations": self.iterations, "solver_status": self.solver_status,
            "plan_cost": self.plan_cost, "solve_time_s": self.solve_time,
            "step_time_s": self.step_time,
        }
        for j, name in enumerate(("ax_cmd", "ay_cmd", "vz_cmd", "yaw_rate_cmd")[
                :self.command.shape[1]]):
            columns[f"{name}"] = self.command[:, j]
            columns[f"{name}_planned"] = self.planned_input[:, j]
        for l in range(self.bogey_position.shape[1]):
            columns[f"bogey{l}_x_m"] = self.bogey_position[:S, l, 0]
            columns[f"bogey{l}_y_m"] = self.bogey_position[:S, l, 1]
            columns[f"bogey{l}_z_m"] = self.bogey_position[:S, l, 2]
            columns[f"bogey{l}_separation_m"] = self.separation[:S, l]
            columns[f"bogey{l}_detected"] = self.detected[:, l]
            columns[f"bogey{l}_tracked"] = self.tracked[:, l]
        return pa.table(columns)

    def to_dataframe(self):
        """The time series as a pandas DataFrame (needs pandas installed)."""
        return self.to_table().to_pandas()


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


def _check_bogeys_clear_terrain(scenario, starts, velocities):
    hills = terrain_array(scenario)
    if len(hills) == 0 or len(starts) == 0:
        return
    t = np.linspace(0.0, scenario.duration_s, 400)
    for l, (p0, v) in enumerate(zip(starts, velocities, strict=True)):
        track = p0 + t[:, None] * v
        clearance = track[:, 2] - ground_height(hills, track[:, 0], track[:, 1])
        if clearance.min() < 1.0:
            raise ConfigError(f"bogeys.{l}", "its straight line runs through the terrain "
                              f"(clearance {clearance.min():.1f} m); raise vertical_offset_m")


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


def build_loop(scenario: Scenario, record_plans: bool = False):
    """Everything :func:`evade.sim.loop.fly` needs, from a validated scenario.

    Returns ``(kwargs, model)``. Host 0 is ``scenario.host``; ``scenario.hosts``
    follow. The bogeys' geometry is relative to host 0.
    """
    planner = scenario.planner
    model = RotorcraftPlanningModel(dt=planner.dt)
    if scenario.plant.kind == "matched":
        plant = MatchedPlant(planning=model)
    else:
        plant = R50Plant(planning=model, substeps=scenario.plant.substeps)
    host_specs = [scenario.host, *scenario.hosts]
    hills, buildings = terrain_array(scenario), buildings_array(scenario)
    routes, headings = zip(*(_course(h, hills) for h in host_specs), strict=True)
    courses, x_plant0, warm = [], [], []
    for spec, route in zip(host_specs, routes, strict=True):
        direction = (route[1] - route[0]) / np.linalg.norm(route[1] - route[0])
        y0, u0 = model.trim(route[0], spec.cruise_speed * direction)
        courses.append(make_course(model, route, spec.cruise_speed))
        x_plant0.append(plant.lift(y0))
        warm.append(np.tile(u0, (planner.horizon, 1)))
    first = host_specs[0]
    start_velocity = first.cruise_speed * (routes[0][1] - routes[0][0]) / np.linalg.norm(
        routes[0][1] - routes[0][0])
    gain = cached_tracking_gain(plant, start_velocity, routes[0][0])
    radius = planner.proximity_radius if planner.proximity == "within" else 0.0
    normal = NORMAL_WEIGHTS.replace(proximity_radius=radius,
                                    **scenario.normal_weights.overrides())
    evasion = EVASION_WEIGHTS.replace(proximity_radius=radius,
                                      **scenario.evasion_weights.overrides())
    sup = scenario.supervisor
    supervisor = default_supervisor_params(
        caution_radius=sup.caution_radius, safety_radius=sup.safety_radius,
        release_margin=sup.release_margin, release_hold=sup.release_hold,
        critical_gain_factor=sup.critical_gain_factor, tie_tolerance=sup.tie_tolerance,
        tie_accel=sup.tie_accel, tie_offset=sup.tie_offset,
        standoff_progress=sup.standoff_progress, standoff_offset=sup.standoff_offset)
    critical = evasion.replace(proximity_gain=evasion.proximity_gain * sup.critical_gain_factor)
    costs = ModeCosts(*(build_cost(model, w, hills=hills, buildings=buildings)
                        for w in (normal, evasion, critical)))
    overrides = {"noise_std": scenario.sensor.noise_std,
                 "detection_probability": scenario.sensor.detection_probability}
    if scenario.sensor.max_range is not None:
        overrides["max_range"] = scenario.sensor.max_range
    sensor = sensor_profile(scenario.sensor.profile, **overrides)
    tracker = default_tracker_params()._replace(
        drop_after=float(scenario.sensor.track_drop_after_s))
    if scenario.sensor.noise_std > 0:
        tracker = tracker._replace(measurement_std=scenario.sensor.noise_std)
    starts, velocities = bogey_initial_states(scenario, routes[0][0], headings[0])
    _check_bogeys_clear_terrain(scenario, starts, velocities)
    n_steps = int(round(scenario.duration_s / planner.dt))
    N = planner.horizon
    coordination = scenario.coordination
    settings = LoopSettings(
        dt=float(planner.dt), n_steps=n_steps,
        prediction_mode=PREDICT_KALMAN if planner.prediction == "kalman" else PREDICT_EQ9,
        plan_from_plan=planner.plan_from == "plan", reset_distance=2.0,
        collision_radius=float(scenario.collision_radius), seed=int(scenario.seed),
        stop_at_destination=True, avoidance=bool(scenario.avoidance),
        stop_at_collision=bool(scenario.stop_at_collision),
        centralized=coordination.mode == "centralized",
        latency_steps=int(round(coordination.latency_s / planner.dt)),
        loss_probability=float(coordination.loss_probability))
    planning = model.params
    if planner.horizontal_only:
        planning = planning._replace(max_climb=0.0, max_descent=0.0)
    vehicle = Vehicle(planning=planning, saturation=model.params, plant=plant.params,
                      gain=np.ascontiguousarray(gain),
                      position_index=tuple(model.position_index),
                      velocity_index=tuple(model.velocity_index),
                      heading_index=int(model.heading_index))
    solver = default_settings(max_iterations=planner.max_iterations,
                              tolerance=planner.tolerance,
                              cost_tolerance=planner.cost_tolerance,
                              time_budget=planner.time_budget_ms * 1e-3)
    H, B = len(host_specs), len(scenario.bogeys)
    I = H - 1 + B
    n, m, n_plant = model.n_states, model.n_inputs, plant.n_states
    S = n_steps
    P = S if record_plans else 0
    rec = Recorder(
        time=np.zeros(S + 1), plant_state=np.zeros((H, S + 1, n_plant)),
        measured=np.zeros((H, S + 1, n)), command=np.zeros((H, S, m)),
        planned_input=np.zeros((H, S, m)), mode=np.zeros((H, S), dtype=np.int8),
        critical=np.zeros((H, S), dtype=np.bool_), tie_break=np.zeros((H, S), dtype=np.bool_),
        predicted_separation=np.zeros((H, S)), plan_separation=np.zeros((H, S)),
        bogey_position=np.zeros((S + 1, B, 3)),
        separation=np.zeros((H, S + 1, I)), detected=np.zeros((H, S, I), dtype=np.bool_),
        tracked=np.zeros((H, S, I), dtype=np.bool_), course_deviation=np.zeros((H, S + 1)),
        iterations=np.zeros((H, S), dtype=np.int32),
        solver_status=np.zeros((H, S), dtype=np.int8), plan_cost=np.zeros((H, S)),
        solve_time=np.zeros((H, S)), plan_received=np.zeros((H, S), dtype=np.bool_),
        step_time=np.zeros(S),
        plans=np.zeros((H, P, N + 1, 3)), plan_inputs=np.zeros((H, P, N, m)),
        plan_start=np.zeros((H, P, n)), plan_reference=np.zeros((H, P, N + 1, n)),
        predicted=np.zeros((H, P, I, N + 1, 3)),
    )
    scale = input_scale(model)
    return dict(
        settings=settings, vehicle=vehicle, costs=costs, solver=solver, supervisor=supervisor,
        sensor=sensor, tracker=tracker, courses=tuple(courses),
        wind=np.asarray(scenario.plant.wind, dtype=float),
        traffic=Traffic(start=starts, velocity=velocities),
        x_plant0=np.ascontiguousarray(x_plant0), U=np.ascontiguousarray(warm),
        works=tuple(make_workspace(n, m, N, scale) for _ in range(H)),
        tables=tuple(new_track_table(I) for _ in range(H)), rec=rec,
    ), model


def simulate(scenario: Scenario, record_plans: bool = False) -> SimulationResult:
    """Fly ``scenario`` in closed loop (Fig. 1) and return host 0's result.

    With several hosts, ``result.hosts`` holds one result per host (host 0
    first); each host's ``bogey_position`` and ``separation`` are those of its
    intruders (the other hosts, then the bogeys).
    """
    args, model = build_loop(scenario, record_plans)
    hills, buildings = args["costs"].normal.hills, args["costs"].normal.buildings
    steps, end = fly(**args)
    rec = args["rec"]
    S = int(steps)
    H = rec.measured.shape[0]
    pi = list(model.position_index)
    vi = list(model.velocity_index)
    hosts_xyz = rec.measured[:, :S + 1][:, :, pi]
    bogeys_xyz = rec.bogey_position[:S + 1]
    wall = rec.step_time[:S]
    results = []
    for h in range(H):
        others = [hosts_xyz[o] for o in range(H) if o != h]
        intruders = np.concatenate(
            [np.stack(others, axis=1), bogeys_xyz], axis=1) if others else bogeys_xyz
        metrics = compute_metrics(
            rec.time[:S + 1], hosts_xyz[h], intruders, rec.course_deviation[h, :S + 1],
            rec.command[h, :S], rec.mode[h, :S], rec.tie_break[h, :S], rec.solve_time[h, :S],
            rec.iterations[h, :S], wall, scenario.collision_radius, END_REASONS[int(end)],
            scenario.planner.dt, plan_separation=rec.plan_separation[h, :S])
        metrics = replace(
            metrics,
            terrain_clearance_m=float(np.min(hosts_xyz[h][:, 2] - ground_height(
                hills, hosts_xyz[h][:, 0], hosts_xyz[h][:, 1]))),
            obstacle_clearance_m=float(np.min(building_clearance(buildings, hosts_xyz[h]))))
        planned = record_plans
        results.append(SimulationResult(
            scenario=scenario, metrics=metrics, time=rec.time[:S + 1],
            host_position=hosts_xyz[h], host_velocity=rec.measured[h, :S + 1][:, vi],
            plant_state=rec.plant_state[h, :S + 1], command=rec.command[h, :S],
            planned_input=rec.planned_input[h, :S], mode=rec.mode[h, :S],
            critical=rec.critical[h, :S], tie_break=rec.tie_break[h, :S],
            predicted_separation=rec.predicted_separation[h, :S],
            plan_separation=rec.plan_separation[h, :S],
            bogey_position=intruders, separation=rec.separation[h, :S + 1],
            detected=rec.detected[h, :S], tracked=rec.tracked[h, :S],
            course_deviation=rec.course_deviation[h, :S + 1], iterations=rec.iterations[h, :S],
            solver_status=rec.solver_status[h, :S], plan_cost=rec.plan_cost[h, :S],
            solve_time=rec.solve_time[h, :S], step_time=wall, route=args["courses"][h].route,
            plans=rec.plans[h, :S] if planned else None,
            plan_inputs=rec.plan_inputs[h, :S] if planned else None,
            plan_start=rec.plan_start[h, :S] if planned else None,
            plan_reference=rec.plan_reference[h, :S] if planned else None,
            predicted=rec.predicted[h, :S] if planned else None,
            plan_received=rec.plan_received[h, :S],
        ))
    first = results[0]
    first.hosts = results
    return first
