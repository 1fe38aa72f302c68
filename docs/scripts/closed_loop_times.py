"""Closed-loop solve times of ``evade bench``'s two scenarios, for comparing commits.

Flies ``head-on`` (1 bogey) and ``three-bogeys`` with each solver named on the command
line, 7 times each, and prints the medians over the flights of the EVASION solves'
median and p99 and of the whole flight's solve time [ms]. Run it in each checkout, one
after the other, with nothing else running:

    PYTHONPATH=src python docs/scripts/closed_loop_times.py gradient,ddp
"""

import sys

import numpy as np

from evade.sim.library import builtin_scenario
from evade.sim.simulator import simulate
from evade.supervisor import MODE_EVASION

solvers = sys.argv[1].split(",") if len(sys.argv) > 1 else ["gradient", "ddp"]
lines = []
for name in ("head-on", "three-bogeys"):
    for solver in solvers:
        scenario = builtin_scenario(name).with_changes(**{"planner.solver": solver})
        simulate(scenario.with_changes(duration_s=1.0))  # load the kernels
        medians, p99s, totals = [], [], []
        for _ in range(7):
            result = simulate(scenario)
            evasion = result.solve_time[result.mode == MODE_EVASION] * 1e3
            medians.append(np.median(evasion))
            p99s.append(np.percentile(evasion, 99))
            totals.append(result.solve_time.sum() * 1e3)
        lines.append(f"{name}/{solver}: EVASION median {np.median(medians):.3f}, "
                     f"p99 {np.median(p99s):.3f}, flight total {np.median(totals):.1f} ms")
print("\n".join(lines))
