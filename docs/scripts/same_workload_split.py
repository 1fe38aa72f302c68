"""Same encounters as ``same_workload.py``, the step split into solve and the rest.

    PYTHONPATH=src python docs/scripts/same_workload_split.py encounters.json [PROFILE] [REPS]

For each of REPS flights of the encounters (default 2) it prints one JSON line: CPU
time per encounter-step, the recorded solve time per step (``solve_time``), solver
iterations per step and solve time per iteration. CPU per step minus solve per step is
the rest of the loop (every other block and the Python around each flight), so two
commits can be compared at equal solver work. To share the machine's noise, run two
commits at once, one process each.
"""

import json
import sys
import time

import numpy as np

from evade.sim.scenario import Scenario
from evade.sim.simulator import simulate

with open(sys.argv[1]) as handle:
    texts = json.load(handle)
profile = sys.argv[2] if len(sys.argv) > 2 and sys.argv[2] != "-" else None
reps = int(sys.argv[3]) if len(sys.argv) > 3 else 2
scenarios = [Scenario.model_validate_json(text) for text in texts]
if profile:
    scenarios = [scenario.with_changes(profile=profile) for scenario in scenarios]
simulate(scenarios[0].with_changes(duration_s=1.0))  # load the compiled kernels
for _ in range(reps):
    steps = 0
    solve_s = 0.0
    iterations = 0.0
    cpu = time.process_time()
    for scenario in scenarios:
        result = simulate(scenario)
        steps += len(result.mode)
        solve_s += float(np.nansum(np.asarray(result.solve_time, dtype=float)))
        iterations += float(np.nansum(np.asarray(result.iterations, dtype=float)))
    cpu = time.process_time() - cpu
    print(json.dumps({
        "profile": profile, "steps": steps,
        "cpu_us_per_step": round(1e6 * cpu / steps, 2),
        "solve_us_per_step": round(1e6 * solve_s / steps, 2),
        "iterations_per_step": round(iterations / steps, 3),
        "solve_us_per_iteration": round(1e6 * solve_s / max(iterations, 1.0), 2),
    }))
