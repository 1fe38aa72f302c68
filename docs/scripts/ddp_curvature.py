"""When DDP adds the dynamics' second-order term: iterations and times for each threshold.

``settings.curvature_below`` is the scaled projected-gradient norm below which the
backward pass adds ``V'_x . f_xx`` (the drag's curvature) to ``Q_xx``: 0 is iLQR
throughout, above 2 (the norm's maximum) is full DDP throughout. This solves the
bench's five equal-accuracy problems and twelve others (1-3 bogeys, seeds
1000 + 7 i) at N = 100 and 400, cold, to 1e-6, with each threshold, and prints per
threshold and horizon the total iterations, the median of the best-of-3 solve times
[ms], and how many problems ended in another local minimum than with 0:

    PYTHONPATH=src python docs/scripts/ddp_curvature.py
"""

import numpy as np

from evade.optim import benchmark as bm
from evade.optim.solver import default_settings, make_solver
from evade.vehicles.planning import RotorcraftPlanningModel

THRESHOLDS = (0.0, 0.5, 1.0, 2.0, 3.0)
model = RotorcraftPlanningModel(dt=0.04)
cases = [("bench", *bm.equal_accuracy_case(i)) for i in range(5)]
cases += [("other", 1 + i % 3, 1000 + 7 * i) for i in range(12)]
_, base = bm.converged_settings("ddp", 10.0)
warm_up, x0 = bm.evasion_problem(model, 25, 2)
make_solver(model, 25, base, "ddp").solve(warm_up, x0, warm_up.u_ref)
for N in (100, 400):
    problems = [(group, *bm.evasion_problem(model, N, B, seed)) for group, B, seed in cases]
    reference = None
    for threshold in THRESHOLDS:
        settings = default_settings(**{**base._asdict(), "curvature_below": threshold})
        iterations = {"bench": 0, "other": 0}
        times = {"bench": [], "other": []}
        costs = []
        for group, problem, x0 in problems:
            best = np.inf
            for _ in range(3):
                result = make_solver(model, N, settings, "ddp").solve(problem, x0,
                                                                      problem.u_ref)
                best = min(best, result.solve_time)
            iterations[group] += result.iterations
            times[group].append(1e3 * best)
            costs.append(result.cost)
        costs = np.array(costs)
        if reference is None:
            reference = costs
        other_minima = int(np.sum(np.abs(costs / reference - 1.0) > 1e-9))
        print(f"N={N} curvature_below={threshold:g}: iterations bench {iterations['bench']}, "
              f"other {iterations['other']}; median ms bench "
              f"{np.median(times['bench']):.3f}, other {np.median(times['other']):.3f}; "
              f"other local minima {other_minima}", flush=True)
