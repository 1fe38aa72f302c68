"""Tests of the constant-velocity Kalman tracker (evade.tracking)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evade.errors import ConfigError
from evade.tracking import (
    MIN_MEASUREMENT_STD,
    TrackerParams,
    default_tracker_params,
    new_track_table,
    reset_tracks,
    update_tracks,
    validate_tracker_params,
)

DT = 0.04


# --------------------------------------------------------------------------- reference
def cv_matrices(dt, q):
    I3 = np.eye(3)
    F = np.block([[I3, dt * I3], [np.zeros((3, 3)), I3]])
    Q = q * np.block([[dt**3 / 3 * I3, dt**2 / 2 * I3], [dt**2 / 2 * I3, dt * I3]])
    return F, Q


class NumpyKF:
    """Textbook CV Kalman filter with track life-cycle, written independently."""

    def __init__(self, params):
        self.p = params
        self.r = max(params.measurement_std, MIN_MEASUREMENT_STD)
        self.active = False
        self.x = np.zeros(6)
        self.P = np.zeros((6, 6))
        self.last_seen = -np.inf

    def step(self, t, dt, detected, z):
        H = np.hstack([np.eye(3), np.zeros((3, 3))])
        R = self.r**2 * np.eye(3)
        if self.active:
            F, Q = cv_matrices(dt, self.p.accel_noise**2)
            self.x = F @ self.x
            self.P = F @ self.P @ F.T + Q
        if detected:
            if self.active:
                S = H @ self.P @ H.T + R
                K = self.P @ H.T @ np.linalg.inv(S)
                self.x = self.x + K @ (z - H @ self.x)
                A = np.eye(6) - K @ H
                self.P = A @ self.P @ A.T + K @ R @ K.T
            else:
                self.active = True
                self.x = np.concatenate([z, np.zeros(3)])
                v, vz = self.p.initial_velocity_std, self.p.initial_vertical_velocity_std
                vz = v if math.isnan(vz) else vz
                self.P = np.diag([self.r**2] * 3 + [v**2] * 2 + [vz**2])
            self.last_seen = t
        elif self.active and t - self.last_seen > self.p.drop_after:
            self.active = False


def straight_line(p0, v, t):
    return np.asarray(p0, dtype=float) + np.asarray(v, dtype=float) * t


# --------------------------------------------------------------------------- tests
def test_defaults_and_validation():
    p = default_tracker_params()
    assert validate_tracker_params(p) == p
    assert p.accel_noise > 0 and p.measurement_std > 0 and p.initial_velocity_std > 0
    assert p.drop_after > 0
    assert validate_tracker_params(p._replace(drop_after=math.inf)).drop_after == math.inf
    for field, bad in [
        ("accel_noise", -1.0),
        ("measurement_std", math.nan),
        ("initial_velocity_std", math.inf),
        ("drop_after", "soon"),
    ]:
        with pytest.raises(ConfigError) as info:
            validate_tracker_params(p._replace(**{field: bad}))
        assert info.value.field == field
    with pytest.raises(ConfigError):
        new_track_table(-1)


def test_new_table_layout():
    tab = new_track_table(4)
    assert tab.state.shape == (4, 6) and tab.covariance.shape == (4, 6, 6)
    assert tab.active.dtype == np.bool_ and not tab.active.any()
    assert tab.n_detections.dtype == np.int64
    for name in ("last_seen", "previous_time", "state_time"):
        assert getattr(tab, name).shape == (4,)
    for name in ("last_measurement", "previous_measurement"):
        assert getattr(tab, name).shape == (4, 3)


def test_track_starts_on_first_detection():
    params = TrackerParams(1.0, 0.2, 15.0, 1.0)
    tab = new_track_table(2)
    z = np.array([[10.0, 20.0, 5.0], [np.nan, np.nan, np.nan]])
    update_tracks(params, tab, 3.0, DT, np.array([True, False]), z)
    np.testing.assert_array_equal(tab.active, [True, False])
    np.testing.assert_array_equal(tab.state[0], [10.0, 20.0, 5.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(np.diag(tab.covariance[0]), [0.04] * 3 + [225.0] * 3)
    assert np.count_nonzero(tab.covariance[0] - np.diag(np.diag(tab.covariance[0]))) == 0
    assert tab.n_detections[0] == 1 and tab.n_detections[1] == 0
    assert tab.last_seen[0] == 3.0 and tab.state_time[0] == 3.0
    np.testing.assert_array_equal(tab.last_measurement[0], z[0])
    assert np.isnan(tab.previous_time[0]) and np.isnan(tab.previous_measurement[0]).all()
    # second detection: Kalman update, measurement history shifts
    z2 = np.array([[10.4, 20.0, 5.0], [1.0, 1.0, 1.0]])
    update_tracks(params, tab, 3.0 + DT, DT, np.array([True, True]), z2)
    assert tab.n_detections[0] == 2 and tab.n_detections[1] == 1
    assert tab.previous_time[0] == 3.0 and tab.last_seen[0] == 3.0 + DT
    np.testing.assert_array_equal(tab.previous_measurement[0], z[0])
    np.testing.assert_array_equal(tab.last_measurement[0], z2[0])
    assert tab.state[0, 3] > 5.0  # moving +x at about 10 m/s after one update


def test_vertical_velocity_prior():
    """A new track's vertical velocity sigma is its own (NaN: the horizontal one), so a
    young track's vertical velocity follows two noisy fixes less: two fixes 0.4 m apart
    vertically in 40 ms (10 m/s apparent; 0.2 m noise) give 3.3 m/s with a 5 m/s prior,
    against 8.9 m/s with the 20 m/s one, and the reference filter agrees."""
    z = np.array([[0.0, 0.0, 10.0]])
    z2 = np.array([[0.4, 0.0, 10.4]])
    estimates = {}
    for vertical in (math.nan, 5.0):
        params = TrackerParams(1.0, 0.2, 20.0, 1.0, vertical)
        assert validate_tracker_params(params).initial_vertical_velocity_std is not None
        tab = new_track_table(1)
        update_tracks(params, tab, 0.0, DT, np.array([True]), z)
        expected = 20.0 if math.isnan(vertical) else vertical
        np.testing.assert_allclose(np.diag(tab.covariance[0]),
                                   [0.04] * 3 + [400.0] * 2 + [expected**2])
        update_tracks(params, tab, DT, DT, np.array([True]), z2)
        reference = NumpyKF(params)
        reference.step(0.0, DT, True, z[0])
        reference.step(DT, DT, True, z2[0])
        np.testing.assert_allclose(tab.state[0], reference.x, rtol=1e-12, atol=1e-12)
        estimates[expected] = tab.state[0]
    # horizontal unchanged by the vertical prior; vertical shrunk towards zero
    assert estimates[5.0][3] == pytest.approx(estimates[20.0][3])
    assert estimates[20.0][5] == pytest.approx(0.4 * 16.0 / 0.72, rel=1e-3)
    assert estimates[5.0][5] == pytest.approx(0.4 * 1.0 / 0.12, rel=1e-3)
    with pytest.raises(ConfigError, match="initial_vertical_velocity_std"):
        validate_tracker_params(TrackerParams(1.0, 0.2, 20.0, 1.0, -1.0))


def test_noiseless_start_floors_measurement_std():
    params = TrackerParams(1.0, 0.0, 10.0, 1.0)
    tab = new_track_table(1)
    update_tracks(params, tab, 0.0, DT, np.array([True]), np.array([[1.0, 2.0, 3.0]]))
    np.testing.assert_allclose(np.diag(tab.covariance[0])[:3], MIN_MEASUREMENT_STD**2)


def test_track_dropped_after_drop_after():
    params = TrackerParams(1.0, 0.1, 10.0, 0.5)
    tab = new_track_table(1)
    yes, no = np.array([True]), np.array([False])
    z = np.array([[0.0, 0.0, 0.0]])
    update_tracks(params, tab, 0.0, DT, yes, z)
    t = 0.0
    for k in range(1, 13):  # up to t = 0.48 <= 0.5: still coasting
        t = k * DT
        update_tracks(params, tab, t, DT, no, z)
        assert tab.active[0], t
        assert tab.state_time[0] == t
    update_tracks(params, tab, 0.52, DT, no, z)
    assert not tab.active[0]
    assert tab.last_seen[0] == 0.0
    # a dropped track is not predicted any more
    frozen = tab.covariance[0].copy()
    update_tracks(params, tab, 0.56, DT, no, z)
    np.testing.assert_array_equal(tab.covariance[0], frozen)
    # re-acquisition starts a fresh track
    update_tracks(params, tab, 0.60, DT, yes, np.array([[7.0, 0.0, 0.0]]))
    assert tab.active[0] and tab.n_detections[0] == 1
    np.testing.assert_array_equal(tab.state[0], [7.0, 0, 0, 0, 0, 0])
    assert np.isnan(tab.previous_time[0])


def test_coasting_covariance_grows():
    params = TrackerParams(1.0, 0.1, 10.0, 10.0)
    tab = new_track_table(1)
    z = np.array([[0.0, 0.0, 0.0]])
    for k in range(20):
        update_tracks(params, tab, k * DT, DT, np.array([True]), z)
    traces = []
    for k in range(20, 40):
        update_tracks(params, tab, k * DT, DT, np.array([False]), z)
        traces.append(np.trace(tab.covariance[0]))
    assert np.all(np.diff(traces) > 0)


@pytest.mark.parametrize("noise", [0.1, 0.0])
def test_converges_to_true_velocity(noise):
    rng = np.random.default_rng(42)
    params = TrackerParams(0.2, noise, 20.0, 1.0)
    p0 = np.array([120.0, -40.0, 10.0])
    v = np.array([-10.0, 3.0, 0.5])
    tab = new_track_table(1)
    errors = []
    for k in range(int(round(5.0 / DT)) + 1):
        t = k * DT
        z = straight_line(p0, v, t) + noise * rng.standard_normal(3)
        update_tracks(params, tab, t, DT, np.array([True]), z[None])
        P = tab.covariance[0]
        np.testing.assert_array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0.0
        if t >= 3.0:
            errors.append(np.linalg.norm(tab.state[0, 3:] - v))
    assert max(errors) < (0.6 if noise else 0.01)
    assert np.linalg.norm(tab.state[0, :3] - straight_line(p0, v, 5.0)) < max(3 * noise, 1e-2)


def test_matches_numpy_reference_with_gaps():
    rng = np.random.default_rng(7)
    params = TrackerParams(0.8, 0.15, 12.0, 0.3)
    n_bogeys = 3
    p0 = rng.uniform(-50, 50, size=(n_bogeys, 3))
    vel = rng.uniform(-15, 15, size=(n_bogeys, 3))
    tab = new_track_table(n_bogeys)
    refs = [NumpyKF(params) for _ in range(n_bogeys)]
    n_updates = 0
    for k in range(200):
        t = k * DT
        # bursts of missed detections, long enough to drop tracks now and then
        detected = rng.random(n_bogeys) < (0.9 if (k // 25) % 2 == 0 else 0.1)
        z = p0 + vel * t + 0.15 * rng.standard_normal((n_bogeys, 3))
        update_tracks(params, tab, t, DT, detected, z)
        for l, ref in enumerate(refs):
            ref.step(t, DT, detected[l], z[l])
            assert tab.active[l] == ref.active
            if ref.active:
                np.testing.assert_allclose(tab.state[l], ref.x, rtol=1e-9, atol=1e-9)
                np.testing.assert_allclose(tab.covariance[l], ref.P, rtol=1e-8, atol=1e-12)
                n_updates += 1
    assert n_updates > 300


def test_filter_is_consistent_nees():
    """Normalised estimation error squared averages to 6 on matching simulated data."""
    rng = np.random.default_rng(2024)
    params = TrackerParams(2.0, 0.2, 5.0, 1.0)
    F, Q = cv_matrices(DT, params.accel_noise**2)
    L = np.linalg.cholesky(Q)
    n_runs, n_steps = 150, 60
    nees = []
    for _ in range(n_runs):
        x = np.concatenate([rng.uniform(-30, 30, 3), rng.normal(0.0, 5.0, 3)])
        tab = new_track_table(1)
        for k in range(n_steps):
            if k > 0:
                x = F @ x + L @ rng.standard_normal(6)
            z = x[:3] + 0.2 * rng.standard_normal(3)
            update_tracks(params, tab, k * DT, DT, np.array([True]), z[None])
        e = tab.state[0] - x
        nees.append(e @ np.linalg.solve(tab.covariance[0], e))
    mean = np.mean(nees)
    # chi-square(6) mean 6, std of the mean sqrt(12 / n_runs) = 0.28
    assert 5.0 < mean < 7.0


def test_reset_tracks():
    params = default_tracker_params()
    tab = new_track_table(2)
    update_tracks(params, tab, 0.0, DT, np.array([True, True]), np.ones((2, 3)))
    reset_tracks(tab)
    assert not tab.active.any()
    assert (tab.n_detections == 0).all()
    assert np.isnan(tab.last_seen).all() and np.isnan(tab.last_measurement).all()
    assert not tab.state.any() and not tab.covariance.any()
