"""The proximity penalty shaped to the protected volume (the daa profile): its value, its
gradient and Hessian against finite differences, and the uncertainty inflation."""

from __future__ import annotations

import numpy as np
import pytest

from evade.cost import build_cost, evaluate_stage
from evade.cost_second_order import evaluate_stage_hessian
from evade.supervisor import EVASION_WEIGHTS
from evade.vehicles.planning import RotorcraftPlanningModel

MODEL = RotorcraftPlanningModel(dt=0.04)
R, H = 15.24 * 1.35, 4.572 * 1.35


def _cost(power, inflation=1.0, **changes):
    return build_cost(MODEL, EVASION_WEIGHTS.replace(volume_extent=(R, H), volume_power=power,
                                                     inflation=inflation, **changes))


def _setup(offset, spread=(0.0, 0.0)):
    x, u = MODEL.trim([0.0, 0.0, 10.0], [3.0, 0.0, 0.0])
    x_ref = x.copy()
    u_ref = u.copy()
    obstacle = np.zeros((1, 3, 5))
    obstacle[0, :, :3] = x[:3] - np.asarray(offset, dtype=float)
    obstacle[0, :, 3:] = spread
    return x, u, x_ref, u_ref, obstacle, np.ones(1, dtype=bool)


def _proximity(cost, x, u, x_ref, u_ref, obstacle, valid):
    value, lx, _ = evaluate_stage(cost, x, u, x_ref, u_ref, obstacle, valid, 1)
    bare, lx0, _ = evaluate_stage(cost, x, u, x_ref, u_ref, obstacle, np.zeros(1, bool), 1)
    return value - bare, lx - lx0


def _check_finite_differences(cost, grad, x, u, x_ref, u_ref, obstacle, valid, h=1e-6):
    """The penalty's gradient ``grad`` against central differences of its value, and its
    Hessian's position block against central differences of the gradient."""
    full, _, _ = evaluate_stage_hessian(cost, x, u, x_ref, u_ref, obstacle, valid, 1)
    bare, _, _ = evaluate_stage_hessian(cost, x, u, x_ref, u_ref, obstacle, np.zeros(1, bool),
                                        1)
    for i in range(3):
        e = np.zeros_like(x)
        e[i] = h
        plus, gp = _proximity(cost, x + e, u, x_ref, u_ref, obstacle, valid)
        minus, gm = _proximity(cost, x - e, u, x_ref, u_ref, obstacle, valid)
        assert grad[i] == pytest.approx((plus - minus) / (2 * h), rel=1e-5, abs=1e-9)
        column = (gp - gm) / (2 * h)
        # central differences of a term cubic in dz (at dz = 0) carry an O(h^2) error
        assert (full - bare)[:3, i] == pytest.approx(column[:3], rel=1e-4, abs=1e-5)


@pytest.mark.parametrize("power", [1.0, 2.0, 3.0])
@pytest.mark.parametrize("offset", [(8.0, 3.0, 1.0), (2.0, -1.0, 4.0), (20.0, 0.5, -2.0),
                                    (0.3, 0.2, 0.0), (0.0, 0.0, 3.0)])
def test_value_gradient_and_hessian_match_finite_differences(power, offset):
    cost = _cost(power)
    x, u, x_ref, u_ref, obstacle, valid = _setup(offset, spread=(1.5, 0.7))
    value, grad = _proximity(cost, x, u, x_ref, u_ref, obstacle, valid)
    dx, dy, dz = offset
    a = (dx * dx + dy * dy) / (R + 1.5) ** 2
    b = dz * dz / (H + 0.7) ** 2
    s = (a ** power + b ** power) ** (1.0 / power)
    assert value == pytest.approx(cost.proximity_gain / (R * R * s + cost.proximity_epsilon),
                                  rel=1e-12)
    _check_finite_differences(cost, grad, x, u, x_ref, u_ref, obstacle, valid)


def test_inflation_grows_the_volume_with_uncertainty():
    cost = _cost(2.0)
    sure = _proximity(cost, *_setup((12.0, 0.0, 0.0)))[0]
    unsure = _proximity(cost, *_setup((12.0, 0.0, 0.0), spread=(5.0, 2.0)))[0]
    assert unsure > 1.5 * sure  # the same offset is nearer the grown volume's wall
    flat = _cost(2.0, inflation=0.0)
    assert _proximity(flat, *_setup((12.0, 0.0, 0.0), spread=(5.0, 2.0)))[0] == pytest.approx(
        _proximity(flat, *_setup((12.0, 0.0, 0.0)))[0])


def test_vertical_separation_counts_as_the_volume_says():
    """A few metres above count as much as R / H times that sideways."""
    cost = _cost(1.0, inflation=0.0)
    above = _proximity(cost, *_setup((0.0, 0.0, 4.0)))[0]
    aside = _proximity(cost, *_setup((4.0 * R / H, 0.0, 0.0)))[0]
    assert above == pytest.approx(aside, rel=1e-12)


def test_the_paper_form_is_untouched():
    paper = build_cost(MODEL, EVASION_WEIGHTS)
    x, u, x_ref, u_ref, obstacle, valid = _setup((3.0, 4.0, 0.0), spread=(9.0, 9.0))
    value, _ = _proximity(paper, x, u, x_ref, u_ref, obstacle, valid)
    assert value == pytest.approx(paper.proximity_gain / (25.0 + 1.0), rel=1e-12)


@pytest.mark.parametrize("offset", [(1.0, 0.5, 4.0), (0.0, 0.0, 3.0), (6.0, -2.0, 1.0),
                                    (0.2, 0.1, 0.0)])
def test_collision_sphere_adds_eq8_and_matches_finite_differences(offset):
    """``sphere_weight`` adds lambda w_P / (d^T G d + eps): its value, gradient, Hessian."""
    weight = 0.2
    cost = _cost(2.0, sphere_weight=weight)
    shaped_only = _cost(2.0)
    x, u, x_ref, u_ref, obstacle, valid = _setup(offset, spread=(1.5, 0.7))
    value, grad = _proximity(cost, x, u, x_ref, u_ref, obstacle, valid)
    plain, _ = _proximity(shaped_only, x, u, x_ref, u_ref, obstacle, valid)
    distance2 = float(np.dot(offset, offset))
    assert value - plain == pytest.approx(
        weight * cost.proximity_gain / (distance2 + cost.proximity_epsilon), rel=1e-12)
    _check_finite_differences(cost, grad, x, u, x_ref, u_ref, obstacle, valid)


def test_collision_sphere_pushes_sideways_under_the_lid():
    """Near the cylinder's axis the flat lid gives no sideways gradient; the sphere does."""
    x, u, x_ref, u_ref, obstacle, valid = _setup((0.5, 0.5, 4.0))
    _, lid = _proximity(_cost(2.0, inflation=0.0), x, u, x_ref, u_ref, obstacle, valid)
    _, both = _proximity(_cost(2.0, inflation=0.0, sphere_weight=0.2), x, u, x_ref, u_ref,
                         obstacle, valid)
    assert abs(both[0]) > 20.0 * abs(lid[0]) and abs(both[1]) > 20.0 * abs(lid[1])
