"""The encounter figure: renders with and without plans, has the thresholds of the profile
(sigma_a only with the paper's distance rules), the protected-volume panel, saves a PNG."""

from __future__ import annotations

import struct
import subprocess
import sys

import numpy as np
import pytest

from evade.plots import plot_encounter
from evade.plots.encounter import DPI
from evade.sim import builtin_scenario, scenario_from_dict, simulate


@pytest.fixture(scope="module")
def result():
    """A short head-on run (closest approach at about 7 s) with the plans recorded."""
    return simulate(builtin_scenario("head-on").with_changes(duration_s=10.0),
                    record_plans=True)


def _axes(fig, label):
    matches = [ax for ax in fig.axes if ax.get_label() == label]
    assert matches, [ax.get_label() for ax in fig.axes]
    return matches[0]


def _horizontal_lines(ax) -> set[float]:
    levels = set()
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        if y.size >= 2 and np.all(y == y[0]):
            levels.add(float(y[0]))
    return levels


def _png_size(path):
    with open(path, "rb") as f:
        header = f.read(24)
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", header[16:24])


def test_figure_with_plans(result, tmp_path):
    assert result.plans is not None
    path = tmp_path / "with.png"
    fig = plot_encounter(result, path)
    for label in ("map", "distance", "volume", "mode", "altitude"):
        _axes(fig, label)
    distance = _axes(fig, "distance")
    # the daa profile: sigma_c and the collision radius, no sigma_a (its rules have none)
    assert result.scenario.profile == "daa"
    assert _horizontal_lines(distance) >= {50.0, 5.0} and 10.0 not in _horizontal_lines(distance)
    assert distance.get_yscale() == "log"
    assert distance.get_xlabel() == "" and _axes(fig, "altitude").get_xlabel() == "time [s]"
    ax_map = _axes(fig, "map")
    assert ax_map.get_xlabel() == "x east [m]" and ax_map.get_ylabel() == "y north [m]"
    assert ax_map.get_aspect() == 1.0
    assert "head-on" in fig.get_suptitle() and "min separation" in fig.get_suptitle()
    assert "collision: no" in fig.get_suptitle() and "snmac: " in fig.get_suptitle()
    # EVASION is shaded in the distance panel
    assert any(p.get_label() == "EVASION" for p in distance.patches)
    width, height = _png_size(path)
    assert width == round(fig.get_figwidth() * DPI)
    assert path.stat().st_size > 20_000


def test_figure_without_plans(result, tmp_path):
    bare = result.without_plans()
    assert bare.plans is None and result.plans is not None
    with_plans = len(_axes(plot_encounter(result), "map").get_lines())
    fig = plot_encounter(bare, tmp_path / "sub" / "without.png")
    assert len(_axes(fig, "map").get_lines()) < with_plans
    assert {50.0, 5.0} <= _horizontal_lines(_axes(fig, "distance"))
    assert (tmp_path / "sub" / "without.png").stat().st_size > 20_000


def test_figure_without_bogeys(tmp_path):
    empty = simulate(scenario_from_dict({"name": "empty", "duration_s": 1.0}))
    fig = plot_encounter(empty, tmp_path / "empty.png")
    assert "no bogeys" in fig.get_suptitle()
    assert {50.0, 5.0} <= _horizontal_lines(_axes(fig, "distance"))
    assert _horizontal_lines(_axes(fig, "volume")) >= {1.0}


def _legend_texts(ax):
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend is not None else []


def test_paper_profile_keeps_sigma_a(tmp_path):
    """The paper's distance rules: sigma_a in the distance panel and on the map, critical
    below sigma_a; the volume panel shows the sNMAC boundary only (no planner's volume)."""
    paper = simulate(builtin_scenario("head-on").with_changes(duration_s=10.0, profile="paper"))
    fig = plot_encounter(paper, tmp_path / "paper.png")
    assert {50.0, 10.0, 5.0} <= _horizontal_lines(_axes(fig, "distance"))
    assert "critical (< σa)" in _legend_texts(_axes(fig, "distance"))
    assert "σc / σa around bogey" in _legend_texts(_axes(fig, "map"))
    assert _horizontal_lines(_axes(fig, "volume")) == {1.0}


def test_daa_profile_draws_the_volume(result):
    """The daa profile: the volume's radius on the map, critical means entering the volume,
    and the planner's grown volume (x 1.35) beside the sNMAC boundary."""
    fig = plot_encounter(result)
    assert "σc / snmac R around bogey" in _legend_texts(_axes(fig, "map"))
    assert "critical (plan enters the volume)" in _legend_texts(_axes(fig, "distance"))
    assert _horizontal_lines(_axes(fig, "volume")) >= {1.0, 1.35}


def test_volume_intervals_are_continuous_in_time():
    """A pass through the cylinder between two samples is shaded although neither sample
    is inside: the bogey crosses the host at 20 m/s with 1 m of vertical offset, its
    closest point halfway between the samples."""
    from types import SimpleNamespace

    from evade.plots.encounter import _volume_margins
    from evade.volumes import VOLUMES

    time = np.array([0.0, 1.0, 2.0])
    host = np.zeros((3, 3))
    bogey = np.array([[[-30.0, 0.0, 1.0]], [[-10.0 - 10.0, 0.0, 1.0]], [[20.0, 0.0, 1.0]]])
    run = SimpleNamespace(time=time, host_position=host, bogey_position=bogey)
    margins, inside = _volume_margins(run, VOLUMES["snmac"])
    assert np.all(margins[[0, 2], 0] > 1.0) and margins[1, 0] > 1.0
    (start, end), = inside
    # x(t) = -20 + 40 (t - 1) on [1, 2]: inside |x| < 15.24 from t = 1.119 to 1.881
    assert start == pytest.approx(1.0 + (20.0 - 15.24) / 40.0)
    assert end == pytest.approx(1.0 + (20.0 + 15.24) / 40.0)


def test_package_does_not_import_plots():
    code = ("import sys, evade, evade.sim, evade.cli; "
            "bad = [m for m in ('evade.plots', 'matplotlib') if m in sys.modules]; "
            "assert not bad, bad")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_recorded_bogey_and_long_description(tmp_path):
    """An encounter-model intruder flies a recorded track (no ``speed`` set): its legend
    gives the median ground speed of the flown track, and the campaign's long description
    (the sampled parameters) is wrapped so the layout does not collapse."""
    import warnings

    from evade.campaign.model_source import ModelSource
    from evade.plots.encounter import DESCRIPTION_LINES, DESCRIPTION_WIDTH

    scenario = ModelSource("paraglider", track_dir=tmp_path / "tracks").encounter(5)
    assert scenario.bogeys[0].speed is None
    assert len(scenario.description) > 2 * DESCRIPTION_WIDTH
    flown = simulate(scenario.with_changes(duration_s=4.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "constrained_layout not applied" is a UserWarning
        fig = plot_encounter(flown, tmp_path / "model.png")
    track = np.asarray(flown.bogey_position)[:, 0, :2]
    speed = np.median(np.linalg.norm(np.diff(track, axis=0), axis=1) / np.diff(flown.time))
    assert f"bogey 0 (recorded, {speed:.1f} m/s)" in _legend_texts(_axes(fig, "map"))
    subtitle = _axes(fig, "map").get_title(loc="right").split("\n")
    assert len(subtitle) == DESCRIPTION_LINES + 1
    assert all(len(line) <= DESCRIPTION_WIDTH for line in subtitle[:-1])
    assert subtitle[-1].startswith("max deviation")


def test_a_held_tie_break_is_one_marker_per_latch(result):
    """The tie-break series is set in every period a tie is held: the strip marks where
    each latch starts and draws a line while it holds, not a marker per period."""
    from evade.plots.encounter import _intervals

    held = np.asarray(result.tie_break, dtype=bool)
    assert held.sum() > 1  # the head-on tie holds for several periods
    latches = _intervals(held, np.asarray(result.time))
    mode = _axes(plot_encounter(result), "mode")
    markers = [line for line in mode.get_lines() if line.get_marker() == "v"]
    assert len(markers) == len(latches) < held.sum()
    assert sum(len(line.get_xdata()) for line in markers) == len(latches)
    assert "tie-break (latched, held)" in _legend_texts(mode)
