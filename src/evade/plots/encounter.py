"""The encounter figure of one closed-loop run (matplotlib, Agg canvas, no pyplot).

Panels (all read from a :class:`~evade.sim.SimulationResult`):

(a) top-down view (x east, y north, equal aspect): the route (dashed), the host
    track coloured by supervisor mode (NORMAL / EVASION / EVASION-critical), the
    bogey tracks, a few of the MPC's planned trajectories (when the run recorded
    them), the two aircraft at the time of minimum separation joined by a line,
    and the threshold circles around the bogey at that time;
(b) distance to each bogey versus time, on a log axis, with the thresholds,
    EVASION intervals shaded and critical intervals shaded darker;
(c) the protected-volume margin ``max(rho / R, |dz| / H)`` to each bogey (the
    scenario's ``volume``, the sNMAC cylinder by default; below 1 is inside), with
    the intervals inside it, in continuous time, shaded;
(d) a mode timeline strip (tie-break events marked);
(e) altitude of every aircraft and the host's deviation from its route.

The thresholds follow the behaviour profile (:mod:`evade.profiles`). With the
paper's distance rules they are sigma_c, sigma_a and the collision radius, and
"critical" means a predicted separation below sigma_a. With the daa profile's
volume rules sigma_a plays no part: the circles are sigma_c, the protected
volume's radius and the collision radius, "critical" means that the plan enters
the volume the planner keeps clear (grown by its margin, drawn in panel (c)).

Every axis clips to the scene (the tracks and the encounter), whatever the
scenario's radii: a threshold circle much larger than the map is left out (its
legend entry says so), a distance threshold more than
:data:`THRESHOLD_DECADES` decades above the largest distance is named at the
panel's top edge instead of stretching the axis, and tracks longer than
:data:`MAX_TRACK_POINTS` samples are drawn thinned.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import NamedTuple

import matplotlib
import numpy as np
from matplotlib import ticker
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

DPI = 130
FIG_WIDTH = 13.0  # in
MAP_WIDTH = 9.4  # in, the width the map panel gets next to its legend

COLOR_NORMAL = "#1f77b4"
COLOR_EVASION = "#ff7f0e"
COLOR_CRITICAL = "#d62728"
COLOR_ROUTE = "0.45"
COLOR_COLLISION = "#7f0000"
BOGEY_COLORS = ("#6a3d9a", "#2ca02c", "#8c564b", "#e377c2", "#17becf", "#7f7f7f")

MAX_CIRCLE_FACTOR = 20.0
"""A threshold circle is drawn only up to this many times the map's span (a dashed circle
of 1e12 m takes matplotlib's rasteriser forever)."""
THRESHOLD_DECADES = 1.0
"""Distance thresholds are drawn up to this many decades above the largest distance (or
above 100 m); a higher one is named at the top of the panel."""
MAX_TRACK_POINTS = 20_000
"""Samples drawn per track at most (longer runs are thinned evenly, the last kept)."""
DESCRIPTION_WIDTH = 110
DESCRIPTION_LINES = 2
"""The scenario's description is wrapped to this many characters per line and this many
lines above the map (a campaign encounter's lists its sampled parameters; drawn whole,
it is wider than the figure and collapses the layout)."""

STYLE = {
    "font.size": 10.5,
    "axes.titlesize": 11.5,
    "axes.titleweight": "bold",
    "axes.labelsize": 10.5,
    "legend.fontsize": 9,
    "legend.framealpha": 0.9,
    "xtick.labelsize": 9.5,
    "ytick.labelsize": 9.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
}


def _bogey_color(index: int) -> str:
    return BOGEY_COLORS[index % len(BOGEY_COLORS)]


def _intervals(mask, time) -> list[tuple[float, float]]:
    """``(start, end)`` times of the runs of True in ``mask`` (one entry per step k,
    which lasts from ``time[k]`` to ``time[k + 1]``)."""
    mask = np.asarray(mask, dtype=bool)
    if mask.size == 0:
        return []
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.nonzero(edges == 1)[0]
    ends = np.nonzero(edges == -1)[0]
    last = len(time) - 1
    return [(float(time[s]), float(time[min(e, last)])) for s, e in zip(starts, ends, strict=True)]


def _thinned(count: int, limit: int = MAX_TRACK_POINTS) -> np.ndarray:
    """Indices of at most ``limit`` samples of ``count``, evenly spread, first and last kept."""
    if count <= limit:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, limit).round().astype(int))


def _step_class(result) -> np.ndarray:
    """Per step: 0 NORMAL, 1 EVASION, 2 EVASION with the critical flag."""
    mode = np.asarray(result.mode) != 0
    critical = np.asarray(result.critical, dtype=bool) & mode
    return mode.astype(np.int8) + critical.astype(np.int8)


def _closest(result):
    """``(step, bogey)`` of the minimum separation, or ``None`` without bogeys."""
    separation = np.asarray(result.separation)
    if separation.ndim != 2 or separation.shape[1] == 0 or separation.shape[0] == 0:
        return None
    k, bogey = np.unravel_index(np.argmin(separation), separation.shape)
    return int(k), int(bogey)


class _VolumeView(NamedTuple):
    """The protected volume as the figure shows it, computed once per figure."""

    shaped: bool  # the planner works to the volume (the daa profile's rules)
    volume: object  # the scenario's ProtectedVolume
    grown: object  # the volume the planner keeps clear
    margins: np.ndarray  # (S+1, B) max(rho / R, |dz| / H) at the samples
    inside: list  # (start, end) [s] with some bogey inside, in continuous time


def _volume_view(result) -> _VolumeView:
    """:class:`_VolumeView` of ``result`` (the profile's rules, :func:`_volume_margins`)."""
    from ..profiles import resolve

    values = resolve(result.scenario)
    margins, inside = _volume_margins(result, values["volume"])
    return _VolumeView(bool(values["volume_shaped"]), values["volume"], values["grown"],
                       margins, inside)


def _critical_label(shaped: bool) -> str:
    return "critical (plan enters the volume)" if shaped else "critical (< σa)"


def _plan_indices(result, count: int = 6) -> np.ndarray:
    """A few steps whose planned trajectories are worth drawing."""
    plans = getattr(result, "plans", None)
    if plans is None or len(plans) == 0:
        return np.zeros(0, dtype=int)
    steps = len(plans)
    evading = np.nonzero(np.asarray(result.mode[:steps]) != 0)[0]
    if len(evading):
        chosen = evading[np.linspace(0, len(evading) - 1, min(count, len(evading))).astype(int)]
        before = evading[0] - max(1, int(round(0.5 / result.scenario.planner.dt)))
        if before >= 0:
            chosen = np.concatenate([[before], chosen])
    else:
        chosen = np.linspace(0, steps - 1, min(4, steps)).astype(int)
    return np.unique(chosen)


def _direction_arrow(ax, track, color, start: int = 0):
    """A small arrow on ``track`` (T, >=2) pointing along the motion from ``start``."""
    if len(track) < 2:
        return
    start = int(np.clip(start, 0, len(track) - 2))
    for end in range(start + 1, len(track)):
        if np.hypot(*(track[end, :2] - track[start, :2])) > 1e-6:
            break
    else:
        return
    ax.annotate("", xy=track[end, :2], xytext=track[start, :2],
                arrowprops=dict(arrowstyle="-|>", color=color, lw=1.5, mutation_scale=16),
                zorder=6)


def _map_limits(result, closest, inner_radius):
    """Data limits ``(x0, x1, y0, y1)`` that hold the host track, the approach of every
    bogey and the inner threshold circle (sigma_a, or the volume's radius) at the minimum
    separation."""
    points = [np.asarray(result.host_position)[:, :2]]
    separation = np.asarray(result.separation)
    bogeys = np.asarray(result.bogey_position)
    for l in range(bogeys.shape[1]):
        near = separation[:, l] <= 1.05 * separation[0, l]
        points.append(bogeys[near, l, :2])
    scene = np.concatenate([p for p in points if len(p)])
    if closest is not None:
        k, l = closest
        centre = bogeys[k, l, :2]
        # the inner circle frames the encounter, but never widens the scene much
        span = float(np.max(scene.max(axis=0) - scene.min(axis=0)))
        reach = min(1.6 * inner_radius, max(span, 20.0))
        points.append(centre + np.array([[-reach, -reach], [reach, reach]]))
    points = np.concatenate([p for p in points if len(p)])
    low, high = points.min(axis=0), points.max(axis=0)
    pad = 0.05 * max(float(np.max(high - low)), 10.0)
    return low[0] - pad, high[0] + pad, low[1] - pad, high[1] + pad


def _fit_aspect(limits, width, min_height, max_height):
    """Height [in] of a map ``width`` inches wide, and limits widened to that box at 1:1."""
    x0, x1, y0, y1 = limits
    dx, dy = x1 - x0, y1 - y0
    height = float(np.clip(width * dy / dx, min_height, max_height))
    if dy / dx < height / width:
        grow = 0.5 * (dx * height / width - dy)
        y0, y1 = y0 - grow, y1 + grow
    else:
        grow = 0.5 * (dy * width / height - dx)
        x0, x1 = x0 - grow, x1 + grow
    return height, (x0, x1, y0, y1)


def _label_point(centre, radius, limits):
    """A point on the circle (``centre``, ``radius``) inside ``limits``, lower right first."""
    x0, x1, y0, y1 = limits
    for angle in (-0.8, 0.8, -2.35, 2.35, -1.57, 1.57, 0.0, math.pi):
        point = centre + radius * np.array([math.cos(angle), math.sin(angle)])
        if x0 < point[0] < x1 and y0 < point[1] < y1:
            return point
    return centre + radius * np.array([math.cos(-0.8), math.sin(-0.8)])


def _bogey_label(index, spec, track, time):
    """Legend text of bogey ``index``: its speed [m/s] and incident angle [deg] as set,
    or, for a recorded motion (no ``speed`` set), its median horizontal ground speed
    along the flown ``track`` (positions [m] at ``time`` [s])."""
    label = f"bogey {index}"
    if spec is None:
        return label
    if spec.speed is not None:
        return label + f" ({spec.speed:.3g} m/s, {spec.incident_angle_deg:.3g}°)"
    steps = np.diff(time[: len(track)])
    if len(steps) == 0 or not np.all(steps > 0):
        return label + " (recorded)"
    ground_speed = np.linalg.norm(np.diff(track[: len(steps) + 1, :2], axis=0), axis=1) / steps
    return label + f" (recorded, {np.median(ground_speed):.1f} m/s)"


def _draw_map(ax, result, closest, limits, view):
    scenario = result.scenario
    shaped, volume = view.shaped, view.volume
    sigma_c = scenario.supervisor.caution_radius
    # the inner circle: sigma_a with the paper's distance rules, the volume's radius else
    inner = ((volume.horizontal_m, f"{volume.name} R") if shaped
             else (scenario.supervisor.safety_radius, "σa"))
    r_col = scenario.collision_radius
    host = np.asarray(result.host_position)
    bogeys = np.asarray(result.bogey_position)
    route = np.asarray(result.route)
    classes = _step_class(result)
    palette = np.array([COLOR_NORMAL, COLOR_EVASION, COLOR_CRITICAL])
    handles = []

    ax.plot(route[:, 0], route[:, 1], "--", color=COLOR_ROUTE, lw=1.3, zorder=1)
    handles.append(Line2D([], [], ls="--", color=COLOR_ROUTE, lw=1.3, label="route"))

    # planned trajectories, faint
    picks = _plan_indices(result)
    for k in picks:
        plan = np.asarray(result.plans[k])
        color = palette[classes[k]] if k < len(classes) else COLOR_NORMAL
        ax.plot(plan[:, 0], plan[:, 1], "-", color=color, lw=1.1, alpha=0.5, zorder=2)
        ax.plot(plan[-1, 0], plan[-1, 1], ".", color=color, ms=4, alpha=0.6, zorder=2)
    if len(picks):
        horizon = result.scenario.planner.horizon * result.scenario.planner.dt
        handles.append(Line2D([], [], color="0.4", lw=0.9, alpha=0.6,
                              label=f"MPC plans ({horizon:g} s horizon)"))

    # host track, one segment per step (thinned on long runs), coloured by mode
    steps = min(len(classes), len(host) - 1)
    if steps > 0:
        keep = _thinned(steps + 1)
        segments = np.stack([host[keep[:-1], :2], host[keep[1:], :2]], axis=1)
        ax.add_collection(LineCollection(segments, colors=palette[classes[keep[:-1]]],
                                         lw=2.6, capstyle="round", zorder=4))
    ax.plot(host[0, 0], host[0, 1], "o", color=COLOR_NORMAL, mfc="white", mew=1.8, ms=7,
            zorder=5)
    _direction_arrow(ax, host, COLOR_NORMAL, start=min(len(host) // 10, 25))
    handles += [Line2D([], [], color=COLOR_NORMAL, lw=2.6, label="host: NORMAL"),
                Line2D([], [], color=COLOR_EVASION, lw=2.6, label="host: EVASION")]
    if np.any(classes == 2):
        handles.append(Line2D([], [], color=COLOR_CRITICAL, lw=2.6,
                              label=f"host: EVASION, {_critical_label(shaped)}"))

    shown = _thinned(len(bogeys))
    for l in range(bogeys.shape[1]):
        color = _bogey_color(l)
        ax.plot(bogeys[shown, l, 0], bogeys[shown, l, 1], "-", color=color, lw=1.6,
                alpha=0.85, zorder=3)
        ax.plot(bogeys[0, l, 0], bogeys[0, l, 1], "s", color=color, mfc="white", mew=1.6,
                ms=6.5, zorder=5)
        _direction_arrow(ax, bogeys[:, l], color, start=min(len(bogeys) // 20, 10))
        spec = scenario.bogeys[l] if l < len(scenario.bogeys) else None
        label = _bogey_label(l, spec, bogeys[:, l], np.asarray(result.time))
        handles.append(Line2D([], [], color=color, lw=1.6, label=label))
    handles.append(Line2D([], [], ls="", marker="o", mfc="white", mec="0.3", mew=1.5,
                          label="start (host ○, bogey □)"))

    if closest is not None:
        k, l = closest
        hp, bp = host[k, :2], bogeys[k, l, :2]
        color = _bogey_color(l)
        largest = MAX_CIRCLE_FACTOR * max(limits[1] - limits[0], limits[3] - limits[2])
        beyond = []
        for radius, style, alpha, name in ((sigma_c, "--", 0.45, "σc"),
                                           (inner[0], "--", 0.6, inner[1])):
            if radius > largest:
                beyond.append(f"{name} = {radius:g} m")
                continue
            ax.add_patch(Circle(bp, radius, fill=False, ls=style, lw=1.0, color=color,
                                alpha=alpha, zorder=2))
            edge = _label_point(bp, radius, limits)
            ax.annotate(f"{name} = {radius:g} m", xy=edge, xytext=(3, -3),
                        textcoords="offset points", ha="left", va="top", fontsize=8,
                        color=color, alpha=0.9, annotation_clip=True)
        if r_col <= largest:
            ax.add_patch(Circle(bp, r_col, color=COLOR_COLLISION, alpha=0.15, lw=0,
                                zorder=2))
        else:
            beyond.append(f"collision radius {r_col:g} m")
        ax.plot([hp[0], bp[0]], [hp[1], bp[1]], ":", color="k", lw=1.4, zorder=6)
        ax.plot(*hp, "*", color="k", mfc=COLOR_EVASION if classes[min(k, len(classes) - 1)]
                else COLOR_NORMAL, ms=13, mew=0.8, zorder=7)
        ax.plot(*bp, "X", color="k", mfc=color, ms=10, mew=0.8, zorder=7)
        distance = float(np.linalg.norm(host[k] - bogeys[k, l]))
        away = hp - bp
        away = away / max(float(np.hypot(*away)), 1e-9) if np.any(away) else np.array([0, 1])
        ax.annotate(f"min {distance:.1f} m\nt = {result.time[k]:.1f} s",
                    xy=hp, xytext=tuple(30.0 * away), textcoords="offset points",
                    fontsize=8.5, ha="left" if away[0] >= -0.3 else "right",
                    va="bottom" if away[1] >= 0 else "top",
                    bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.6", alpha=0.9),
                    arrowprops=dict(arrowstyle="-", color="0.4", lw=0.8), zorder=8)
        handles += [Line2D([], [], ls=":", color="k", marker="*", ms=9,
                           label="at min. separation"),
                    Line2D([], [], ls="--", color=color, alpha=0.6,
                           label=f"σc / {inner[1]} around bogey"),
                    Patch(color=COLOR_COLLISION, alpha=0.25,
                          label=f"collision radius {r_col:g} m")]
        if beyond:
            handles.append(Line2D([], [], ls="", label=f"beyond the view: {', '.join(beyond)}"))

    ax.set_xlim(limits[0], limits[1])
    ax.set_ylim(limits[2], limits[3])
    # let the 1:1 aspect widen these limits to fill the panel (autoscale back on, so
    # matplotlib does not warn about "fixed" limits; nothing is added afterwards)
    ax.set_autoscale_on(True)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0)


def _shade_modes(ax, result, critical_label: str | None = None):
    """EVASION and critical intervals shaded; labelled when ``critical_label`` is given."""
    time = np.asarray(result.time)
    label = critical_label is not None
    evasion = _intervals(np.asarray(result.mode) != 0, time)
    critical = _intervals(np.asarray(result.critical, dtype=bool), time)
    for i, (a, b) in enumerate(evasion):
        ax.axvspan(a, b, color=COLOR_EVASION, alpha=0.13, lw=0,
                   label="EVASION" if label and i == 0 else None, zorder=0)
    for i, (a, b) in enumerate(critical):
        ax.axvspan(a, b, color=COLOR_CRITICAL, alpha=0.22, lw=0,
                   label=critical_label if label and i == 0 else None, zorder=0)


def _log_axis(ax, low, high):
    """A log y axis from ``low`` to ``high`` with plain 1-2-5 tick labels."""
    ax.set_yscale("log")
    ax.set_ylim(low, high)
    ax.yaxis.set_major_locator(ticker.LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(ticker.NullFormatter())


def _draw_distance(ax, result, closest, view):
    scenario = result.scenario
    time = np.asarray(result.time)
    separation = np.asarray(result.separation)
    thresholds = [(scenario.supervisor.caution_radius, "σc caution", COLOR_EVASION, "--"),
                  (scenario.supervisor.safety_radius, "σa safety", COLOR_CRITICAL, "--"),
                  (scenario.collision_radius, "collision", COLOR_COLLISION, "-")]
    if view.shaped:
        del thresholds[1]  # the volume rules have no sigma_a (panel (c) has the volume)
    _shade_modes(ax, result, _critical_label(view.shaped))
    values = []
    keep = _thinned(len(time))
    for l in range(separation.shape[1]):
        ax.plot(time[keep], separation[keep, l], color=_bogey_color(l), lw=2.0,
                label=f"bogey {l}", zorder=3)
        values.append(separation[:, l])
    predicted = np.asarray(result.predicted_separation, dtype=float)
    finite = np.isfinite(predicted)
    if np.any(finite):
        shown = np.where(finite, predicted, np.nan)
        steps = _thinned(len(shown))
        ax.plot(time[steps], shown[steps], ":", color="0.35", lw=1.2,
                label="predicted min. over horizon", zorder=2)
    if closest is not None:
        k, l = closest
        d = float(separation[k, l])
        ax.plot(time[k], d, "o", color="k", mfc=_bogey_color(l), ms=7, zorder=5)
        ax.annotate(f"{d:.1f} m", xy=(time[k], d), xytext=(6, -14),
                    textcoords="offset points", fontsize=8.5)
    data = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.zeros(0)
    data = data[data > 0]
    low = min(scenario.collision_radius * 0.6, float(data.min()) * 0.8 if data.size else math.inf)
    low = max(low, 1e-2)
    # the thresholds are framed, but at most THRESHOLD_DECADES above the data
    ceiling = 10.0**THRESHOLD_DECADES * max(float(data.max()) if data.size else 0.0, 100.0,
                                            low)
    high = min(max(scenario.supervisor.caution_radius * 1.6,
                   float(data.max()) * 1.25 if data.size else 0.0), ceiling)
    transform = ax.get_yaxis_transform()
    above = []
    for value, name, color, style in thresholds:
        if not low <= value <= high:
            above.append((name, value, color))
            continue
        ax.axhline(value, color=color, ls=style, lw=1.3, zorder=1)
        ax.text(0.995, value, f"{name} {value:g} m", transform=transform, ha="right",
                va="bottom", fontsize=8.5, color=color)
    for i, (name, value, color) in enumerate(above):
        where = "above" if value > high else "below"
        ax.text(0.995, 0.98 - 0.07 * i if where == "above" else 0.02 + 0.07 * i,
                f"{name} {value:g} m ({where} the axis)", transform=ax.transAxes,
                ha="right", va="top" if where == "above" else "bottom", fontsize=8.5,
                color=color)
    _log_axis(ax, low, high)
    ax.set_ylabel("distance [m] (log)")
    ax.tick_params(labelbottom=False)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _volume_margins(result, volume):
    """Per sample and bogey, ``max(rho / R, |dz| / H)`` to ``volume`` (S+1, B), and the
    ``(start, end)`` times with some bogey inside it, in continuous time."""
    from ..sim.separation import cylinder_intervals

    time = np.asarray(result.time, dtype=float)
    relative = np.asarray(result.bogey_position) - np.asarray(result.host_position)[:, None, :]
    margins = np.maximum(np.hypot(relative[..., 0], relative[..., 1]) / volume.horizontal_m,
                         np.abs(relative[..., 2]) / volume.vertical_m)
    if relative.shape[0] < 2 or relative.shape[1] == 0:
        return margins, []
    lo, hi = cylinder_intervals(relative, volume.horizontal_m, volume.vertical_m)
    inside = hi > lo
    span = np.diff(time)[:, None]
    starts = np.where(inside, time[:-1, None] + lo * span, np.inf).min(axis=1)
    ends = np.where(inside, time[:-1, None] + hi * span, -np.inf).max(axis=1)
    spans = []
    for k in np.flatnonzero(inside.any(axis=1)):
        if spans and starts[k] <= spans[-1][1] + 1e-9:
            spans[-1][1] = max(spans[-1][1], ends[k])
        else:
            spans.append([float(starts[k]), float(ends[k])])
    return margins, [tuple(pair) for pair in spans]


def _draw_volume(ax, result, view):
    """Panel (c): the protected-volume margin to each bogey (log axis, 1 = its boundary)."""
    shaped, volume, grown, margins, inside = view
    time = np.asarray(result.time)
    _shade_modes(ax, result)
    for i, (a, b) in enumerate(inside):
        ax.axvspan(a, b, color=COLOR_COLLISION, alpha=0.35, lw=0, zorder=1,
                   label=f"inside {volume.name}" if i == 0 else None)
    keep = _thinned(len(time))
    for l in range(margins.shape[1]):
        ax.plot(time[keep], margins[keep, l], color=_bogey_color(l), lw=1.8, zorder=3)
    ax.axhline(1.0, color=COLOR_COLLISION, lw=1.3, zorder=2,
               label=f"{volume.name}: {volume.horizontal_m:g} m / {volume.vertical_m:g} m")
    levels = [1.0]
    if shaped and grown.horizontal_m > volume.horizontal_m:
        level = grown.horizontal_m / volume.horizontal_m
        levels.append(level)
        ax.axhline(level, color=COLOR_CRITICAL, ls="--", lw=1.1, zorder=2,
                   label=f"planner's volume (×{level:.2f})")
    data = margins[np.isfinite(margins) & (margins > 0)]
    low = max(min(0.5, float(data.min()) * 0.8 if data.size else 0.5), 1e-2)
    high = max(2.0 * max(levels), min(float(data.max()) * 1.25 if data.size else 0.0, 30.0))
    _log_axis(ax, low, high)
    ax.set_ylabel("margin (log)")
    ax.tick_params(labelbottom=False)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)


def _draw_modes(ax, result):
    time = np.asarray(result.time)
    steps = len(result.mode)
    end = float(time[min(steps, len(time) - 1)]) if steps else float(time[-1])
    spans = [(0.0, end, COLOR_NORMAL, 0.55)]
    for a, b in _intervals(np.asarray(result.mode) != 0, time):
        spans.append((a, b, COLOR_EVASION, 0.9))
    for a, b in _intervals(np.asarray(result.critical, dtype=bool), time):
        spans.append((a, b, COLOR_CRITICAL, 0.95))
    for a, b, color, alpha in spans:
        ax.broken_barh([(a, b - a)], (0.0, 1.0), color=color, alpha=alpha, lw=0)
    # a tie is reported in every period it is held: a marker where it latches and a
    # line while it holds (a marker per period drew a solid bar)
    ties = _intervals(np.asarray(result.tie_break, dtype=bool), time)
    for a, b in ties:
        ax.plot([a, b], [0.5, 0.5], "-", color="k", lw=1.2)
        ax.plot([a], [0.5], "v", color="k", ms=6)
    ax.set_ylim(0, 1)
    ax.set_yticks([])
    ax.grid(False)
    ax.set_ylabel("mode", rotation=0, ha="right", va="center")
    handles = [Patch(color=COLOR_NORMAL, alpha=0.55, label="NORMAL"),
               Patch(color=COLOR_EVASION, alpha=0.9, label="EVASION")]
    if np.any(result.critical):
        handles.append(Patch(color=COLOR_CRITICAL, label="critical"))
    if len(ties):
        handles.append(Line2D([], [], ls="-", lw=1.2, marker="v", color="k",
                              label="tie-break (latched, held)"))
    ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5),
              borderaxespad=0.0, ncol=2, fontsize=8)
    ax.tick_params(labelbottom=False)


def _draw_altitude(ax, result):
    time = np.asarray(result.time)
    host = np.asarray(result.host_position)
    bogeys = np.asarray(result.bogey_position)
    _shade_modes(ax, result)
    ax.plot(time, host[:, 2], color=COLOR_NORMAL, lw=1.8, label="host altitude")
    for l in range(bogeys.shape[1]):
        ax.plot(time, bogeys[:, l, 2], "--", color=_bogey_color(l), lw=1.3,
                label=f"bogey {l} altitude")
    z = np.concatenate([host[:, 2], bogeys[:, :, 2].ravel()])
    centre = 0.5 * (float(z.min()) + float(z.max()))
    half = max(0.5 * (float(z.max()) - float(z.min())) * 1.2, 2.0)
    ax.set_ylim(centre - half, centre + half)
    ax.set_ylabel("altitude [m]")
    ax.set_xlabel("time [s]")
    handles, labels = ax.get_legend_handles_labels()
    deviation = np.asarray(getattr(result, "course_deviation", np.zeros(0)), dtype=float)
    if deviation.size:
        twin = ax.twinx()
        twin.spines["right"].set_visible(True)
        twin.plot(time[:len(deviation)], deviation, color="0.25", lw=1.1, alpha=0.8,
                  label="deviation from route")
        twin.set_ylabel("deviation [m]", color="0.25")
        twin.set_ylim(0, max(float(np.nanmax(deviation)) * 1.15, 1.0))
        twin.grid(False)
        h, lab = twin.get_legend_handles_labels()
        handles, labels = handles + h, labels + lab
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.07, 1.0),
              borderaxespad=0.0, fontsize=8)


def _title(result, view) -> tuple[str, str]:
    scenario = result.scenario
    m = result.metrics
    if math.isfinite(m.min_separation_m):
        head = (f"{scenario.name}: min separation {m.min_separation_m:.1f} m "
                f"at t = {m.time_of_min_separation_s:.1f} s, "
                f"collision: {'YES' if m.collision else 'no'}")
        head += f", {view.volume.name}: {'entered' if view.inside else 'clear'}"
    else:
        head = f"{scenario.name}: no bogeys"
    parts = [f"max deviation {m.max_deviation_m:.1f} m",
             f"EVASION {m.evasion_time_s:.1f} s ({m.evasion_activations}×)"]
    if math.isfinite(m.solve_ms_median):
        parts.append(f"solve median {m.solve_ms_median:.2f} ms, p95 {m.solve_ms_p95:.2f} ms")
    if math.isfinite(m.realtime_factor):
        parts.append(f"{m.realtime_factor:.0f}× real time")
    sub = "   ·   ".join(parts)
    if scenario.description:
        lines = textwrap.wrap(scenario.description, DESCRIPTION_WIDTH,
                              max_lines=DESCRIPTION_LINES, placeholder=" …")
        sub = "\n".join([*lines, sub])
    return head, sub


def plot_encounter(result, path=None) -> Figure:
    """The encounter figure of ``result``; written as PNG (dpi 130) to ``path`` if given."""
    with matplotlib.rc_context(STYLE):
        closest = _closest(result)
        view = _volume_view(result)
        inner = (view.volume.horizontal_m if view.shaped
                 else result.scenario.supervisor.safety_radius)
        map_height, limits = _fit_aspect(_map_limits(result, closest, inner),
                                         width=MAP_WIDTH, min_height=3.2, max_height=7.0)
        heights = [map_height, 3.0, 1.7, 0.42, 1.8]
        # a bare Figure on an Agg canvas: no pyplot, no global backend switch, no display
        fig = Figure(figsize=(FIG_WIDTH, sum(heights) + 2.8), layout="constrained")
        FigureCanvasAgg(fig)
        grid = fig.add_gridspec(5, 1, height_ratios=heights)
        ax_map = fig.add_subplot(grid[0])
        ax_dist = fig.add_subplot(grid[1])
        ax_volume = fig.add_subplot(grid[2], sharex=ax_dist)
        ax_mode = fig.add_subplot(grid[3], sharex=ax_dist)
        ax_alt = fig.add_subplot(grid[4], sharex=ax_dist)
        ax_map.set_label("map")
        ax_dist.set_label("distance")
        ax_volume.set_label("volume")
        ax_mode.set_label("mode")
        ax_alt.set_label("altitude")

        _draw_map(ax_map, result, closest, limits, view)
        _draw_distance(ax_dist, result, closest, view)
        _draw_volume(ax_volume, result, view)
        _draw_modes(ax_mode, result)
        _draw_altitude(ax_alt, result)
        time = np.asarray(result.time)
        ax_dist.set_xlim(float(time[0]), float(time[-1]) if time[-1] > time[0] else 1.0)

        head, sub = _title(result, view)
        ax_map.set_title("(a) top-down view", loc="left")
        ax_dist.set_title("(b) distance to each bogey", loc="left")
        ax_volume.set_title(f"(c) {view.volume.name} volume margin max(ρ/R, |Δz|/H): below 1 "
                            "is inside", loc="left", fontsize=10)
        ax_mode.set_title("(d) supervisor mode", loc="left", fontsize=10)
        ax_alt.set_title("(e) altitude and route deviation", loc="left", fontsize=10)
        collision = bool(result.metrics.collision)
        fig.suptitle(head, fontsize=14.5, fontweight="bold",
                     color=COLOR_COLLISION if collision else "black")
        ax_map.set_title(sub, loc="right", fontsize=9, fontweight="normal", color="0.3")
        if path is not None:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(path, dpi=DPI, format="png")
    return fig
