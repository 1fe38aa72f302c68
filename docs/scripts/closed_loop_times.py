"""Closed-loop solve times of ``evade bench``'s two scenarios, for comparing commits.

Flies ``head-on`` (1 bogey) and ``three-bogeys`` with each solver configuration named on
the command line (keys of ``evade.optim.solver.SOLVER_CONFIGS``; default: all of them),
7 times each after a warm-up, and prints the medians over the flights of the EVASION
solves' median and p99 (with the p99's range) and of the whole flight's solve time [ms].
Run it in each checkout, one after the other, with nothing else running:

    PYTHONPATH=src python docs/scripts/closed_loop_times.py gradient,ddp
"""

import sys

import numpy as np

from evade.optim.solver import SOLVER_CONFIGS
from evade.sim.library import builtin_scenario
from evade.sim.simulator import simulate
from evade.supervisor import MODE_EVASION

configs = sys.argv[1].split(",") if len(sys.argv) > 1 else list(SOLVER_CONFIGS)
for name in ("head-on", "three-bogeys"):
    for config in configs:
        solver, preconditioner = SOLVER_CONFIGS[config]
        scenario = builtin_scenario(name).with_changes(
            **{"planner.solver": solver, "planner.preconditioner": preconditioner})
        simulate(scenario.with_changes(duration_s=1.0))  # load or compile the kernels
        medians, p99s, totals = [], [], []
        for _ in range(7):
            result = simulate(scenario)
            evasion = result.solve_time[result.mode == MODE_EVASION] * 1e3
            medians.append(np.median(evasion))
            p99s.append(np.percentile(evasion, 99))
            totals.append(result.solve_time.sum() * 1e3)
        print(f"{name}/{config}: EVASION median {np.median(medians):.3f}, p99 "
              f"{np.median(p99s):.3f} ({min(p99s):.3f}-{max(p99s):.3f}), flight total "
              f"{np.median(totals):.1f} ms", flush=True)
