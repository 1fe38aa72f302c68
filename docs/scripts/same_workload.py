"""Throughput of two commits on the same encounters: one process, CPU time.

The campaign distribution and the default profile change between commits, so
``evade bench-campaign`` figures of two commits fly different encounters. This script
flies the *same* scenario files under each commit:

    # in a checkout of the older commit: write its first N campaign encounters
    PYTHONPATH=src python docs/scripts/same_workload.py dump encounters.json 200
    # in each checkout (the newer one with the old profile, e.g. paper)
    PYTHONPATH=src python docs/scripts/same_workload.py fly encounters.json [PROFILE]

It prints the encounter-steps flown per CPU-second of ``simulate`` (build, fly,
results and metrics; the kernels are loaded before the clock starts).
"""

import json
import sys
import time

mode = sys.argv[1]
if mode == "dump":
    from evade.campaign.distribution import (
        EncounterDistribution,
        encounter_seed,
        sample_encounter,
    )

    n = int(sys.argv[3])
    texts = [sample_encounter(EncounterDistribution(), encounter_seed(2026, i),
                              name=f"encounter-{i}").model_dump_json() for i in range(n)]
    with open(sys.argv[2], "w") as handle:
        json.dump(texts, handle)
    sys.exit()

from evade.sim.scenario import Scenario  # noqa: E402
from evade.sim.simulator import simulate  # noqa: E402

with open(sys.argv[2]) as handle:
    texts = json.load(handle)
profile = sys.argv[3] if len(sys.argv) > 3 else None
scenarios = []
for text in texts:
    scenario = Scenario.model_validate_json(text)
    scenarios.append(scenario.with_changes(profile=profile) if profile else scenario)
simulate(scenarios[0].with_changes(duration_s=1.0))  # load the compiled kernels
steps = 0
cpu = time.process_time()
for scenario in scenarios:
    steps += len(simulate(scenario).mode)
cpu = time.process_time() - cpu
print(json.dumps({"profile": profile, "encounters": len(scenarios), "steps": steps,
                  "cpu_s": round(cpu, 2), "steps_per_cpu_s": round(steps / cpu)}))
