"""The compiled loop's state records: the references the kernels get share the arrays."""

import numpy as np
from numba import njit

from evade.sim import builtin_scenario
from evade.sim.loop import HostRef, fly, host_ref
from evade.sim.recording import RecorderRef, recorder_ref
from evade.sim.simulator import build_loop, simulate


@njit
def _write_through(host, rec):
    host.U[0, 0] = 7.0
    host.work.X[1, 1] = 3.0
    host.table.state[0, 0] = 2.0
    host.mode_state[0] = 1.0
    rec.time[1] = 0.5
    return host.plant_state[0] + rec.measured[0, 0, 0]


def _loop():
    return build_loop(builtin_scenario("head-on").with_changes(duration_s=1.0))


def test_kernels_get_references_to_the_python_records():
    loop = _loop()
    args = loop.kernel_args()
    assert all(isinstance(ref, HostRef) for ref in args[9])
    assert isinstance(args[11], RecorderRef)
    assert len(args[9]) == len(loop.hosts)


def test_a_kernel_writes_through_the_references_into_the_python_arrays():
    loop = _loop()
    state, rec = loop.hosts[0], loop.rec
    state.plant_state[0] = 11.0
    rec.measured[0, 0, 0] = -1.0
    read = _write_through(host_ref(state), recorder_ref(rec))
    assert read == 10.0  # the kernel saw what Python wrote
    assert state.U[0, 0] == 7.0  # and Python sees what the kernel wrote
    assert state.work.X[1, 1] == 3.0  # nested records included
    assert state.table.state[0, 0] == 2.0
    assert state.mode_state[0] == 1.0
    assert rec.time[1] == 0.5


def test_the_python_records_hold_the_flown_run():
    scenario = builtin_scenario("head-on").with_changes(duration_s=2.0)
    result = simulate(scenario)
    assert len(result.mode) == 50
    assert np.all(np.isfinite(result.host_position))
    travelled = np.linalg.norm(result.host_position[-1] - result.host_position[0])
    assert 4.0 < travelled < 8.0  # 3 m/s for 2 s: the kernels filled the Python arrays


def test_the_profile_decides_a_new_tracks_vertical_velocity_prior():
    """``daa`` and ``daa-local`` start a track's vertical velocity at 1 m/s sigma,
    ``paper`` at the horizontal 20 m/s (NaN in the record);
    ``sensor.track_vertical_velocity_std`` overrides either."""
    base = builtin_scenario("head-on").with_changes(duration_s=1.0)
    for profile, expected in (("paper", np.nan), ("daa", 1.0), ("daa-local", 1.0)):
        loop = build_loop(base.with_changes(profile=profile))
        np.testing.assert_equal(loop.tracker.initial_vertical_velocity_std, expected)
        assert loop.tracker.initial_velocity_std == 20.0
    loop = build_loop(base.with_changes(**{"profile": "paper",
                                           "sensor.track_vertical_velocity_std": 3.0}))
    assert loop.tracker.initial_vertical_velocity_std == 3.0


def _course_flight(reference_from: str, wind=(2.0, -1.5, 0.0)):
    """Straight flight along the course in a steady wind, no intruder in range."""
    scenario = builtin_scenario("head-on").with_changes(**{
        "duration_s": 4.0, "profile": "daa", "plant.wind": list(wind),
        "planner.reference_from": reference_from, "bogeys": []})
    loop = build_loop(scenario)
    result = simulate(scenario)
    return loop, result


def test_the_profile_decides_where_the_course_reference_starts():
    base = builtin_scenario("head-on").with_changes(duration_s=1.0)
    for profile, expected in (("paper", False), ("daa", True), ("daa-local", True)):
        loop = build_loop(base.with_changes(profile=profile))
        assert loop.settings.reference_from_plan is expected
    loop = build_loop(base.with_changes(**{"profile": "daa",
                                           "planner.reference_from": "position"}))
    assert loop.settings.reference_from_plan is False


def test_a_reference_from_the_plan_start_keeps_a_steady_wind_from_forcing_re_solves():
    """Anchored at the measured position, the reference moves by the tracking error
    every period and the warm start is re-solved; anchored at the plan's start, the
    shifted plan stays (nearly) optimal, and the vehicle still tracks its course."""
    _, from_position = _course_flight("position")
    _, from_plan = _course_flight("plan")
    late = slice(25, None)  # after the first second
    iterations_position = np.mean(from_position.iterations[late])
    iterations_plan = np.mean(from_plan.iterations[late])
    assert iterations_position >= 2.0
    assert iterations_plan <= 0.5 * iterations_position
    for result in (from_position, from_plan):
        assert np.max(result.course_deviation) < 0.5  # m, the tracking law holds the route


def test_the_reference_starts_at_the_route_projection_of_the_plan_start():
    loop, _ = _course_flight("plan")
    fly(*loop.kernel_args())
    host = loop.hosts[0]
    assert host.mode_state[0] == 0  # NORMAL
    # the route is straight along +x at the start altitude: the reference's first
    # point is the plan start's along-track station, on the route
    route = host.course.route
    anchor = host.reference_anchor
    np.testing.assert_allclose(anchor, host.x0[:3], atol=0.0)
    direction = (route[1] - route[0]) / np.linalg.norm(route[1] - route[0])
    station = np.dot(anchor - route[0], direction)
    np.testing.assert_allclose(host.x_ref[0, :3], route[0] + station * direction, atol=1e-9)


def test_an_evasion_keeps_the_reference_at_the_measured_position():
    """With ``reference_from = "plan"``, only course following anchors the reference at
    the plan's start: an EVASION period anchors it where the vehicle is."""
    scenario = builtin_scenario("head-on").with_changes(**{
        "profile": "daa", "plant.wind": [2.0, -1.5, 0.0]})
    modes = simulate(scenario).mode
    first = int(np.argmax(modes == 1))
    assert modes[first] == 1
    # end the run a few periods into the evasion
    end = (first + 5) * scenario.planner.dt
    loop = build_loop(scenario.with_changes(duration_s=end))
    steps, _ = fly(*loop.kernel_args())
    host = loop.hosts[0]
    assert host.mode_state[0] == 1  # EVASION in the last period
    measured = np.asarray(loop.rec.measured)[0, steps - 1, :3]  # the last period's y
    np.testing.assert_array_equal(host.reference_anchor, measured)
    assert np.max(np.abs(host.x0[:3] - measured)) > 0.0  # the plan start differs (wind)


def test_the_profile_decides_the_critical_gain_and_the_collision_sphere():
    """``daa`` multiplies the proximity gain by 8 while the plan enters the volume and adds
    the collision sphere (lambda 0.1); ``paper`` keeps the factor 3 and no sphere; a
    scenario's own value overrides either."""
    base = builtin_scenario("head-on").with_changes(duration_s=1.0)
    for profile, factor, sphere in (("paper", 3.0, 0.0), ("daa", 8.0, 0.1),
                                    ("daa-local", 8.0, 0.1)):
        loop = build_loop(base.with_changes(profile=profile))
        costs = loop.strategies[0].costs
        assert costs.critical.proximity_gain == factor * costs.evasion.proximity_gain
        assert loop.supervisor.critical_gain_factor == factor
        assert costs.evasion.sphere_weight == sphere == costs.critical.sphere_weight
        assert costs.normal.sphere_weight == 0.0
    loop = build_loop(base.with_changes(**{"profile": "daa",
                                           "supervisor.critical_gain_factor": 5.0,
                                           "planner.sphere_weight": 0.0}))
    costs = loop.strategies[0].costs
    assert costs.critical.proximity_gain == 5.0 * costs.evasion.proximity_gain
    assert costs.evasion.sphere_weight == 0.0
