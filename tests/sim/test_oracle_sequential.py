"""The sequential escape oracle of encounters with several intruders.

It must equal the single-intruder search with one intruder, never react to an
intruder it has not seen, re-decide one reaction delay after each detection, and
report the minima of the flight it chose (checked by re-flying its choices).
"""

from __future__ import annotations

import numpy as np
import pytest

from evade.errors import ConfigError
from evade.sim.oracle import _evaluate, _prepare, escape_oracle, sequential_escape_oracle
from evade.vehicles.planning import RotorcraftPlanningModel

DT = 0.04
MODEL = RotorcraftPlanningModel(dt=DT)
DELAY_STEPS = 8  # ceil(0.3 s / 40 ms)
RANGE = 50.0


def straight(start, velocity, samples):
    """Positions (K, 3) of an intruder flying ``velocity`` [m/s] from ``start`` [m]."""
    t = np.arange(samples)[:, None] * DT
    return np.asarray(start, dtype=float) + t * np.asarray(velocity, dtype=float)


def host(altitude=100.0, speed=3.0):
    x0, _ = MODEL.trim([0.0, 0.0, altitude], [speed, 0.0, 0.0])
    return x0


@pytest.mark.parametrize("offset, vertical", [(0.0, 0.0), (4.0, 1.0), (-9.0, -2.0), (2.0, 6.0)])
def test_one_intruder_equals_the_single_intruder_search(offset, vertical):
    samples = 300
    t = np.arange(samples) * DT
    intruder = straight([48.0, offset, 100.0 + vertical], [-12.0, 0.0, 0.0], samples)
    single = escape_oracle(MODEL, host(), t, intruder)
    sequential = sequential_escape_oracle(MODEL, host(), t, intruder[:, None], RANGE)
    assert sequential.best_min_separation_m == pytest.approx(single.best_min_separation_m,
                                                             abs=1e-9)
    assert sequential.best_volume_margin == pytest.approx(single.best_volume_margin, abs=1e-9)
    assert sequential.unmitigated_min_separation_m == pytest.approx(
        single.unmitigated_min_separation_m, abs=1e-9)
    assert sequential.separation_decisions == sequential.volume_decisions == 1
    assert np.all(sequential.separation_choice[:DELAY_STEPS] == -1)
    assert sequential.separation_choice[DELAY_STEPS] >= 0


def test_an_intruder_never_in_range_is_never_reacted_to():
    samples = 300
    t = np.arange(samples) * DT
    near = straight([45.0, 0.0, 100.0], [-12.0, 0.0, 0.0], samples)
    far = straight([0.0, 400.0, 100.0], [3.0, 0.0, 0.0], samples)  # stays 400 m abeam
    single = escape_oracle(MODEL, host(), t, near)
    both = sequential_escape_oracle(MODEL, host(), t, np.stack([near, far], axis=1), RANGE)
    assert both.separation_decisions == 1
    assert both.separation_detection_step[0] == 0 and both.separation_detection_step[1] == -1
    assert both.best_min_separation_m == pytest.approx(single.best_min_separation_m, abs=1e-9)


def test_a_second_intruder_is_answered_one_delay_after_it_is_seen():
    samples = 400
    t = np.arange(samples) * DT
    first = straight([45.0, 0.0, 100.0], [-12.0, 0.0, 0.0], samples)
    # a second one, from the right, entering the 50 m range later
    second = straight([20.0, -80.0, 100.0], [0.0, 8.0, 0.0], samples)
    result = sequential_escape_oracle(MODEL, host(), t, np.stack([first, second], axis=1),
                                      RANGE)
    seen = int(result.separation_detection_step[1])
    assert seen > DELAY_STEPS
    assert result.separation_decisions == 2
    choice = result.separation_choice
    changes = np.flatnonzero(np.diff(choice)) + 1
    # the command changes only at the two decision moments
    assert set(changes.tolist()) <= {DELAY_STEPS, seen + DELAY_STEPS}
    assert choice[seen + DELAY_STEPS - 1] == choice[DELAY_STEPS]


def test_reported_minima_are_those_of_the_flight_it_chose():
    samples = 400
    t = np.arange(samples) * DT
    intruders = np.stack([straight([45.0, 3.0, 101.0], [-12.0, 0.0, 0.0], samples),
                          straight([30.0, -70.0, 99.0], [0.0, 8.0, 0.5], samples),
                          straight([-40.0, 20.0, 100.0], [7.0, -2.0, 0.0], samples)], axis=1)
    result = sequential_escape_oracle(MODEL, host(), t, intruders, RANGE)
    setup = _prepare(MODEL, host(), t, intruders[:, 0], (15.24, 4.57), 5.0, 3.0, 0.0, 0.3, 32)
    for choice, column, reported in ((result.separation_choice, 0, result.best_min_separation_m),
                                     (result.volume_choice, 4, result.best_volume_margin)):
        # at 100 m the floor rule never acts, so the inputs are the chosen commands
        inputs = np.array([setup["u_trim"] if c < 0 else setup["commands"][c] for c in choice])
        flown = min(_evaluate(MODEL, setup, inputs, intruders[:, l])[column] for l in range(3))
        assert flown == pytest.approx(reported, rel=1e-12)
    assert result.best_min_separation_m >= 0.0
    assert result.separation_decisions >= 1


def test_a_duplicated_intruder_changes_nothing():
    samples = 300
    t = np.arange(samples) * DT
    intruder = straight([48.0, 2.0, 100.5], [-15.0, 0.0, 0.0], samples)
    one = sequential_escape_oracle(MODEL, host(), t, intruder[:, None], RANGE)
    two = sequential_escape_oracle(MODEL, host(), t, np.stack([intruder, intruder], axis=1),
                                   RANGE)
    assert two.best_min_separation_m == one.best_min_separation_m
    assert two.best_volume_margin == one.best_volume_margin
    assert two.separation_decisions == 1


def flown_path(result, setup, samples):
    """Positions (K, 3) of the separation flight of ``result`` (floor rule inactive)."""
    x = host()
    path = [x[list(MODEL.position_index)]]
    for c in result.separation_choice[:samples - 1]:
        x = MODEL.step(x, setup["u_trim"] if c < 0 else setup["commands"][c])
        path.append(x[list(MODEL.position_index)])
    return np.array(path)


def test_a_fast_intruder_seen_late_and_aimed_at_the_escape_is_unavoidable():
    samples = 300
    t = np.arange(samples) * DT
    easy = straight([48.0, 0.0, 100.0], [-10.0, 0.0, 0.0], samples)
    greedy = (np.inf,)  # one rule, so that both flights start alike
    alone = sequential_escape_oracle(MODEL, host(), t, easy[:, None], RANGE, sufficiency=greedy)
    assert alone.escapes_collision
    # a second intruder at 60 m/s from the left, aimed at where that escape is at step 150:
    # seen 50 m (0.8 s) out, answered 0.32 s later, it leaves too little time to move 5 m
    setup = _prepare(MODEL, host(), t, easy, (15.24, 4.57), 5.0, 3.0, 0.0, 0.3, 32)
    target = flown_path(alone, setup, samples)[150]
    late = target + (150 - np.arange(samples))[:, None] * DT * np.array([0.0, 60.0, 0.0])
    both = sequential_escape_oracle(MODEL, host(), t, np.stack([easy, late], axis=1), RANGE,
                                    sufficiency=greedy)
    seen = int(both.separation_detection_step[1])
    assert 150 - 25 < seen < 150
    assert both.separation_decisions == 2
    assert not both.escapes_collision
    assert both.best_min_separation_m < 5.0 < alone.best_min_separation_m


@pytest.mark.parametrize("change, field", [
    (dict(sensor_range=0.0), "sensor_range"),
    (dict(sensor_range=np.nan), "sensor_range"),
    (dict(sensor_range=10.0), "x_start"),
    (dict(intruder_positions=np.zeros((300, 3))), "intruder_positions"),
    (dict(intruder_positions=np.zeros((299, 1, 3))), "intruder_positions"),
    (dict(intruder_positions=np.full((300, 1, 3), np.nan)), "intruder_positions"),
])
def test_bad_arguments_name_the_argument(change, field):
    samples = 300
    args = dict(intruder_time=np.arange(samples) * DT,
                intruder_positions=straight([45.0, 0.0, 100.0], [-12.0, 0.0, 0.0],
                                            samples)[:, None],
                sensor_range=RANGE)
    args.update(change)
    with pytest.raises(ConfigError) as error:
        sequential_escape_oracle(MODEL, host(), **args)
    assert error.value.field == field


def test_result_serialises():
    samples = 200
    t = np.arange(samples) * DT
    result = sequential_escape_oracle(
        MODEL, host(), t, straight([45.0, 0.0, 100.0], [-12.0, 0.0, 0.0], samples)[:, None],
        RANGE)
    out = result.to_dict()
    assert isinstance(out["escapes_volume"], bool)
    assert isinstance(out["separation_decisions"], int)
    assert out["reaction_delay_s"] == pytest.approx(DELAY_STEPS * DT)
    assert "separation_choice" not in out


def test_the_best_of_the_rules_is_never_below_the_greedy_rule():
    samples = 400
    t = np.arange(samples) * DT
    intruders = np.stack([straight([45.0, 3.0, 101.0], [-12.0, 0.0, 0.0], samples),
                          straight([20.0, -80.0, 100.0], [0.0, 8.0, 0.0], samples)], axis=1)
    greedy = sequential_escape_oracle(MODEL, host(), t, intruders, RANGE,
                                      sufficiency=(np.inf,))
    rules = sequential_escape_oracle(MODEL, host(), t, intruders, RANGE)
    assert rules.best_min_separation_m >= greedy.best_min_separation_m
    assert rules.best_volume_margin >= greedy.best_volume_margin
    assert greedy.volume_sufficiency == np.inf
    # a sufficient rule takes the first candidate that clears: against a slow intruder
    # 3 m abeam and 1 m above, trim and holding the course do not (rows 0 and 1), the
    # climb on course does (row 2), while the greedy rule takes a more extreme escape
    slow = straight([45.0, 3.0, 101.0], [-3.0, 0.0, 0.0], samples)[:, None]
    capped = sequential_escape_oracle(MODEL, host(), t, slow, RANGE, sufficiency=(1.2,))
    assert capped.volume_choice[DELAY_STEPS] == 2
    assert capped.candidate_commands[2, 2] > 0.0
    assert np.allclose(capped.candidate_commands[2, :2], capped.candidate_commands[0, :2])
    assert capped.best_volume_margin >= 1.2
    extreme = sequential_escape_oracle(MODEL, host(), t, slow, RANGE, sufficiency=(np.inf,))
    assert extreme.volume_choice[DELAY_STEPS] != 2
    assert extreme.best_volume_margin > capped.best_volume_margin


@pytest.mark.parametrize("sufficiency", [(), (0.5,), ("a",)])
def test_bad_sufficiency_is_named(sufficiency):
    samples = 200
    t = np.arange(samples) * DT
    with pytest.raises(ConfigError) as error:
        sequential_escape_oracle(
            MODEL, host(), t, straight([45.0, 0.0, 100.0], [-12.0, 0.0, 0.0], samples)[:, None],
            RANGE, sufficiency=sufficiency)
    assert error.value.field == "sufficiency"
