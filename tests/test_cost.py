"""The cost record's sizes, which the compiled kernels take as compile-time constants."""

from __future__ import annotations

import pytest
from numba import njit

from evade.cost import build_cost, input_count, state_count
from evade.supervisor import EVASION_WEIGHTS
from evade.vehicles.fixed_wing import FixedWingPlanningModel
from evade.vehicles.planning import RotorcraftPlanningModel


@njit
def _sizes(cost):
    return state_count(cost), input_count(cost)


@pytest.mark.parametrize("model", [RotorcraftPlanningModel(dt=0.04), FixedWingPlanningModel()],
                         ids=["rotorcraft", "fixed-wing"])
def test_compiled_sizes_are_the_models(model):
    assert _sizes(build_cost(model, EVASION_WEIGHTS)) == (model.n_states, model.n_inputs)
