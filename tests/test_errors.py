"""The hint appended to an "unknown key" or unknown-name reason (evade.errors.close_key_hint),
and the lookups and choices that use it."""

from __future__ import annotations

import pytest

from evade.errors import ConfigError, close_key_hint, unknown_name


@pytest.mark.parametrize(("typed", "known", "hint"), [
    ("profil", ["profile", "noise_std"], " (did you mean profile?)"),
    ("duration", ["duration_s", "name"], " (did you mean duration_s?)"),
    # too far for difflib, but contained in a known key
    ("speed", ["cruise_speed", "altitude"], " (did you mean cruise_speed?)"),
    ("zzz", ["b", "a"], " (known here: a, b)"),
    ("zzz", [], ""),
])
def test_the_hint_names_the_closest_key_or_lists_them(typed, known, hint):
    assert close_key_hint(typed, known) == hint


def test_an_empty_key_gets_the_list_not_a_match_of_every_key():
    assert close_key_hint("", ["a", "b"]) == " (known here: a, b)"


def test_a_letter_or_two_is_not_matched_by_containment():
    assert close_key_hint("a", ["approach-2", "head-on"]) == " (known here: approach-2, head-on)"


def test_without_the_list_only_a_close_key_is_named():
    assert close_key_hint("headon", ["head-on", "three-bogeys"], list_known=False) == \
        " (did you mean head-on?)"
    assert close_key_hint("zzz", ["head-on"], list_known=False) == ""


def _lookups():
    from evade.campaign.encounter_models import load_model
    from evade.campaign.model_source import ModelSource
    from evade.profiles import get_profile
    from evade.sensing import sensor_profile
    from evade.strategies import get_strategy
    from evade.vehicles.presets import vehicle_profile
    from evade.volumes import protected_volume

    return [
        (get_profile, "daaa", "profile", "daa"),
        (vehicle_profile, "fixedwing", "vehicle", "fixed-wing"),
        (protected_volume, "snmak", "volume", "snmac"),
        (sensor_profile, "lazer", "sensor", "laser"),
        (load_model, "paraglide", "model", "paraglider"),
        (ModelSource, "glidr", "model", "glider"),
        (get_strategy, "potential", "strategy", "potential-field"),
    ]


@pytest.mark.parametrize("case", range(7))
def test_every_name_lookup_answers_a_near_miss_with_the_nearest_name(case):
    lookup, typed, field, nearest = _lookups()[case]
    with pytest.raises(ConfigError) as info:
        lookup(typed)
    assert info.value.field == field
    assert "unknown " in info.value.reason and f"(did you mean {nearest}?)" in info.value.reason
    with pytest.raises(ConfigError) as info:
        lookup("zzzz")
    assert "did you mean" not in info.value.reason


@pytest.mark.parametrize(("key", "value", "reason"), [
    ("sensor.profile", "lazer", "Input should be 'laser', 'vision' or 'adsb' (did you mean "
                                "laser?)"),
    ("planner.solver", "dpp", "Input should be 'gradient', 'ddp' or 'auto' (did you mean ddp?)"),
    ("planner.solver", "zzz", "Input should be 'gradient', 'ddp' or 'auto'"),
    ("planner.solver", 5, "Input should be 'gradient', 'ddp' or 'auto'"),
])
def test_a_value_outside_a_choice_is_answered_with_the_nearest_choice(key, value, reason):
    from evade.sim import builtin_scenario

    with pytest.raises(ConfigError) as info:
        builtin_scenario("head-on").with_changes(**{key: value})
    assert info.value.field == key and info.value.reason == reason


def test_an_unknown_name_lists_the_known_ones_in_their_order_and_hints_in_lower_case():
    assert unknown_name("strategy", "MPC", ["orca", "mpc"]) == \
        "unknown strategy 'MPC' (did you mean mpc?) (known: orca, mpc)"
    assert unknown_name("profile", "zzz", ["paper", "daa"]) == \
        "unknown profile 'zzz' (known: paper, daa)"
