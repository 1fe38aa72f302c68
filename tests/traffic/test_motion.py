"""Motion specifications and truth tables against closed forms and a naive reference."""

import math

import numpy as np
import pytest
from pydantic import BaseModel, ValidationError
from scipy.integrate import quad

from evade.errors import ConfigError
from evade.traffic.motion import (
    GUIDANCE_STEP_S,
    MotionSequence,
    _e1,
    _e2,
    intruder_truth,
    parse_motions,
    truth_table,
)

DT = 0.04
TIMES = np.arange(0, 2501) * DT  # 0 .. 100 s, the control-step times k * dt
P0 = np.array([0.0, 0.0, 100.0])
V0 = np.array([50.0, 0.0, 0.0])


def _circle(start, course, speed, rate, tau):
    """Closed form of a constant-rate turn: (positions (n, 2), velocities (n, 2)).

    Evaluated in extended precision: for a slow turn the centre is far away and
    the double-precision difference would lose more digits than the tested code.
    """
    start, tau = np.asarray(start, dtype=np.longdouble), np.asarray(tau, dtype=np.longdouble)
    course, speed, rate = (np.longdouble(v) for v in (course, speed, rate))
    radius = speed / rate
    centre = start + radius * np.array([-np.sin(course), np.cos(course)])
    angle = course + rate * tau
    position = centre + radius * np.stack([np.sin(angle), -np.cos(angle)], axis=-1)
    velocity = speed * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    return position.astype(float), velocity.astype(float)


def test_straight_is_the_loop_arithmetic_exactly():
    for motion in ([], [{"kind": "straight"}], [{"kind": "straight", "start_s": 20.0,
                                                  "duration_s": 5.0}]):
        velocity = V0 + [0.0, -3.0, 0.5]
        states = intruder_truth(P0, velocity, motion, TIMES)
        np.testing.assert_array_equal(states[:, :3], P0 + velocity * TIMES[:, None])
        np.testing.assert_array_equal(states[:, 3:], np.tile(velocity, (TIMES.size, 1)))


@pytest.mark.parametrize("rate_deg", [3.0, -3.0, 12.0, 1e-4])
def test_turn_is_a_circular_arc(rate_deg):
    start, duration = 10.0, 30.0
    states = intruder_truth(P0, V0, [{"kind": "turn", "start_s": start, "duration_s": duration,
                                      "turn_rate_deg_s": rate_deg}], TIMES)
    rate = math.radians(rate_deg)
    during = (TIMES >= start) & (TIMES <= start + duration)
    position, velocity = _circle(np.array([500.0, 0.0]), 0.0, 50.0, rate, TIMES[during] - start)
    np.testing.assert_allclose(states[during, :2], position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(states[during, 3:5], velocity, rtol=0, atol=1e-9)
    np.testing.assert_allclose(states[:, 2], 100.0)
    np.testing.assert_allclose(np.linalg.norm(states[:, 3:5], axis=1), 50.0, rtol=1e-14)
    k = np.searchsorted(TIMES, start + 2.0)  # counter-clockwise seen from above: an
    assert np.sign(states[k, 1]) == np.sign(rate_deg)  # eastbound intruder turns north
    after = TIMES > start + duration  # then straight on the new course
    end_position, end_velocity = _circle(np.array([500.0, 0.0]), 0.0, 50.0, rate,
                                         np.array([duration]))
    expected = end_position + end_velocity * (TIMES[after] - start - duration)[:, None]
    np.testing.assert_allclose(states[after, :2], expected, rtol=0, atol=1e-9)


def test_climb_is_linear_and_a_timed_climb_returns_to_the_previous_vertical_speed():
    motion = [{"kind": "climb", "start_s": 5.0, "duration_s": 10.0, "vertical_speed_mps": 4.0},
              {"kind": "climb", "start_s": 40.0, "vertical_speed_mps": -2.5}]
    states = intruder_truth(P0, V0 + [0, 0, 1.0], motion, TIMES)
    z = np.where(TIMES < 5, 100 + TIMES,
                 np.where(TIMES < 15, 105 + 4 * (TIMES - 5),
                          np.where(TIMES < 40, 145 + (TIMES - 15), 170 - 2.5 * (TIMES - 40))))
    vz = np.where(TIMES < 5, 1.0, np.where(TIMES < 15, 4.0, np.where(TIMES < 40, 1.0, -2.5)))
    np.testing.assert_allclose(states[:, 2], z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(states[:, 5], vz, rtol=0, atol=0)
    np.testing.assert_array_equal(states[:, 0], 50.0 * TIMES)


@pytest.mark.parametrize("target, accel", [(70.0, 1.5), (20.0, 2.0)])
def test_speed_change_is_quadratic_until_the_target(target, accel):
    start = 12.0
    course = math.atan2(-30.0, 40.0)
    velocity = np.array([40.0, -30.0, 0.0])  # 50 m/s
    states = intruder_truth(P0, velocity, [{"kind": "speed_change", "start_s": start,
                                            "target_speed_mps": target,
                                            "acceleration_mps2": accel}], TIMES)
    signed = math.copysign(accel, target - 50.0)
    reach = abs(target - 50.0) / accel
    tau = np.clip(TIMES - start, 0.0, None)
    during = np.minimum(tau, reach)
    distance = 50.0 * during + 0.5 * signed * during**2 + target * (tau - during)
    speed = 50.0 + signed * during
    unit = np.array([math.cos(course), math.sin(course)])
    np.testing.assert_allclose(states[:, :2], P0[:2] + (50.0 * np.minimum(TIMES, start)
                                                        + distance)[:, None] * unit,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(states[:, 3:5], speed[:, None] * unit, rtol=0, atol=1e-12)


def test_an_intruder_at_rest_accelerates_east():
    states = intruder_truth(P0, [0.0, 0.0, 0.0], [{"kind": "speed_change",
                                                   "target_speed_mps": 10.0,
                                                   "acceleration_mps2": 1.0}], TIMES)
    k = np.searchsorted(TIMES, 4.0)
    np.testing.assert_allclose(states[k], [8.0, 0.0, 100.0, 4.0, 0.0, 0.0], atol=1e-12)


def test_a_turn_while_accelerating_is_the_integral_of_its_velocity():
    motion = [{"kind": "turn", "start_s": 0.0, "duration_s": 60.0, "turn_rate_deg_s": 6.0},
              {"kind": "speed_change", "start_s": 5.0, "target_speed_mps": 80.0,
               "acceleration_mps2": 1.0}]
    states = intruder_truth(P0, V0, motion, TIMES)
    rate = math.radians(6.0)

    def speed(t):
        return 50.0 + min(max(t - 5.0, 0.0), 30.0)

    for t in (3.0, 17.32, 35.0, 47.96, 60.0):
        k = int(round(t / DT))
        t = TIMES[k]
        x = quad(lambda s: speed(s) * math.cos(rate * s), 0, t, points=[5, 35], epsabs=1e-11)[0]
        y = quad(lambda s: speed(s) * math.sin(rate * s), 0, t, points=[5, 35], epsabs=1e-11)[0]
        np.testing.assert_allclose(states[k, :2], [x, y], rtol=0, atol=1e-7)
        np.testing.assert_allclose(states[k, 3:5], speed(t) * np.array(
            [math.cos(rate * t), math.sin(rate * t)]), rtol=0, atol=1e-9)


def test_composition_in_sequence_with_overlapping_channels():
    motion = [
        {"kind": "straight", "start_s": 0.0, "duration_s": 10.0},
        {"kind": "turn", "start_s": 10.0, "duration_s": 30.0, "turn_rate_deg_s": 3.0},
        {"kind": "climb", "start_s": 20.0, "duration_s": 15.0, "vertical_speed_mps": 4.0},
        {"kind": "speed_change", "start_s": 50.0, "target_speed_mps": 70.0,
         "acceleration_mps2": 1.0},
        {"kind": "climb", "start_s": 60.0, "vertical_speed_mps": -2.0},
    ]
    states = intruder_truth(P0, V0, motion, TIMES)
    rate = math.radians(3.0)
    expected = np.empty((TIMES.size, 6))
    t = TIMES
    seg = t <= 10
    expected[seg, :2] = np.stack([50 * t[seg], 0 * t[seg]], -1)
    expected[seg, 3:5] = [50.0, 0.0]
    seg = (t > 10) & (t <= 40)
    expected[seg, :2], expected[seg, 3:5] = _circle(np.array([500.0, 0.0]), 0.0, 50.0, rate,
                                                    t[seg] - 10)
    end, _ = _circle(np.array([500.0, 0.0]), 0.0, 50.0, rate, np.array([30.0]))
    end = end[0]  # course is now 90 deg: north
    seg = (t > 40) & (t <= 50)
    expected[seg, :2] = np.stack([end[0] + 0 * t[seg], end[1] + 50 * (t[seg] - 40)], -1)
    expected[seg, 3:5] = [0.0, 50.0]
    seg = t > 50
    tau = t[seg] - 50
    during = np.minimum(tau, 20.0)
    north = end[1] + 500 + 50 * during + 0.5 * during**2 + 70 * (tau - during)
    expected[seg, :2] = np.stack([end[0] + 0 * tau, north], -1)
    expected[seg, 3:5] = np.stack([0 * tau, 50 + during], -1)
    expected[:, 2] = np.where(t < 20, 100, np.where(t < 35, 100 + 4 * (t - 20),
                                                    np.where(t < 60, 160, 160 - 2 * (t - 60))))
    expected[:, 5] = np.where(t < 20, 0, np.where(t < 35, 4.0, np.where(t < 60, 0, -2.0)))
    np.testing.assert_allclose(states[:, :3], expected[:, :3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(states[:, 3:], expected[:, 3:], rtol=0, atol=1e-9)


def test_an_implicit_segment_ends_when_the_next_on_its_channel_starts():
    # an open climb is cut by the next climb; a speed change is cut by a straight
    motion = [{"kind": "climb", "start_s": 0.0, "vertical_speed_mps": 3.0},
              {"kind": "climb", "start_s": 10.0, "vertical_speed_mps": 0.0},
              {"kind": "speed_change", "start_s": 0.0, "target_speed_mps": 100.0,
               "acceleration_mps2": 2.0},
              {"kind": "straight", "start_s": 5.0}]
    states = intruder_truth(P0, V0, motion, TIMES)
    np.testing.assert_allclose(states[-1, 2], 130.0, atol=1e-9)
    np.testing.assert_allclose(states[-1, 3], 60.0, atol=1e-12)  # 50 + 2 * 5, then held


def test_series_and_closed_forms_of_e1_e2_agree_at_the_switch():
    x = np.array([0.0999999, 0.1000001, -0.0999999, -0.1000001, 1e-9, 2.0])
    closed_e1 = (np.exp(1j * x) - 1) / (1j * x)
    closed_e2 = np.exp(1j * x) / (1j * x) + (np.exp(1j * x) - 1) / x**2
    np.testing.assert_allclose(_e1(x)[:4], closed_e1[:4], rtol=1e-13)
    np.testing.assert_allclose(_e2(x)[:4], closed_e2[:4], rtol=1e-10)
    np.testing.assert_allclose(_e1(np.array([0.0])), [1.0])
    np.testing.assert_allclose(_e2(np.array([0.0])), [0.5])


# ----------------------------------------------------------------------------- waypoints

def _naive_waypoints(state, waypoints, max_rate, tau, max_vz, acceptance, step, t0, t_end):
    """The documented guidance law, integrated step by step in plain Python."""
    x, y, z, course, speed, vz = state
    active, leg = 0, (x, y)
    t, samples = t0, []
    while t < t_end - 1e-12:
        while active < len(waypoints):
            wx, wy, _ = waypoints[active]
            dx, dy = x - wx, y - wy
            lx, ly = wx - leg[0], wy - leg[1]
            if math.hypot(dx, dy) <= acceptance or (dx * lx + dy * ly >= 0 and (lx or ly)):
                leg, active = (wx, wy), active + 1
            else:
                break
        if active == len(waypoints):
            break
        wx, wy, wz = waypoints[active]
        bearing = math.atan2(wy - y, wx - x)
        error = (bearing - course + math.pi) % (2 * math.pi) - math.pi
        rate = min(max(error / tau, -max_rate), max_rate)
        distance = math.hypot(wx - x, wy - y)
        vz = min(max((wz - z) * speed / distance, -max_vz), max_vz)
        h = min(step, t_end - t)
        if abs(rate) > 0:
            x += speed / rate * (math.sin(course + rate * h) - math.sin(course))
            y += speed / rate * (math.cos(course) - math.cos(course + rate * h))
        else:
            x += speed * h * math.cos(course)
            y += speed * h * math.sin(course)
        z += vz * h
        course += rate * h
        t += h
        samples.append((t, x, y, z, speed * math.cos(course), speed * math.sin(course), vz))
    return np.array(samples)


ROUTE = [[1500.0, 800.0, 250.0], [800.0, 2200.0, 180.0], [-500.0, 1500.0, 180.0]]


def test_waypoint_kernel_matches_a_naive_reference():
    spec = {"kind": "waypoints", "start_s": 5.0, "waypoints": ROUTE, "speed_mps": 45.0,
            "max_turn_rate_deg_s": 4.0, "max_vertical_speed_mps": 3.0,
            "heading_time_constant_s": 1.5}
    times = np.arange(0, 5001) * GUIDANCE_STEP_S  # every guidance step, to compare 1:1
    states = intruder_truth(P0, V0, [spec], times)
    reference = _naive_waypoints([250.0, 0.0, 100.0, 0.0, 45.0, 0.0], ROUTE, math.radians(4.0),
                                 1.5, 3.0, 0.0, GUIDANCE_STEP_S, 5.0, times[-1])
    k = np.searchsorted(times, reference[:, 0] - 1e-9)
    n = len(reference) - 1  # the last reference sample is where the route ends
    np.testing.assert_allclose(states[k[:n], :3], reference[:n, 1:4], rtol=0, atol=1e-6)
    np.testing.assert_allclose(states[k[:n], 3:5], reference[:n, 4:6], rtol=0, atol=1e-6)


def test_waypoints_respect_their_bounds_and_pass_every_waypoint():
    spec = {"kind": "waypoints", "waypoints": ROUTE, "speed_mps": 45.0,
            "max_turn_rate_deg_s": 4.0, "max_vertical_speed_mps": 3.0}
    times = np.arange(0, 4001) * DT
    states = intruder_truth(P0, V0, [spec], times)
    speed = np.linalg.norm(states[1:, 3:5], axis=1)  # set at t = 0 (from 50 to 45 m/s)
    np.testing.assert_allclose(speed, 45.0, rtol=1e-12)
    course = np.unwrap(np.arctan2(states[:, 4], states[:, 3]))
    assert np.max(np.abs(np.diff(course[1:]))) <= math.radians(4.0) * DT * (1 + 1e-9)
    assert np.max(np.abs(states[:, 5])) <= 3.0 + 1e-12
    turn_radius = 45.0 / math.radians(4.0)
    for waypoint in ROUTE:
        horizontal = np.linalg.norm(states[:, :2] - waypoint[:2], axis=1)
        assert horizontal.min() < 0.5 * turn_radius
    last = np.argmin(np.linalg.norm(states[:, :2] - ROUTE[-1][:2], axis=1))
    assert abs(states[last, 2] - 180.0) < 1.0
    np.testing.assert_allclose(states[-50:, 5], 0.0)  # level after the last waypoint
    np.testing.assert_allclose(np.diff(states[-50:, 3]), 0.0, atol=1e-9)


def test_a_waypoint_dead_ahead_is_flown_straight():
    states = intruder_truth(P0, V0, [{"kind": "waypoints", "waypoints": [[2000.0, 0.0, 100.0]]}],
                            TIMES)
    np.testing.assert_allclose(states[:, :3], P0 + V0 * TIMES[:, None], rtol=0, atol=1e-9)


def test_a_later_segment_cuts_the_waypoints_short():
    motion = [{"kind": "waypoints", "waypoints": [[5000.0, 3000.0, 100.0]]},
              {"kind": "turn", "start_s": 30.0, "duration_s": 10.0, "turn_rate_deg_s": 0.0}]
    states = intruder_truth(P0, V0, motion, TIMES)
    k = np.searchsorted(TIMES, 30.0)
    np.testing.assert_allclose(np.diff(states[k:, 3]), 0.0, atol=1e-9)  # straight from 30 s


# ----------------------------------------------------------------------------- tables

def test_truth_table_stacks_the_intruders():
    motions = [[], [{"kind": "turn", "duration_s": 20.0, "turn_rate_deg_s": -3.0}],
               parse_motions([{"kind": "climb", "vertical_speed_mps": 1.0}])]
    positions = np.array([[0.0, 0.0, 50.0], [100.0, 0.0, 60.0], [0.0, 100.0, 70.0]])
    velocities = np.array([[10.0, 0.0, 0.0], [0.0, 20.0, 0.0], [-5.0, -5.0, 0.0]])
    table = truth_table(positions, velocities, motions, TIMES)
    assert table.shape == (TIMES.size, 3, 6)
    for b in range(3):
        np.testing.assert_array_equal(table[:, b], intruder_truth(positions[b], velocities[b],
                                                                  motions[b], TIMES))


@pytest.mark.parametrize("args, field", [
    (([[0, 0, 0]], [[1, 0, 0]], [[], []], TIMES), "bogeys"),
    (([[0, 0, 0]], [[1, 0]], [[]], TIMES), "bogeys"),
    (([[0, 0, np.nan]], [[1, 0, 0]], [[]], TIMES), "bogeys initial positions"),
    (([[0, 0, 0]], [[1, 0, 0]], [[]], TIMES[::-1]), "bogeys times"),
    (([[0, 0, 0]], [[1, 0, 0]], [[]], TIMES - 1.0), "bogeys times"),
])
def test_truth_table_rejects_bad_arguments(args, field):
    with pytest.raises(ConfigError) as error:
        truth_table(*args)
    assert error.value.field == field


# ----------------------------------------------------------------------------- validation

@pytest.mark.parametrize("data, field, words", [
    ([{"kind": "spiral"}], "motion.0", "spiral"),
    ([{"kind": "turn", "turn_rate_deg_s": 3.0, "duration_s": -1.0}], "motion.0.duration_s",
     "greater than 0"),
    ([{"kind": "turn", "turn_rate_deg_s": 3.0}], "motion.0.duration_s", "missing"),
    ([{"kind": "climb", "vertical_speed_mps": True}], "motion.0.vertical_speed_mps", "number"),
    ([{"kind": "climb", "vertical_speed_mps": "5"}], "motion.0.vertical_speed_mps", "number"),
    ([{"kind": "climb", "vertical_speed_mps": float("nan")}], "motion.0.vertical_speed_mps",
     "finite"),
    ([{"kind": "climb", "vertical_speed_mps": 1.0, "start_s": -2.0}], "motion.0.start_s",
     "greater than or equal"),
    ([{"kind": "straight", "speed": 3.0}], "motion.0.speed", "unknown key"),
    ([{"kind": "turn", "turn_rate_deg_s": 3.0, "duration_s": 1.0, "durat": 1.0}],
     "motion.0.durat", "did you mean duration_s?"),
    ([{"kind": "waypoints", "waypoints": []}], "motion.0.waypoints", "at least 1"),
    ([{"kind": "waypoints", "waypoints": [[0.0, 1.0, float("inf")]]}],
     "motion.0.waypoints.0.2", "finite"),
    ([{"kind": "turn", "duration_s": 10.0, "turn_rate_deg_s": 3.0},
      {"kind": "turn", "start_s": 5.0, "duration_s": 10.0, "turn_rate_deg_s": -3.0}],
     "motion.1.start_s", "inside turn 0"),
    ([{"kind": "climb", "start_s": 8.0, "duration_s": 10.0, "vertical_speed_mps": 3.0},
      {"kind": "straight", "start_s": 12.0}], "motion.1.start_s", "vertical"),
    ([{"kind": "recorded", "path": "a.csv"}, {"kind": "straight"}], "motion.0.kind",
     "only one"),
    ([{"kind": "recorded", "path": "a.daa", "origin": [91.0, 0.0, 0.0]}], "motion.0.origin",
     "latitude"),
])
def test_bad_motions_are_one_line_errors_naming_the_field(data, field, words):
    with pytest.raises(ConfigError) as error:
        parse_motions(data)
    assert error.value.field == field
    assert words in error.value.reason
    assert "\n" not in str(error.value)


def test_different_channels_may_overlap():
    motions = parse_motions([
        {"kind": "turn", "duration_s": 10.0, "turn_rate_deg_s": 3.0},
        {"kind": "climb", "start_s": 2.0, "duration_s": 20.0, "vertical_speed_mps": 3.0},
        {"kind": "speed_change", "start_s": 4.0, "target_speed_mps": 10.0,
         "acceleration_mps2": 1.0},
    ])
    assert [m.kind for m in motions] == ["turn", "climb", "speed_change"]


def test_motion_sequence_embeds_in_a_schema_with_the_field_convention():
    class Bogey(BaseModel):
        motion: MotionSequence = []

    assert Bogey().motion == []
    with pytest.raises(ValidationError) as error:
        Bogey(motion=[{"kind": "climb", "vertical_speed_mps": 1.0, "duration_s": 5.0},
                      {"kind": "climb", "start_s": 1.0, "vertical_speed_mps": 2.0}])
    first = error.value.errors()[0]
    assert first["loc"] == ("motion",)
    assert first["msg"].startswith("Value error, 1.start_s: ")


def test_motion_models_are_frozen():
    motion = parse_motions([{"kind": "turn", "duration_s": 10.0, "turn_rate_deg_s": 3.0}])[0]
    with pytest.raises(ValidationError):
        motion.duration_s = 3.0
    assert motion.end_s == 10.0
