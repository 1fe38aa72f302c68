"""Save the plans of the bench's problems, or compare two saved sets bit for bit.

Every configuration at N = 25 and 100, ddp also at N = 400, from the bench's five
equal-accuracy problems: each converged to 1e-6 (plan, plus cost, iterations, status
and projected-gradient norm) and with the default settings (plan). Run it in each
checkout, then compare:

    PYTHONPATH=src python docs/scripts/same_plans.py save old.npz
    PYTHONPATH=src python docs/scripts/same_plans.py compare old.npz new.npz
"""

import sys

import numpy as np


def save(path):
    from evade.optim import benchmark as bm
    from evade.optim.solver import SOLVER_CONFIGS, default_settings, make_solver
    from evade.vehicles.planning import RotorcraftPlanningModel

    model = RotorcraftPlanningModel(dt=0.04)
    out = {}
    for N in (25, 100, 400):
        for index in range(5):
            problem, x0 = bm.evasion_problem(model, N, *bm.equal_accuracy_case(index))
            for name, (solver, preconditioner) in SOLVER_CONFIGS.items():
                if N == 400 and solver != "ddp":
                    continue  # the gradient configurations do not converge there
                key = f"{name}_N{N}_p{index}"
                _, settings = bm.converged_settings(name, 0.0)
                result = make_solver(model, N, settings, solver).solve(problem, x0, problem.u_ref)
                out[key + "_u"] = result.u
                out[key + "_meta"] = np.array([result.cost, result.iterations, result.status,
                                               result.projected_gradient_norm])
                result = make_solver(model, N, default_settings(preconditioner=preconditioner),
                                     solver).solve(problem, x0, problem.u_ref)
                out[key + "_default_u"] = result.u
    np.savez(path, **out)
    plans = sum(key.endswith("_u") for key in out)
    print(f"saved {plans} plans ({len(out)} arrays) to {path}")


def compare(old_path, new_path):
    old, new = np.load(old_path), np.load(new_path)
    if sorted(old.files) != sorted(new.files):
        sys.exit("the two files hold different problems")
    differ = [key for key in sorted(old.files) if not np.array_equal(old[key], new[key])]
    print(f"{len(old.files)} arrays, {len(differ)} differ" + (": " + ", ".join(differ)
                                                             if differ else ""))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "save":
        save(sys.argv[2])
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        compare(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)
