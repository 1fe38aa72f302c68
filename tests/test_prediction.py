"""Tests of the horizon prediction (evade.prediction) and of the blocks in a compiled loop."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from evade.prediction import (
    PREDICT_EQ9,
    PREDICT_KALMAN,
    predict_bogeys,
    predict_constant_velocity,
)
from evade.sensing import SensorParams, detect, seed_kernel_rng
from evade.tracking import TrackerParams, new_track_table, update_tracks

DT = 0.04
N = 100


def predict(mode, tab, t, n_steps=N, dt=DT):
    B = tab.active.shape[0]
    out = np.zeros((B, n_steps + 1, 3))
    valid = np.zeros(B, dtype=np.bool_)
    predict_bogeys(mode, tab, t, dt, n_steps, out, valid)
    return out, valid


def eq9_reference(tab, t, dt, n_steps):
    """Eq. (9) written directly from the paper, with the index shift i -> i + 1."""
    B = tab.active.shape[0]
    out = np.full((B, n_steps + 1, 3), np.nan)
    for l in range(B):
        if not tab.active[l]:
            continue
        eta = tab.last_measurement[l]
        if tab.n_detections[l] >= 2:
            v = (eta - tab.previous_measurement[l]) / (tab.last_seen[l] - tab.previous_time[l])
        else:
            v = np.zeros(3)
        start = eta + v * (t - tab.last_seen[l])  # coast to now
        for i_paper in range(1, n_steps + 2):  # paper: i = 1 is now
            out[l, i_paper - 1] = start + dt * v * (i_paper - 1)
    return out


def truth_horizon(p0, v, t, n_steps=N, dt=DT):
    return predict_constant_velocity(p0 + v * t, v, dt, n_steps)


def test_predict_constant_velocity():
    out = predict_constant_velocity([1.0, 2.0, 3.0], [10.0, 0.0, -1.0], 0.5, 4)
    assert out.shape == (5, 3)
    np.testing.assert_allclose(out[0], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(out[4], [21.0, 2.0, 1.0])


def test_eq9_exact_measurements_equal_truth_including_coasting():
    params = TrackerParams(1.0, 0.0, 20.0, 1.0)
    p0 = np.array([[60.0, 0.0, 10.0], [0.0, -45.0, 12.0]])
    v = np.array([[-10.0, 0.0, 0.0], [3.0, 8.0, -0.5]])
    tab = new_track_table(2)
    rng = np.random.default_rng(0)
    for k in range(60):
        t = k * DT
        detected = rng.random(2) < 0.6
        detected[:] = detected | (k < 2)  # two detections at least
        update_tracks(params, tab, t, DT, detected, p0 + v * t)
        if k >= 1:
            out, valid = predict(PREDICT_EQ9, tab, t)
            assert valid.all()
            for l in range(2):
                np.testing.assert_allclose(out[l], truth_horizon(p0[l], v[l], t), atol=1e-9)
            np.testing.assert_allclose(out, eq9_reference(tab, t, DT, N), atol=1e-12)


def test_eq9_single_detection_is_stationary_and_index_shift():
    tab = new_track_table(1)
    params = TrackerParams(1.0, 0.0, 20.0, 1.0)
    z = np.array([[5.0, 6.0, 7.0]])
    update_tracks(params, tab, 1.0, DT, np.array([True]), z)
    out, valid = predict(PREDICT_EQ9, tab, 1.0)
    assert valid[0]
    np.testing.assert_array_equal(out[0], np.tile(z[0], (N + 1, 1)))
    # with two detections, step 0 is the latest measurement ("now", the paper's i = 1)
    z2 = np.array([[5.4, 6.0, 7.0]])
    update_tracks(params, tab, 1.0 + DT, DT, np.array([True]), z2)
    out, _ = predict(PREDICT_EQ9, tab, 1.0 + DT)
    np.testing.assert_array_equal(out[0, 0], z2[0])
    np.testing.assert_allclose(out[0, N], z2[0] + [0.4 * N, 0.0, 0.0])


def test_eq9_matches_reference_with_noise():
    rng = np.random.default_rng(5)
    params = TrackerParams(1.0, 0.3, 20.0, 0.4)
    B = 3
    p0 = rng.uniform(-40, 40, (B, 3))
    v = rng.uniform(-12, 12, (B, 3))
    tab = new_track_table(B)
    for k in range(150):
        t = k * DT
        detected = rng.random(B) < 0.5
        update_tracks(params, tab, t, DT, detected, p0 + v * t + 0.3 * rng.standard_normal((B, 3)))
        out, valid = predict(PREDICT_EQ9, tab, t, n_steps=20)
        np.testing.assert_array_equal(valid, tab.active)
        np.testing.assert_allclose(out, eq9_reference(tab, t, DT, 20), atol=1e-9)


def test_kalman_prediction_accurate_after_convergence():
    rng = np.random.default_rng(11)
    noise = 0.1
    params = TrackerParams(0.2, noise, 20.0, 1.0)
    p0 = np.array([80.0, 10.0, 10.0])
    v = np.array([-10.0, -2.0, 0.0])
    tab = new_track_table(1)
    for k in range(int(round(3.0 / DT)) + 1):
        t = k * DT
        z = p0 + v * t + noise * rng.standard_normal(3)
        update_tracks(params, tab, t, DT, np.array([True]), z[None])
    out, valid = predict(PREDICT_KALMAN, tab, t)
    truth = truth_horizon(p0, v, t)
    err = np.linalg.norm(out[0] - truth, axis=1)
    assert valid[0]
    assert err[0] < 0.15  # now
    assert err[-1] < 2.0  # 4 s ahead, 40 m travelled
    # filtering beats the raw eq. (9) finite difference on noisy data
    out9, _ = predict(PREDICT_EQ9, tab, t)
    err9 = np.linalg.norm(out9[0] - truth, axis=1)
    assert err[-1] < err9[-1]
    # the kernel is the constant-velocity extrapolation of the filter state
    np.testing.assert_allclose(
        out[0], predict_constant_velocity(tab.state[0, :3], tab.state[0, 3:], DT, N), atol=1e-12
    )


def test_kalman_prediction_extrapolates_from_state_time():
    params = TrackerParams(1.0, 0.0, 20.0, 1.0)
    p0 = np.array([0.0, 0.0, 10.0])
    v = np.array([5.0, 0.0, 0.0])
    tab = new_track_table(1)
    for k in range(10):
        update_tracks(params, tab, k * DT, DT, np.array([True]), (p0 + v * k * DT)[None])
    t_state = 9 * DT
    out_later, _ = predict(PREDICT_KALMAN, tab, t_state + 0.5)
    np.testing.assert_allclose(out_later[0], truth_horizon(p0, v, t_state + 0.5), atol=1e-2)


def test_invalid_rows_are_nan_and_errors():
    params = TrackerParams(1.0, 0.0, 20.0, 1.0)
    tab = new_track_table(3)
    z = np.array([[0.0] * 3, [1.0] * 3, [0.0] * 3])
    update_tracks(params, tab, 0.0, DT, np.array([False, True, False]), z)
    for mode in (PREDICT_EQ9, PREDICT_KALMAN):
        out, valid = predict(mode, tab, 0.0, n_steps=5)
        np.testing.assert_array_equal(valid, [False, True, False])
        assert np.isnan(out[[0, 2]]).all() and np.isfinite(out[1]).all()
    with pytest.raises(ValueError):
        predict(7, tab, 0.0)
    with pytest.raises(ValueError):
        predict_bogeys(PREDICT_EQ9, tab, 0.0, DT, 10, np.zeros((3, 10, 3)), np.zeros(3, np.bool_))


@njit
def _run(sensor, tracker, mode, seed, table, host, bogey0, bogey_vel, n_control, dt, n_steps, out):
    seed_kernel_rng(seed)
    B = bogey0.shape[0]
    detected = np.zeros(B, dtype=np.bool_)
    meas = np.zeros((B, 3))
    pos = np.zeros((B, 3))
    valid = np.zeros(B, dtype=np.bool_)
    n_valid = 0
    for k in range(n_control):
        t = k * dt
        for l in range(B):
            for j in range(3):
                pos[l, j] = bogey0[l, j] + bogey_vel[l, j] * t
        detect(sensor, host, pos, detected, meas)
        update_tracks(tracker, table, t, dt, detected, meas)
        predict_bogeys(mode, table, t, dt, n_steps, out, valid)
        for l in range(B):
            if valid[l]:
                n_valid += 1
    return n_valid


def test_compiled_loop_reproducible_and_detects_approach():
    sensor = SensorParams(50.0, 0.05, 0.9)
    tracker = TrackerParams(0.5, 0.05, 20.0, 1.0)
    host = np.array([0.0, 0.0, 10.0])
    bogey0 = np.array([[100.0, 0.0, 10.0], [0.0, 80.0, 10.0], [-200.0, 0.0, 10.0]])
    bogey_vel = np.array([[-10.0, 0.0, 0.0], [0.0, -5.0, 0.0], [0.0, 0.0, 0.0]])
    results = []
    for _ in range(2):
        tab = new_track_table(3)
        out = np.zeros((3, N + 1, 3))
        n_valid = _run(
            sensor, tracker, PREDICT_KALMAN, 3, tab, host, bogey0, bogey_vel, 150, DT, N, out
        )
        results.append((n_valid, tab.state.copy(), out.copy()))
    assert results[0][0] == results[1][0] > 0
    np.testing.assert_array_equal(results[0][1], results[1][1])
    np.testing.assert_array_equal(results[0][2], results[1][2])
    tab_active = ~np.isnan(results[0][2][:, 0, 0])
    # bogey 0 enters 50 m at t = 5 s, bogey 1 at t = 6 s (after the loop), bogey 2 never
    np.testing.assert_array_equal(tab_active, [True, False, False])
    t_end = 149 * DT
    truth = truth_horizon(bogey0[0], bogey_vel[0], t_end)
    assert np.linalg.norm(results[0][2][0, -1] - truth[-1]) < 5.0
