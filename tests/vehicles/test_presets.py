"""Tests of the named vehicle profiles (evade.vehicles.presets)."""

from __future__ import annotations

import numpy as np
import pytest

from evade.control import linearize_plant_state, spectral_radius, tracking_gain
from evade.cost import CostWeights, build_cost
from evade.errors import ConfigError
from evade.frames import GRAVITY
from evade.optim import OptimalControlProblem, solve_trajectory
from evade.optim.solver import default_settings
from evade.sensing import PROFILES
from evade.tracking import TrackerParams, validate_tracker_params
from evade.vehicles.fixed_wing import FixedWingPlanningModel, FixedWingPlant
from evade.vehicles.planning import RotorcraftPlanningModel
from evade.vehicles.plant import R50Plant
from evade.vehicles.presets import (
    LIGHT_HELICOPTER,
    NMAC_RADIUS,
    VEHICLE_PROFILES,
    WELL_CLEAR_RADIUS,
    profile_for_speed,
    vehicle_profile,
)
from evade.vehicles.r50 import R50


def test_profiles_and_their_models():
    assert list(VEHICLE_PROFILES) == ["r50", "light-helicopter", "fixed-wing"]
    assert vehicle_profile(" Light_Helicopter ") is VEHICLE_PROFILES["light-helicopter"]
    with pytest.raises(ConfigError) as info:
        vehicle_profile("glider")
    assert info.value.field == "vehicle" and "fixed-wing" in str(info.value)
    r50 = vehicle_profile("r50")
    assert r50.vehicle is R50 and dict(r50.planner) == {"horizon": 100, "dt": 0.04}
    assert r50.sensor == "laser" and r50.scenario_overrides()["planner.dt"] == 0.04
    heli = vehicle_profile("light-helicopter")
    model = heli.planning_model()
    assert isinstance(model, RotorcraftPlanningModel) and model.vehicle is LIGHT_HELICOPTER
    assert model.dt == 0.25
    plant = heli.plant(model)
    assert isinstance(plant, R50Plant) and plant.vehicle is LIGHT_HELICOPTER
    wing = vehicle_profile("fixed-wing")
    assert isinstance(wing.planning_model(), FixedWingPlanningModel)
    assert isinstance(wing.plant(), FixedWingPlant) and wing.plant().dt == 0.5
    for profile in VEHICLE_PROFILES.values():
        assert profile.sensor in PROFILES
        validate_tracker_params(TrackerParams(**{**{"accel_noise": 1.0, "measurement_std": 0.05,
                                                   "initial_velocity_std": 20.0,
                                                   "drop_after": 1.0}, **profile.tracker}))
        for mode in ("normal", "evasion"):
            assert isinstance(profile.cost_weights(mode), CostWeights)
        overrides = profile.scenario_overrides()
        assert overrides["sensor.profile"] == profile.sensor
        assert all("." in key for key in overrides)


def test_preview_covers_manned_closing_speeds():
    for name, closing in (("light-helicopter", 150.0), ("fixed-wing", 200.0)):
        planner = vehicle_profile(name).planner
        preview = planner["horizon"] * planner["dt"]
        assert preview >= 30.0
        # the alert distance (the well-clear radius plus the preview at that closing speed)
        # fits inside the ADS-B range
        assert WELL_CLEAR_RADIUS + closing * preview <= PROFILES["adsb"].max_range


def test_profile_for_speed():
    assert profile_for_speed(3.0).name == "r50"
    assert profile_for_speed(40.0).name == "light-helicopter"
    assert profile_for_speed(61.0, 0.0).name == "light-helicopter"  # hover to 61 m/s
    assert profile_for_speed(100.0, 60.0).name == "fixed-wing"
    assert profile_for_speed(128.0).name == "fixed-wing"
    with pytest.raises(ConfigError) as info:
        profile_for_speed(100.0, 20.0)  # too slow for the aircraft, too fast for the helicopter
    assert info.value.field == "speed"
    with pytest.raises(ConfigError):
        profile_for_speed(200.0)
    with pytest.raises(ConfigError):
        profile_for_speed(float("nan"))


def test_light_helicopter_limits_and_sources():
    v = LIGHT_HELICOPTER
    assert v.max_speed == pytest.approx(61.67, abs=0.01)  # 222 km/h
    assert v.max_horizontal_accel == pytest.approx(GRAVITY * np.tan(np.radians(30.0)))
    # at full tilt the drag balances at the drag-limited speed
    assert v.drag_coefficient * v.drag_limited_speed**2 == pytest.approx(v.max_horizontal_accel)
    assert v.max_climb_rate > R50.max_climb_rate and v.accel_time_constant > R50.accel_time_constant


@pytest.mark.parametrize("speed", [40.0, 55.0])
def test_the_helicopter_preset_flies_its_trim(speed):
    profile = vehicle_profile("light-helicopter")
    model = profile.planning_model()
    plant = profile.plant(model)
    y, u = model.trim((0.0, 0.0, 300.0), (speed, 0.0, 0.0))
    # the planning model holds it: the trim acceleration is the drag at that speed
    expected = y.copy()
    expected[0] += speed * model.dt
    np.testing.assert_allclose(model.step(y, u), expected, atol=1e-12)
    assert y[6] == pytest.approx(LIGHT_HELICOPTER.drag_coefficient * speed**2)
    # so does the plant, for 40 s
    x = plant.lift(y)
    for _ in range(160):
        x = plant.advance(x, u)
    np.testing.assert_allclose(plant.output(x)[3:], y[3:], atol=1e-8)
    assert plant.output(x)[0] == pytest.approx(speed * 40.0, abs=1e-6)
    # and eq. (7)'s gain stabilises it there
    K = tracking_gain(plant, velocity=(speed, 0.0, 0.0), position=(0.0, 0.0, 300.0))
    A, B, C, _ = linearize_plant_state(plant, y, u)
    assert spectral_radius(A - B @ K @ C) < 0.95


def test_the_helicopter_turns_at_its_tilt_limit():
    """At 40 m/s the drag takes part of the tilt; the rest turns the helicopter:
    a_lat = sqrt(a_max^2 - (c_d V^2)^2), turn rate a_lat / V (7.7 deg/s)."""
    model = vehicle_profile("light-helicopter").planning_model()
    speed = 40.0
    x, _ = model.trim((0.0, 0.0, 300.0), (speed, 0.0, 0.0))
    v = LIGHT_HELICOPTER
    drag = v.drag_coefficient * speed**2
    lateral = np.sqrt(v.max_horizontal_accel**2 - drag**2)
    courses = []
    for _ in range(240):  # 60 s
        ahead = x[3:5] / np.hypot(x[3], x[4])
        left = np.array([-ahead[1], ahead[0]])
        u = model.project(np.r_[drag * ahead + 1.01 * lateral * left, 0.0, 0.0])
        assert np.hypot(u[0], u[1]) <= v.max_horizontal_accel + 1e-12
        x = model.step(x, u)
        courses.append(np.arctan2(x[4], x[3]))
    # the lagged acceleration leads the track a little, so the speed settles a bit higher;
    # the turn rate is the lateral acceleration left over at that speed
    final = np.hypot(x[3], x[4])
    assert speed < final < 1.15 * speed
    left_over = np.sqrt(v.max_horizontal_accel**2 - (v.drag_coefficient * final**2) ** 2)
    rate = np.diff(np.unwrap(courses))[-40:] / model.dt
    np.testing.assert_allclose(rate, left_over / final, rtol=0.03)
    assert np.degrees(lateral / speed) == pytest.approx(7.66, abs=0.01)


def test_the_fixed_wing_preset_plans_an_evasion_at_100_m_s():
    """One EVASION solve with the preset's weights and preview: a 100 m/s intruder
    head-on, 50 m to the host's left (a tie displaced by the right-of-way rule), 40 s
    away; the first-order solver turns the host right and passes beyond the NMAC radius."""
    profile = vehicle_profile("fixed-wing")
    model = profile.planning_model()
    N, dt = profile.planner["horizon"], model.dt
    speed = model.vehicle.cruise_speed
    x0, u0 = model.trim((0.0, 0.0, 1000.0), (speed, 0.0, 0.0))
    t = np.arange(N + 1) * dt
    x_ref = np.tile(x0, (N + 1, 1))
    x_ref[:, 0] = speed * t
    u_ref = np.tile(u0, (N, 1))
    intruder = np.stack([8000.0 - 100.0 * t, 50.0 + 0 * t, 1000.0 + 0 * t], axis=1)[None]
    cost = build_cost(model, profile.cost_weights("evasion"))
    problem = OptimalControlProblem.build(model, cost, x_ref, u_ref, intruder)
    plan = solve_trajectory(problem, x0, u0=u_ref,
                            settings=default_settings(max_iterations=200, time_budget=0.0))
    separation = np.linalg.norm(plan.x[:, :3] - intruder[0], axis=1)
    assert separation.min() > 2.0 * NMAC_RADIUS
    closest = int(np.argmin(separation))
    assert plan.x[closest, 1] < -2.0 * NMAC_RADIUS  # to the right (south) of the eastbound host
    assert np.all(np.abs(plan.u[:, 0]) <= model.vehicle.max_bank + 1e-12)
    # without the intruder the same problem keeps the course
    quiet = OptimalControlProblem.build(model, cost, x_ref, u_ref)
    calm = solve_trajectory(quiet, x0, u0=u_ref, settings=default_settings(time_budget=0.0))
    np.testing.assert_allclose(calm.x[:, :3], x_ref[:, :3], atol=1e-6)


def test_manned_profiles_keep_the_daa_settings_they_were_tuned_with():
    """No collision sphere (the NMAC cylinder's 30.5 m half-height clears any collision),
    1 sigma of inflation and the critical gain of 3; the r50 takes the profile's own."""
    for name in ("light-helicopter", "fixed-wing"):
        overrides = vehicle_profile(name).scenario_overrides()
        assert overrides["planner.sphere_weight"] == 0.0
        assert overrides["planner.inflation"] == 1.0
        assert overrides["supervisor.critical_gain_factor"] == 3.0
    r50 = vehicle_profile("r50").scenario_overrides()
    assert not {"planner.sphere_weight", "planner.inflation",
                "supervisor.critical_gain_factor"} & set(r50)
