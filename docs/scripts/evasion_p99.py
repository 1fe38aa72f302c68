"""Closed-loop EVASION solve-time p99 at N = 100, for comparing commits.

Flies the bench's two scenarios (``head-on``, ``three-bogeys``) with each solver
configuration, seven flights each after a warm-up, and prints the median and range of
the seven flights' p99 solve time on EVASION steps, and the median of their medians
[ms]. Run it in each checkout, alternating, with nothing else running:

    PYTHONPATH=src python docs/scripts/evasion_p99.py
"""

import numpy as np

from evade.optim.solver import SOLVER_CONFIGS
from evade.sim.library import builtin_scenario
from evade.sim.simulator import simulate
from evade.supervisor import MODE_EVASION

for name in ("head-on", "three-bogeys"):
    for config, (solver, preconditioner) in SOLVER_CONFIGS.items():
        scenario = builtin_scenario(name).with_changes(
            **{"planner.solver": solver, "planner.preconditioner": preconditioner})
        simulate(scenario.with_changes(duration_s=1.0))  # load or compile the kernels
        p99, median = [], []
        for _ in range(7):
            result = simulate(scenario)
            evasion = 1e3 * result.solve_time[result.mode == MODE_EVASION]
            p99.append(np.percentile(evasion, 99))
            median.append(np.median(evasion))
        print(f"{name:14s} {config:18s} EVASION p99 {np.median(p99):.3f} ms "
              f"({min(p99):.3f}-{max(p99):.3f}), median {np.median(median):.3f} ms",
              flush=True)
