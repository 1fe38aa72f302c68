"""Tests of the range-limited sensor (evade.sensing)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evade.errors import ConfigError
from evade.sensing import (
    LASER,
    VISION,
    SensorParams,
    detect,
    seed_kernel_rng,
    sensor_profile,
    validate_sensor_params,
)


def run_detect(params, host, bogeys, seed=None):
    host = np.asarray(host, dtype=float)
    bogeys = np.atleast_2d(np.asarray(bogeys, dtype=float))
    detected = np.zeros(bogeys.shape[0], dtype=np.bool_)
    measurements = np.zeros_like(bogeys)
    if seed is not None:
        seed_kernel_rng(seed)
    detect(params, host, bogeys, detected, measurements)
    return detected, measurements


def test_profiles_match_paper():
    assert LASER == SensorParams(50.0, 0.0, 1.0)
    assert VISION == SensorParams(100.0, 0.0, 1.0)
    assert sensor_profile("laser") == LASER
    assert sensor_profile(" Vision ") == VISION
    p = sensor_profile("laser", noise_std=0.1, detection_probability=0.5)
    assert p == SensorParams(50.0, 0.1, 0.5)
    assert all(isinstance(v, float) for v in sensor_profile("vision", max_range=80))


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"max_range": -1.0}, "max_range"),
        ({"max_range": math.nan}, "max_range"),
        ({"noise_std": -0.1}, "noise_std"),
        ({"noise_std": math.inf}, "noise_std"),
        ({"noise_std": math.nan}, "noise_std"),
        ({"detection_probability": 1.01}, "detection_probability"),
        ({"detection_probability": -0.01}, "detection_probability"),
        ({"detection_probability": math.nan}, "detection_probability"),
        ({"max_range": "far"}, "max_range"),
        ({"max_range": True}, "max_range"),
        ({"range": 10.0}, "range"),
    ],
)
def test_bad_values_raise_config_error(overrides, field):
    with pytest.raises(ConfigError) as info:
        sensor_profile("laser", **overrides)
    assert info.value.field == field


def test_unknown_profile_raises():
    with pytest.raises(ConfigError) as info:
        sensor_profile("radar")
    assert info.value.field == "sensor"
    assert "laser" in str(info.value)


def test_edge_values_accepted():
    assert validate_sensor_params(SensorParams(0.0, 0.0, 0.0)).max_range == 0.0
    assert validate_sensor_params(SensorParams(math.inf, 1.0, 1.0)).max_range == math.inf


def test_detection_at_inside_outside_range():
    host = np.array([1.0, 2.0, 3.0])
    offsets = np.array(
        [
            [30.0, 40.0, 0.0],  # exactly 50 m (exact in floating point)
            [0.0, 0.0, -50.0],  # exactly 50 m, vertical
            [30.0, 40.0, 0.0001],  # just outside
            [29.999, 40.0, 0.0],  # just inside
            [40.0, 30.0, 10.0],  # 50.99 m: outside only because of z (3-D distance)
            [0.0, 0.0, 0.0],  # co-located
            [-100.0, 0.0, 0.0],  # far outside
        ]
    )
    detected, measurements = run_detect(LASER, host, host + offsets, seed=0)
    np.testing.assert_array_equal(detected, [True, True, False, True, False, True, False])
    # noiseless sensor: the measurement is the truth, exactly
    np.testing.assert_array_equal(measurements[detected], (host + offsets)[detected])
    assert np.all(np.isnan(measurements[~detected]))


def test_vision_range_and_unlimited_range():
    host = np.zeros(3)
    bogeys = np.array([[99.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.5, 0.0, 0.0], [1e6, 0.0, 0.0]])
    detected, _ = run_detect(VISION, host, bogeys, seed=0)
    np.testing.assert_array_equal(detected, [True, True, False, False])
    detected, _ = run_detect(SensorParams(math.inf, 0.0, 1.0), host, bogeys, seed=0)
    assert detected.all()
    detected, _ = run_detect(SensorParams(10.0, 0.0, 0.0), host, np.zeros((5, 3)), seed=0)
    assert not detected.any()


def test_detection_probability_empirical_rate():
    n = 40_000
    rng = np.random.default_rng(3)
    bogeys = rng.uniform(-20.0, 20.0, size=(n, 3))  # all within 50 m (|d| <= 34.7 m)
    for p in (0.3, 0.7, 0.95):
        detected, _ = run_detect(SensorParams(50.0, 0.0, p), np.zeros(3), bogeys, seed=11)
        sigma = math.sqrt(p * (1 - p) / n)
        assert abs(detected.mean() - p) < 4 * sigma


def test_noise_std_empirical():
    n = 40_000
    truth = np.tile([5.0, -3.0, 2.0], (n, 1))
    params = SensorParams(50.0, 0.3, 1.0)
    detected, measurements = run_detect(params, np.zeros(3), truth, seed=5)
    assert detected.all()
    err = measurements - truth
    std = err.std(axis=0)
    np.testing.assert_allclose(std, 0.3, rtol=0.03)
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=4 * 0.3 / math.sqrt(n))
    corr = np.corrcoef(err.T)
    assert np.max(np.abs(corr - np.eye(3))) < 0.03


def test_reproducible_with_seed():
    bogeys = np.random.default_rng(0).uniform(-60.0, 60.0, size=(50, 3))
    params = SensorParams(60.0, 0.5, 0.6)
    d1, m1 = run_detect(params, np.zeros(3), bogeys, seed=123)
    d2, m2 = run_detect(params, np.zeros(3), bogeys, seed=123)
    d3, m3 = run_detect(params, np.zeros(3), bogeys, seed=124)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(m1, m2)  # NaN rows compare equal
    assert not (np.array_equal(d1, d3) and np.array_equal(m1, m3, equal_nan=True))
    # several calls in sequence are reproducible too
    seed_kernel_rng(9)
    seq_a = [run_detect(params, np.zeros(3), bogeys)[1].copy() for _ in range(3)]
    seed_kernel_rng(9)
    seq_b = [run_detect(params, np.zeros(3), bogeys)[1].copy() for _ in range(3)]
    for a, b in zip(seq_a, seq_b, strict=True):
        np.testing.assert_array_equal(a, b)


def test_common_random_numbers_across_sensors():
    """Same seed, different sensors: the draws line up bogey by bogey."""
    bogeys = np.random.default_rng(1).uniform(-80.0, 80.0, size=(200, 3))
    d_near, m_near = run_detect(SensorParams(50.0, 0.2, 0.8), np.zeros(3), bogeys, seed=77)
    d_far, m_far = run_detect(SensorParams(100.0, 0.2, 0.8), np.zeros(3), bogeys, seed=77)
    assert d_far.sum() > d_near.sum()
    assert np.all(d_far[d_near])
    np.testing.assert_array_equal(m_near[d_near], m_far[d_near])
