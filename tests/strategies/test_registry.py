"""The strategy interface end to end: every registered strategy flies the closed loop through
the same tracking law and plant; a toy strategy needs no edit outside its own file."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest

from evade._jit import kernel
from evade.errors import ConfigError
from evade.sim import builtin_scenario, simulate
from evade.strategies import STRATEGIES, register_strategy, strategy_names
from evade.strategies.base import (
    ALERT_RESOLVING,
    REPORT_ALERT,
    REPORT_TIE,
    velocity_reference,
)
from evade.strategies.none import no_memory
from evade.vehicles.planning import RotorcraftPlanningModel

HEAD_ON = builtin_scenario("head-on").with_changes(**{"planner.time_budget_ms": 0.0})
BASELINES = ("mpc", "orca", "mvp", "ardupilot", "bands", "potential-field")
# the strategies that, by design, cannot resolve the head-on (10 m/s bogey, offset 0) with this
# vehicle: the repulsion of eq. (8) on the current state points straight back along the course
# (no lateral component in the symmetric geometry, and no horizon to see a way round), and it
# grows only as the bogey closes (as 1/d^3): at a 13 m/s closing speed the push comes when no
# acceleration the vehicle has (4.6 m/s^2) can move it 5 m aside in the time left
EXACT_HEAD_ON_FAILS = {"potential-field"}


def test_every_strategy_is_registered():
    assert {"none", *BASELINES} <= set(strategy_names())
    for spec in STRATEGIES.values():
        assert spec.description


@pytest.fixture(scope="module")
def head_on_results():
    return {name: simulate(HEAD_ON.with_changes(strategy=name)) for name in ("none", *BASELINES)}


@pytest.mark.parametrize("name", BASELINES)
def test_each_strategy_on_the_head_on(head_on_results, name):
    result = head_on_results[name]
    unequipped = head_on_results["none"].metrics
    m = result.metrics
    assert unequipped.collision
    if name in EXACT_HEAD_ON_FAILS:
        assert m.collision  # the documented physical reason (module constant)
        assert np.abs(result.host_position[:, 1]).max() < 0.5  # no lateral escape at all
        return
    assert not m.collision
    assert m.min_separation_m > 5.0
    assert m.evasion_activations >= 1
    assert m.rejoined


@pytest.mark.parametrize("name", BASELINES)
def test_vehicle_limits_bind_every_strategy(head_on_results, name):
    u = head_on_results[name].command
    limits = RotorcraftPlanningModel().params
    assert np.all(np.hypot(u[:, 0], u[:, 1]) <= limits.max_accel + 1e-9)
    assert np.all(u[:, 2] <= limits.max_climb + 1e-9)
    assert np.all(u[:, 2] >= -limits.max_descent - 1e-9)


def test_the_potential_field_avoids_a_slow_bogey_but_barely_a_fast_one():
    """Without a horizon the field pushes only once the bogey is close: at 10 m/s it
    scrapes past near the 5 m collision radius (with the daa profile's penalty, the
    collision sphere and the critical gain of 8, at 5.1 m; with the earlier penalty it
    collided), where the MPC on the same penalty keeps outside the sNMAC radius."""
    def fly(strategy, speed):
        return simulate(HEAD_ON.with_changes(strategy=strategy, bogeys=[
            {"speed": speed, "offset_m": 3.0, "start_range_m": 90.0}])).metrics

    assert fly("none", 3.0).collision and fly("none", 10.0).collision
    assert not fly("potential-field", 3.0).collision
    field, mpc = fly("potential-field", 10.0), fly("mpc", 10.0)
    assert field.min_separation_m < 1.5 * 5.0  # the reason above: no horizon
    assert not mpc.collision and mpc.min_separation_m > 15.24


def _velocity_change(result) -> float:
    """Horizontal velocity change the commands asked for [m/s]: the integral of
    |a_cmd - a_cruise| over the run (a_cruise, the cruise trim, is the median command)."""
    command = result.command[:, :2]
    return float(np.sum(np.linalg.norm(command - np.median(command, axis=0), axis=1))
                 * result.scenario.planner.dt)


def test_orca_is_reciprocal_two_hosts_share_the_effort():
    """Two ORCA UAVs head-on each take about half the velocity change one takes against a
    passive bogey flying the other's path (ORCA's responsibility 1/2 against 1)."""
    two = builtin_scenario("two-uav").with_changes(strategy="orca",
                                                   **{"planner.time_budget_ms": 0.0,
                                                      "planner.horizontal_only": False})
    pair = simulate(two)
    passive = simulate(two.with_changes(
        hosts=[], bogeys=[{"speed": 3.0, "offset_m": 0.0, "start_range_m": 100.0}]))
    alone = _velocity_change(passive)
    efforts = [_velocity_change(h) for h in pair.hosts]
    assert not pair.metrics.collision and not passive.metrics.collision
    assert efforts[0] == pytest.approx(efforts[1], rel=0.15)
    for effort in efforts:
        assert 0.3 * alone < effort < 0.7 * alone


def test_an_unknown_strategy_is_one_line():
    with pytest.raises(ConfigError) as error:
        HEAD_ON.with_changes(strategy="warp-drive")
    assert error.value.field == "strategy" and "mpc" in error.value.reason


# --- a toy strategy, defined here and nowhere else ------------------------------------


class ClimbParams(NamedTuple):
    climb: float  # m/s


@kernel
def climb_plan(params, guidance, vehicle, host, k, dt, x0, entered):
    """Climb straight ahead at ``params.climb`` whenever an intruder is tracked."""
    tracked = False
    for j in range(host.valid.shape[0]):
        tracked = tracked or host.valid[j]
    velocity = np.zeros(3)
    vi = vehicle.velocity_index
    for a in range(2):
        velocity[a] = host.x_ref[0, vi[a]]
    velocity[2] = params.climb if tracked else 0.0
    velocity_reference(vehicle, host, x0, velocity)
    host.report[REPORT_ALERT] = ALERT_RESOLVING if tracked else 0
    host.report[REPORT_TIE] = 0.0


def test_a_toy_strategy_needs_no_other_edit():
    register_strategy("test-climb", ClimbParams, plan=climb_plan,
                      build=lambda setup: ClimbParams(2.0), memory=no_memory,
                      uses_supervisor=False, description="climb when anything is tracked")
    result = simulate(HEAD_ON.with_changes(strategy="test-climb"))
    assert result.strategy == "test-climb"
    assert not result.metrics.collision
    assert result.host_position[:, 2].max() > HEAD_ON.host.altitude + 4.0
    assert result.metrics.evasion_activations == 1
