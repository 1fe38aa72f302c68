"""The hint appended to an "unknown key" reason (evade.errors.close_key_hint)."""

from __future__ import annotations

import pytest

from evade.errors import close_key_hint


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
