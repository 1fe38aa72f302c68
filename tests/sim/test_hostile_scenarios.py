"""Property-based tests of hostile and careless input (issue 11, item 6).

Scenario dicts and TOML files are generated from the schema's fields, then
mutated: wrong types, out-of-range values, NaN and infinities, missing and
unknown keys, huge values and lists, unicode, broken bytes. API calls get
generated shapes and values. The property, everywhere: the input either
validates and flies (a short run) to a sound result, or fails with a one-line
:class:`ConfigError`; never another exception, a hang, or a NaN presented as a
result.

Time is bounded by the hypothesis profile (``tests/conftest.py``: ``ci``
derandomised by default, ``HYPOTHESIS_PROFILE=long`` for forty times as many
random examples) and by flying each valid scenario for at most
:data:`FLIGHT_S`. The loop kernel is compiled per plant type, host count and
strategy, and an R-50 tracking gain takes seconds to design for a new start,
so a valid scenario is flown only when it needs no new compilation or R-50
gain (:func:`cheap_to_fly`); the others are validated but not flown (their
build is covered by the fast cases and by ``test_validation.py``).
"""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evade.errors import ConfigError
from evade.sim import load_scenario, scenario_from_dict, simulate
from evade.sim.scenario import HostSpec, Scenario
from evade.vehicles.planning import RotorcraftPlanningModel
from evade.vehicles.plant import MatchedPlant, R50Plant
from evade.vehicles.r50 import R50Parameters

FLIGHT_S = 0.3
"""Longest flight of a generated scenario [s] (its duration is cut to this)."""
MAX_FLIGHT_ITERATIONS = 30
"""Solver iterations per step at most in a flight (a generated cap of 100,000 with a
2000-step horizon would be valid but slow)."""


def examples(fraction: float) -> int:
    """``fraction`` of the profile's examples (at least 10)."""
    return max(10, int(settings.default.max_examples * fraction))


# --------------------------------------------------------------------------- the checks

def assert_one_line(error: ConfigError) -> None:
    """A ConfigError names a field and fits on one line."""
    assert isinstance(error, ConfigError)
    assert error.field, error
    assert "\n" not in str(error) and "\r" not in str(error), repr(str(error))


def assert_sound(result) -> None:
    """No NaN or infinity is presented as a result; the documented 'none' values are NaN only
    when there is nothing to report."""
    m = result.metrics
    for array in (result.host_position, result.host_velocity, result.command,
                  result.course_deviation, result.bogey_position, result.separation):
        assert np.all(np.isfinite(array)), "non-finite values in a result series"
    for name in ("max_deviation_m", "rms_deviation_m", "control_effort", "evasion_time_s",
                 "duration_s", "time_of_min_separation_s"):
        assert math.isfinite(getattr(m, name)), name
    has_intruders = result.bogey_position.shape[1] > 0
    assert math.isfinite(m.min_separation_m) == has_intruders
    if has_intruders:
        assert m.min_separation_m >= 0
        assert m.collision == (m.min_separation_m < result.scenario.collision_radius)
    assert math.isnan(m.rejoin_time_s) == (not m.rejoined)
    if m.steps > 0:
        assert math.isfinite(m.solve_ms_median) and math.isfinite(m.iterations_mean)
    assert math.isnan(m.unavoidable_predicted_at_s) == (not m.unavoidable_predicted)
    assert m.terrain_clearance_m > -math.inf and not math.isnan(m.terrain_clearance_m)


_DEFAULT_HOST = HostSpec()


def cheap_to_fly(scenario: Scenario) -> bool:
    """Flying needs no new kernel compilation and no new R-50 gain design (module doc):
    the plant, host count and strategy of a built-in or suite run, and for the R-50 plant
    host 0 at the default start and speed (the head-on gain)."""
    hosts = 1 + len(scenario.hosts)
    strategy = scenario.strategy if scenario.avoidance else "none"
    if scenario.plant.kind == "matched":
        return hosts == 1 and strategy == "mpc"
    if strategy not in ("mpc", "none") or hosts > 2 or (hosts == 2 and strategy != "mpc"):
        return False
    host = scenario.host
    return (scenario.planner.dt == 0.04 and scenario.plant.substeps == 10
            and not scenario.terrain.hills and host.waypoints is None
            and (host.cruise_speed, host.altitude, host.course_deg, host.start_xy)
            == (_DEFAULT_HOST.cruise_speed, _DEFAULT_HOST.altitude,
                _DEFAULT_HOST.course_deg, _DEFAULT_HOST.start_xy))


def validate_and_fly(make) -> None:
    """``make()`` builds a scenario; it either raises a one-line ConfigError or gives a
    scenario that flies (when cheap) to a sound result or fails the physical checks with a
    one-line ConfigError."""
    try:
        scenario = make()
    except ConfigError as error:
        assert_one_line(error)
        return
    assert isinstance(scenario, Scenario)
    if not cheap_to_fly(scenario):
        return
    short = scenario.with_changes(**{
        "duration_s": min(scenario.duration_s, FLIGHT_S),
        "planner.max_iterations": min(scenario.planner.max_iterations,
                                      MAX_FLIGHT_ITERATIONS)})
    try:
        result = simulate(short)
    except ConfigError as error:
        assert_one_line(error)
        return
    assert_sound(result)


# --------------------------------------------------------------------------- generators

def reals(low: float, high: float):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


def xy(span: float = 200.0):
    return st.lists(reals(-span, span), min_size=2, max_size=2)


def xyz(span: float = 200.0):
    return st.tuples(reals(-span, span), reals(-span, span), reals(2.0, 60.0)).map(list)


hosts = st.fixed_dictionaries({}, optional={
    "cruise_speed": st.one_of(st.sampled_from([3.0, 3, 5.0]), reals(0.1, 14.0)),
    "altitude": st.one_of(st.just(10.0), reals(-5.0, 60.0)),
    "course_deg": st.one_of(st.just(90.0), reals(-360.0, 720.0)),
    "route_length": reals(1.0, 2000.0),
    "start_xy": st.one_of(st.just([0.0, 0.0]), xy()),
    "waypoints": st.lists(xyz(), min_size=0, max_size=4),
})

motions = st.one_of(
    st.fixed_dictionaries({"kind": st.just("straight")},
                          optional={"start_s": reals(0, 5), "duration_s": reals(0.1, 5)}),
    st.fixed_dictionaries({"kind": st.just("turn"), "turn_rate_deg_s": reals(-30, 30),
                           "duration_s": reals(0.1, 5)}, optional={"start_s": reals(0, 5)}),
    st.fixed_dictionaries({"kind": st.just("climb"), "vertical_speed_mps": reals(-5, 5)},
                          optional={"start_s": reals(0, 5), "duration_s": reals(0.1, 5)}),
    st.fixed_dictionaries({"kind": st.just("speed_change"), "target_speed_mps": reals(0, 40),
                           "acceleration_mps2": reals(0.1, 10)},
                          optional={"start_s": reals(0, 5)}),
)

bogeys = st.fixed_dictionaries({"speed": st.one_of(reals(0.0, 60.0), st.integers(0, 30))},
                               optional={
    "incident_angle_deg": reals(-360.0, 360.0),
    "offset_m": reals(-30.0, 30.0),
    "vertical_offset_m": reals(-15.0, 15.0),
    "start_range_m": reals(1.0, 300.0),
    "motion": st.lists(motions, max_size=1),
})

buildings = st.one_of(
    st.fixed_dictionaries({"kind": st.just("box"), "center": xy(), "height": reals(1, 50),
                           "half_size": st.lists(reals(1, 30), min_size=2, max_size=2)},
                          optional={"base": reals(-5, 20)}),
    st.fixed_dictionaries({"kind": st.just("cylinder"), "center": xy(),
                           "height": reals(1, 50), "radius": reals(1, 30)},
                          optional={"base": reals(-5, 20)}),
)

weights = st.fixed_dictionaries({}, optional={
    "position": st.lists(reals(0, 10), min_size=3, max_size=3),
    "heading": reals(0, 5),
    "proximity_gain": reals(0, 1e4),
    "proximity_epsilon": reals(0.001, 10),
    "speed_limit": reals(0.5, 20),
    "altitude_floor": reals(-5, 20),
})

scenarios = st.fixed_dictionaries({}, optional={
    "name": st.text(max_size=30),
    "description": st.text(max_size=100),
    "duration_s": reals(0.05, 60.0),
    "collision_radius": reals(0.5, 10.0),
    "seed": st.integers(0, 2**63 - 1),
    "avoidance": st.booleans(),
    "strategy": st.sampled_from(["mpc", "mpc", "none", "potential-field"]),
    "stop_at_collision": st.booleans(),
    "host": st.one_of(st.just({}), hosts),  # often the default: flown with the R-50 plant
    "hosts": st.lists(hosts, max_size=1),
    "coordination": st.fixed_dictionaries({}, optional={
        "mode": st.sampled_from(["decentralized", "centralized"]),
        "latency_s": reals(0, 1), "loss_probability": reals(0, 0.99)}),
    "bogeys": st.lists(bogeys, max_size=3),
    "terrain": st.fixed_dictionaries({}, optional={"hills": st.lists(
        st.tuples(reals(-100, 100), reals(-100, 100), reals(-5, 20), reals(1, 50)).map(list),
        max_size=2)}),
    "buildings": st.lists(buildings, max_size=2),
    "sensor": st.fixed_dictionaries({}, optional={
        "profile": st.sampled_from(["laser", "vision"]), "max_range": reals(1, 500),
        "noise_std": reals(0, 2), "detection_probability": reals(0, 1),
        "track_drop_after_s": reals(0.05, 5), "track_vertical_velocity_std": reals(0.01, 50)}),
    "planner": st.fixed_dictionaries({}, optional={
        "horizon": st.integers(2, 150), "dt": st.sampled_from([0.04, 0.04, 0.02, 0.1]),
        "prediction": st.sampled_from(["kalman", "eq9"]),
        "proximity": st.sampled_from(["always", "within"]),
        "plan_from": st.sampled_from(["plan", "measured"]),
        "reference_from": st.sampled_from(["plan", "position"]),
        "max_iterations": st.integers(0, 100), "time_budget_ms": reals(0, 20),
        "horizontal_only": st.booleans()}),
    "supervisor": st.fixed_dictionaries({}, optional={
        "caution_radius": reals(11, 200), "safety_radius": reals(0.5, 10),
        "release_hold": reals(0, 3), "critical_gain_factor": reals(1, 10)}),
    "plant": st.fixed_dictionaries({}, optional={
        "kind": st.sampled_from(["r50", "matched"]),
        "wind": st.lists(reals(-10, 10), min_size=3, max_size=3),
        "substeps": st.sampled_from([10, 10, 5, 1])}),
    "normal_weights": weights,
    "evasion_weights": weights,
})

HOSTILE = st.one_of(
    st.sampled_from([True, False, None, "3", "true", "off", "", "∞", "NaN", [], {}, [1.0],
                     [[[]]], math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0, -1,
                     2**64, -(2**64), 10**400, "x" * 20_000, "ü\u202e\x00"]),
    st.floats(),
    st.integers(),
    st.text(max_size=8),
    st.lists(st.floats(), max_size=4),
)


def _places(node, path=()):
    """Every (container, key) of a nested dict/list."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield node, key
            yield from _places(value, (*path, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield node, i
            yield from _places(value, (*path, i))


def mutate(data, draw) -> None:
    """Apply one hostile change to the nested ``data`` in place (a drawn value is copied:
    ``sampled_from`` hands out the same ``[]`` and ``{}`` objects, which must not end up
    in two places, or inside themselves)."""
    def hostile():
        return copy.deepcopy(draw(HOSTILE))

    places = list(_places(data))
    operation = draw(st.sampled_from(["replace", "replace", "delete", "extra", "grow",
                                      "huge"]))
    if operation == "extra" or not places:
        targets = [data] + [c[k] for c, k in places if isinstance(c[k], dict)]
        target = draw(st.sampled_from(targets))
        target[draw(st.text(min_size=1, max_size=12))] = hostile()
        return
    container, key = draw(st.sampled_from(places))
    if operation == "delete":
        del container[key]
    elif operation == "grow":
        value = container[key]
        item = copy.deepcopy(value[0] if isinstance(value, list) and value else value)
        container[key] = [item] * draw(st.sampled_from([17, 65, 1001, 10_001]))
    elif operation == "huge":
        value = container[key]
        factor = draw(st.sampled_from([1e6, 1e12, 1e300, -1e300]))
        if isinstance(value, int | float) and not isinstance(value, bool) and abs(
                value) < 1e300:
            container[key] = value * factor
        else:
            container[key] = hostile()
    else:
        container[key] = hostile()


# --------------------------------------------------------------------------- scenario dicts

@settings(max_examples=examples(2.0))
@given(base=scenarios)
def test_generated_scenarios_fly_or_fail_in_one_line(base):
    """Scenarios drawn from the schema's ranges (some impossible: underground, too fast,
    overlapping starts) either fly soundly or fail with one line."""
    validate_and_fly(lambda: scenario_from_dict(copy.deepcopy(base)))


@settings(max_examples=examples(3.0))
@given(base=scenarios, data=st.data())
def test_mutated_scenarios_fly_or_fail_in_one_line(base, data):
    """The same, after one to three hostile mutations."""
    base = copy.deepcopy(base)  # the mutations act in place; st.just values are shared
    for _ in range(data.draw(st.integers(1, 3))):
        mutate(base, data.draw)
    validate_and_fly(lambda: scenario_from_dict(base))


@settings(max_examples=examples(0.5))
@given(value=HOSTILE)
def test_anything_as_a_whole_scenario_is_a_config_error_or_a_scenario(value):
    validate_and_fly(lambda: scenario_from_dict(value))


# --------------------------------------------------------------------------- TOML text

def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _toml_string(key)


def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F or 0xD800 <= ord(ch) <= 0xDFFF:
            out.append(f"\\u{ord(ch):04x}" if ord(ch) < 0x10000 else "?")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(value) -> str:
    """``value`` as an inline TOML value (None is not representable: the key is dropped)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value if v is not None) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(v)}" for k, v in value.items()
                               if v is not None) + "}"
    raise TypeError(type(value))


def toml_text(data: dict) -> str:
    return "".join(f"{_toml_key(k)} = {toml_value(v)}\n" for k, v in data.items()
                   if v is not None)


def test_toml_writer_round_trips():
    import tomllib

    data = {"name": 'a "q" \\ ü\n', "host": {"start_xy": [1.5, -2]}, "bogeys": [{"speed": 3}],
            "odd key": {"x y": True}}
    assert tomllib.loads(toml_text(data)) == data


def _break_bytes(raw: bytes, draw) -> bytes:
    operation = draw(st.sampled_from(["bom", "bad-byte", "truncate", "nest", "nul",
                                      "none"]))
    if operation == "bom":
        return b"\xef\xbb\xbf" + raw
    if operation == "bad-byte":
        at = draw(st.integers(0, len(raw)))
        return raw[:at] + draw(st.sampled_from([b"\xff", b"\xc3", b"\xed\xa0\x80"])) + raw[at:]
    if operation == "truncate":
        return raw[:draw(st.integers(0, len(raw)))]
    if operation == "nest":
        depth = draw(st.sampled_from([5, 300, 3000, 100_000]))
        return raw + b"deep = " + b"[" * depth + b"]" * depth + b"\n"
    if operation == "nul":
        at = draw(st.integers(0, len(raw)))
        return raw[:at] + b"\x00" + raw[at:]
    return raw


@settings(max_examples=examples(2.0))
@given(base=scenarios, data=st.data())
def test_generated_toml_files_load_or_fail_in_one_line(tmp_path_factory, base, data):
    """Scenario files written from generated (and sometimes mutated) dicts, then broken at
    the byte level: a BOM, invalid UTF-8, truncation, deep nesting, NUL bytes."""
    base = copy.deepcopy(base)
    if data.draw(st.booleans()):
        mutate(base, data.draw)
    raw = _break_bytes(toml_text(base).encode("utf-8", "surrogatepass"), data.draw)
    path = tmp_path_factory.mktemp("toml") / "generated.toml"
    path.write_bytes(raw)
    validate_and_fly(lambda: load_scenario(path))


# --------------------------------------------------------------------------- API calls

ARRAYS = st.one_of(
    st.integers(0, 4).flatmap(lambda n: st.lists(st.floats(), min_size=n, max_size=n)),
    st.lists(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3), min_size=1, max_size=2),
    st.lists(st.integers(-10, 10), min_size=3, max_size=3),
    st.lists(st.booleans(), min_size=3, max_size=3),
    HOSTILE,
)


@settings(max_examples=examples(1.0))
@given(dt=st.one_of(HOSTILE, reals(1e-4, 2.0)), position=ARRAYS, velocity=ARRAYS,
       heading=st.one_of(st.none(), HOSTILE))
def test_planning_model_and_trim_validate_their_arguments(dt, position, velocity, heading):
    """``RotorcraftPlanningModel(dt)`` and ``trim(position, velocity, heading)``: a
    ConfigError naming the argument, or a finite trim of the right shapes."""
    try:
        model = RotorcraftPlanningModel(dt=dt)
    except ConfigError as error:
        assert_one_line(error)
        assert error.field == "dt"
        return
    assert 0 < model.dt <= 1.0 and model.dt == dt
    try:
        x, u = model.trim(position, velocity, heading)
    except ConfigError as error:
        assert_one_line(error)
        assert error.field in ("position", "velocity", "heading")
        return
    assert np.all(np.abs(np.asarray(velocity, dtype=float)) <= 1e4)
    assert x.shape == (model.n_states,) and u.shape == (model.n_inputs,)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(u))
    np.testing.assert_array_equal(x[:3], np.asarray(position, dtype=float))


@settings(max_examples=examples(0.5))
@given(substeps=st.one_of(HOSTILE, st.integers(-5, 2000)),
       planning=st.one_of(st.just(None), HOSTILE), field=st.sampled_from(
           ["mass", "max_tilt", "max_speed", "drag_limited_speed", "inertia", "rotor_lag"]),
       value=HOSTILE)
def test_plant_and_vehicle_constructors_validate_their_arguments(substeps, planning, field,
                                                                 value):
    model = RotorcraftPlanningModel(dt=0.04)
    try:
        plant = R50Plant(planning=model if planning is None else planning, substeps=substeps)
    except ConfigError as error:
        assert_one_line(error)
        assert error.field in ("planning", "substeps")
    else:
        assert planning is None and 1 <= plant.substeps <= 1000
    with pytest.raises(ConfigError) as info:
        MatchedPlant(planning=planning if planning is not None else "a model")
    assert info.value.field == "planning"
    try:
        vehicle = R50Parameters(**{field: value})
    except ConfigError as error:
        assert_one_line(error)
        assert error.field.split(".")[0] == field
    else:  # accepted: then every derived quantity is a finite positive number
        assert vehicle.max_horizontal_accel > 0 and math.isfinite(vehicle.max_horizontal_accel)
        assert vehicle.drag_coefficient >= 0 and math.isfinite(vehicle.drag_coefficient)


@settings(max_examples=examples(0.3))
@given(value=st.one_of(HOSTILE, st.just(b"x.toml"), st.just(object())),
       plans=st.one_of(st.booleans(), HOSTILE))
def test_simulate_and_load_scenario_reject_wrong_types(value, plans):
    """Not a Scenario, not a path: a ConfigError, never a numba TypingError or an
    AttributeError."""
    with pytest.raises(ConfigError) as info:
        simulate(value)
    assert info.value.field == "scenario"
    if not isinstance(value, str):
        with pytest.raises(ConfigError) as info:
            load_scenario(value)
        assert info.value.field == "path"
    if not isinstance(plans, bool):
        with pytest.raises(ConfigError) as info:
            simulate(Scenario(duration_s=0.1), record_plans=plans)
        assert info.value.field == "record_plans"
