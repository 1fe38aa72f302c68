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
    if field.startswith("--"):  # the option typed, not the library's argument
        assert lines[0].startswith(f"error: {field}: "), err


@pytest.mark.parametrize("args, field", [
    (["mavlink", "--connect", "bogus:1"], "--connect"),
    (["mavlink", "--connect", "udpin:127.0.0.1"], "--connect"),
    (["mavlink", "--scenario", "no-such-encounter"], "no-such-encounter"),
    (["mavlink", "--scenario", "no-such-encounter"], "--scenario"),
    (["sitl", "--scenario", "no-such-encounter"], "--scenario"),
    (["mavlink", "--autopilot-action", "dive"], "--autopilot-action"),
    (["mavlink", "--authority", "boss"], "--authority"),
    (["mavlink", "--origin", "100,0,0"], "--origin"),
    (["mavlink", "--origin", "a,b"], "--origin"),
    (["mavlink", "--miss-limit", "0"], "--miss-limit"),
    (["mavlink", "--deadline-ms", "90"], "--deadline-ms"),
    (["mavlink", "--route", "atlas"], "--route"),
    (["mavlink", "--duration", "-1"], "--duration"),
    (["sitl", "--connect", "http://x"], "--connect"),
    (["sitl", "--scenario", "missing.toml"], "missing.toml"),
    (["sitl", "--telemetry-hz", "0"], "--telemetry-hz"),
    # numbers out of range
    # rates, baud
    (["sitl", "--telemetry-hz", "1e9"], "--telemetry-hz"),
    (["sitl", "--telemetry-hz", "401"], "--telemetry-hz"),
    (["sitl", "--telemetry-hz", "nan"], "--telemetry-hz"),
    (["sitl", "--telemetry-hz", "inf"], "--telemetry-hz"),
    (["sitl", "--telemetry-hz", "-25"], "--telemetry-hz"),
    (["sitl", "--telemetry-hz", "1e-320"], "--telemetry-hz"),
    (["mavlink", "--baud", "0"], "--baud"),
    (["mavlink", "--baud", "-115200"], "--baud"),
    (["mavlink", "--baud", "49"], "--baud"),
    (["mavlink", "--baud", "4000001"], "--baud"),
    (["mavlink", "--baud", "99999999999999999999999"], "--baud"),
    (["sitl", "--baud", "0"], "--baud"),
    # the companion's other numbers
    (["mavlink", "--duration", "0"], "--duration"),
    (["mavlink", "--duration", "nan"], "--duration"),
    (["mavlink", "--duration", "inf"], "--duration"),
    (["mavlink", "--deadline-ms", "0"], "--deadline-ms"),
    (["mavlink", "--deadline-ms", "nan"], "--deadline-ms"),
    (["mavlink", "--deadline-ms", "-5"], "--deadline-ms"),
    (["mavlink", "--miss-limit", "-3"], "--miss-limit"),
    (["mavlink", "--state-max-age", "0"], "--state-max-age"),
    (["mavlink", "--state-max-age", "nan"], "--state-max-age"),
    (["mavlink", "--state-max-age", "inf"], "--state-max-age"),
    (["mavlink", "--state-max-age", "1e300"], "--state-max-age"),
    (["mavlink", "--traffic-max-age", "-1"], "--traffic-max-age"),
    (["mavlink", "--traffic-max-age", "1e300"], "--traffic-max-age"),
    (["mavlink", "--max-messages", "0"], "--max-messages"),
    (["mavlink", "--max-messages", "99999999999999999999"], "--max-messages"),
    (["mavlink", "--max-aircraft", "1"], "--max-aircraft"),
    (["mavlink", "--max-aircraft", "100000"], "--max-aircraft"),
    (["mavlink", "--target-system", "0"], "--target-system"),
    (["mavlink", "--target-system", "256"], "--target-system"),
    (["mavlink", "--target-component", "-1"], "--target-component"),
    (["mavlink", "--system-id", "300"], "--system-id"),
    (["mavlink", "--component-id", "0"], "--component-id"),
    (["mavlink", "--origin", "0,0,1e300"], "--origin"),
    (["mavlink", "--origin", "0,0,nan"], "--origin"),
    # the SITL's other numbers
    (["sitl", "--origin", "0,0,1e300"], "--origin"),
    (["sitl", "--system-id", "0"], "--system-id"),
    (["sitl", "--traffic-range", "nan"], "--traffic-range"),
    (["sitl", "--traffic-range", "0"], "--traffic-range"),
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


def test_deadline_is_judged_in_the_milliseconds_typed(capsys):
    with pytest.raises(SystemExit):
        main(["mavlink", "--deadline-ms", "-5"])
    assert "got -5" in capsys.readouterr().err  # not the -0.005 s the library would see
    with pytest.raises(SystemExit):
        main(["mavlink", "--deadline-ms", "41"])
    assert "(40 ms" in capsys.readouterr().err  # head-on's 0.04 s period, in ms
