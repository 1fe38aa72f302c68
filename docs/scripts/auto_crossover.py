"""Where ``solver="auto"`` switches: the gradient method with the diagonal preconditioner
against ddp, over the horizon N.

For each N in 50-200, eleven EVASION problems of ``evade bench``: its five equal-accuracy
encounters (1-3 bogeys) and the scaling grid's problem at each B in {1, 2, 4, 8, 16, 32};
cold start, converged to the scaled projected-gradient norm 1e-6, best of 5 solves (the
benchmark's own timing, ``evade.optim.benchmark._solve``: a solve over 1 s timed once;
a cap of 2 s). Run it with nothing else running:

    PYTHONPATH=src python docs/scripts/auto_crossover.py

Each line gives, per method, the median time [ms] over the five equal-accuracy problems
and over all eleven, how many converged, and on how many ddp was the faster (or the
gradient method did not converge). ``evade.optim.solver.AUTO_DDP_FROM`` is set from it.
"""
import numpy as np

from evade.optim import benchmark as bm
from evade.vehicles.planning import RotorcraftPlanningModel

model = RotorcraftPlanningModel(dt=0.04)
names = ["gradient_diagonal", "ddp"]
warm_up, x0 = bm.evasion_problem(model, 25, 2)
for name in names:
    bm._solve(model, warm_up, x0, warm_up.u_ref, name, 1, 0.0)  # compile or load first
for N in (50, 75, 100, 125, 150, 175, 200):
    cases = [bm.equal_accuracy_case(i) for i in range(5)] + \
        [(B, 1000 * N + B) for B in (1, 2, 4, 8, 16, 32)]
    found = {name: [] for name in names}  # (best time [ms], converged)
    for B, seed in cases:
        problem, x0 = bm.evasion_problem(model, N, B, seed)
        for name in names:
            result, seconds = bm._solve(model, problem, x0, problem.u_ref, name, 5, 2.0)
            found[name].append((1e3 * seconds, result.status_name == "converged"))
    line = f"N={N:4d}"
    for name in names:
        times = [time for time, _ in found[name]]
        converged = sum(ok for _, ok in found[name])
        line += (f" | {name} eq-median {np.median(times[:5]):.3f} all-median "
                 f"{np.median(times):.3f} conv {converged}/{len(cases)}")
    ddp_faster = sum(ddp[0] < gradient[0] or not gradient[1]
                     for ddp, gradient in zip(found["ddp"], found["gradient_diagonal"],
                                              strict=True))
    print(line + f" | ddp faster on {ddp_faster}/{len(cases)}", flush=True)
