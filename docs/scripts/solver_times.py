"""Converged cold solve times of the bench's equal-accuracy problems, for comparing commits.

The five encounters of ``evade bench``'s equal-accuracy comparison (1-3 bogeys), cold
start, tolerance 1e-6 on the scaled projected gradient, no deadline; each configuration
at N = 100 and ddp also at N = 400. Run it in each checkout, one after the other, with
nothing else running (the kernels are loaded or compiled before the clock starts):

    PYTHONPATH=src python docs/scripts/solver_times.py

It prints, per configuration, the median over the problems of the best of 9 solves
[ms], and per problem ``time/iterations/cost``; equal iterations and costs mean the
commits took the same iterates.
"""

import numpy as np

from evade.optim import benchmark as bm
from evade.optim.solver import make_solver
from evade.vehicles.planning import RotorcraftPlanningModel

model = RotorcraftPlanningModel(dt=0.04)
names = ["gradient", "gradient_diagonal", "ddp"]
warm_up, x0 = bm.evasion_problem(model, 25, 2)
for name in names:
    bm._solve(model, warm_up, x0, warm_up.u_ref, name, 1, 0.0)
for N in (100, 400):
    for name in names:
        if N == 400 and name != "ddp":
            continue  # the gradient configurations do not converge there (README)
        solver, settings = bm.converged_settings(name, 10.0)
        best, cells = [], []
        for index in range(5):
            problem, x0 = bm.evasion_problem(model, N, *bm.equal_accuracy_case(index))
            times = []
            for _ in range(9):
                result = make_solver(model, N, settings, solver).solve(problem, x0,
                                                                       problem.u_ref)
                times.append(result.solve_time)
            best.append(min(times))
            cells.append(f"{1e3 * min(times):.3f}/{result.iterations}/{result.cost:.9g}")
        print(f"N={N} {name:18s} median {1e3 * np.median(best):.3f} ms | " + "  ".join(cells),
              flush=True)
