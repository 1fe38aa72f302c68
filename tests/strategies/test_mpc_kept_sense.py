"""The escape seeds' kept vertical sense (``keep_escape_sense``, the daa profile): kept
through a critical episode, forgotten when it ends, and freed for the rest of the episode
when an intruder not tracked at the choice is tracked."""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from evade.profiles import resolve
from evade.sim import simulate
from evade.sim.scenario import Scenario
from evade.strategies.mpc import episode_sense, remember_sense

HARSH_713 = Path(__file__).parent.parent / "data" / "harsh_encounter_713.json"
"""Encounter 713 of `evade campaign --n 1000 --seed 1 --distribution harsh`: three
intruders, the 50 m laser; the one that collided (4.05 m with the sense chosen afresh
each period) closes at 25 m/s co-altitude, first in range 2.0 s before the closest
approach (docs/campaigns.md)."""


class Memory(NamedTuple):
    """The fields of MpcMemory the two kernels use."""

    kept_sense: np.ndarray
    sense_free: np.ndarray
    sense_tracks: np.ndarray


def _memory(intruders=2):
    return Memory(np.zeros(1), np.zeros(1, dtype=np.bool_),
                  np.zeros(intruders, dtype=np.bool_))


def test_a_sense_chosen_in_a_critical_episode_is_kept_until_it_ends():
    memory = _memory()
    first = np.array([True, False])
    assert episode_sense(memory, True, first) == 0.0  # nothing chosen yet: free
    remember_sense(memory, -1.0, first)  # a descending seed won
    assert episode_sense(memory, True, first) == -1.0
    remember_sense(memory, 1.0, first)  # a later climbing winner does not replace it
    assert episode_sense(memory, True, first) == -1.0
    # the plan leaves the volume: forgotten, and the next episode chooses again
    assert episode_sense(memory, False, first) == 0.0
    assert episode_sense(memory, True, first) == 0.0
    remember_sense(memory, 1.0, first)
    assert episode_sense(memory, True, first) == 1.0


def test_a_level_winner_keeps_nothing():
    memory = _memory()
    valid = np.array([True, False])
    remember_sense(memory, 0.0, valid)
    assert episode_sense(memory, True, valid) == 0.0
    remember_sense(memory, 1.0, valid)
    assert episode_sense(memory, True, valid) == 1.0


def test_an_intruder_tracked_after_the_choice_frees_it_for_the_rest_of_the_episode():
    memory = _memory()
    remember_sense(memory, 1.0, np.array([True, False]))
    assert episode_sense(memory, True, np.array([True, False])) == 1.0
    # an intruder lost and found again was tracked at the choice: still kept
    assert episode_sense(memory, True, np.array([False, False])) == 1.0
    assert episode_sense(memory, True, np.array([True, False])) == 1.0
    # the second intruder comes into range: the climb was not chosen against it
    assert episode_sense(memory, True, np.array([True, True])) == 0.0
    # freed for the rest of the episode, even if it drops out of track again, and no
    # new winner is kept in it
    assert episode_sense(memory, True, np.array([True, False])) == 0.0
    remember_sense(memory, -1.0, np.array([True, True]))
    assert episode_sense(memory, True, np.array([True, True])) == 0.0
    # a new episode keeps again
    assert episode_sense(memory, False, np.array([True, True])) == 0.0
    remember_sense(memory, -1.0, np.array([True, True]))
    assert episode_sense(memory, True, np.array([True, True])) == -1.0


def _sign_changes_when_critical(result) -> int:
    """Sign changes of the planned vertical-speed input (beyond 0.5 m/s) within the
    critical episodes of a flight."""
    changes, last = 0, 0.0
    for critical, vz in zip(result.critical, result.planned_input[:, 2], strict=True):
        if not critical:
            last = 0.0
            continue
        sign = float(np.sign(vz)) if abs(vz) > 0.5 else 0.0
        if sign != 0.0:
            changes += last != 0.0 and sign != last
            last = sign
    return changes


def test_the_setting_is_the_profiles_and_can_be_switched_off():
    scenario = Scenario.model_validate(json.loads(HARSH_713.read_text()))
    assert resolve(scenario)["keep_escape_sense"] is True
    off = scenario.with_changes(**{"planner.keep_escape_sense": False})
    assert resolve(off)["keep_escape_sense"] is False
    assert resolve(scenario.with_changes(profile="paper"))["keep_escape_sense"] is False


def test_the_kept_sense_stops_the_climb_descend_chatter_of_a_young_track():
    scenario = Scenario.model_validate(json.loads(HARSH_713.read_text()))
    kept = simulate(scenario)
    free = simulate(scenario.with_changes(**{"planner.keep_escape_sense": False}))
    # on 2026-12-25: six reversals chosen afresh, two kept (the solver stays free, and
    # another intruder coming into range frees the seeds' choice); 4.05 m against 4.96 m
    assert _sign_changes_when_critical(kept) < _sign_changes_when_critical(free)
    assert kept.metrics.min_separation_m > free.metrics.min_separation_m
