"""The daa profile's supervisor: volume-based alerting, the vertical tie-break in both
directions, and the latch that waits for a settled track and lets go when the geometry
it latched on no longer holds."""

from __future__ import annotations

import numpy as np
import pytest

from evade.sim import builtin_scenario, simulate
from evade.supervisor import (
    MODE_EVASION,
    break_tie_volume,
    default_supervisor_params,
    predicted_volume_entry,
    supervise_volume,
)
from evade.vehicles.planning import RotorcraftPlanningModel

MODEL = RotorcraftPlanningModel(dt=0.04)
N = 50
DT = 0.04
R, H = 15.24 * 1.35, 4.572 * 1.35
PARAMS = default_supervisor_params(volume_radius=R, volume_height=H, inflation=1.0,
                                   alert_time=8.0, vertical_tie=1.0, tie_vertical_offset=2.0,
                                   tie_climb=3.0, climb_input=2.0, altitude_floor=3.0,
                                   settle_detections=8.0, settle_velocity_std=1.5,
                                   tie_release=4.0)


def _plan(altitude=10.0, speed=3.0):
    """The host flying east at ``speed`` [m/s] and ``altitude`` [m] over the horizon."""
    x, u = MODEL.trim([0.0, 0.0, altitude], [speed, 0.0, 0.0])
    X = np.tile(x, (N + 1, 1))
    X[:, 0] = speed * DT * np.arange(N + 1)
    U = np.tile(u, (N, 1))
    return X, U


def _bogey(lateral=0.0, dz=0.0, altitude=10.0, start=30.0, speed=10.0):
    """A bogey head-on, ``lateral`` m to the host's right, ``dz`` above it (5 columns)."""
    t = DT * np.arange(N + 1)
    rows = np.zeros((1, N + 1, 5))
    rows[0, :, 0] = start - speed * t
    rows[0, :, 1] = -lateral
    rows[0, :, 2] = altitude + dz
    return rows


def _tie(X, U, obstacles, settled=True, seed=True, latched=None, vertical=None):
    x_ref = X.copy()
    latched = np.zeros(1, dtype=bool) if latched is None else latched
    vertical = np.zeros(1) if vertical is None else vertical
    standoff = np.zeros(1, dtype=bool)
    acted = break_tie_volume(PARAMS, MODEL.params, X, U, x_ref, (0, 1, 2), (3, 4, 5), (0, 1),
                             obstacles, np.ones(1, dtype=bool), np.array([settled]), seed,
                             latched, vertical, standoff)
    return acted, latched, vertical


def test_a_co_altitude_tie_climbs_when_the_climb_clears_more():
    """The R-50 climbs at 3 m/s and descends at 2 m/s: from level flight the climb
    leaves more vertical separation at the closest approach whether the intruder is
    level, just above or just below, with or without room to descend."""
    for altitude, dz in ((10.0, 0.0), (10.0, 0.6), (30.0, 0.0), (30.0, -0.6)):
        X, U = _plan(altitude=altitude)
        obstacles = _bogey(dz=dz, altitude=altitude)
        acted, latched, vertical = _tie(X, U, obstacles)
        assert acted and latched[0] and vertical[0] == 1.0, (altitude, dz)
        assert np.all(U[:5, 2] > 0.0)  # the warm start climbs
        # shown below, pushed up
        assert obstacles[0, 0, 2] == pytest.approx(altitude + dz - 2.0)


def _descending(altitude, rate):
    """:func:`_plan` with the host descending at ``rate`` [m/s] now, and a warm start
    that levels off (so the plan still meets the intruder co-altitude)."""
    X, U = _plan(altitude=altitude)
    X[0, 5] = -rate
    return X, U


def test_a_host_already_descending_away_keeps_descending_with_room():
    """Descending at the 2 m/s limit with the intruder level and 1.15 s to go:
    reversing into the 3 m/s climb costs the lag and the speed already gained, so the
    descent clears more. With 2.3 s to go the faster climb makes up for the reversal."""
    X, U = _descending(30.0, 2.0)
    acted, latched, vertical = _tie(X, U, _bogey(dz=0.0, altitude=30.0, start=15.0))
    assert latched[0] and vertical[0] == -1.0 and np.all(U[:5, 2] < 0.0)
    X, U = _descending(30.0, 2.0)
    _, _, vertical = _tie(X, U, _bogey(dz=0.0, altitude=30.0, start=30.0))
    assert vertical[0] == 1.0
    # over a floor 7 m below: no room to descend through the volume, so climb
    X, U = _descending(10.0, 2.0)
    _, _, vertical = _tie(X, U, _bogey(dz=0.0, altitude=10.0, start=15.0))
    assert vertical[0] == 1.0


def test_a_vehicle_that_descends_faster_descends_only_with_room():
    """With a 1 m/s climb and a 4 m/s descent the descent wins from level flight,
    above or below the intruder, but only with room over the floor."""
    quick_down = MODEL.params._replace(max_climb=1.0, max_descent=4.0)
    for altitude, dz, expected in ((30.0, 0.5, -1.0), (30.0, -0.5, -1.0),
                                   (10.0, 0.5, 1.0)):
        X, U = _plan(altitude=altitude)
        latched, vertical, standoff = np.zeros(1, bool), np.zeros(1), np.zeros(1, bool)
        break_tie_volume(PARAMS, quick_down, X, U, X.copy(), (0, 1, 2), (3, 4, 5), (0, 1),
                         _bogey(dz=dz, altitude=altitude), np.ones(1, bool),
                         np.ones(1, bool), True, latched, vertical, standoff)
        assert vertical[0] == expected, (altitude, dz)


def test_no_vertical_tie_without_climb_authority_or_when_clear_vertically():
    X, U = _plan()
    _, latched, vertical = _tie(X, U, _bogey(dz=3.0))  # 3 m above: no co-altitude tie
    assert latched[0] and vertical[0] == 0.0
    flat = MODEL.params._replace(max_climb=0.0, max_descent=0.0)  # horizontal_only
    X, U = _plan()
    latched, vertical, standoff = np.zeros(1, bool), np.zeros(1), np.zeros(1, bool)
    break_tie_volume(PARAMS, flat, X, U, X.copy(), (0, 1, 2), (3, 4, 5), (0, 1), _bogey(),
                     np.ones(1, bool), np.ones(1, bool), True, latched, vertical, standoff)
    assert latched[0] and vertical[0] == 0.0


def test_a_young_track_does_not_latch_and_a_settled_one_does():
    X, U = _plan()
    _, latched, _ = _tie(X, U, _bogey(), settled=False)
    assert not latched[0]
    _, latched, _ = _tie(X, U, _bogey(), settled=True)
    assert latched[0]


def test_the_latch_lets_go_when_the_track_settles_onto_the_other_side():
    """Latched on a tie; the settled track then shows the intruder passing 6.5 m to the
    right of the course: the latch (which pushes the host right) must let go."""
    X, U = _plan()
    latched, vertical = np.array([True]), np.array([1.0])
    acted, latched, vertical = _tie(X, U, _bogey(lateral=6.5), latched=latched,
                                    vertical=vertical, seed=False)
    assert not latched[0] and vertical[0] == 0.0
    # a pass within the release distance keeps it
    latched, vertical = np.array([True]), np.array([1.0])
    _, latched, _ = _tie(X, U, _bogey(lateral=2.0), latched=latched, vertical=vertical,
                         seed=False)
    assert latched[0]


def test_volume_entry_and_its_inflation():
    X, _ = _plan()
    margin, entry = predicted_volume_entry(X, (0, 1, 2), _bogey(lateral=30.0),
                                           np.ones(1, bool), PARAMS, DT)
    # sampled over the horizon: the nearest sample is within one step of the crossing
    assert 30.0 / R <= margin < 1.01 * 30.0 / R and entry == np.inf
    wide = _bogey(lateral=22.0)
    wide[0, :, 3] = 4.0  # 4 m of horizontal uncertainty: 22 m is inside R + 4
    margin, entry = predicted_volume_entry(X, (0, 1, 2), wide, np.ones(1, bool), PARAMS, DT)
    assert margin < 1.0 and entry < np.inf


def test_supervise_alerts_on_a_predicted_entry_and_sets_the_critical_flag():
    state = np.zeros(4)
    assert supervise_volume(PARAMS, state, 80.0, 0.8, 2.0, DT)  # far, but entering in 2 s
    assert state[0] == MODE_EVASION and state[1] == 1.0
    for _ in range(int(PARAMS.release_hold / DT) + 2):
        supervise_volume(PARAMS, state, 80.0, 1.5, np.inf, DT)
    assert state[0] != MODE_EVASION


@pytest.mark.parametrize("altitude, dz, up", [(10.0, 0.0, True), (30.0, -0.5, True),
                                              (30.0, 0.5, True)])
def test_the_daa_head_on_leaves_the_volume_vertically(altitude, dz, up):
    """The R-50's 3 m/s climb clears the volume sooner than its 2 m/s descent, with the
    intruder level, 0.5 m below or 0.5 m above (the climb then crosses its height)."""
    scenario = builtin_scenario("head-on").with_changes(**{
        "host.altitude": altitude, "planner.time_budget_ms": 0.0,
        "bogeys": [{"speed": 10.0, "vertical_offset_m": dz, "start_range_m": 90.0}]})
    result = simulate(scenario)
    m = result.metrics
    assert not m.collision
    k = int(np.argmin(result.separation[:, 0]))
    host_z = result.host_position[k, 2]
    bogey_z = result.bogey_position[k, 0, 2]
    assert (host_z > bogey_z) == up
    assert abs(host_z - bogey_z) > 4.572 or m.horizontal_separation_at_min_m > 15.24
