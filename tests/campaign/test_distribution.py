"""The encounter distribution: reproducible from a seed, covering its documented ranges."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from evade.campaign.distribution import (
    EncounterDistribution,
    closing_speed,
    encounter_parameters,
    encounter_seed,
    make_distribution,
    sample_encounter,
)
from evade.errors import ConfigError
from evade.frames import heading_from_compass_deg
from evade.sim import scenario_from_dict
from evade.sim.simulator import bogey_initial_states

DEFAULT = EncounterDistribution()


@pytest.fixture(scope="module")
def sample():
    seeds = [encounter_seed(7, i) for i in range(600)]
    return [sample_encounter(DEFAULT, s) for s in seeds]


def test_same_seed_same_encounter_and_different_seeds_differ():
    a = sample_encounter(DEFAULT, 12345)
    b = sample_encounter(DEFAULT, 12345)
    c = sample_encounter(DEFAULT, 12346)
    assert a.model_dump() == b.model_dump()
    assert a.model_dump() != c.model_dump()
    assert a.seed == 12345 and a.name == "encounter-12345"


def test_encounter_seed_is_the_spawned_seed_sequence_child():
    children = np.random.SeedSequence(5).spawn(4)
    for i, child in enumerate(children):
        expected = int(child.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
        assert encounter_seed(5, i) == expected
    seeds = {encounter_seed(5, i) for i in range(1000)}
    assert len(seeds) == 1000
    assert all(0 <= s < 2**63 for s in seeds)
    assert encounter_seed(5, 3) != encounter_seed(6, 3)
    with pytest.raises(ConfigError):
        encounter_seed(-1, 0)


def test_scenario_json_round_trips_exactly():
    s = sample_encounter(DEFAULT, encounter_seed(1, 3))
    again = scenario_from_dict(json.loads(s.model_dump_json()))
    assert again == s


def test_every_sampled_scenario_is_deterministic_and_has_no_time_budget(sample):
    for s in sample[:50]:
        assert s.planner.time_budget_ms == 0.0
        assert s.sensor.profile == "laser"
        assert s.host.course_deg == 90.0
        assert s.host.route_length >= s.host.cruise_speed * s.duration_s


def test_ranges_are_covered(sample):
    counts = np.bincount([len(s.bogeys) for s in sample], minlength=4)[1:]
    frequencies = counts / counts.sum()
    assert counts.min() > 0
    np.testing.assert_allclose(frequencies, DEFAULT.bogey_count_probabilities, atol=0.06)
    assert {s.host.cruise_speed for s in sample} == set(DEFAULT.cruise_speeds)
    assert {s.host.altitude for s in sample} == set(DEFAULT.altitudes)
    bogeys = [(s, b) for s in sample for b in s.bogeys]
    angles = np.array([b.incident_angle_deg for _, b in bogeys])
    speeds = np.array([b.speed for _, b in bogeys])
    h = np.array([b.offset_m for _, b in bogeys])
    v = np.array([b.vertical_offset_m for _, b in bogeys])
    assert angles.min() >= -180 and angles.max() < 180
    assert np.histogram(angles, bins=8, range=(-180, 180))[0].min() > 0.05 * len(angles)
    assert speeds.min() >= 2.0 and speeds.max() <= 20.0
    assert speeds.min() < 3.0 and speeds.max() > 19.0
    assert np.abs(h).max() <= 60.0 and np.abs(v).max() <= 20.0
    assert (h > 0).any() and (h < 0).any() and (v > 0).any() and (v < 0).any()
    for s, b in bogeys:
        assert s.host.altitude + b.vertical_offset_m >= DEFAULT.min_bogey_altitude - 1e-12
        assert b.start_range_m >= DEFAULT.min_start_range
    # concentrated near 0: most unequipped encounters inside the sNMAC cylinder
    near = (np.abs(h) < 15.24) & (np.abs(v) < 4.572)
    assert near.mean() > 0.5
    assert np.median(np.abs(h)) < 8.0


def test_times_of_closest_approach_and_duration(sample):
    for s in sample:
        row = encounter_parameters(s, DEFAULT.max_bogeys)
        t = [row[f"bogey{j}_t_cpa_s"] for j in range(len(s.bogeys))]
        assert DEFAULT.t_cpa[0] - 1e-6 <= t[0] <= DEFAULT.t_cpa[1] + 1e-6
        for tj in t[1:]:
            assert tj >= DEFAULT.t_cpa_min - 1e-6
            assert abs(tj - t[0]) <= DEFAULT.t_cpa_spread + 1e-6 or \
                tj == pytest.approx(DEFAULT.t_cpa_min)
        assert s.duration_s == pytest.approx(max(t) + DEFAULT.after_cpa, abs=0.006)
        for j in range(len(s.bogeys), DEFAULT.max_bogeys):
            assert row[f"bogey{j}_speed"] is None


def test_unavoided_closest_approach_happens_at_t_cpa_with_the_offsets():
    """The start range puts the unavoided closest approach at (t_cpa, hypot(h, v))."""
    for i in range(20):
        s = sample_encounter(DEFAULT, encounter_seed(11, i))
        heading = float(heading_from_compass_deg(s.host.course_deg))
        start = np.array([0.0, 0.0, s.host.altitude])
        starts, velocities = bogey_initial_states(s, start, heading)
        host_velocity = s.host.cruise_speed * np.array([math.cos(heading),
                                                        math.sin(heading), 0.0])
        row = encounter_parameters(s)
        for j, b in enumerate(s.bogeys):
            relative_start = starts[j] - start
            relative_velocity = velocities[j] - host_velocity
            t_min = -relative_start @ relative_velocity / (relative_velocity @ relative_velocity)
            closest = relative_start + t_min * relative_velocity
            assert t_min == pytest.approx(row[f"bogey{j}_t_cpa_s"], rel=1e-9, abs=1e-9)
            assert np.linalg.norm(closest) == pytest.approx(
                math.hypot(b.offset_m, b.vertical_offset_m), abs=1e-6)
            assert closest[2] == pytest.approx(b.vertical_offset_m, abs=1e-9)
            assert float(np.linalg.norm(relative_velocity)) == pytest.approx(
                closing_speed(s.host.cruise_speed, b.speed, b.incident_angle_deg))


def test_sensor_option_and_custom_ranges():
    d = make_distribution(sensor="vision", bogey_count_probabilities=(0.0, 0.0, 1.0),
                          cruise_speeds=(3.0,), altitudes=(10.0,))
    s = sample_encounter(d, 4)
    assert s.sensor.profile == "vision"
    assert len(s.bogeys) == 3
    assert s.host.cruise_speed == 3.0 and s.host.altitude == 10.0


@pytest.mark.parametrize("fields, field", [
    ({"bogey_count_probabilities": (0.5, 0.2)}, "bogey_count_probabilities"),
    ({"bogey_speed": (10.0, 2.0)}, "bogey_speed"),
    ({"sensor": "sonar"}, "sensor"),
    ({"no_such_field": 1}, "no_such_field"),
])
def test_invalid_distribution_names_the_field(fields, field):
    with pytest.raises(ConfigError) as error:
        make_distribution(**fields)
    assert error.value.field == field
