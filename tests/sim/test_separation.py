"""Separation in continuous time: closest approach within each period, cylinders, the loop."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evade.campaign.daa_metrics import THRESHOLDS, separation_metrics
from evade.sim import builtin_scenario, simulate
from evade.sim.separation import (
    continuous_separation,
    cylinder_entry,
    segment_closest_approach,
    segment_min_distance,
    volume_margin,
)

FINE = 20001  # samples per period of the brute-force references


def _dense(time, host, intruders):
    """Linear interpolation of every period on a fine grid (the brute-force reference)."""
    tau = np.linspace(0.0, 1.0, FINE)
    rel = intruders - host[:, None, :]
    pieces = [rel[k] + tau[:, None, None] * (rel[k + 1] - rel[k]) for k in range(len(time) - 1)]
    times = [time[k] + tau * (time[k + 1] - time[k]) for k in range(len(time) - 1)]
    return np.concatenate(times), np.concatenate(pieces)


def test_segment_closest_approach_matches_brute_force():
    rng = np.random.default_rng(3)
    r0 = rng.normal(0, 20, (50, 3))
    r1 = rng.normal(0, 20, (50, 3))
    distance, tau = segment_closest_approach(r0, r1)
    grid = np.linspace(0, 1, FINE)
    for i in range(50):
        track = r0[i] + grid[:, None] * (r1[i] - r0[i])
        brute = np.linalg.norm(track, axis=1)
        assert distance[i] == pytest.approx(brute.min(), abs=1e-6)
        assert distance[i] <= brute.min() + 1e-12
        assert segment_min_distance(*r0[i], *r1[i]) == pytest.approx(distance[i], abs=1e-12)
        assert 0.0 <= tau[i] <= 1.0


def test_a_pass_between_samples_is_seen():
    # 600 m/s straight through the origin: samples at -12 m and +12 m, closest 0.5 m
    time = np.array([0.0, 0.04])
    host = np.zeros((2, 3))
    bogey = np.array([[[-12.0, 0.5, 0.0]], [[12.0, 0.5, 0.0]]])
    out = continuous_separation(time, host, bogey)
    assert out["min_separation_m"] == pytest.approx(0.5)
    assert out["time_of_min_separation_s"] == pytest.approx(0.02)
    assert out["horizontal_separation_at_min_m"] == pytest.approx(0.5)
    sampled = np.linalg.norm(bogey - host[:, None], axis=2).min()
    assert sampled > 12.0
    inside, first, duration = cylinder_entry(time, host, bogey, 15.24, 4.572)
    assert inside and first == pytest.approx(0.0)
    assert duration == pytest.approx(0.04)
    inside, first, duration = cylinder_entry(time, host, bogey, 5.0, 1.0)
    # |x| < sqrt(25 - 0.25) for x in [-12, 12]: a stay of 2 * 4.975 m at 600 m/s
    assert inside
    assert duration == pytest.approx(2 * math.sqrt(25 - 0.25) / 600.0, rel=1e-9)
    assert first == pytest.approx((12 - math.sqrt(25 - 0.25)) / 600.0, rel=1e-9)


def test_cylinder_needs_both_conditions_at_once():
    # horizontally inside only while 10 m above, then below the half-height only far away
    time = np.array([0.0, 1.0, 2.0])
    host = np.zeros((3, 3))
    bogey = np.array([[[0.0, 0.0, 10.0]], [[20.0, 0.0, 6.0]], [[40.0, 0.0, 0.0]]])
    inside, _, _ = cylinder_entry(time, host, bogey, 15.24, 4.572)
    assert not inside


def _random_run(draw_seed, n=6, bogeys=2):
    rng = np.random.default_rng(draw_seed)
    time = np.cumsum(np.r_[0.0, rng.uniform(0.02, 0.1, n - 1)])
    host = np.cumsum(rng.normal(0, 1, (n, 3)), axis=0)
    intruders = host[:, None, :] + rng.normal(0, 12, (1, bogeys, 3)) + np.cumsum(
        rng.normal(0, 8, (n, bogeys, 3)), axis=0)
    return time, host, intruders


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(0, 2**31 - 1))
def test_continuous_minima_match_a_dense_reference(seed):
    time, host, intruders = _random_run(seed)
    out = continuous_separation(time, host, intruders)
    t, rel = _dense(time, host, intruders)
    d3 = np.linalg.norm(rel, axis=2)
    dh = np.hypot(rel[..., 0], rel[..., 1])
    dv = np.abs(rel[..., 2])
    assert out["min_separation_m"] == pytest.approx(d3.min(), abs=1e-3)
    assert out["min_separation_m"] <= d3.min() + 1e-9
    assert out["min_horizontal_separation_m"] == pytest.approx(dh.min(), abs=1e-3)
    assert out["min_vertical_separation_m"] == pytest.approx(dv.min(), abs=1e-3)
    sampled = np.linalg.norm(intruders - host[:, None], axis=2).min()
    assert out["min_separation_m"] <= sampled + 1e-12
    k = int(np.argmin(d3.min(axis=1)))
    assert out["time_of_min_separation_s"] == pytest.approx(t[k], abs=1e-3)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(0, 2**31 - 1), st.floats(2.0, 30.0), st.floats(1.0, 10.0))
def test_cylinder_entry_matches_a_dense_reference(seed, radius, half_height):
    time, host, intruders = _random_run(seed)
    inside, first, duration = cylinder_entry(time, host, intruders, radius, half_height)
    t, rel = _dense(time, host, intruders)
    flags = ((np.hypot(rel[..., 0], rel[..., 1]) < radius)
             & (np.abs(rel[..., 2]) < half_height)).any(axis=1)
    if flags.any():
        assert inside
        assert first == pytest.approx(t[np.argmax(flags)], abs=2e-3)
        # time inside by the dense grid (periods differ in length)
        k = np.repeat(np.arange(len(time) - 1), FINE)
        dense = np.bincount(k, weights=flags, minlength=len(time) - 1) / FINE * np.diff(time)
        assert duration == pytest.approx(dense.sum(), abs=2e-3)
    else:
        # a stay shorter than the dense grid can resolve is the only admissible difference
        assert not inside or duration < 1e-3


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(0, 2**31 - 1), st.floats(2.0, 30.0), st.floats(1.0, 10.0))
def test_volume_margin_matches_a_dense_reference(seed, radius, half_height):
    """The least ``max(rho / R, |dz| / H)`` in closed form: never above the dense grid's
    minimum (it is attained on the segment), and within the grid's resolution of it."""
    time, host, intruders = _random_run(seed)
    out = volume_margin(time, host, intruders, radius, half_height)
    t, rel = _dense(time, host, intruders)
    dense = np.maximum(np.hypot(rel[..., 0], rel[..., 1]) / radius,
                       np.abs(rel[..., 2]) / half_height)
    assert out["min_margin"] <= dense.min() + 1e-12
    assert out["min_margin"] == pytest.approx(dense.min(), abs=1e-3)
    k, b = np.unravel_index(np.argmin(dense), dense.shape)
    assert out["bogey"] == b or dense[:, out["bogey"]].min() == pytest.approx(dense.min(),
                                                                              abs=1e-3)
    # inside the cylinder at some instant exactly when the least margin is below 1
    inside, _, duration = cylinder_entry(time, host, intruders, radius, half_height)
    if out["min_margin"] < 1.0 - 1e-6:
        assert inside
    elif out["min_margin"] > 1.0 + 1e-6:
        assert not inside


def test_volume_margin_sees_a_pass_between_samples():
    """Both samples 20 m away horizontally, 1 m apart vertically: the pass through the
    host between them has margin 1 / H at its middle."""
    time = np.array([0.0, 1.0])
    host = np.zeros((2, 3))
    bogey = np.array([[[-20.0, 0.0, 1.0]], [[20.0, 0.0, 1.0]]])
    out = volume_margin(time, host, bogey, 15.24, 4.572)
    assert out["min_margin"] == pytest.approx(1.0 / 4.572)
    assert out["time_s"] == pytest.approx(0.5, abs=0.07)  # anywhere with rho < R / H
    assert out["bogey"] == 0
    none = volume_margin(time, host, np.zeros((2, 0, 3)), 15.24, 4.572)
    assert none == {"min_margin": math.inf, "time_s": none["time_s"], "bogey": -1}
    assert math.isnan(none["time_s"])


def test_separation_metrics_and_thresholds_use_continuous_time():
    time = np.array([0.0, 0.04, 0.08])
    host = np.zeros((3, 3))
    bogey = np.array([[[-12.0, 1.0, 0.5]], [[12.0, 1.0, 0.5]], [[36.0, 1.0, 0.5]]])
    out = separation_metrics(time, host, bogey, 5.0, {"snmac": THRESHOLDS["snmac"]})
    assert out["collision"]
    assert out["min_separation_m"] == pytest.approx(math.hypot(1.0, 0.5))
    assert out["snmac"]


def test_a_600_m_s_bogey_through_the_host_counts_a_collision():
    scenario = builtin_scenario("head-on").with_changes(
        **{"bogeys": [{"speed": 600.0, "offset_m": 0.3, "start_range_m": 450.0}],
           "duration_s": 1.5, "avoidance": False})
    result = simulate(scenario)
    m = result.metrics
    assert m.collision
    assert m.end_reason == "collision"
    assert m.min_separation_m < 1.0
    # the samples alone would have missed it: every recorded sample is metres away
    assert result.separation[:, 0].min() > 2.0
