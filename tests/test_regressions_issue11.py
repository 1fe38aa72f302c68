"""Issue 11: every reproducer of "Nothing lost, nothing wrong, nothing unbounded", one test
each, as the issue lists them.

Where a reproducer is kept by a test elsewhere, it is named here instead of repeated:

* data loss outside ``--out`` (parts folder, symlinks, provenance, concurrent writers,
  corrupt files on ``--resume``, workers after ``kill -9``): ``tests/campaign/test_store.py``;
* the 600 m/s bogey between samples: ``tests/sim/test_separation.py``
  (``test_a_600_m_s_bogey_through_the_host_counts_a_collision``);
* the optimiser's front doors (a NaN warm start, ``rollout`` with a U of the wrong
  shape, wrong types to ``solve_trajectory``): the tests of ``evade.optim``.

The last test runs every scenario-file reproducer through the command line and proves
that none reaches "internal error".
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from evade.cli import main
from evade.errors import ConfigError
from evade.sim import builtin_scenario, load_scenario, scenario_from_dict, simulate
from evade.sim.simulator import build_loop
from evade.sim.validation import run_bytes, run_sizes
from evade.vehicles.planning import RotorcraftPlanningModel
from evade.vehicles.plant import R50Plant


def _rejects(data, field: str, *, at_build: bool = False, record_plans: bool = False):
    """``data`` fails, at the schema or when the loop is built, naming ``field``."""
    with pytest.raises(ConfigError) as info:
        scenario = scenario_from_dict(data)
        if at_build:
            build_loop(scenario, record_plans)
    assert info.value.field == field, info.value
    assert "\n" not in str(info.value)
    return info.value


# --- 2. silently wrong answers --------------------------------------------------------

def test_a_host_at_altitude_minus_10_does_not_fly_underground():
    _rejects({"host": {"altitude": -10.0}}, "host.altitude", at_build=True)


def test_a_host_below_a_hill_is_rejected_too():
    _rejects({"host": {"waypoints": [[0, 0, 3], [50, 0, 3]]},
              "terrain": {"hills": [[0, 0, 8, 20]]}}, "host.waypoints", at_build=True)


def test_a_bogey_underground_is_rejected_on_flat_ground_too():
    """The "within 1 m of the ground" rule held only with hills."""
    _rejects({"bogeys": [{"speed": 5.0, "vertical_offset_m": -9.5}]}, "bogeys.0",
             at_build=True)


def test_a_host_starting_inside_a_building_is_rejected():
    _rejects({"buildings": [{"center": [2, 0], "height": 40, "half_size": [4, 4]}]},
             "host.start_xy", at_build=True)


def test_two_hosts_at_one_point_are_rejected():
    _rejects({"hosts": [{}]}, "hosts.0", at_build=True)


@pytest.mark.parametrize("speed", [13.0, 16.0, 100.0])
def test_a_cruise_speed_above_what_the_vehicle_holds_is_rejected(speed):
    error = _rejects({"host": {"cruise_speed": speed}}, "host.cruise_speed", at_build=True)
    assert "admissible speed" in error.reason


def test_speed_true_is_not_one_metre_per_second():
    _rejects({"bogeys": [{"speed": True}]}, "bogeys.0.speed")


def test_avoidance_off_as_a_string_is_not_false():
    _rejects({"avoidance": "off"}, "avoidance")


def test_horizon_as_a_string_is_not_read_as_a_number():
    _rejects({"planner": {"horizon": "50"}}, "planner.horizon")


@pytest.mark.parametrize("dt", [0, -1, math.nan])
def test_a_planning_model_with_a_bad_dt_is_refused(dt):
    with pytest.raises(ConfigError) as info:
        RotorcraftPlanningModel(dt=dt)
    assert info.value.field == "dt"


# --- 3. unbounded work ------------------------------------------------------------------

def test_an_hour_at_horizon_1000_with_plans_is_refused_before_it_allocates():
    """It took over 3 GB in 11 s (plans were recorded by default). Recorded, the plans
    alone would take about 13 GiB: refused at once; without them the run takes 40 MB."""
    data = {"duration_s": 3600.0, "planner": {"horizon": 1000}}
    error = _rejects(data, "duration_s", at_build=True, record_plans=True)
    assert "record no plans" in error.reason
    scenario = scenario_from_dict(data)
    model = RotorcraftPlanningModel()
    lean = run_bytes(run_sizes(scenario, model, R50Plant(planning=model), 90_000, False))
    assert lean < 50 * 1024**2


def test_dt_of_a_microsecond_is_refused():
    _rejects({"planner": {"dt": 1e-6}}, "planner.dt")


def test_ten_thousand_bogeys_are_refused():
    _rejects({"bogeys": [{"speed": 5.0}] * 10_000}, "bogeys")


def test_a_50_mb_description_is_refused(tmp_path):
    _rejects({"description": "x" * (50 * 1024 * 1024)}, "description")
    path = tmp_path / "huge.toml"
    path.write_bytes(b'description = "' + b"x" * (50 * 1024 * 1024) + b'"\n')
    with pytest.raises(ConfigError, match="byte limit") as info:
        load_scenario(path)
    assert info.value.field == str(path)


def test_a_campaign_of_10_to_the_30_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["campaign", "--n", str(10**30), "--out", str(tmp_path / "c"), "--no-progress"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --n"), err


def test_a_caution_radius_of_1e12_is_refused_and_figures_clip_anyway():
    """It hung matplotlib. The schema now stops it at 1e6 m; a figure of a result whose
    radii are huge (set behind the schema's back) still draws, within the scene."""
    from evade.plots import plot_encounter

    _rejects({"supervisor": {"caution_radius": 1e12}}, "supervisor.caution_radius")
    result = simulate(builtin_scenario("head-on").with_changes(duration_s=2.0))
    supervisor = result.scenario.supervisor.model_copy(
        update={"caution_radius": 1e12, "safety_radius": 1e11})
    result.scenario = result.scenario.model_copy(update={"supervisor": supervisor,
                                                        "collision_radius": 1e10})
    figure = plot_encounter(result)
    figure.canvas.draw()
    for axes in figure.axes:
        for low, high in (axes.get_xlim(), axes.get_ylim()):
            assert high - low < 1e6, (axes.get_label(), low, high)


def test_dev_zero_is_not_read_forever():
    with pytest.raises(ConfigError, match="not a regular file"):
        load_scenario("/dev/zero")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_does_not_block(tmp_path):
    os.mkfifo(tmp_path / "pipe.toml")
    with pytest.raises(ConfigError, match="not a regular file"):
        load_scenario(tmp_path / "pipe.toml")


# --- 4. the error contract ----------------------------------------------------------------

def test_non_utf8_bytes_are_one_config_error(tmp_path):
    path = tmp_path / "bytes.toml"
    path.write_bytes(b'name = "\xff\xfe"\n')
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_scenario(path)


def test_a_byte_order_mark_is_read(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b'\xef\xbb\xbfduration_s = 2.0\n')
    assert load_scenario(path).duration_s == 2.0


def test_deeply_nested_arrays_are_one_config_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ConfigError, match="nested too deeply"):
        load_scenario(path)
    nested: list = []
    for _ in range(100_000):
        nested = [nested]
    with pytest.raises(ConfigError):
        scenario_from_dict({"host": {"start_xy": nested}})


def test_duplicate_waypoints_are_one_config_error():
    _rejects({"host": {"waypoints": [[0, 0, 10], [0, 0, 10], [50, 0, 10]]}},
             "host.waypoints")


def test_cruise_speed_100_no_longer_reaches_the_gain_design():
    """It gave "no stabilising initial gain for the output-feedback design" (exit 1)."""
    _rejects({"host": {"cruise_speed": 100.0}}, "host.cruise_speed", at_build=True)


def test_scheduler_garbage_fails_at_once(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["campaign", "--n", "2", "--scheduler", "garbage", "--out",
              str(tmp_path / "c"), "--no-progress"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "scheduler" in err


@pytest.mark.parametrize("value", [{"duration_s": 1.0}, None, "head-on", 3, np.zeros(3)])
def test_wrong_types_to_simulate_are_a_config_error(value):
    with pytest.raises(ConfigError) as info:
        simulate(value)
    assert info.value.field == "scenario"


@pytest.mark.parametrize("value", [None, 3, b"x.toml", ["a.toml"], {"path": "a"}])
def test_wrong_types_to_load_scenario_are_a_config_error(value):
    with pytest.raises(ConfigError) as info:
        load_scenario(value)
    assert info.value.field == "path"


FILE_REPRODUCERS = {
    "altitude-minus-10.toml": b"[host]\naltitude = -10.0\n",
    "inside-building.toml": (b"[[buildings]]\ncenter = [0.0, 0.0]\nheight = 30.0\n"
                             b"half_size = [5.0, 5.0]\n"),
    "two-hosts.toml": b"[[hosts]]\ncruise_speed = 3.0\n",
    "fast.toml": b"[host]\ncruise_speed = 100.0\n",
    "speed-true.toml": b"[[bogeys]]\nspeed = true\n",
    "avoidance-off.toml": b'avoidance = "off"\n',
    "horizon-string.toml": b'[planner]\nhorizon = "50"\n',
    "dt.toml": b"[planner]\ndt = 1e-6\n",
    "swarm.toml": b"[[bogeys]]\nspeed = 5.0\n" * 10_000,
    "description.toml": b'description = "' + b"x" * 20_000 + b'"\n',
    "caution.toml": b"[supervisor]\ncaution_radius = 1e12\n",
    "non-utf8.toml": b'name = "\xff"\n',
    "nested.toml": b"x = " + b"[" * 50_000 + b"]" * 50_000 + b"\n",
    "duplicate-waypoints.toml": b"[host]\nwaypoints = [[0.0, 0.0, 10.0], [0.0, 0.0, 10.0]]\n",
    "bogey-underground.toml": b"[[bogeys]]\nspeed = 5.0\nvertical_offset_m = -20.0\n",
}


@pytest.mark.parametrize("name", sorted(FILE_REPRODUCERS))
def test_no_reproducer_reaches_internal_error(tmp_path, capsys, name):
    path = tmp_path / name
    path.write_bytes(FILE_REPRODUCERS[name])
    with pytest.raises(SystemExit) as info:
        main(["run", str(path), "--no-figure", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert info.value.code == 2, err
    assert "internal error" not in err and "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("error: ")
