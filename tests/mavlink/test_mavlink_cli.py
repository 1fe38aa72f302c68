"""``evade mavlink`` and ``evade sitl`` at the command line: one-line errors with exit code 2
for bad input, and the help."""

from __future__ import annotations

import pytest

from evade.cli import main


def _one_line_error(capsys, args, field):
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and field in lines[0], err


@pytest.mark.parametrize("args, field", [
    (["mavlink", "--connect", "bogus:1"], "--connect"),
    (["mavlink", "--connect", "udpin:127.0.0.1"], "--connect"),
    (["mavlink", "--scenario", "no-such-encounter"], "no-such-encounter"),
    (["mavlink", "--authority", "boss"], "authority"),
    (["mavlink", "--origin", "100,0,0"], "--origin"),
    (["mavlink", "--origin", "a,b"], "--origin"),
    (["mavlink", "--miss-limit", "0"], "miss_limit"),
    (["mavlink", "--deadline-ms", "90"], "deadline_s"),
    (["mavlink", "--route", "atlas"], "route_source"),
    (["mavlink", "--duration", "-1"], "--duration"),
    (["sitl", "--connect", "http://x"], "--connect"),
    (["sitl", "--scenario", "missing.toml"], "missing.toml"),
    (["sitl", "--telemetry-hz", "0"], "telemetry_hz"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, args, field):
    _one_line_error(capsys, args, field)


def test_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["mavlink", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for option in ("--connect", "--authority", "--json", "--deadline-ms", "--origin"):
        assert option in text


# a short run without an autopilot (exit 3 at --duration, its JSON summary and logs),
# Ctrl-C (exit 130) and the numeric bounds: tests/mavlink/test_mavlink_bounds.py
