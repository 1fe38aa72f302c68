"""The shaped penalty's cost in a rollout and a costate pass, and what keeping the
rollout's penalty partials for the costate pass saves (the solver's pair since
2026-12-24: ``rollout_cost_keeping`` and ``costate_gradient_kept_into``).

The times without the penalty (w_P = 0) should match the G-form kernels' on the same
problem (about 1.8 and 2.3 us on this machine): before 2026-12-24 a branch in the
shaped penalty made them 8.4 and 10.6 us (README, "A branch that cost half the
throughput").

The lead: the rollout evaluates the volume-shaped penalty of eq. (8) at every step, and
the costate pass evaluates it again for its gradient. Storing the partials during the
rollout would save the second evaluation (less the storing, and wasted on rejected line-
search trials). This times one rollout (``rollout_cost``) and one costate pass
(``costate_gradient``), the compiled kernels of every iteration, inside compiled loops
(a call from Python costs several microseconds more than the kernel), on the EVASION
problem of ``evade bench`` at N = 100 with 1, 2 and 3 bogeys, with the ``daa`` profile's
shaped penalty (the sNMAC cylinder grown by its margin, p = 2, 0.25 sigma of inflation
with a 0.8 m spread, the collision sphere) and once more without any penalty (w_P = 0,
as in NORMAL). The difference of the two costate passes is the most the reuse can save
per iteration; the kept pair is timed beside it, and its gradient is checked to be the
same, bit for bit. Best of 5 runs of 20,000 calls each. Run it with nothing else running:

    PYTHONPATH=src python docs/scripts/penalty_gradient_share.py
"""
import time

import numpy as np
from numba import njit

from evade.cost import build_cost
from evade.optim.benchmark import evasion_problem
from evade.optim.kernels import (
    costate_gradient,
    costate_gradient_kept_into,
    make_workspace,
    rollout_cost,
    rollout_cost_keeping,
)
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


@njit
def _rollouts(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, calls):
    total = 0.0
    for _ in range(calls):
        total += rollout_cost(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X)
    return total


@njit
def _costates(model, cost, X, U, x_ref, u_ref, obstacles, valid, work, G, calls):
    for _ in range(calls):
        costate_gradient(model, cost, X, U, x_ref, u_ref, obstacles, valid, work, G)
    return G[0, 0]


@njit
def _kept_rollouts(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X, partials, calls):
    total = 0.0
    for _ in range(calls):
        total += rollout_cost_keeping(model, cost, x0, U, x_ref, u_ref, obstacles, valid, X,
                                      partials)
    return total


@njit
def _kept_costates(model, cost, X, U, x_ref, u_ref, obstacles, valid, work, partials, G,
                   calls):
    lam, lam_next, A, B = work.costate, work.costate_next, work.A, work.B
    lx, lu, u_tmp = work.lx, work.lu, work.u_tmp
    for _ in range(calls):
        costate_gradient_kept_into(model, cost, X, U, x_ref, u_ref, obstacles, valid, lam,
                                   lam_next, A, B, lx, lu, u_tmp, partials, G)
    return G[0, 0]


def best_time(loop, *args) -> float:
    """Best of REPEATS mean times [s] of one call inside ``loop`` (CALLS calls)."""
    loop(*args, 1)
    best = np.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        loop(*args, CALLS)
        best = min(best, (time.perf_counter() - start) / CALLS)
    return best


for bogeys in (1, 2, 3):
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
        common = (model.params, p.cost)
        data = (p.x_ref, p.u_ref, p.obstacles, p.valid)
        times[label] = (best_time(_rollouts, *common, x0, U, *data, work.X),
                        best_time(_costates, *common, work.X, U, *data, work, G))
        if label == "shaped":
            partials = np.empty((obstacles.shape[0], 101, 3))
            G_kept = np.zeros_like(U)
            times["kept"] = (best_time(_kept_rollouts, *common, x0, U, *data, work.X,
                                       partials),
                             best_time(_kept_costates, *common, work.X, U, *data, work,
                                       partials, G_kept))
            same = np.array_equal(G, G_kept)
    (rollout, costate), (rollout_0, costate_0), (kept_rollout, kept_costate) = (
        (1e6 * a, 1e6 * b) for a, b in (times["shaped"], times["none"], times["kept"]))
    saved = costate - costate_0
    print(f"N = 100, B = {bogeys}: rollout {rollout:.1f} us ({rollout_0:.1f} without the "
          f"penalty), costate pass {costate:.1f} us ({costate_0:.1f}); the penalty's part "
          f"of the costate pass, {saved:.1f} us, is {100 * saved / (rollout + costate):.0f} "
          f"% of one rollout and costate pass; with the partials kept: rollout "
          f"{kept_rollout:.1f} us, costate pass {kept_costate:.1f} us, together "
          f"{100 * (1 - (kept_rollout + kept_costate) / (rollout + costate)):.0f} % less, "
          f"the same gradient to the bit: {same}")
