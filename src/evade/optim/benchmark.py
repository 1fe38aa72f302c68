"""Solver-level benchmark: converged solve time against the horizon and the number of
bogeys, for both compiled solvers and for IPOPT, at equal accuracy.

:func:`run_solver_benchmark` returns a dict (JSON-ready) and prints nothing; ``evade
bench --json`` reports it. What it measures:

**Problems.** Representative EVASION problems (:func:`evasion_problem`): the host in trim
at 3 m/s cruise, 10 m up, on a straight eastbound course; ``B`` bogeys at 8-12 m/s from
incident angles spread around head-on (within +-115 deg), each predicted at constant
velocity on a collision course (miss distance 0-2 m horizontally, 0-1 m vertically) with
its closest approach 2.0-3.5 s ahead; EVASION weights (:data:`evade.supervisor.EVASION_WEIGHTS`).
The geometry is the same for every horizon (a longer horizon also plans the return to the
course), drawn from a seeded generator.

**Accuracy.** Every solve of our solvers must reach the stationarity test: a scaled
projected-gradient norm <= ``tolerance`` (1e-6; ``cost_tolerance = 0`` so nothing else
stops them; no wall-clock budget but a cap of 10 s per solve). A solve that stops otherwise
is reported with its status and left out of the fits and speed-ups. IPOPT (CasADi, exact
Hessian, multiple shooting, :mod:`evade.optim.reference`) runs with its ``tol = 1e-8``;
when its cost is still above the better of ours by more than 1e-9 (relative) it is
solved again with ``tol = 1e-10`` ("tolerance matched by achieved cost"); the tolerance
used is reported. Solve times exclude IPOPT's NLP build.

**Starts.** Cold: the trim input along the whole horizon (``u_ref``). Warm: the problem
one control period later (the host at the first planned state, the predictions one step
on), started from the cold solution shifted by one step, as the closed loop does; IPOPT
gets the same warm start.

**Grid.** N in {25, 50, 100, 200, 400, 800} x B in {1, 2, 4, 8, 16, 32} for each
configuration of ``SOLVER_CONFIGS`` (the two solvers, the gradient method with its
diagonal preconditioner, and ``auto``, which runs one of those by the horizon;
``quick``: N in {25, 100, 400}, B in {1, 4}). IPOPT is sampled: the N row at B = 1
and the B column at N = 100 (its NLP build alone takes seconds at N B >= 3200).

**Fits.** Growth exponents by log-log least squares over the converged cells: time,
iterations and time per iteration against N (per B) and against B (per N).

**Equal-accuracy speed-up** at N = 100 and N = 400: over ``problems`` encounters (1-3
bogeys), for each configuration of ``SOLVER_CONFIGS``, IPOPT's time over ours, both
converged as above, median over the encounters (cold and warm), with the cost gaps to IPOPT.

Times are wall clock inside the solvers (``PlanResult.solve_time``; IPOPT's solve call),
the minimum over ``repeats`` solves (the least disturbed by other load: the machine is
shared, so the numbers are indicative; a solve over 1 s is timed once).
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from ..cost import build_cost
from ..course import make_course, reference_along, straight_route
from .solver import SOLVER_CONFIGS, OptimalControlProblem, default_settings, make_solver

HORIZONS = (25, 50, 100, 200, 400, 800)
BOGEYS = (1, 2, 4, 8, 16, 32)
QUICK_HORIZONS = (25, 100, 400)
QUICK_BOGEYS = (1, 4)
# the configurations of the scaling grid and of the equal-accuracy comparison
SOLVER_NAMES = tuple(SOLVER_CONFIGS)
EQUAL_ACCURACY_NAMES = SOLVER_NAMES
TOLERANCE = 1e-6  # scaled projected gradient, every configuration


def evasion_problem(model, horizon: int, bogeys: int, seed: int = 0, step: int = 0):
    """A representative EVASION problem (module docstring), ``step`` periods on.

    Returns ``(problem, x0)``; for ``step > 0`` the caller supplies ``x0`` (the
    planned state) and only ``problem`` is meaningful.
    """
    from ..supervisor import EVASION_WEIGHTS

    rng = np.random.default_rng(seed)
    start = np.array([0.0, 0.0, 10.0])
    cruise = 3.0
    x0, _ = model.trim(start, [cruise, 0.0, 0.0])
    dt = model.dt
    positions, velocities = [], []
    for _ in range(bogeys):
        closest = rng.uniform(2.0, 3.5)  # s
        angle = np.pi + rng.uniform(-2.0, 2.0)  # incident direction around head-on
        velocity = rng.uniform(8.0, 12.0) * np.array([np.cos(angle), np.sin(angle), 0.0])
        miss = np.array([0.0, rng.uniform(-2.0, 2.0), rng.uniform(-1.0, 1.0)])
        host_then = start + np.array([cruise * closest, 0.0, 0.0])
        positions.append(host_then + miss - closest * velocity)
        velocities.append(velocity)
    times = dt * (step + np.arange(horizon + 1))
    obstacles = np.array([p + np.outer(times, v) for p, v in zip(positions, velocities,
                                                                   strict=True)])
    course = make_course(model, straight_route(start, 0.0, 5000.0), cruise)
    position = start + np.array([cruise * dt * step, 0.0, 0.0])
    x_ref, u_ref = reference_along(course, model, position, dt, horizon)
    problem = OptimalControlProblem.build(model, build_cost(model, EVASION_WEIGHTS), x_ref,
                                          u_ref, obstacles)
    return problem, x0


def _warm_problem(model, horizon, bogeys, seed, cold_result):
    """The problem one period later, from the first planned state, with the shifted plan."""
    problem, _ = evasion_problem(model, horizon, bogeys, seed, step=1)
    x_ref, u_ref = reference_along(
        make_course(model, straight_route([0.0, 0.0, 10.0], 0.0, 5000.0), 3.0), model,
        cold_result.x[1, list(model.position_index)], model.dt, horizon)
    problem = OptimalControlProblem.build(model, problem.cost, x_ref, u_ref, problem.obstacles)
    warm = np.vstack([cold_result.u[1:], cold_result.u[-1:]])
    return problem, cold_result.x[1].copy(), warm


def equal_accuracy_case(index: int) -> tuple[int, int]:
    """``(bogeys, seed)`` of the equal-accuracy comparison's encounter ``index``
    (1, 2 and 3 bogeys in turn), for :func:`evasion_problem`."""
    return 1 + index % 3, 77 + 13 * index


def converged_settings(solver: str, cap: float):
    """``(name, settings)`` of the configuration ``solver`` (a key of ``SOLVER_CONFIGS``)
    solving to the scaled projected-gradient ``TOLERANCE`` only, within ``cap`` [s]
    (0: no deadline)."""
    name, preconditioner = SOLVER_CONFIGS[solver]
    return name, default_settings(max_iterations=10_000_000, tolerance=TOLERANCE,
                                  cost_tolerance=0.0, time_budget=cap,
                                  preconditioner=preconditioner)


def _solve(model, problem, x0, u0, solver, repeats, cap):
    """Solve with the configuration ``solver`` (a key of ``SOLVER_CONFIGS``)."""
    name, settings = converged_settings(solver, cap)
    times = []
    result = None
    for _ in range(repeats):
        # a fresh solver each time: nothing (the gradient method's step) is carried over
        result = make_solver(model, problem.horizon, settings, name).solve(problem, x0, u0)
        times.append(result.solve_time)
        if result.solve_time > 1.0:
            break  # a slow solve is timed once
    return result, float(np.min(times))


def _row(result, seconds):
    converged = result.status_name == "converged"
    return {
        "time_ms": 1e3 * seconds,
        "iterations": int(result.iterations),
        "per_iteration_us": 1e6 * seconds / max(result.iterations, 1),
        "status": result.status_name,
        "converged": converged,
        "cost": float(result.cost),
        "projected_gradient_norm": float(result.projected_gradient_norm),
    }


def _ipopt(problem, x0, u0, best_cost, repeats=1):
    """IPOPT at tol 1e-8, tightened to 1e-10 if its cost is above ``best_cost``."""
    from .reference import solve_reference

    result = None
    used = 0.0
    for tol in (1e-8, 1e-10):
        result = solve_reference(problem, x0, u0, tol=tol)
        used = tol
        if not np.isfinite(best_cost) or result.cost <= best_cost * (1 + 1e-9) + 1e-12:
            break
    seconds = result.solve_time
    for _ in range(repeats - 1):
        if seconds > 1.0:
            break  # a slow solve is timed once
        seconds = min(seconds, solve_reference(problem, x0, u0, tol=used).solve_time)
    return {
        "time_ms": 1e3 * seconds,
        "build_ms": 1e3 * result.build_time,
        "iterations": int(result.iterations),
        "per_iteration_us": 1e6 * seconds / max(result.iterations, 1),
        "status": result.status,
        "converged": bool(result.success),
        "tol": used,
        "cost": float(result.cost),
        "cost_check": float(result.cost_check),
    }


def _fit(x, y) -> float | None:
    """Slope of log y against log x (least squares); None with fewer than 2 points."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    keep = (x > 0) & (y > 0) & np.isfinite(y)
    if keep.sum() < 2 or np.unique(x[keep]).size < 2:
        return None
    return float(np.polyfit(np.log(x[keep]), np.log(y[keep]), 1)[0])


def _exponents(rows, horizons, bogeys):
    """Growth exponents of time, iterations, per-iteration time vs N (per B) and B (per N)."""
    out = {}
    for key in ("time_ms", "iterations", "per_iteration_us"):
        versus_n = {}
        versus_n_long = {}
        for B in bogeys:
            cells = [r for r in rows if r["B"] == B and r["converged"]]
            versus_n[str(B)] = _fit([r["N"] for r in cells], [r[key] for r in cells])
            long = [r for r in cells if r["N"] >= 100]
            versus_n_long[str(B)] = _fit([r["N"] for r in long], [r[key] for r in long])
        versus_b = {}
        for N in horizons:
            cells = [r for r in rows if r["N"] == N and r["converged"]]
            versus_b[str(N)] = _fit([r["B"] for r in cells], [r[key] for r in cells])
        out[key] = {"vs_N_per_B": versus_n, "vs_N_per_B_from_N100": versus_n_long,
                    "vs_B_per_N": versus_b}
    return out


def scaling_table(model, horizons, bogeys, repeats=3, cap=10.0, ipopt=True, progress=None):
    """The scaling grid (module docstring). Returns ``(rows, ipopt_rows)``."""
    rows, ipopt_rows = [], []
    for N in horizons:
        for B in bogeys:
            if progress:
                progress(f"scaling N={N} B={B}")
            problem, x0 = evasion_problem(model, N, B, seed=1000 * N + B)
            cold = {}
            for solver in SOLVER_NAMES:
                result, seconds = _solve(model, problem, x0, problem.u_ref, solver, repeats, cap)
                cold[solver] = result
                rows.append(dict(solver=solver, start="cold", N=N, B=B, **_row(result, seconds)))
            # warm: one period on, from the best cold plan shifted (the same for all)
            base = min(cold.values(), key=lambda r: r.cost)
            warm_problem, x1, warm = _warm_problem(model, N, B, 1000 * N + B, base)
            warm_results = {}
            for solver in SOLVER_NAMES:
                result, seconds = _solve(model, warm_problem, x1, warm, solver, repeats, cap)
                warm_results[solver] = result
                rows.append(dict(solver=solver, start="warm", N=N, B=B, **_row(result, seconds)))
            if ipopt and (B == 1 or N == 100):
                best = min(r.cost for r in cold.values() if r.status_name == "converged") if any(
                    r.status_name == "converged" for r in cold.values()) else np.inf
                entry = _ipopt(problem, x0, problem.u_ref, best, repeats)
                entry.update(N=N, B=B, start="cold")
                for solver, result in cold.items():
                    entry[f"cost_gap_{solver}"] = float(result.cost / entry["cost"] - 1.0)
                ipopt_rows.append(entry)
                best_warm = min(r.cost for r in warm_results.values())
                entry = _ipopt(warm_problem, x1, warm, best_warm, repeats)
                entry.update(N=N, B=B, start="warm")
                for solver, result in warm_results.items():
                    entry[f"cost_gap_{solver}"] = float(result.cost / entry["cost"] - 1.0)
                ipopt_rows.append(entry)
    return rows, ipopt_rows


def equal_accuracy(model, horizon, problems=5, repeats=3, cap=10.0, progress=None):
    """Speed-up over IPOPT at equal accuracy on ``problems`` encounters (1-3 bogeys)."""
    per_problem = []
    for index in range(problems):
        B, seed = equal_accuracy_case(index)
        if progress:
            progress(f"equal accuracy N={horizon} problem {index + 1}/{problems}")
        problem, x0 = evasion_problem(model, horizon, B, seed)
        entry = {"B": B, "seed": seed}
        cold = {}
        for solver in EQUAL_ACCURACY_NAMES:
            result, seconds = _solve(model, problem, x0, problem.u_ref, solver, repeats, cap)
            cold[solver] = result
            entry[solver] = _row(result, seconds)
        converged = [r.cost for r in cold.values() if r.status_name == "converged"]
        entry["ipopt"] = _ipopt(problem, x0, problem.u_ref, min(converged) if converged
                                else np.inf, repeats)
        base = min(cold.values(), key=lambda r: r.cost)
        warm_problem, x1, warm = _warm_problem(model, horizon, B, seed, base)
        warm_results = {}
        for solver in EQUAL_ACCURACY_NAMES:
            result, seconds = _solve(model, warm_problem, x1, warm, solver, repeats, cap)
            warm_results[solver] = result
            entry[f"{solver}_warm"] = _row(result, seconds)
        entry["ipopt_warm"] = _ipopt(warm_problem, x1, warm,
                                     min(r.cost for r in warm_results.values()), repeats)
        for solver in EQUAL_ACCURACY_NAMES:
            for suffix in ("", "_warm"):
                ours = entry[solver + suffix]
                theirs = entry["ipopt" + suffix]
                ours["cost_gap_vs_ipopt"] = ours["cost"] / theirs["cost"] - 1.0
                ours["speedup"] = theirs["time_ms"] / ours["time_ms"] if ours["converged"] \
                    else None
        per_problem.append(entry)
    summary = {"problems": per_problem}
    for solver in EQUAL_ACCURACY_NAMES:
        for suffix, label in (("", "cold"), ("_warm", "warm")):
            speedups = [p[solver + suffix]["speedup"] for p in per_problem
                        if p[solver + suffix]["speedup"] is not None]
            gaps = [p[solver + suffix]["cost_gap_vs_ipopt"] for p in per_problem]
            summary[f"{solver}_{label}"] = {
                "speedup_median": float(np.median(speedups)) if speedups else None,
                "speedup_min": float(np.min(speedups)) if speedups else None,
                "converged": f"{len(speedups)}/{len(per_problem)}",
                "time_ms_median": float(np.median([p[solver + suffix]["time_ms"]
                                                   for p in per_problem])),
                "cost_gap_pct_median": 100.0 * float(np.median(gaps)),
                "cost_gap_pct_max": 100.0 * float(np.max(gaps)),
            }
    summary["ipopt_cold_ms_median"] = float(np.median([p["ipopt"]["time_ms"]
                                                       for p in per_problem]))
    summary["ipopt_warm_ms_median"] = float(np.median([p["ipopt_warm"]["time_ms"]
                                                       for p in per_problem]))
    return summary


def run_solver_benchmark(quick: bool = False, model=None, repeats: int | None = None,
                         problems: int | None = None, ipopt: bool = True,
                         progress=None) -> dict:
    """The solver benchmark (module docstring); returns a dict and prints nothing.

    Parameters
    ----------
    quick : bool, the smaller grid (N in {25, 100, 400}, B in {1, 4}), one repeat,
        three equal-accuracy problems
    model : planning model (default: the R-50 rotorcraft at dt = 0.04 s)
    repeats : solves per cell (median time); default 3 (quick: 1)
    problems : encounters of the equal-accuracy comparison; default 5 (quick: 3)
    ipopt : include IPOPT (needs CasADi); False skips it and the speed-ups
    progress : optional callable taking a message string
    """
    from ..vehicles.planning import RotorcraftPlanningModel

    started = time.perf_counter()
    model = RotorcraftPlanningModel(dt=0.04) if model is None else model
    horizons = QUICK_HORIZONS if quick else HORIZONS
    bogeys = QUICK_BOGEYS if quick else BOGEYS
    repeats = (1 if quick else 3) if repeats is None else int(repeats)
    problems = (3 if quick else 5) if problems is None else int(problems)
    if ipopt:
        from .reference import ipopt_reference_available

        ipopt = ipopt_reference_available()
    # compile (or load) every kernel before the clock matters
    problem, x0 = evasion_problem(model, 25, 2)
    for solver in EQUAL_ACCURACY_NAMES:
        _solve(model, problem, x0, problem.u_ref, solver, 1, 0.0)
    rows, ipopt_rows = scaling_table(model, horizons, bogeys, repeats, ipopt=ipopt,
                                     progress=progress)
    exponents = {solver: {start: _exponents([r for r in rows if r["solver"] == solver
                                             and r["start"] == start], horizons, bogeys)
                          for start in ("cold", "warm")} for solver in SOLVER_NAMES}
    if ipopt_rows:
        cold = [r for r in ipopt_rows if r["start"] == "cold" and r["converged"]]
        exponents["ipopt"] = {
            "cold": {"time_ms": {
                "vs_N_at_B1": _fit([r["N"] for r in cold if r["B"] == 1],
                                   [r["time_ms"] for r in cold if r["B"] == 1]),
                "vs_B_at_N100": _fit([r["B"] for r in cold if r["N"] == 100],
                                     [r["time_ms"] for r in cold if r["N"] == 100])}}}
    out = {
        "tolerance": TOLERANCE,
        "horizons": list(horizons),
        "bogeys": list(bogeys),
        "repeats": repeats,
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpus": os.cpu_count()},
        "scaling": {"rows": rows, "ipopt": ipopt_rows, "exponents": exponents,
                    "ipopt_sampling": "IPOPT on the N row at B = 1 and the B column at N = 100"},
    }
    if ipopt:
        out["speedup_equal_accuracy"] = {
            f"N={N}": equal_accuracy(model, N, problems, repeats, progress=progress)
            for N in (100, 400)}
        out["targets"] = _targets(out)
    out["wall_time_s"] = time.perf_counter() - started
    return out


def _targets(out) -> dict:
    """The targets of issue 9, as measured (True / False / None when not measured).

    The cost target is judged on the warm-started problems (the closed loop's case,
    IPOPT given the same warm start); from a cold start a local solver may settle in
    another local minimum of the non-convex eq. (8) than IPOPT, which is reported as
    the share of encounters in the same minimum (gap below 0.1 %) and the worst gap.
    """
    speedups = out["speedup_equal_accuracy"]
    exponents = out["scaling"]["exponents"]

    def best(N, start="cold"):
        values = [speedups[f"N={N}"][f"{s}_{start}"]["speedup_median"]
                  for s in EQUAL_ACCURACY_NAMES]
        values = [v for v in values if v is not None]
        return max(values) if values else None

    def gaps(solver, start):
        suffix = "" if start == "cold" else "_warm"
        return [p[solver + suffix]["cost_gap_vs_ipopt"] for N in (100, 400)
                for p in speedups[f"N={N}"]["problems"]]

    growth = {s: {"all_N": exponents[s]["cold"]["time_ms"]["vs_N_per_B"].get("1"),
                  "N_from_100": exponents[s]["cold"]["time_ms"]["vs_N_per_B_from_N100"].get("1")}
              for s in SOLVER_NAMES}
    targets = {
        "speedup_N100": {"cold": best(100), "warm": best(100, "warm")},
        "speedup_N400": {"cold": best(400), "warm": best(400, "warm")},
        "time_growth_exponent_B1_cold": growth,
    }
    targets["speedup_N100_ge_100"] = None if best(100) is None else best(100) >= 100.0
    targets["speedup_N400_ge_50"] = None if best(400) is None else best(400) >= 50.0
    targets["time_growth_le_1.3"] = {
        s: None if g["N_from_100"] is None else g["N_from_100"] <= 1.3 for s, g in growth.items()}
    names = EQUAL_ACCURACY_NAMES
    targets["cost_gap_pct_max_warm"] = {s: 100.0 * max(gaps(s, "warm")) for s in names}
    targets["cost_within_0.1pct_warm"] = {s: max(gaps(s, "warm")) <= 1e-3 for s in names}
    targets["cold_same_minimum_share"] = {
        s: float(np.mean([abs(g) <= 1e-3 for g in gaps(s, "cold")])) for s in names}
    targets["cost_gap_pct_max_cold"] = {s: 100.0 * max(gaps(s, "cold")) for s in names}
    return targets


__all__ = ["evasion_problem", "equal_accuracy", "run_solver_benchmark", "scaling_table"]
