"""The benchmarks: closed-loop solve times, IPOPT beside them, and where the loop's time goes.

``evade bench`` flies the head-on encounter (1 bogey) and the three-bogey
encounter at N = 100 in closed loop, warm-started, and reports per-solve
times and the real-time factor of the whole loop (sensing, tracking, planning,
control and plant). In the same run it re-solves a sample of the very problems
the closed loop posed (same x0, reference, predictions and mode weights) with
CasADi + IPOPT started from the same warm start, and reports IPOPT's time, the
speed-up on those same problems (median IPOPT time over the median of our solve
times at the sampled steps, three quarters of which are EVASION steps) and the
cost gap ``(sum V_gradient / sum V_ipopt - 1)`` in percent.
Each case is flown with each configuration of ``SOLVER_CONFIGS`` (``planner.solver`` =
gradient, ddp, auto; the gradient method also with its diagonal preconditioner): the
per-solver keys give the solve times on EVASION steps only (median and p99) and the
closed-loop plans' cost gap to IPOPT on the same problems.

:func:`run_benchmark` adds the solver-level benchmark of
:func:`evade.optim.benchmark.run_solver_benchmark` (equal-accuracy speed-up over IPOPT,
the scaling table over N and B with fitted exponents) and the ``targets`` block: each
target of issue 9 item 4 with the measured figure and whether it meets it.

:func:`block_profile` times the blocks of the closed loop (sense, perceive, broadcast,
decide, transmit, control, actuate, ...) per encounter-step; :func:`campaign_benchmark`
is ``evade bench-campaign``: :func:`evade.campaign.runner.bench_campaign` plus that
profile and the throughput target.

These are measurements, never targets asserted by a test.
"""

from __future__ import annotations

import time

import numpy as np

from ._jit import kernel
from .clock import monotonic_ns
from .course import make_course, reference_along
from .optim.solver import SOLVER_CONFIGS, OptimalControlProblem
from .sim.library import builtin_scenario
from .sim.loop import (
    STATUS_DONE,
    STATUS_END,
    STATUS_STEPS,
    _intruder_of,
    _place,
    _place_bogeys,
    _record_host_period,
    _record_world,
    actuate,
    begin,
    broadcast,
    control,
    decide,
    perceive,
    sense,
    transmit,
)
from .sim.separation import segment_min_distance
from .sim.simulator import _results, build_loop, simulate
from .supervisor import MODE_EVASION

CASES = (("1 bogey", "head-on"), ("3 bogeys", "three-bogeys"))
SOLVERS = tuple(SOLVER_CONFIGS)  # the solver configurations, each flown and timed
EVASION_P99_TARGET_MS = 1.0  # issue 9 item 4, at N = 100
COST_GAP_TARGET_PCT = 0.1  # issue 9 item 4: closed-loop plans within 0.1 % of IPOPT's cost
SPEEDUP_TARGETS = {100: 100.0, 400: 50.0}  # equal-accuracy speed-up over IPOPT
GROWTH_TARGET = 1.3  # converged solve time growing no faster than N^1.3
THROUGHPUT_TARGET = 100_000  # equipped encounter-steps per second on 2 cores (item 5)


def _problem_at(result, k, costs, model, course):
    """The optimal-control problem the closed loop solved at period ``k``."""
    scenario = result.scenario
    N = scenario.planner.horizon
    _, u_ref = reference_along(course, model, result.host_position[k], scenario.planner.dt, N)
    x_ref = result.plan_reference[k]  # as the loop used it (the stand-off rule may move it)
    if result.mode[k] == MODE_EVASION:
        cost = costs.critical if result.critical[k] else costs.evasion
    else:
        cost = costs.normal
    return OptimalControlProblem.build(model, cost, x_ref, u_ref, result.predicted[k],
                                       result.tracked[k])


def _reference_sample(result, n_samples):
    """Steps to re-solve with IPOPT: evasion periods first, then normal ones, spread out."""
    evading = np.nonzero(result.mode == MODE_EVASION)[0]
    normal = np.nonzero(result.mode != MODE_EVASION)[0]
    n_evasion = min(len(evading), max(1, (3 * n_samples) // 4))
    picks = list(evading[np.linspace(0, len(evading) - 1, n_evasion).astype(int)]) if len(
        evading) else []
    n_normal = min(len(normal), n_samples - len(picks))
    if n_normal > 0:
        picks += list(normal[np.linspace(0, len(normal) - 1, n_normal).astype(int)])
    return sorted({int(k) for k in picks if k > 0})


def benchmark_case(name: str, n_reference: int = 40, solver: str | None = None) -> dict:
    """Measure one built-in scenario (see module docstring).

    Parameters
    ----------
    name : str, a built-in scenario
    n_reference : int, problems of the closed loop re-solved with IPOPT
    solver : str or None, a configuration of ``SOLVER_CONFIGS`` ("gradient", "ddp",
        "gradient_diagonal": ``planner.solver`` and ``planner.preconditioner``; None: the
        scenario's)

    Returns
    -------
    dict
        Solve times [ms] over all steps and over EVASION steps only
        (``solve_ms_evasion_median``, ``solve_ms_evasion_p99``), IPOPT's times, the
        speed-up on the same problems and the cost gaps [%], the real-time factor and
        the minimum separation [m].
    """
    from .optim.reference import solve_reference

    scenario = builtin_scenario(name)
    if solver is not None:
        name_of_solver, preconditioner = SOLVER_CONFIGS[solver]
        scenario = scenario.with_changes(**{"planner.solver": name_of_solver,
                                            "planner.preconditioner": preconditioner})
    simulate(scenario.with_changes(duration_s=1.0))  # compile / load caches outside timing
    timed = simulate(scenario)
    recorded = simulate(scenario, record_plans=True)
    loop = build_loop(scenario)
    costs, model = loop.costs, loop.model
    course = make_course(model, recorded.route, scenario.host.cruise_speed)
    ours, theirs, ref_ms, our_ms, mismatch, failed = [], [], [], [], [], 0
    for k in _reference_sample(recorded, n_reference):
        problem = _problem_at(recorded, k, costs, model, course)
        warm = np.vstack([recorded.plan_inputs[k - 1][1:], recorded.plan_inputs[k - 1][-1:]])
        reference = solve_reference(problem, recorded.plan_start[k], u0=warm)
        ours.append(problem.cost_of(recorded.plan_start[k], recorded.plan_inputs[k]))
        theirs.append(reference.cost)
        mismatch.append(reference.cost_mismatch)  # IPOPT's objective vs our cost at its plan
        failed += not reference.success
        ref_ms.append(reference.solve_time * 1e3)
        our_ms.append(recorded.solve_time[k] * 1e3)
    ours_a, theirs_a = np.array(ours), np.array(theirs)
    solve_ms = timed.solve_time * 1e3
    evading = solve_ms[timed.mode == MODE_EVASION]
    # per-solve relative gaps are reported where the cost is not ~0 (V >= 1), since a
    # gap of 1e-10 on a cost of 1e-9 in cruise is meaningless as a percentage
    significant = np.abs(theirs_a) >= 1.0
    per_solve_gap = 100.0 * (ours_a - theirs_a)[significant] / np.abs(theirs_a[significant])
    median = float(np.median(solve_ms))
    return {
        "scenario": name,
        "solver": solver or scenario.planner.solver,
        "bogeys": len(scenario.bogeys),
        "horizon": scenario.planner.horizon,
        "steps": int(len(solve_ms)),
        "solve_ms_median": median,
        "solve_ms_p95": float(np.percentile(solve_ms, 95)),
        "solve_ms_max": float(np.max(solve_ms)),
        "evasion_steps": int(len(evading)),
        "solve_ms_evasion_median": float(np.median(evading)) if len(evading) else None,
        "solve_ms_evasion_p99": float(np.percentile(evading, 99)) if len(evading) else None,
        "iterations_mean": float(np.mean(timed.iterations)),
        "reference_solves": len(ours),
        "reference_ms_median": float(np.median(ref_ms)),
        "reference_failures": int(failed),
        "reference_cost_mismatch_max": float(max(mismatch)),
        # the speed-up compares the same problems: IPOPT's time over ours at the sampled steps
        "sample_solve_ms_median": float(np.median(our_ms)),
        "speedup": float(np.median(ref_ms) / np.median(our_ms)),
        "speedup_vs_all_solves": float(np.median(ref_ms) / median),
        "cost_gap_pct": float(100.0 * (ours_a.sum() / theirs_a.sum() - 1.0)),
        "cost_gap_pct_median_per_solve": float(np.median(per_solve_gap))
        if per_solve_gap.size else None,
        "cost_gap_pct_max_per_solve": float(np.max(per_solve_gap))
        if per_solve_gap.size else None,
        "cost_gap_abs_max": float(np.max(ours_a - theirs_a)),
        "realtime_factor": timed.metrics.realtime_factor,
        "min_separation_m": timed.metrics.min_separation_m,
    }


# the per-solver keys kept in each case's ``by_solver`` table
_SOLVER_KEYS = ("solve_ms_median", "solve_ms_p95", "solve_ms_evasion_median",
                "solve_ms_evasion_p99", "evasion_steps", "iterations_mean", "speedup",
                "cost_gap_pct", "cost_gap_pct_max_per_solve", "reference_failures",
                "reference_cost_mismatch_max", "min_separation_m")


def closed_loop_case(name: str, n_reference: int = 40) -> dict:
    """One scenario flown with every solver: the gradient method's keys (as before) plus
    ``solve_ms_evasion_median`` / ``solve_ms_evasion_p99`` per solver [ms] and
    ``by_solver`` (each solver's times, iterations, speed-up and cost gap to IPOPT)."""
    runs = {solver: benchmark_case(name, n_reference, solver=solver) for solver in SOLVERS}
    case = dict(runs[SOLVERS[0]])
    case.pop("solver")
    for key in ("solve_ms_evasion_median", "solve_ms_evasion_p99"):
        case[key] = {solver: runs[solver][key] for solver in SOLVERS}
    case["by_solver"] = {solver: {key: runs[solver][key] for key in _SOLVER_KEYS}
                         for solver in SOLVERS}
    return case


def benchmark_targets(results: dict) -> dict:
    """Issue 9 item 4, target by target: what it asks, the measured figure, met or not.

    ``results`` holds ``cases`` (:func:`closed_loop_case`) and, when IPOPT ran,
    ``speedup_equal_accuracy`` and ``scaling`` (:func:`run_solver_benchmark`). ``met``
    is per solver; ``met_any`` tells whether the project meets it with one of them, and
    ``one_configuration_meets_all`` lists the configurations that meet every target.
    A target that was not measured has ``met`` None.
    """
    cases = results["cases"]
    # the configurations the cases were flown with (SOLVER_CONFIGS, in its order)
    solvers = [solver for solver in SOLVERS
               if all(solver in case["by_solver"] for case in cases.values())]
    targets = {}
    speedups = results.get("speedup_equal_accuracy") or {}
    for N, wanted in SPEEDUP_TARGETS.items():
        entry = speedups.get(f"N={N}")
        measured = {solver: {start: (entry or {}).get(f"{solver}_{start}", {}).get(
            "speedup_median") for start in ("cold", "warm")} for solver in solvers}
        met = {solver: None if measured[solver]["cold"] is None
               else measured[solver]["cold"] >= wanted for solver in solvers}
        targets[f"speedup_equal_accuracy_N{N}"] = {
            "target": f">= {wanted:g}x over IPOPT at N = {N}, both converged (median over "
                      "the encounters, cold start; warm shown too)",
            "measured": measured, "met": met, "met_any": _any(met)}
    exponents = (results.get("scaling") or {}).get("exponents") or {}
    growth = {solver: exponents.get(solver, {}).get("cold", {}).get("time_ms", {}).get(
        "vs_N_per_B_from_N100", {}).get("1") for solver in solvers}
    met = {solver: None if growth[solver] is None else growth[solver] <= GROWTH_TARGET
           for solver in solvers}
    targets["time_growth_exponent"] = {
        "target": f"converged solve time grows no faster than N^{GROWTH_TARGET:g} (log-log "
                  "fit over N >= 100, B = 1, cold start)",
        "measured": growth, "met": met, "met_any": _any(met)}
    p99 = {solver: {label: case["solve_ms_evasion_p99"][solver] for label, case in
                    cases.items() if case["horizon"] == 100} for solver in solvers}
    met = {solver: None if not p99[solver] or None in p99[solver].values()
           else max(p99[solver].values()) <= EVASION_P99_TARGET_MS for solver in solvers}
    targets["evasion_p99_ms_N100"] = {
        "target": f"closed-loop solve time on EVASION steps, p99 <= {EVASION_P99_TARGET_MS:g} "
                  "ms at N = 100 (every case)",
        "measured": p99, "met": met, "met_any": _any(met)}
    gaps = {solver: {label: case["by_solver"][solver]["cost_gap_pct"]
                     for label, case in cases.items()} for solver in solvers}
    worst = {solver: {label: case["by_solver"][solver]["cost_gap_pct_max_per_solve"]
                      for label, case in cases.items()} for solver in solvers}
    met = {solver: max(gaps[solver].values()) <= COST_GAP_TARGET_PCT for solver in solvers}
    targets["closed_loop_cost_gap_pct"] = {
        "target": f"closed-loop plans within {COST_GAP_TARGET_PCT:g} % of IPOPT's cost on the "
                  "same problems (sum of our costs over the sum of IPOPT's, every case)",
        "measured": gaps, "max_per_solve": worst, "met": met,
        "met_all": all(met.values())}
    # one setting for everything: the configurations that meet every target above
    meeting = [solver for solver in solvers
               if all(target["met"].get(solver) is True for target in targets.values())]
    targets["one_configuration_meets_all"] = {
        "target": "one configuration meets every target above", "measured": meeting,
        "met": {solver: solver in meeting for solver in solvers}, "met_any": bool(meeting)}
    return targets


def _any(met: dict):
    values = [v for v in met.values() if v is not None]
    return any(values) if values else None


def run_benchmark(quick: bool = False, progress=None, solver_benchmark: bool = True) -> dict:
    """Run every case with every solver, then the solver benchmark; return one dict.

    The top-level keys are those of the 1-bogey case (the gradient method's, as before;
    the per-solver ones are dicts keyed by solver), then ``cases``,
    ``speedup_equal_accuracy`` and ``scaling`` (of
    :func:`evade.optim.benchmark.run_solver_benchmark`, whose settings are in
    ``solver_benchmark``), ``targets`` (:func:`benchmark_targets`) and ``wall_time_s``.

    Parameters
    ----------
    quick : bool
        Fewer IPOPT re-solves (8 instead of 40 per case and solver) and the solver
        benchmark's quick grid (N in {25, 100, 400}, B in {1, 4}, one repeat).
    progress : callable or None
        Takes a message string.
    solver_benchmark : bool
        False skips the solver benchmark (no speed-up at equal accuracy, no scaling).
    """
    from .optim.benchmark import run_solver_benchmark

    started = time.perf_counter()
    cases = {}
    for label, name in CASES:
        if progress:
            progress(f"benchmarking {label} ({name}), solvers {', '.join(SOLVERS)}")
        cases[label] = closed_loop_case(name, n_reference=8 if quick else 40)
    headline = dict(cases["1 bogey"])
    headline["cases"] = cases
    if solver_benchmark:
        solver = run_solver_benchmark(quick=quick, progress=progress)
        if "speedup_equal_accuracy" in solver:
            headline["speedup_equal_accuracy"] = solver["speedup_equal_accuracy"]
        headline["scaling"] = solver["scaling"]
        headline["solver_benchmark"] = {key: solver[key] for key in (
            "tolerance", "horizons", "bogeys", "repeats", "machine", "wall_time_s")}
    headline["targets"] = benchmark_targets(headline)
    headline["wall_time_s"] = time.perf_counter() - started
    return headline


# ----------------------------------------------------------------------------------------
# where the closed loop's time goes, block by block

BLOCKS = ("traffic", "sense", "perceive", "broadcast", "decide", "transmit", "control",
          "actuate", "record", "world")
"""The timed sections of one period, in the order :func:`evade.sim.loop.step_period` runs
them: ``traffic`` copies the intruders' truth into each host; ``record`` is the per-host
recording; ``world`` moves every aircraft on, records the truth and checks collisions and
the destination. ``decide`` includes the strategy (the planner), reported apart too."""


@kernel
def _clock_cost_ns(samples):
    """The smallest difference of two consecutive clock readings [ns] (the timer's own
    cost, included once in every timed section)."""
    best = 1 << 62
    for _ in range(samples):
        first = monotonic_ns()
        second = monotonic_ns()
        best = min(best, second - first)
    return best


@kernel
def _timed_step_period(settings, vehicles, guidances, strategies, supervisor, sensor, tracker,
                       wind, traffic, hosts, world, rec, k, clock):
    """:func:`evade.sim.loop.step_period` with every block timed into ``clock`` [ns]
    (indexed as :data:`BLOCKS`). The same block kernels in the same order: the record
    it fills is the one ``fly`` fills (tested), the wall times aside."""
    started = monotonic_ns()
    H = len(hosts)
    dt = settings.dt
    t = k * dt
    for h in range(H):
        host = hosts[h]
        vehicle = vehicles[h]
        t0 = monotonic_ns()
        for j in range(host.intruders.shape[0]):
            o = _intruder_of(h, j, H)
            host.intruders[j] = world.positions[o]
            host.intruder_velocities[j] = world.velocities[o]
        t1 = monotonic_ns()
        clock[0] += t1 - t0
        if settings.centralized:
            broadcast(vehicle, host, h, hosts, world, k, dt)
            t2 = monotonic_ns()
            clock[3] += t2 - t1
        else:
            sense(sensor, host, t, dt)
            t15 = monotonic_ns()
            clock[1] += t15 - t1
            perceive(tracker, supervisor, settings.prediction_mode, host, t, dt)
            t2 = monotonic_ns()
            clock[2] += t2 - t15
        decide(settings, supervisor, strategies[h], guidances[h], vehicle, host, k)
        t3 = monotonic_ns()
        clock[4] += t3 - t2
        transmit(settings, host, k)
        t4 = monotonic_ns()
        clock[5] += t4 - t3
        control(vehicle, host)
        t5 = monotonic_ns()
        clock[6] += t5 - t4
        actuate(vehicle, host, wind)
        t6 = monotonic_ns()
        clock[7] += t6 - t5
        _record_host_period(rec, h, k, vehicle, host)
        clock[8] += monotonic_ns() - t6
    t7 = monotonic_ns()
    world.previous[:, :] = world.positions
    for h in range(H):
        host = hosts[h]
        host.y[:] = host.y_next
        _place(vehicles[h], host, world, h)
        rec.plant_state[h, k + 1, :] = host.plant_state
        rec.measured[h, k + 1, :] = host.y
    _place_bogeys(traffic, world, H, k + 1)
    _record_world(rec, world, H, k + 1)
    rec.time[k + 1] = (k + 1) * dt
    rec.step_time[k] = (monotonic_ns() - started) * 1e-9
    world.status[STATUS_STEPS] = k + 1
    positions = world.positions
    previous = world.previous
    n_intruders = hosts[0].intruders.shape[0]
    collided = False
    for h in range(H):
        for j in range(n_intruders):
            o = _intruder_of(h, j, H)
            d = segment_min_distance(
                previous[o, 0] - previous[h, 0], previous[o, 1] - previous[h, 1],
                previous[o, 2] - previous[h, 2], positions[o, 0] - positions[h, 0],
                positions[o, 1] - positions[h, 1], positions[o, 2] - positions[h, 2])
            if d < settings.collision_radius:
                collided = True
    done = False
    if collided:
        world.status[STATUS_END] = 1  # END_COLLISION
        if settings.stop_at_collision:
            done = True
    if not done and settings.stop_at_destination:
        arrived = True
        for h in range(H):
            host = hosts[h]
            route = host.course.route
            final = route[route.shape[0] - 1]
            d = 0.0
            for a in range(3):
                d += (positions[h, a] - final[a]) ** 2
            if np.sqrt(d) >= 1.0 or host.mode_state[0] == 1.0:
                arrived = False
        if arrived:
            world.status[STATUS_END] = 2  # END_DESTINATION
            done = True
    if k + 1 >= settings.n_steps:
        done = True
    world.status[STATUS_DONE] = 1 if done else 0
    clock[9] += monotonic_ns() - t7
    return done


@kernel
def fly_timed(settings, vehicles, guidances, strategies, supervisor, sensor, tracker, wind,
              traffic, hosts, world, rec, clock):
    """:func:`evade.sim.loop.fly` with the blocks timed into ``clock`` (len(BLOCKS),) [ns].
    Returns ``(steps, end_reason)``."""
    begin(settings, vehicles, guidances, traffic, hosts, world, rec)
    for k in range(settings.n_steps):
        if _timed_step_period(settings, vehicles, guidances, strategies, supervisor, sensor,
                              tracker, wind, traffic, hosts, world, rec, k, clock):
            break
    return world.status[STATUS_STEPS], world.status[STATUS_END]


def profile_encounters(n: int = 20, seed: int = 2026) -> list:
    """The first ``n`` encounters of campaign ``seed`` (the default distribution), as the
    campaign's workers receive them (through their JSON)."""
    import json

    from .campaign.distribution import EncounterDistribution
    from .campaign.runner import DistributionSource
    from .sim.scenario import scenario_from_dict

    source = DistributionSource(EncounterDistribution())
    return [scenario_from_dict(json.loads(source.scenario(int(seed), i).model_dump_json()))
            for i in range(int(n))]


PERIOD_KINDS = ("normal", "evasion", "critical")
"""The kinds of planning period :func:`block_profile` splits the planner's time by: NORMAL,
EVASION with the critical flag down, and EVASION with it up (the periods in which the
daa profile's escape seeds run)."""


def _add_period_kinds(by_kind: dict, rec, n_steps: int) -> None:
    """Add the first ``n_steps`` periods of every host of ``rec`` to ``by_kind`` {kind:
    [periods, strategy time s, solve time s, iterations]}."""
    mode = np.asarray(rec.mode[:, :n_steps])
    critical = np.asarray(rec.critical[:, :n_steps])
    evading = mode == MODE_EVASION
    masks = {"normal": ~evading, "evasion": evading & ~critical, "critical": evading & critical}
    strategy = np.asarray(rec.strategy_time[:, :n_steps])
    solve = np.asarray(rec.solve_time[:, :n_steps])
    iterations = np.asarray(rec.iterations[:, :n_steps], dtype=float)
    for kind, mask in masks.items():
        by_kind[kind] += (np.count_nonzero(mask), float(np.sum(strategy[mask])),
                          float(np.sum(solve[mask])), float(np.sum(iterations[mask])))


def _period_kind_table(by_kind: dict) -> dict:
    """{kind: share_of_periods, us_per_period (the strategy's time), solve_us_per_period
    (the solver's own), outside_solve_us_per_period (the rest: tie-break, escape seeds),
    iterations_mean, us_per_step (share times time: the kinds add up to the planner's
    us per step when every step has one host)} from :func:`_add_period_kinds`; None
    for a kind no period was of."""
    total = sum(float(v[0]) for v in by_kind.values())
    table = {}
    for kind, (periods, strategy_s, solve_s, iterations) in by_kind.items():
        if periods == 0:
            table[kind] = {"share_of_periods": 0.0, "us_per_period": None,
                           "solve_us_per_period": None, "outside_solve_us_per_period": None,
                           "iterations_mean": None, "us_per_step": 0.0}
            continue
        table[kind] = {
            "share_of_periods": periods / total,
            "us_per_period": 1e6 * strategy_s / periods,
            "solve_us_per_period": 1e6 * solve_s / periods,
            "outside_solve_us_per_period": 1e6 * (strategy_s - solve_s) / periods,
            "iterations_mean": iterations / periods,
            "us_per_step": 1e6 * strategy_s / total,
        }
    return table


def block_profile(scenarios) -> dict:
    """Where one closed-loop encounter-step's time goes, block by block [us per step].

    Method: every scenario is flown twice in this process, one after the other, from
    the same loop state: once by :func:`evade.sim.loop.fly` (untimed, the production
    kernel) and once by :func:`fly_timed`, a compiled harness that calls the very same
    block kernels in the same order with a clock reading between blocks (the records of
    both runs are compared: ``identical_to_fly``). Each block's total [ns] over all
    steps is divided by the number of encounter-steps (a step of an H-host encounter
    counts once and holds H hosts' blocks). ``planner`` is the strategy's own time
    inside ``decide`` (``strategy_time`` of the record); ``decide_other`` the rest of
    ``decide`` (course reference, supervisor, separations). The timer's cost
    (``timer_ns``, the smallest gap of two readings) is subtracted once per timed
    section. Python-side costs per step are reported apart: building the loop
    (:func:`evade.sim.simulator.build_loop`, scenario to compiled records) and the
    results and metrics (:func:`evade.sim.simulator._results` and the campaign's
    :func:`evade.campaign.daa_metrics.encounter_metrics`). ``fly_us_per_step`` is the
    untimed kernel's wall time per step, ``timed_us_per_step`` the harness's; their
    difference is the timing's own overhead. Wall-clock figures on a shared machine:
    indicative.

    Parameters
    ----------
    scenarios : sequence of Scenario

    Returns
    -------
    dict
        ``block_us_per_step`` {block: us}, ``planner_share`` (of the timed step),
        ``planner_by_period`` {kind of :data:`PERIOD_KINDS`: its share of the periods,
        the planner's time per period, inside and outside the solve, the iterations},
        ``python_us_per_step`` {stage: us}, ``steps``, ``encounters``,
        ``fly_us_per_step``, ``timed_us_per_step``, ``single_core_steps_per_s`` (steps
        over the whole in-process cost: build, fly, results), ``identical_to_fly``,
        ``timer_ns``.
    """
    from .campaign.daa_metrics import (
        DEFAULT_NMAC,
        DEFAULT_WELL_CLEAR,
        encounter_metrics,
        parse_threshold,
    )
    from .sim.loop import fly

    nmac = parse_threshold(DEFAULT_NMAC)
    well_clear = parse_threshold(DEFAULT_WELL_CLEAR)
    timer = float(_clock_cost_ns(1000))
    clock = np.zeros(len(BLOCKS))
    calls = np.zeros(len(BLOCKS))
    steps = 0
    strategy_ns = 0.0
    build_s = fly_s = timed_s = results_s = metrics_s = 0.0
    identical = True
    by_kind = {kind: np.zeros(4) for kind in PERIOD_KINDS}
    for scenario in scenarios:
        t0 = time.perf_counter()
        loop = build_loop(scenario)
        t1 = time.perf_counter()
        n_steps, end = fly(*loop.kernel_args())
        t2 = time.perf_counter()
        result = _results(scenario, loop, n_steps, end)
        t3 = time.perf_counter()
        encounter_metrics(result, nmac, well_clear)
        t4 = time.perf_counter()
        reference = {name: np.array(getattr(loop.rec, name)) for name in (
            "measured", "command", "iterations", "mode", "plan_cost")}
        timed = build_loop(scenario)
        t5 = time.perf_counter()
        timed_steps, _ = fly_timed(*timed.kernel_args(), clock)
        t6 = time.perf_counter()
        identical &= timed_steps == n_steps and all(
            np.array_equal(getattr(timed.rec, name), value, equal_nan=True)
            for name, value in reference.items())
        hosts = len(loop.hosts)
        centralized = bool(loop.settings.centralized)
        per_host = n_steps * hosts
        calls += np.array([per_host, 0 if centralized else per_host,
                           0 if centralized else per_host, per_host if centralized else 0,
                           per_host, per_host, per_host, per_host, per_host, n_steps])
        strategy_ns += float(np.sum(timed.rec.strategy_time[:, :n_steps])) * 1e9
        _add_period_kinds(by_kind, timed.rec, n_steps)
        steps += int(n_steps)
        build_s += t1 - t0
        fly_s += t2 - t1
        results_s += t3 - t2
        metrics_s += t4 - t3
        timed_s += t6 - t5
    if steps == 0:
        raise ValueError("block_profile: no step flown")
    net = np.maximum(clock - timer * calls, 0.0)
    per_step = {name: float(net[i]) * 1e-3 / steps for i, name in enumerate(BLOCKS)}
    planner = strategy_ns * 1e-3 / steps
    per_step["planner"] = planner
    per_step["decide_other"] = max(per_step["decide"] - planner, 0.0)
    timed_total = float(np.sum(net)) * 1e-3 / steps
    python = {"build_loop": 1e6 * build_s / steps, "results": 1e6 * results_s / steps,
              "encounter_metrics": 1e6 * metrics_s / steps}
    in_process = build_s + fly_s + results_s + metrics_s
    return {
        "encounters": len(scenarios),
        "steps": steps,
        "block_us_per_step": per_step,
        "blocks_us_per_step_total": timed_total,
        "planner_share": planner / timed_total if timed_total > 0 else None,
        "planner_by_period": _period_kind_table(by_kind),
        "python_us_per_step": python,
        "fly_us_per_step": 1e6 * fly_s / steps,
        "timed_us_per_step": 1e6 * timed_s / steps,
        "single_core_steps_per_s": steps / in_process if in_process > 0 else None,
        "identical_to_fly": bool(identical),
        "timer_ns": timer,
        "method": "compiled harness (fly_timed) calling the loop's block kernels in order, "
                  "clock read between blocks; same encounters flown by fly() untimed",
    }


def campaign_benchmark(n: int = 200, seed: int = 2026, *, workers: int | None = None,
                       scheduler=None, progress: bool = True, profile_encounters_n: int = 20,
                       out_dir=None) -> dict:
    """``evade bench-campaign``: campaign throughput plus where the time goes.

    :func:`evade.campaign.runner.bench_campaign` (equipped-only and paired throughput on
    every worker), then, in this process, :func:`block_profile` over the first
    ``min(n, profile_encounters_n)`` encounters of the same campaign; the profile's
    ``block_us_per_step`` is copied to the top level, and
    ``target_encounter_steps_per_s`` is issue 9's 100,000 equipped encounter-steps per
    second on 2 cores (``target_met``).
    """
    from .campaign.runner import bench_campaign

    results = bench_campaign(n, seed, workers=workers, scheduler=scheduler,
                             progress=progress, out_dir=out_dir)
    profile = block_profile(profile_encounters(min(int(n), int(profile_encounters_n)), seed))
    results["target_encounter_steps_per_s"] = THROUGHPUT_TARGET
    rate = results.get("encounter_steps_per_s")
    results["target_met"] = None if rate is None else rate >= THROUGHPUT_TARGET
    results["block_us_per_step"] = profile["block_us_per_step"]
    results["profile"] = {k: v for k, v in profile.items() if k != "block_us_per_step"}
    return results
