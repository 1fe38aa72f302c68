"""What reusing the rollout's penalty partials in the costate pass could save, at most.

The lead: the rollout evaluates the volume-shaped penalty of eq. (8) at every step, and
the costate pass evaluates it again for its gradient. Storing the partials during the
rollout would save the second evaluation (less the storing, and wasted on rejected line-
search trials). This times one rollout (``rollout_cost``) and one costate pass
(``costate_gradient``), the compiled kernels of every iteration, on the EVASION problem
of ``evade bench`` at N = 100 with 1 and 3 bogeys, with the ``daa`` profile's shaped
penalty (the sNMAC cylinder grown by its margin, p = 2, 0.25 sigma of inflation with a
0.8 m spread, the collision sphere) and once more without any penalty (w_P = 0). The
difference of the two costate passes is the most the reuse can save per iteration.
Best of 5 runs of 20,000 calls each. Run it with nothing else running:

    PYTHONPATH=src python docs/scripts/penalty_gradient_share.py
"""
import time

import numpy as np

from evade.cost import build_cost
from evade.optim.benchmark import evasion_problem
from evade.optim.kernels import costate_gradient, make_workspace, rollout_cost
from evade.optim.solver import OptimalControlProblem, input_groups, input_scale
from evade.profiles import get_profile
from evade.supervisor import EVASION_WEIGHTS
from evade.vehicles.planning import RotorcraftPlanningModel
from evade.volumes import protected_volume

REPEATS, CALLS, SPREAD_M = 5, 20_000, 0.8
model = RotorcraftPlanningModel(dt=0.04)
daa = get_profile("daa")
grown = protected_volume("snmac").grown(daa.volume_margin)
shaped = EVASION_WEIGHTS.replace(volume_extent=(grown.horizontal_m, grown.vertical_m),
                                 volume_power=daa.volume_power, inflation=daa.inflation,
                                 sphere_weight=daa.sphere_weight)


def best_time(call) -> float:
    """Best of REPEATS mean times of CALLS calls [s]."""
    call()
    best = np.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        for _ in range(CALLS):
            call()
        best = min(best, (time.perf_counter() - start) / CALLS)
    return best


for bogeys in (1, 3):
    problem, x0 = evasion_problem(model, 100, bogeys, seed=3)
    spreads = np.full(problem.obstacles.shape[:2] + (2,), SPREAD_M)
    obstacles = np.concatenate([problem.obstacles, spreads], axis=2)
    times = {}
    for label, weights in (("shaped", shaped), ("none", shaped.replace(proximity_gain=0.0))):
        p = OptimalControlProblem.build(model, build_cost(model, weights), problem.x_ref,
                                        problem.u_ref, obstacles)
        work = make_workspace(model.n_states, model.n_inputs, 100, input_scale(model),
                              input_groups(model))
        U = np.zeros((100, model.n_inputs))
        G = np.zeros_like(U)
        times[label] = (
            best_time(lambda p=p, work=work, U=U, x0=x0: rollout_cost(
                model.params, p.cost, x0, U, p.x_ref, p.u_ref, p.obstacles, p.valid, work.X)),
            best_time(lambda p=p, work=work, U=U, G=G: costate_gradient(
                model.params, p.cost, work.X, U, p.x_ref, p.u_ref, p.obstacles, p.valid, work,
                G)))
    rollout, costate = (1e6 * t for t in times["shaped"])
    saved = costate - 1e6 * times["none"][1]
    print(f"N = 100, B = {bogeys}: rollout {rollout:.1f} us, costate pass {costate:.1f} us, "
          f"of which the penalty {saved:.1f} us = {100 * saved / (rollout + costate):.0f} % "
          f"of one rollout and costate pass")
