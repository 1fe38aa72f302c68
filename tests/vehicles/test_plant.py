"""Tests of the RK4 integrator and the simulation plants (R-50 and matched)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from evade.frames import GRAVITY
from evade.vehicles.integrators import LinearDynamicsParams, rk4_advance
from evade.vehicles.planning import RotorcraftPlanningModel
from evade.vehicles.plant import (
    MAX_FLAP,
    MatchedPlant,
    R50Plant,
    attitude_loop_gains,
    r50_derivative,
)
from evade.vehicles.r50 import R50

NO_WIND = np.zeros(3)


@pytest.fixture(scope="module")
def plant():
    return R50Plant()


def simulate(plant, x, u, n, wind=NO_WIND):
    """States (n + 1, N) of the plant with the input ``u`` held for n periods."""
    xs = [np.asarray(x, dtype=float)]
    for _ in range(n):
        xs.append(plant.advance(xs[-1], u, wind))
    return np.array(xs)


def rotation(roll, pitch, yaw):
    """ZYX rotation body -> world, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def random_state(rng):
    x = np.zeros(15)
    x[0:3] = rng.normal(size=3) * 10
    x[3:6] = rng.normal(size=3) * 3
    x[6:8] = rng.uniform(-0.3, 0.3, size=2)
    x[8] = rng.uniform(-np.pi, np.pi)
    x[9:12] = rng.normal(size=3) * 0.3
    x[12:14] = rng.uniform(-0.1, 0.1, size=2)
    x[14] = GRAVITY * rng.uniform(0.8, 1.2)
    return x


# --- RK4 ---------------------------------------------------------------------------


def test_rk4_fourth_order_on_linear_system():
    # Damped oscillator with a forced input and wind: exact solution by expm.
    a = np.array([[0.0, 1.0], [-4.0, -0.4]])
    b = np.array([[0.0], [1.0]])
    e = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    params = LinearDynamicsParams(a=a, b=b, e=e)
    x0 = np.array([1.0, -0.5])
    u = np.array([0.7])
    wind = np.array([1.5, 0.0, 0.0])
    T = 2.0
    # x(T) = e^{aT} x0 + a^{-1} (e^{aT} - I)(b u + e w)
    phi = scipy.linalg.expm(a * T)
    exact = phi @ x0 + np.linalg.solve(a, (phi - np.eye(2)) @ (b @ u + e @ wind))
    errors = []
    for n in (10, 20, 40):
        out = np.empty(2)
        rk4_advance(params, x0, u, wind, T, n, out)
        errors.append(np.linalg.norm(out - exact))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 14.0) & (ratios < 18.0)), ratios
    assert errors[-1] < 1e-5


def test_rk4_zero_steps_and_aliasing():
    params = LinearDynamicsParams(a=np.array([[-1.0]]), b=np.zeros((1, 1)), e=np.zeros((1, 3)))
    x = np.array([2.0])
    out = np.empty(1)
    rk4_advance(params, x, np.zeros(1), NO_WIND, 1.0, 0, out)
    assert out[0] == 2.0
    rk4_advance(params, x, np.zeros(1), NO_WIND, 1.0, 50, x)  # out is x
    assert x[0] == pytest.approx(2.0 * np.exp(-1.0), rel=1e-8)


def test_rk4_fourth_order_on_r50_plant(plant):
    # Self-convergence away from every saturation (small command, cruise, no clipping).
    y, u = plant.planning.trim((0, 0, 10), (3.0, 1.0, 0.0))
    x0 = plant.lift(y)
    u = u + np.array([0.5, -0.3, 0.2, 0.1])
    p = plant.params
    dt = 0.2
    ref = np.empty(15)
    rk4_advance(p, x0, u, NO_WIND, dt, 4096, ref)
    errors = []
    for n in (32, 64, 128):  # step 6 ms .. 1.6 ms: the asymptotic regime
        out = np.empty(15)
        rk4_advance(p, x0, u, NO_WIND, dt, n, out)
        errors.append(np.linalg.norm(out - ref))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 14.0) & (ratios < 18.5)), ratios
    # The default 10 substeps per 40 ms are converged far below any physical tolerance.
    out10 = plant.advance(x0, u)
    rk4_advance(p, x0, u, NO_WIND, p.dt_control, 400, ref)
    assert np.abs(out10 - ref).max() < 1e-6


# --- R-50 plant: structure and kinematics ------------------------------------------


def test_r50_attributes(plant):
    assert plant.n_states == 15 == len(plant.state_names)
    assert plant.state_names[12:] == ("a1", "b1", "thrust")
    assert plant.substeps == 10
    assert plant.params.dt_control == pytest.approx(0.04)
    assert plant.params.substeps == 10
    assert isinstance(plant.planning, RotorcraftPlanningModel)
    assert R50Plant(planning=RotorcraftPlanningModel(dt=0.1)).params.dt_control == 0.1
    with pytest.raises(ValueError):
        R50Plant(substeps=0)


def test_thrust_direction_matches_rotation_matrix(plant):
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = random_state(rng)
        y = plant.output(x)
        e3 = rotation(x[6], x[7], x[8]) @ np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(y[6:8], x[14] * e3[:2], atol=1e-12)
        np.testing.assert_array_equal(y[:6], x[:6])
        assert y[8] == x[8]


def test_sign_conventions(plant):
    x = np.zeros(15)
    x[14] = GRAVITY
    x[7] = 0.1  # positive pitch, heading east: accelerates east (forward)
    assert plant.output(x)[6] > 0.5 and abs(plant.output(x)[7]) < 1e-12
    x[7] = 0.0
    x[6] = 0.1  # positive roll, heading east: accelerates to the right = south (-y)
    assert plant.output(x)[7] < -0.5 and abs(plant.output(x)[6]) < 1e-12
    x[8] = np.pi / 2  # heading north: right is east
    assert plant.output(x)[6] > 0.5


def test_output_acceleration_is_velocity_derivative_without_drag(plant):
    # With drag removed, (ax, ay) of the output and T cos(theta) cos(phi) - g are
    # the time derivative of the velocity: check by central differences of RK4.
    p = plant.params._replace(drag=0.0, vertical_drag=0.0)
    rng = np.random.default_rng(2)
    h = 1e-5
    for _ in range(10):
        x = random_state(rng)
        u = np.array([1.0, -0.5, 0.3, 0.1])
        fwd = np.empty(15)
        bwd = np.empty(15)
        rk4_advance(p, x, u, NO_WIND, h, 1, fwd)
        rk4_advance(p, x, u, NO_WIND, -h, 1, bwd)
        vdot = (fwd[3:6] - bwd[3:6]) / (2 * h)
        y = plant.output(x)
        np.testing.assert_allclose(vdot[:2], y[6:8], atol=1e-6)
        np.testing.assert_allclose(vdot[2], x[14] * np.cos(x[6]) * np.cos(x[7]) - GRAVITY,
                                   atol=1e-6)


def test_euler_kinematics_match_body_rates(plant):
    # dR/dt = R [omega]x with omega the body rates: central differences of R(euler(t)).
    p = plant.params
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = random_state(rng)
        xdot = np.empty(15)
        r50_derivative(p, x, np.zeros(4), NO_WIND, xdot)
        h = 1e-6
        plus = rotation(*(x[6:9] + h * xdot[6:9]))
        minus = rotation(*(x[6:9] - h * xdot[6:9]))
        rdot = (plus - minus) / (2 * h)
        wp, wq, wr = x[9:12]
        skew = np.array([[0, -wr, wq], [wr, 0, -wp], [-wq, wp, 0]])
        np.testing.assert_allclose(rdot, rotation(*x[6:9]) @ skew, atol=1e-7)


def test_attitude_loop_gains_place_the_poles():
    tau, damping, moment = R50.rotor_lag, 20.0, 100.0
    k_att, k_rate, sigma, w0 = attitude_loop_gains(moment, damping, tau, 0.25)
    # Closed loop of tau a' = k_att (e) - k_rate q - a, q' = moment a - damping q.
    poly = np.polyadd(np.polymul([tau, 1.0], [1.0, damping, 0.0]),
                      [0.0, 0.0, moment * k_rate, moment * k_att])
    roots = np.sort_complex(np.roots(poly))
    zeta = 0.7
    expected = np.sort_complex(np.array([-sigma, -zeta * w0 + 1j * w0 * np.sqrt(1 - zeta**2),
                                         -zeta * w0 - 1j * w0 * np.sqrt(1 - zeta**2)]))
    np.testing.assert_allclose(roots, expected, rtol=1e-8)
    assert 1.0 / sigma + 2 * zeta / w0 == pytest.approx(0.25)
    assert k_att > 0 and k_rate > 0
    with pytest.warns(UserWarning):
        _, _, sigma, w0 = attitude_loop_gains(moment, 0.0, tau, 0.05)
    assert sigma == pytest.approx(w0)  # the fastest reachable design
    assert 1.0 / sigma + 2 * zeta / w0 == pytest.approx((1 + 2 * zeta) ** 2 * tau)


# --- R-50 plant: trim and responses ------------------------------------------------


@pytest.mark.parametrize("velocity", [(0.0, 0.0, 0.0), (3.0, 0.0, 0.0), (2.0, 2.0, 1.0),
                                      (-8.0, 3.0, -1.0)])
def test_trim_is_an_equilibrium(plant, velocity):
    y, u = plant.planning.trim((5.0, -3.0, 10.0), velocity)
    x0 = plant.lift(y)
    n = 50
    xs = simulate(plant, x0, u, n)
    t = plant.dt * n
    expected = x0.copy()
    expected[0:3] += np.asarray(velocity) * t
    np.testing.assert_allclose(xs[-1], expected, atol=1e-9)
    yn = plant.output(xs[-1])
    np.testing.assert_allclose(yn[3:9], y[3:9], atol=1e-9)
    # lift is consistent with y: output(lift(y)) == y
    np.testing.assert_allclose(plant.output(x0), y, atol=1e-12)


def test_lift_of_a_tilted_trim(plant):
    y, _ = plant.planning.trim((0, 0, 10), (10.0, 0.0, 0.0))  # needs ~2 m/s^2 of tilt
    x = plant.lift(y)
    assert x[7] == pytest.approx(np.arctan2(y[6], GRAVITY))
    assert x[6] == pytest.approx(0.0, abs=1e-12)
    assert x[14] == pytest.approx(np.hypot(y[6], GRAVITY))
    np.testing.assert_array_equal(x[9:14], 0.0)


def step_response(plant, u_step, heading=0.0, n=100):
    y, u = plant.planning.trim((0, 0, 10), (0.0, 0.0, 0.0), heading=heading)
    xs = simulate(plant, plant.lift(y), np.asarray(u_step, dtype=float), n)
    ys = np.array([plant.output(x) for x in xs])
    return plant.dt * np.arange(n + 1), xs, ys


def time_constant(t, signal, final):
    """Time [s] to 63.2 % of the step, interpolated between samples."""
    frac = signal / final
    i = int(np.argmax(frac >= 1 - np.exp(-1.0)))
    return float(np.interp(1 - np.exp(-1.0), frac[i - 1:i + 1], t[i - 1:i + 1]))


@pytest.mark.parametrize("axis", [0, 1])
def test_acceleration_step_response(plant, axis):
    cmd = np.zeros(4)
    cmd[axis] = 1.0
    t, xs, ys = step_response(plant, cmd)
    a = ys[:, 6 + axis]
    tc = time_constant(t, a, 1.0)
    assert 0.15 < tc < 0.45, tc
    assert abs(a[-1] - 1.0) < 1e-3  # settles at the command
    assert a.max() < 1.05  # well damped
    assert np.abs(ys[:, 7 - axis]).max() < 1e-6  # no cross-coupling
    assert np.abs(xs[:, 2] - 10.0).max() < 0.05  # altitude held while tilting


def test_acceleration_step_in_world_frame_with_yawed_vehicle(plant):
    # The command is an ENU acceleration whatever the heading.
    t, _, ys = step_response(plant, [0.6, 0.8, 0.0, 0.0], heading=2.0)
    np.testing.assert_allclose(ys[-1, 6:8], [0.6, 0.8], atol=1e-3)
    assert ys[-1, 8] == pytest.approx(2.0)


def test_tilt_limit_is_respected(plant):
    t, xs, ys = step_response(plant, [20.0, 20.0, 0.0, 0.0], n=75)
    tilt = np.arccos(np.cos(xs[:, 6]) * np.cos(xs[:, 7]))
    assert tilt.max() <= R50.max_tilt + np.radians(0.5)
    a_h = np.hypot(ys[-1, 6], ys[-1, 7])
    assert a_h == pytest.approx(GRAVITY * np.tan(R50.max_tilt), rel=1e-3)
    np.testing.assert_allclose(ys[-1, 6], ys[-1, 7], rtol=1e-6)  # direction kept
    # The internal states stay physical: flapping within its limit, thrust bounded.
    assert np.abs(xs[:, 12:14]).max() <= MAX_FLAP + 1e-12
    assert xs[:, 14].max() < 1.6 * GRAVITY


def test_climb_and_yaw_rate_commands(plant):
    t, xs, ys = step_response(plant, [0.0, 0.0, 2.0, 0.5], n=75)
    assert ys[-1, 5] == pytest.approx(2.0, rel=1e-3)
    tc = time_constant(t, ys[:, 5], 2.0)
    assert 0.15 < tc < 0.5, tc
    yaw_rate = np.diff(ys[:, 8]) / plant.dt
    assert yaw_rate[-1] == pytest.approx(0.5, rel=1e-3)


def test_wind_makes_the_vehicle_drift_downwind(plant):
    y, u = plant.planning.trim((0, 0, 10), (0.0, 0.0, 0.0))
    for wind in ([4.0, 0.0, 0.0], [0.0, -3.0, 0.0]):
        wind = np.array(wind)
        xs = simulate(plant, plant.lift(y), u, 150, wind)
        drift = xs[-1, 0:2]
        assert drift @ wind[:2] > 0.5 * np.linalg.norm(wind) ** 2  # several metres downwind
        np.testing.assert_allclose(np.cross(np.r_[drift, 0], wind), 0.0, atol=1e-6)
        v = xs[:, 3:5] @ wind[:2] / np.linalg.norm(wind)
        assert np.all(np.diff(v) >= -1e-12) and v[-1] < np.linalg.norm(wind)
        # the wind drags the vehicle along: no tilt command, so the tilt stays zero
        assert np.abs(xs[:, 6:8]).max() < 1e-9


def test_vertical_wind_is_rejected_by_the_vertical_loop(plant):
    y, u = plant.planning.trim((0, 0, 10), (0.0, 0.0, 0.0))
    xs = simulate(plant, plant.lift(y), u, 100, np.array([0.0, 0.0, 1.0]))
    # gust up: the vehicle climbs a little but keeps a bounded vertical speed
    assert 0.0 < xs[-1, 5] < 0.3


# --- matched plant -----------------------------------------------------------------


def test_matched_plant_is_the_planning_model():
    planning = RotorcraftPlanningModel(dt=0.04)
    plant = MatchedPlant(planning=planning)
    assert plant.n_states == 9 and plant.state_names == planning.state_names
    assert plant.dt == 0.04
    rng = np.random.default_rng(4)
    for _ in range(5):
        y = rng.normal(size=9)
        u = rng.normal(size=4)
        np.testing.assert_array_equal(plant.advance(y, u), planning.step(y, u))
        np.testing.assert_array_equal(plant.advance(y, u, (5.0, 1.0, 0.0)), planning.step(y, u))
        np.testing.assert_array_equal(plant.output(y), y)
        np.testing.assert_array_equal(plant.lift(y), y)
