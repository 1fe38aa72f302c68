"""The scenario's limits and strict types (schema) and its physical validity (build).

Every limit is checked on both sides of its boundary; every physical check
with one case it rejects (naming the field) and one it accepts. Physical
checks run in :func:`build_loop` before the tracking gain is designed, so the
rejected cases cost nothing; accepted ones use the matched plant (a cheap
gain) where they need a new start.
"""

from __future__ import annotations

import numpy as np
import pytest

from evade.errors import ConfigError
from evade.sim import Scenario, builtin_scenario, scenario_from_dict
from evade.sim import scenario as schema
from evade.sim.recording import SERIES
from evade.sim.simulator import build_loop
from evade.sim.validation import (
    DEFAULT_MEMORY_BUDGET_BYTES,
    MAX_PLANT_STEP_S,
    MEMORY_BUDGET_VARIABLE,
    check_memory,
    memory_budget,
    run_bytes,
    run_sizes,
)
from evade.vehicles.planning import RotorcraftPlanningModel
from evade.vehicles.plant import R50Plant
from evade.vehicles.r50 import R50


def _field_of(data) -> str:
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data)
    assert "\n" not in str(info.value)
    return info.value.field


def _build_field(data, record_plans=False) -> str:
    scenario = scenario_from_dict(data)
    with pytest.raises(ConfigError) as info:
        build_loop(scenario, record_plans)
    assert "\n" not in str(info.value)
    return info.value.field


# --------------------------------------------------------------------------- limits

BOGEY = {"speed": 5.0}
WAYPOINTS_OK = [[0.0, 0.0, 10.0], [0.1, 0.0, 10.0]]


@pytest.mark.parametrize(("accepted", "rejected", "field"), [
    ({"duration_s": schema.MAX_DURATION_S}, {"duration_s": 3600.5}, "duration_s"),
    # a run shorter than one control period flew nothing and crashed the figure
    ({"duration_s": 0.04}, {"duration_s": 0.01}, "duration_s"),
    ({"duration_s": 0.002, "planner": {"dt": 0.001}},
     {"duration_s": 0.002, "planner": {"dt": 0.004}}, "duration_s"),
    ({"planner": {"dt": schema.MIN_DT}}, {"planner": {"dt": 0.99e-3}}, "planner.dt"),
    ({"planner": {"dt": schema.MAX_DT}}, {"planner": {"dt": 1.01}}, "planner.dt"),
    ({"planner": {"horizon": schema.MAX_HORIZON}}, {"planner": {"horizon": 2001}},
     "planner.horizon"),
    ({"bogeys": [BOGEY] * schema.MAX_BOGEYS}, {"bogeys": [BOGEY] * 65}, "bogeys"),
    ({"hosts": [{}] * (schema.MAX_HOSTS - 1)}, {"hosts": [{}] * schema.MAX_HOSTS}, "hosts"),
    ({"description": "d" * schema.MAX_DESCRIPTION_CHARS}, {"description": "d" * 10_001},
     "description"),
    ({"name": "n" * schema.MAX_NAME_CHARS}, {"name": "n" * 201}, "name"),
    ({"duration_s": 1000.0, "planner": {"dt": 0.001}},
     {"duration_s": 1000.5, "planner": {"dt": 0.001}}, "duration_s"),
    ({"host": {"waypoints": WAYPOINTS_OK}},
     {"host": {"waypoints": [[0.0, 0.0, 10.0], [0.05, 0.0, 10.0]]}}, "host.waypoints"),
    ({"host": {"waypoints": WAYPOINTS_OK * 5000}},
     {"host": {"waypoints": [[float(i), 0.0, 10.0] for i in range(10_001)]}},
     "host.waypoints"),
    ({"bogeys": [{"speed": schema.MAX_BOGEY_SPEED}]}, {"bogeys": [{"speed": 1000.5}]},
     "bogeys.0.speed"),
    ({"host": {"start_xy": [1e6, -1e6]}}, {"host": {"start_xy": [1e6 + 1, 0.0]}},
     "host.start_xy.0"),
    ({"terrain": {"hills": [[0, 0, 5, 1.0]]}}, {"terrain": {"hills": [[0, 0, 5, 0.5]]}},
     "terrain.hills.0.3"),
    ({"normal_weights": {"proximity_epsilon": 1e-3}},
     {"normal_weights": {"proximity_epsilon": 1e-4}}, "normal_weights.proximity_epsilon"),
    ({"plant": {"wind": [50, -50, 0]}}, {"plant": {"wind": [50.5, 0, 0]}}, "plant.wind.0"),
    ({"supervisor": {"caution_radius": 1e6}}, {"supervisor": {"caution_radius": 1e12}},
     "supervisor.caution_radius"),
    ({"evasion_weights": {"proximity_gain": 1e9}},
     {"evasion_weights": {"proximity_gain": 1e10}}, "evasion_weights.proximity_gain"),
])
def test_limits_hold_on_both_sides(accepted, rejected, field):
    scenario_from_dict(accepted)
    assert _field_of(rejected) == field


def test_waypoint_legs_name_the_duplicate():
    with pytest.raises(ConfigError) as info:
        scenario_from_dict({"host": {"waypoints": [[0, 0, 10], [5, 0, 10], [5, 0, 10]]}})
    assert info.value.field == "host.waypoints"
    assert "waypoints 1 and 2" in info.value.reason


# --------------------------------------------------------------------------- strict types

@pytest.mark.parametrize(("data", "field"), [
    ({"bogeys": [{"speed": True}]}, "bogeys.0.speed"),
    ({"avoidance": "off"}, "avoidance"),
    ({"avoidance": 0}, "avoidance"),
    ({"planner": {"horizon": "50"}}, "planner.horizon"),
    ({"planner": {"horizon": 50.0}}, "planner.horizon"),
    ({"planner": {"horizon": True}}, "planner.horizon"),
    ({"planner": {"dt": "0.04"}}, "planner.dt"),
    ({"host": {"cruise_speed": "3"}}, "host.cruise_speed"),
    ({"host": {"start_xy": [True, 0.0]}}, "host.start_xy.0"),
    ({"plant": {"wind": ["1", 0, 0]}}, "plant.wind.0"),
    ({"seed": True}, "seed"),
    ({"seed": 1.0}, "seed"),
    ({"name": 3}, "name"),
    ({"stop_at_collision": "yes"}, "stop_at_collision"),
    ({"planner": {"horizontal_only": 1}}, "planner.horizontal_only"),
    ({"sensor": {"detection_probability": False}}, "sensor.detection_probability"),
])
def test_no_bool_as_a_number_no_string_as_a_number_or_a_bool(data, field):
    assert _field_of(data) == field


def test_ints_and_numpy_values_are_accepted_where_they_make_sense():
    s = scenario_from_dict({"bogeys": [{"speed": 3}], "planner": {"horizon": np.int64(50),
                                                                 "dt": np.float64(0.05)},
                            "avoidance": np.bool_(False), "seed": np.uint32(7)})
    assert s.bogeys[0].speed == 3.0 and isinstance(s.bogeys[0].speed, float)
    assert s.planner.horizon == 50 and type(s.planner.horizon) is int
    assert s.avoidance is False and s.seed == 7


def _leaves(node, path=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, (*path, key))
    elif isinstance(node, list | tuple):
        for i, value in enumerate(node):
            yield from _leaves(value, (*path, i))
    else:
        yield path, node


def _set(data, path, value):
    for part in path[:-1]:
        data = data[part]
    data[path[-1]] = value


RICH = {
    "name": "rich", "description": "every optional field set", "seed": 3,
    "host": {"waypoints": [[0, 0, 10], [50, 0, 10]]},
    "hosts": [{"start_xy": [0, 60]}],
    "bogeys": [{"speed": 5, "motion": [{"kind": "turn", "turn_rate_deg_s": 3,
                                        "duration_s": 2}]}],
    "terrain": {"hills": [[100, 100, 5, 20]]},
    "buildings": [{"kind": "box", "center": [200, 0], "height": 10, "half_size": [5, 5]},
                  {"kind": "cylinder", "center": [0, 200], "height": 10, "radius": 3}],
    "sensor": {"max_range": 60},
    "planner": {"horizontal_only": True},
    "normal_weights": {"position": [1, 1, 2], "heading": 0.5, "proximity_epsilon": 1},
    "evasion_weights": {"input": [1, 1, 1, 1], "altitude_floor": 3},
}


def test_every_number_bool_and_string_of_the_schema_is_strict():
    """Walk every leaf of a scenario with every optional section set (a field added later
    is covered too): a number refuses a bool and a string, a bool refuses 1 and "true", a
    string refuses a number."""
    full = scenario_from_dict(RICH).model_dump(mode="json")
    checked = 0
    for path, value in _leaves(full):
        if value is None:
            continue
        if isinstance(value, bool):
            wrong = [1, "true"]
        elif isinstance(value, int | float):
            wrong = [True, str(value)]
        elif isinstance(value, str):
            wrong = [3] if path[-1] != "kind" else []  # a tag: its union reports the tag
        else:
            continue
        for bad in wrong:
            data = scenario_from_dict(RICH).model_dump(mode="json")
            _set(data, path, bad)
            with pytest.raises(ConfigError) as info:
                scenario_from_dict(data)
            assert info.value.field.split(".")[0] == str(path[0]), (path, bad, info.value)
            checked += 1
    assert checked > 150  # the walk reached every section


def test_the_scenario_constructor_raises_config_error_too():
    with pytest.raises(ConfigError) as info:
        Scenario(duration_s=-1.0)
    assert info.value.field == "duration_s"
    with pytest.raises(ConfigError) as info:
        schema.HostSpec(cruise_speed=True)
    assert info.value.field == "cruise_speed"


def test_front_doors_reject_wrong_types():
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(["not", "a", "dict"])
    assert info.value.field == "scenario"
    with pytest.raises(ConfigError) as info:
        build_loop({"duration_s": 1.0})
    assert info.value.field == "scenario"
    with pytest.raises(ConfigError) as info:
        build_loop(builtin_scenario("head-on"), record_plans="yes")
    assert info.value.field == "record_plans"


# --------------------------------------------------------------------------- physics

@pytest.mark.parametrize(("data", "field"), [
    ({"host": {"altitude": -10.0}}, "host.altitude"),
    ({"host": {"altitude": 0.5}}, "host.altitude"),
    ({"host": {"waypoints": [[0, 0, 4], [50, 0, 4]]}, "terrain": {"hills": [[0, 0, 6, 30]]}},
     "host.waypoints"),
    ({"hosts": [{"altitude": -1.0, "start_xy": [0, 50]}]}, "hosts.0.altitude"),
    ({"buildings": [{"center": [0, 0], "height": 30, "half_size": [5, 5]}]},
     "host.start_xy"),
    ({"buildings": [{"kind": "cylinder", "center": [1, 1], "height": 30, "radius": 3}]},
     "host.start_xy"),
    ({"hosts": [{}]}, "hosts.0"),
    ({"hosts": [{"start_xy": [0, 4.9]}]}, "hosts.0"),
    ({"bogeys": [{"speed": 5.0, "start_range_m": 2.0}]}, "bogeys.0.start_range_m"),
    ({"host": {"cruise_speed": 100.0}}, "host.cruise_speed"),
    ({"hosts": [{"cruise_speed": 12.5, "start_xy": [0, 50]}]}, "hosts.0.cruise_speed"),
    ({"host": {"waypoints": [[0, 0, 10], [10, 0, 30]], "cruise_speed": 5.0}},
     "host.waypoints"),
    ({"host": {"waypoints": [[0, 0, 30], [10, 0, 10]], "cruise_speed": 5.0}},
     "host.waypoints"),
    ({"planner": {"dt": 0.5}, "plant": {"substeps": 5}}, "plant.substeps"),
    ({"planner": {"dt": 0.2}, "plant": {"substeps": 1}}, "plant.substeps"),
])
def test_physically_impossible_set_ups_fail_at_build(data, field):
    assert _build_field(data) == field


@pytest.mark.parametrize(("motion", "needle"), [
    ({"kind": "climb", "vertical_speed_mps": 4e154}, "not finite"),
    ({"kind": "climb", "vertical_speed_mps": 1500.0}, "faster than 1000 m/s"),
    ({"kind": "speed_change", "target_speed_mps": 5000.0, "acceleration_mps2": 1000.0},
     "faster than 1000 m/s"),
])
def test_a_motion_beyond_any_aircraft_is_rejected_naming_it(motion, needle):
    data = {"duration_s": 5.0, "bogeys": [{"speed": 5.0, "vertical_offset_m": 5.0,
                                           "motion": [motion]}]}
    with pytest.raises(ConfigError, match=needle) as info:
        build_loop(scenario_from_dict(data))
    assert info.value.field == "bogeys.0.motion"


def test_messages_say_what_is_wrong():
    data = {"host": {"cruise_speed": 100.0}}
    with pytest.raises(ConfigError, match="admissible speed 12 m/s"):
        build_loop(scenario_from_dict(data))
    with pytest.raises(ConfigError, match="within the collision radius 5 m"):
        build_loop(scenario_from_dict({"hosts": [{}]}))
    with pytest.raises(ConfigError, match="use at least 10"):
        build_loop(scenario_from_dict({"planner": {"dt": 0.5}, "plant": {"substeps": 5}}))


@pytest.mark.parametrize("data", [
    {"host": {"cruise_speed": R50.max_speed}},
    {"host": {"altitude": 1.0}},
    {"host": {"waypoints": [[0, 0, 10], [10, 0, 14]], "cruise_speed": 5.0}},  # 2.8 m/s up
    {"hosts": [{"start_xy": [0, 5.0]}]},
    {"bogeys": [{"speed": 5.0, "start_range_m": 5.0}]},
    {"buildings": [{"center": [0, 0], "base": 10.5, "height": 30, "half_size": [5, 5]}]},
    {"planner": {"dt": 0.5}, "plant": {"substeps": 10}},
])
def test_the_boundary_cases_build(data):
    """Just inside each physical check (matched plant: no R-50 gain to design)."""
    data = {**data, "plant": {**data.get("plant", {}), "kind": "matched"}}
    loop = build_loop(scenario_from_dict(data))
    assert loop.settings.n_steps > 0


def test_the_plant_step_limit_is_the_validation_constant():
    step = 0.04 / 10
    assert step < MAX_PLANT_STEP_S
    assert R50Plant(planning=RotorcraftPlanningModel(dt=1.0), substeps=20).params.substeps == 20


# --------------------------------------------------------------------------- memory

def test_the_memory_estimate_is_what_build_allocates():
    scenario = scenario_from_dict({"duration_s": 2.0, "bogeys": [BOGEY, BOGEY],
                                   "hosts": [{"start_xy": [0, 40]}]})
    for plans in (False, True):
        loop = build_loop(scenario, record_plans=plans)
        allocated = sum(getattr(loop.rec, s.name).nbytes for s in SERIES)
        allocated += loop.traffic.truth.nbytes
        sizes = run_sizes(scenario, loop.model, R50Plant(planning=loop.model),
                          loop.settings.n_steps, plans)
        assert run_bytes(sizes) == allocated


def test_the_issue_runs_are_refused_before_any_memory_is_taken():
    model = RotorcraftPlanningModel()
    plant = R50Plant(planning=model)
    long_run = scenario_from_dict({"duration_s": 3600.0, "planner": {"horizon": 1000},
                                   "bogeys": [BOGEY]})
    with pytest.raises(ConfigError) as info:
        check_memory(long_run, model, plant, 90_000, True)
    assert info.value.field == "duration_s"
    assert "record no plans" in info.value.reason
    check_memory(long_run, model, plant, 90_000, False)  # 36 MB without plans
    crowded = scenario_from_dict({"duration_s": 3600.0, "planner": {"dt": 0.004},
                                  "bogeys": [BOGEY] * 64, "hosts": [
                                      {"start_xy": [0, 10 * (h + 1)]} for h in range(15)]})
    with pytest.raises(ConfigError, match="fewer bogeys or hosts"):
        check_memory(crowded, model, plant, 900_000, False)


def test_the_memory_budget_variable(monkeypatch):
    monkeypatch.delenv(MEMORY_BUDGET_VARIABLE, raising=False)
    assert memory_budget() == DEFAULT_MEMORY_BUDGET_BYTES
    monkeypatch.setenv(MEMORY_BUDGET_VARIABLE, "64")
    assert memory_budget() == 64 * 1024**2
    for bad in ("lots", "0", "-5", "nan", "inf"):
        monkeypatch.setenv(MEMORY_BUDGET_VARIABLE, bad)
        with pytest.raises(ConfigError) as info:
            memory_budget()
        assert info.value.field == MEMORY_BUDGET_VARIABLE
    monkeypatch.setenv(MEMORY_BUDGET_VARIABLE, "0.001")
    with pytest.raises(ConfigError, match="budget"):
        build_loop(builtin_scenario("head-on"))


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), np.float64("nan")])
@pytest.mark.parametrize("key", ["bogeys.0.speed", "duration_s", "sensor.noise_std"])
def test_a_non_finite_number_is_named_as_such(key, value):
    """NaN and infinities say "finite", not a bound that NaN merely fails to meet."""
    from evade.campaign.sweep import apply_changes

    with pytest.raises(ConfigError) as info:
        apply_changes(builtin_scenario("head-on"), {key: value})
    assert info.value.field == key
    assert "must be a finite number" in str(info.value)


def test_a_huge_integer_is_out_of_bounds_not_an_overflow():
    """An int beyond any float is finite: it fails the field's bound in one line."""
    from evade.campaign.sweep import apply_changes

    with pytest.raises(ConfigError) as info:
        apply_changes(builtin_scenario("head-on"), {"duration_s": 10 ** 400})
    assert info.value.field == "duration_s"
    assert "finite" not in str(info.value)


def test_with_changes_follows_lists_and_leaves_the_original():
    """Dotted keys index lists (``bogeys.1``, ``bogeys.-1``, ``bogeys.*``) as in a sweep."""
    base = builtin_scenario("three-bogeys")
    changed = base.with_changes(**{"bogeys.1.speed": 4.0, "bogeys.-1.offset_m": 2.5,
                                   "bogeys.*.vertical_offset_m": 1.5, "planner.horizon": 30})
    assert [b.speed for b in changed.bogeys] == [base.bogeys[0].speed, 4.0,
                                                 base.bogeys[2].speed]
    assert changed.bogeys[2].offset_m == 2.5
    assert [b.vertical_offset_m for b in changed.bogeys] == [1.5, 1.5, 1.5]
    assert changed.planner.horizon == 30
    assert base.bogeys[1].speed != 4.0 and base.planner.horizon != 30
    for key, reason in (("bogeys.3.speed", "index 3 out of range (bogeys has 3)"),
                        ("bogeys.x.speed", "bogeys is a list: use an index or *"),
                        ("planner.horizon.x", "unknown scenario field"),
                        ("planner..horizon", "empty key")):
        with pytest.raises(ConfigError) as info:
            base.with_changes(**{key: 1.0})
        assert info.value.field == key and info.value.reason == reason


@pytest.mark.parametrize(("data", "field", "reason"), [
    ({"duration": 20}, "duration", "unknown key (did you mean duration_s?)"),
    ({"host": {"speed": 3}}, "host.speed", "unknown key (did you mean cruise_speed?)"),
    ({"sensor": {"profil": "laser"}}, "sensor.profil", "unknown key (did you mean profile?)"),
    ({"bogeys": [{"speed": 3, "incident_angle": 5}]}, "bogeys.0.incident_angle",
     "unknown key (did you mean incident_angle_deg?)"),
    ({"hosts": [{"altitud": 12}]}, "hosts.0.altitud", "unknown key (did you mean altitude?)"),
    ({"bogeys": [{"speed": 3, "motion": [{"kind": "turn", "turn_rate_deg_s": 1,
                                          "duration_s": 2, "durat": 2}]}]},
     "bogeys.0.motion.0.durat", "unknown key (did you mean duration_s?)"),
    ({"host": {"track": {"path": "x.csv", "zzz": 1}}}, "host.track.zzz",
     "unknown key (known here: aircraft, interpolation, origin, path, time_offset_s)"),
])
def test_an_unknown_key_is_answered_with_the_nearest_known_one(data, field, reason):
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data)
    assert info.value.field == field and info.value.reason == reason


def test_an_unknown_strategy_is_answered_with_the_nearest_one():
    with pytest.raises(ConfigError) as info:
        scenario_from_dict({"strategy": "potential"})
    assert info.value.field == "strategy"
    assert info.value.reason.startswith(
        "unknown strategy 'potential' (did you mean potential-field?) (known: ")


def test_a_model_built_directly_hints_its_own_keys():
    with pytest.raises(ConfigError) as info:
        schema.HostSpec(altitud=12.0)
    assert str(info.value) == "altitud: unknown key (did you mean altitude?)"


def test_a_changed_key_that_does_not_exist_is_answered_with_the_nearest_one():
    base = builtin_scenario("head-on")
    for key, reason in (("duration", "unknown scenario field (did you mean duration_s?)"),
                        ("planner.horizn", "unknown scenario field (did you mean horizon?)"),
                        ("bogey.0.speed", "unknown scenario field (did you mean bogeys?)")):
        with pytest.raises(ConfigError) as info:
            base.with_changes(**{key: 1.0})
        assert info.value.field == key and info.value.reason == reason


def test_one_seed_bound_for_the_schema_and_every_caller():
    """``Scenario.seed``, the campaigns and the command line share ``MAX_SEED``."""
    from evade.campaign.distribution import sample_encounter
    from evade.cli.common import check_seed as check_cli_seed

    assert schema.MAX_SEED == 2**63 - 1
    for good in (0, np.int64(7), schema.MAX_SEED):
        schema.check_seed(good)
    assert scenario_from_dict({"seed": schema.MAX_SEED}).seed == schema.MAX_SEED
    with pytest.raises(ConfigError, match="seed"):
        scenario_from_dict({"seed": schema.MAX_SEED + 1})
    for bad in (-1, schema.MAX_SEED + 1, 1.5, True, "3"):
        with pytest.raises(ConfigError, match=r"^seed: must be an integer from 0 to"):
            schema.check_seed(bad)
    with pytest.raises(ConfigError, match=r"^--seed: must be an integer"):
        check_cli_seed(-1)
    with pytest.raises(ConfigError, match=r"^seed: must be an integer"):
        sample_encounter(seed=schema.MAX_SEED + 1)
