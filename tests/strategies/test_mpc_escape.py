"""The MPC's escape seeds (the daa profile): the warm start is replaced by the cheapest
full-authority escape, in the vertical sense and on the side its own cost prefers, and is
left alone when nothing beats it."""

from __future__ import annotations

import numpy as np
import pytest

from evade.cost import build_cost
from evade.optim.kernels import rollout_cost, rollout_cost_within
from evade.profiles import PROFILES
from evade.sim import builtin_scenario, simulate
from evade.strategies.mpc import seed_escape
from evade.supervisor import EVASION_WEIGHTS, default_supervisor_params
from evade.vehicles.planning import RotorcraftPlanningModel

MODEL = RotorcraftPlanningModel(dt=0.04)
N = 100
DT = 0.04
R, H = 15.24 * 1.35, 4.572 * 1.35
COST = build_cost(MODEL, EVASION_WEIGHTS.replace(volume_extent=(R, H), volume_power=2.0,
                                                 inflation=1.0, proximity_gain=6000.0))
PARAMS = default_supervisor_params(volume_radius=R, volume_height=H, climb_input=2.0,
                                   escape_directions=8.0)


def _problem(altitude=40.0, speed=3.0, bogey_dz=0.0, bogey_lateral=0.0, bogey_speed=12.0,
             start=45.0):
    """The host cruising east at ``altitude``; one bogey head-on, ``bogey_dz`` above and
    ``bogey_lateral`` to the right of the host's line (predictions with 0.3 m spreads)."""
    x0, u = MODEL.trim([0.0, 0.0, altitude], [speed, 0.0, 0.0])
    x_ref = np.tile(x0, (N + 1, 1))
    x_ref[:, 0] = speed * DT * np.arange(N + 1)
    u_ref = np.tile(u, (N, 1))
    t = DT * np.arange(N + 1)
    obstacles = np.zeros((1, N + 1, 5))
    obstacles[0, :, 0] = start - bogey_speed * t
    obstacles[0, :, 1] = -bogey_lateral
    obstacles[0, :, 2] = altitude + bogey_dz
    obstacles[0, :, 3:] = 0.3
    return x0, u_ref.copy(), x_ref, u_ref, obstacles, np.ones(1, dtype=bool)


def _seed_and_sense(x0, U, x_ref, u_ref, obstacles, valid, params=PARAMS,
                    model=MODEL.params, sense=0.0, keep_right=False):
    """seed_escape's (replaced, vertical sense of the winning seed)."""
    n, m = x0.shape[0], U.shape[1]
    scratch = (np.zeros((N, m)), np.zeros((N + 1, n)), np.zeros((N, m)), np.zeros((N + 1, n)))
    return seed_escape(params, model, COST, x0, U, x_ref, u_ref, obstacles, valid, (0, 1, 2),
                       (3, 4, 5), (0, 1), sense, keep_right, *scratch)


def _seed(*args, **kwargs):
    """True when a seed replaced the warm start."""
    replaced, _ = _seed_and_sense(*args, **kwargs)
    return replaced


def _cost(x0, U, x_ref, u_ref, obstacles, valid):
    return rollout_cost(MODEL.params, COST, x0, U, x_ref, u_ref, obstacles, valid,
                        np.zeros((N + 1, x0.shape[0])))


def test_the_bounded_rollout_is_the_rollout_or_inf():
    x0, U, x_ref, u_ref, obstacles, valid = _problem()
    X = np.zeros((N + 1, x0.shape[0]))
    full = _cost(x0, U, x_ref, u_ref, obstacles, valid)
    assert rollout_cost_within(MODEL.params, COST, x0, U, x_ref, u_ref, obstacles, valid, X,
                               full) == full  # bit for bit: the same sum in the same order
    assert rollout_cost_within(MODEL.params, COST, x0, U, x_ref, u_ref, obstacles, valid, X,
                               np.inf) == full
    assert rollout_cost_within(MODEL.params, COST, x0, U, x_ref, u_ref, obstacles, valid, X,
                               np.nextafter(full, 0.0)) == np.inf


def test_a_cheaper_escape_replaces_a_warm_start_flying_into_the_intruder():
    problem = _problem()
    x0, U, x_ref, u_ref, obstacles, valid = problem
    before = _cost(*problem)
    warm = U.copy()
    assert _seed(x0, U, x_ref, u_ref, obstacles, valid)
    after = _cost(x0, U, x_ref, u_ref, obstacles, valid)
    assert after < 0.5 * before
    assert not np.array_equal(U, warm)
    projected = U.copy()
    for row in projected:
        MODEL.project(row)
    np.testing.assert_array_equal(U, projected)  # every seed is admissible (eq. 6)


def test_the_vertical_sense_is_the_one_that_needs_less_travel():
    # 3 m below the intruder, a descent needs ~3 m to clear the grown half-height, a
    # climb ~9 m: the seed descends even though climbing is faster (3 against 2 m/s)
    x0, U, x_ref, u_ref, obstacles, valid = _problem(bogey_dz=3.0)
    U[:, 2] = MODEL.params.max_climb  # a warm start that climbs towards the intruder
    assert _seed_and_sense(x0, U, x_ref, u_ref, obstacles, valid) == (True, -1.0)
    assert np.all(U[:10, 2] == -MODEL.params.max_descent)
    # mirrored: 3 m above it, the seed climbs
    x0, U, x_ref, u_ref, obstacles, valid = _problem(bogey_dz=-3.0)
    U[:, 2] = -MODEL.params.max_descent
    assert _seed_and_sense(x0, U, x_ref, u_ref, obstacles, valid) == (True, 1.0)
    assert np.all(U[:10, 2] == MODEL.params.max_climb)


def test_the_side_follows_the_geometry():
    # an intruder passing 6 m to the host's right, co-altitude, with climb switched off
    # (the flight test's horizontal_only): the escape turns left, away from it
    flat = MODEL.params._replace(max_climb=0.0, max_descent=0.0)
    for lateral, sign in ((6.0, 1.0), (-6.0, -1.0)):
        x0, U, x_ref, u_ref, obstacles, valid = _problem(bogey_lateral=lateral)
        # a level escape: no vertical sense to keep
        assert _seed_and_sense(x0, U, x_ref, u_ref, obstacles, valid, model=flat) == (True, 0.0)
        assert np.all(U[:, 2] == 0.0)
        assert np.mean(U[:10, 1]) * sign > 1.0  # +y is the host's left when flying east


def test_a_latched_tie_keeps_its_vertical_sense_and_its_side():
    # the descent of the test above is barred by a latched climb
    x0, U, x_ref, u_ref, obstacles, valid = _problem(bogey_dz=3.0)
    U[:, 2] = MODEL.params.max_climb
    _seed(x0, U, x_ref, u_ref, obstacles, valid, sense=1.0)
    assert np.all(U[:, 2] >= 0.0)
    # an intruder 6 m to the right would send the escape left; a lateral tie forbids it
    flat = MODEL.params._replace(max_climb=0.0, max_descent=0.0)
    x0, U, x_ref, u_ref, obstacles, valid = _problem(bogey_lateral=6.0)
    _seed(x0, U, x_ref, u_ref, obstacles, valid, model=flat, keep_right=True)
    assert np.all(U[:, 1] <= 1e-12)


def test_the_warm_start_is_kept_when_no_escape_is_cheaper():
    # the intruder far away below: the cruise warm start is already the best plan
    x0, U, x_ref, u_ref, obstacles, valid = _problem(bogey_dz=-30.0, start=200.0)
    warm = U.copy()
    assert not _seed(x0, U, x_ref, u_ref, obstacles, valid)
    np.testing.assert_array_equal(U, warm)
    # no valid intruder: nothing to escape from
    x0, U, x_ref, u_ref, obstacles, _ = _problem()
    assert _seed_and_sense(x0, U, x_ref, u_ref, obstacles,
                           np.zeros(1, dtype=bool)) == (False, 0.0)
    np.testing.assert_array_equal(U, warm)


def test_escape_seeds_are_on_in_daa_and_off_in_daa_local_and_paper():
    assert PROFILES["paper"].escape_directions == 0
    assert PROFILES["daa"].escape_directions == 8
    assert PROFILES["daa-local"].escape_directions == 0
    daa, local = PROFILES["daa"].__dict__, PROFILES["daa-local"].__dict__
    assert {k for k in daa if daa[k] != local[k]} == {"name", "description",
                                                      "escape_directions"}
    assert PROFILES["daa"].keep_escape_sense and not PROFILES["paper"].keep_escape_sense


@pytest.mark.parametrize("altitude, dz", [(10.0, 0.0), (30.0, -0.5)])
def test_the_daa_head_on_with_seeds_leaves_the_volume(altitude, dz):
    # the co-altitude head-ons of tests/test_supervisor_volume.py with the seeds on: the
    # vertical sense is the cheapest escape's, and the volume is left
    scenario = builtin_scenario("head-on").with_changes(**{
        "profile": "daa", "host.altitude": altitude, "planner.time_budget_ms": 0.0,
        "bogeys": [{"speed": 10.0, "vertical_offset_m": dz, "start_range_m": 90.0}]})
    result = simulate(scenario)
    m = result.metrics
    assert not m.collision
    assert abs(m.vertical_separation_at_min_m) > 4.572 or m.horizontal_separation_at_min_m > 15.24


@pytest.mark.parametrize("directions", [0, 8])
def test_the_closed_loop_flies_with_and_without_escape_seeds(directions):
    scenario = builtin_scenario("head-on").model_copy(update={"profile": "daa"})
    scenario = scenario.model_copy(update={"planner": scenario.planner.model_copy(
        update={"escape_directions": directions})})
    result = simulate(scenario)
    assert not result.metrics.collision
    assert result.metrics.min_separation_m > 5.0
