"""Campaign aggregates: collision rate, risk ratio and LoWC ratio with bootstrap intervals.

Definitions (``../shared/REFERENCE.md``, "How the field measures a DAA system"),
over the encounters whose ``status`` is ``"ok"`` (error rows are counted, not
used):

* **risk ratio** = P(NMAC | equipped) / P(NMAC | unequipped), equipped = the
  ``_on`` run, unequipped = the ``_off`` run of the same encounter;
* **induced share**: NMACs that happen only with the system on (NMAC on and
  not off), as a fraction of the equipped NMACs;
* **LoWC ratio**: the same with loss of well clear;
* **alert rate**: fraction of encounters with at least one evasion-mode
  activation (the system's "alert");
* deviation: the per-encounter maximum deviation from the course (on run),
  its mean and 95th percentile;
* ``by_motion_kind``: when the rows fly more than one motion kind (a
  ``manoeuvring`` campaign: ``straight``, ``turn``, ``climb``, ``turn+climb``,
  ``mixed``), the main aggregates (:data:`MOTION_SUMMARY_KEYS`) per kind
  (:func:`motion_kinds`);
* ``by_sensor_profile``: when the rows fly more than one sensor profile (the
  ``harsh`` distribution samples the laser or the vision sensor per encounter), the
  main aggregates and issue 6's target figures (:data:`SENSOR_SUMMARY_KEYS`) per
  profile, from the ``sensor_profile`` column: a sensor's range sets the warning
  time, so a mixed campaign's overall ratio hides what each sensor allows.

Bootstrap 95 % intervals resample the encounters with replacement
(``n_bootstrap`` = 2000 resamples, fixed seed 0, so the interval is
reproducible). Each encounter contributes a pair (NMAC on, NMAC off); a
resample is drawn as multinomial counts of the four pair categories with the
observed frequencies, which is exactly resampling the encounters and costs
O(n_bootstrap) whatever the campaign size. The interval is the percentile
interval (numpy ``inverted_cdf`` quantiles, no interpolation, so that an
infinite resample ratio stays well defined).

Zero counts: with no unequipped NMAC the ratio is not estimable: ``risk_ratio``
is None and ``risk_ratio_note`` says why (the resample ratios are infinite or
undefined). With no equipped NMAC but some unequipped ones the ratio is 0 and
the percentile interval collapses to [0, 0]; the note then also gives a
rule-of-three upper bound (3 / n) / P(NMAC | unequipped). Encounter weights:
the sampler draws from the distribution itself, so every encounter weighs 1.
"""

from __future__ import annotations

import math

import numpy as np

from .daa_metrics import THRESHOLDS, volume_efficiency

N_BOOTSTRAP = 2000
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95


def ratio_with_interval(on, off, *, n_bootstrap: int = N_BOOTSTRAP,
                        seed: int = BOOTSTRAP_SEED, confidence: float = CONFIDENCE) -> dict:
    """P(on) / P(off) over paired boolean outcomes, with a bootstrap interval.

    Returns ``ratio`` (None when not estimable), ``ci`` ([lo, hi] or None),
    ``equipped`` / ``unequipped`` counts, ``induced`` (on and not off),
    ``resolved`` (off and not on), ``induced_share`` (None without equipped
    events) and ``note``.
    """
    on = np.asarray(on, dtype=bool)
    off = np.asarray(off, dtype=bool)
    n = int(on.size)
    counts = np.array([np.sum(on & off), np.sum(on & ~off), np.sum(~on & off),
                       np.sum(~on & ~off)], dtype=np.int64)  # both, only on, only off, none
    equipped = int(counts[0] + counts[1])
    unequipped = int(counts[0] + counts[2])
    out = {"n": n, "equipped": equipped, "unequipped": unequipped,
           "induced": int(counts[1]), "resolved": int(counts[2]),
           "induced_share": (counts[1] / equipped) if equipped else None,
           "ratio": None, "ci": None, "note": ""}
    if n == 0:
        out["note"] = "no encounters"
        return out
    if unequipped == 0:
        out["note"] = ("not estimable: no event without avoidance" if equipped == 0 else
                       "not estimable: events only with avoidance on (ratio infinite)")
        return out
    out["ratio"] = equipped / unequipped
    rng = np.random.default_rng(seed)
    draws = rng.multinomial(n, counts / n, size=int(n_bootstrap))
    numerator = draws[:, 0] + draws[:, 1]
    denominator = draws[:, 0] + draws[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = numerator / denominator
    ratios = ratios[~np.isnan(ratios)]  # 0/0 resamples carry no information on the ratio
    alpha = (1.0 - confidence) / 2.0
    if ratios.size:
        lo, hi = np.quantile(ratios, [alpha, 1.0 - alpha], method="inverted_cdf")
        out["ci"] = [float(lo), float(hi)]
    if equipped == 0:
        bound = (3.0 / n) / (unequipped / n)
        out["note"] = (f"no event with avoidance on: the percentile interval collapses to "
                       f"[0, 0]; rule-of-three upper bound {bound:.3g}")
    return out


def _flag(frame, column):
    if column not in frame.columns:
        return None
    return frame[column].fillna(False).astype(bool).to_numpy()


def _num(frame, column):
    if column not in frame.columns:
        return np.array([])
    values = frame[column].to_numpy(dtype=float, na_value=np.nan)
    return values[np.isfinite(values)]


def _stat(values, fn):
    return float(fn(values)) if values.size else None


def _count(values) -> int | None:
    return int(np.sum(values)) if values is not None else None


def aggregate(table, *, wall_s: float | None = None, n_bootstrap: int = N_BOOTSTRAP,
              seed: int = BOOTSTRAP_SEED, confidence: float = CONFIDENCE,
              equipped: str = "_on", unequipped: str = "_off") -> dict:
    """The campaign's aggregates from its results table (pandas DataFrame).

    ``wall_s``: wall time that flew every row of the table; when given,
    ``encounter_steps_per_s`` (avoidance-on steps per wall second) and
    ``total_steps_per_s`` (on + off) are computed from it. ``equipped`` and
    ``unequipped``: the column suffixes of the two flights compared (a strategy
    comparison passes ``"_<strategy>"`` and ``"_none"``).
    """
    on_, off_ = equipped, unequipped
    import pandas as pd

    frame = table if isinstance(table, pd.DataFrame) else pd.DataFrame(table)
    total = len(frame)
    if "status" in frame.columns:
        failed = frame[frame["status"] != "ok"]
        frame = frame[frame["status"] == "ok"]
    else:
        failed = frame.iloc[0:0]
    n = len(frame)
    out: dict = {"n": n, "n_total": total, "errors": len(failed),
                 "error_seeds": [int(s) for s in failed["seed"]] if "seed" in failed else []}
    col_on, col_off = _flag(frame, f"collision{on_}"), _flag(frame, f"collision{off_}")
    out["collisions"] = _count(col_on)
    out["collisions_equipped"] = out["collisions"]
    out["collisions_unequipped"] = _count(col_off)
    out["induced_collisions"] = (int(np.sum(col_on & ~col_off))
                                 if col_on is not None and col_off is not None else None)
    out.update(_oracle_classification(frame, on_, off_))
    out["collision_rate"] = out["collisions"] / n if n and col_on is not None else None
    out["collision_rate_unequipped"] = (out["collisions_unequipped"] / n
                                        if n and col_off is not None else None)
    kw = {"n_bootstrap": n_bootstrap, "seed": seed, "confidence": confidence}
    for prefix, label in (("nmac", "nmac"), ("lowc", "lowc")):
        on, off = _flag(frame, f"{prefix}{on_}"), _flag(frame, f"{prefix}{off_}")
        if on is None or off is None:
            continue
        r = ratio_with_interval(on, off, **kw)
        ratio_key = "risk_ratio" if prefix == "nmac" else "lowc_ratio"
        out[f"{label}_equipped"] = r["equipped"]
        out[f"{label}_unequipped"] = r["unequipped"]
        out[f"p_{label}_equipped"] = r["equipped"] / n if n else None
        out[f"p_{label}_unequipped"] = r["unequipped"] / n if n else None
        out[ratio_key] = r["ratio"]
        out[f"{ratio_key}_ci"] = r["ci"]
        out[f"{ratio_key}_note"] = r["note"]
        out[f"{label}_induced"] = r["induced"]
        out[f"{label}_resolved"] = r["resolved"]
        out[f"{label}_induced_share"] = r["induced_share"]
    out["induced_share"] = out.get("nmac_induced_share")
    out["by_threshold"] = {}
    for name, threshold in THRESHOLDS.items():
        on, off = _flag(frame, f"within_{name}{on_}"), _flag(frame, f"within_{name}{off_}")
        if on is None or off is None:
            continue
        r = ratio_with_interval(on, off, **kw)
        out["by_threshold"][name] = {
            "horizontal_m": threshold.horizontal_m, "vertical_m": threshold.vertical_m,
            "equipped": r["equipped"], "unequipped": r["unequipped"], "ratio": r["ratio"],
            "ci": r["ci"], "induced_share": r["induced_share"], "note": r["note"]}
    alerts = _num(frame, f"evasion_activations{on_}")
    out["alert_rate"] = float(np.mean(alerts > 0)) if alerts.size else None
    out["alerts_unequipped"] = (int(np.sum(_num(frame, f"evasion_activations{off_}") > 0))
                                if f"evasion_activations{off_}" in frame.columns else None)
    deviation = _num(frame, f"max_deviation_m{on_}")
    out["deviation_mean_m"] = _stat(deviation, np.mean)
    out["deviation_median_m"] = _stat(deviation, np.median)
    out["deviation_p95_m"] = _stat(deviation, lambda v: np.percentile(v, 95))
    out["control_effort_mean"] = _stat(_num(frame, f"control_effort{on_}"), np.mean)
    out["strategy_us_per_step"] = _stat(_num(frame, f"strategy_us_mean{on_}"), np.median)
    out["deadline_misses"] = int(_num(frame, f"deadline_misses{on_}").sum())
    out["fallbacks"] = int(_num(frame, f"fallbacks{on_}").sum())
    out["deviation_max_m"] = _stat(deviation, np.max)
    out["rms_deviation_mean_m"] = _stat(_num(frame, f"rms_deviation_m{on_}"), np.mean)
    rejoined = _flag(frame, f"rejoined{on_}")
    out["rejoin_rate"] = float(np.mean(rejoined)) if rejoined is not None and n else None
    out["rejoin_time_median_s"] = _stat(_num(frame, f"rejoin_time_s{on_}"), np.median)
    out["min_separation_median_on_m"] = _stat(_num(frame, f"min_separation_m{on_}"), np.median)
    out["min_separation_median_off_m"] = _stat(_num(frame, f"min_separation_m{off_}"), np.median)
    out["min_separation_min_on_m"] = _stat(_num(frame, f"min_separation_m{on_}"), np.min)
    out["solve_ms_median"] = _stat(_num(frame, f"solve_ms_median{on_}"), np.median)
    out["solve_ms_p95"] = _stat(_num(frame, f"solve_ms_p95{on_}"), lambda v: np.percentile(v, 95))
    out["solve_ms_max"] = _stat(_num(frame, f"solve_ms_max{on_}"), np.max)
    steps_on = _num(frame, f"steps{on_}")
    steps_off = _num(frame, f"steps{off_}")
    out[f"steps{on_}"] = int(steps_on.sum()) if steps_on.size else 0
    out[f"steps{off_}"] = int(steps_off.sum()) if steps_off.size else 0
    if wall_s is not None and wall_s > 0:
        out["wall_s"] = float(wall_s)
        out["encounter_steps_per_s"] = out[f"steps{on_}"] / wall_s
        out["total_steps_per_s"] = (out[f"steps{on_}"] + out[f"steps{off_}"]) / wall_s
    else:
        out.setdefault("encounter_steps_per_s", None)
        out.setdefault("total_steps_per_s", None)
    def split_by(labels, keys) -> dict:
        """The aggregates ``keys`` of each label's rows (labels: a Series over ``frame``)."""
        return {str(label): _summary(aggregate(frame[labels == label], n_bootstrap=n_bootstrap,
                                               seed=seed, confidence=confidence,
                                               equipped=on_, unequipped=off_), keys)
                for label in sorted(labels.dropna().unique())}

    kinds = motion_kinds(frame)
    if kinds is not None and kinds.nunique() > 1:  # additive: only when traffic manoeuvres
        out["by_motion_kind"] = split_by(kinds, MOTION_SUMMARY_KEYS)
    if "sensor_profile" in frame.columns and frame["sensor_profile"].nunique() > 1:
        out["by_sensor_profile"] = split_by(frame["sensor_profile"], SENSOR_SUMMARY_KEYS)
    return out


MOTION_SUMMARY_KEYS = (
    "n", "collisions_equipped", "collisions_unequipped", "nmac_equipped", "nmac_unequipped",
    "risk_ratio", "risk_ratio_ci", "lowc_equipped", "lowc_unequipped", "lowc_ratio",
    "lowc_ratio_ci", "alert_rate", "deviation_mean_m", "deviation_p95_m",
    "min_separation_median_on_m", "min_separation_median_off_m")
"""The aggregates given per motion kind (``by_motion_kind``)."""


SENSOR_SUMMARY_KEYS = MOTION_SUMMARY_KEYS + (
    "collision_rate", "induced_collisions", "avoidable_collisions", "unavoidable_collisions",
    "avoidable_volume_losses", "unavoidable_volume_losses", "efficiency_median",
    "volume_efficiency_median", "deviation_median_m", "rejoin_rate")
"""The aggregates given per sensor profile (``by_sensor_profile``)."""


def _summary(agg: dict, keys) -> dict:
    return {key: agg.get(key) for key in keys}


def motion_kinds(frame):
    """The motion kind of every row (pandas Series), or None when the table cannot tell.

    From the ``motion_kind`` column when present; else from each row's
    ``scenario_json`` (:func:`evade.campaign.distribution.encounter_motion_kind`), so a
    results table whose schema has no motion column still splits.
    """
    import json

    import pandas as pd

    if "motion_kind" in frame.columns and frame["motion_kind"].notna().all():
        return frame["motion_kind"].astype(str)
    if "scenario_json" not in frame.columns or not len(frame):
        return None

    def kind_of(text) -> str | None:
        if not isinstance(text, str):
            return None
        bogeys = json.loads(text).get("bogeys") or []
        kinds = set()
        for bogey in bogeys:
            segments = {m.get("kind") for m in bogey.get("motion") or []} - {"straight"}
            kinds.add("+".join(k for k in ("turn", "climb", "speed_change", "waypoints",
                                           "recorded") if k in segments) or "straight")
        kinds.discard("straight")
        if not kinds:
            return "straight"
        return kinds.pop() if len(kinds) == 1 else "mixed"

    values = pd.Series([kind_of(t) for t in frame["scenario_json"]], index=frame.index)
    return None if values.isna().any() else values


def _oracle_classification(frame, on_: str, off_: str) -> dict:
    """Collisions and volume losses split by what the escape oracle says physics allowed.

    Over the encounters the oracle could judge (an intruder seen by the sensor,
    one rotorcraft host): a collision (or a loss of the protected volume, the ``nmac``
    cylinder) is *avoidable* when the oracle escapes it and *unavoidable*
    otherwise; *induced* when the unequipped flight kept clear of it.
    ``efficiency`` per encounter = min(achieved, R) / min(oracle, R) with the
    minimum 3-D separations and R the volume's radius (1 = as good as physics
    allows, capped where both clear the radius); ``volume_efficiency`` the same in
    cylinder margins (:func:`evade.campaign.daa_metrics.volume_efficiency`: 1 for every
    flight that keeps the volume clear, vertically too), from the rows'
    ``nmac_margin`` (None for results written before that column).
    """
    judged = frame["oracle_escapes_collision"].notna() if "oracle_escapes_collision" in \
        frame.columns else None
    out = {"oracle_judged": 0, "avoidable_collisions": None, "unavoidable_collisions": None,
           "avoidable_volume_losses": None, "unavoidable_volume_losses": None,
           "induced_volume_losses": None, "efficiency_median": None, "efficiency_p10": None,
           "volume_efficiency_median": None, "volume_efficiency_p10": None}
    col_on = _flag(frame, f"collision{on_}")
    nmac_on, nmac_off = _flag(frame, f"nmac{on_}"), _flag(frame, f"nmac{off_}")
    if nmac_on is not None and nmac_off is not None:
        out["induced_volume_losses"] = int(np.sum(nmac_on & ~nmac_off))
    if judged is None or col_on is None or nmac_on is None:
        return out
    judged = judged.to_numpy(dtype=bool)
    escapes_collision = _flag(frame, "oracle_escapes_collision")
    escapes_volume = _flag(frame, "oracle_escapes_volume")
    out["oracle_judged"] = int(judged.sum())
    out["avoidable_collisions"] = int(np.sum(col_on & judged & escapes_collision))
    out["unavoidable_collisions"] = int(np.sum(col_on & judged & ~escapes_collision))
    out["avoidable_volume_losses"] = int(np.sum(nmac_on & judged & escapes_volume))
    out["unavoidable_volume_losses"] = int(np.sum(nmac_on & judged & ~escapes_volume))
    radius = None
    if "oracle_min_separation_m" in frame.columns and f"min_separation_m{on_}" in frame.columns:
        achieved = frame[f"min_separation_m{on_}"].to_numpy(dtype=float, na_value=np.nan)
        best = frame["oracle_min_separation_m"].to_numpy(dtype=float, na_value=np.nan)
        radius = _volume_radius(frame)
        with np.errstate(divide="ignore", invalid="ignore"):
            efficiency = np.minimum(achieved, radius) / np.minimum(best, radius)
        efficiency = efficiency[judged & np.isfinite(efficiency)]
        if efficiency.size:
            out["efficiency_median"] = float(np.median(efficiency))
            out["efficiency_p10"] = float(np.percentile(efficiency, 10))
    if "oracle_volume_margin" in frame.columns and f"nmac_margin{on_}" in frame.columns:
        efficiency = volume_efficiency(
            frame[f"nmac_margin{on_}"].to_numpy(dtype=float, na_value=np.nan),
            frame["oracle_volume_margin"].to_numpy(dtype=float, na_value=np.nan))
        efficiency = efficiency[judged & np.isfinite(efficiency)]
        if efficiency.size:
            out["volume_efficiency_median"] = float(np.median(efficiency))
            out["volume_efficiency_p10"] = float(np.percentile(efficiency, 10))
    return out


def _volume_radius(frame) -> float:
    """The horizontal radius of the campaign's protected (nmac) volume [m]."""
    return float(frame.attrs.get("nmac_horizontal_m", THRESHOLDS["snmac"].horizontal_m))


def aggregate_by(table, column: str, bins=None, *, n_bootstrap: int = N_BOOTSTRAP,
                 seed: int = BOOTSTRAP_SEED, confidence: float = CONFIDENCE,
                 equipped: str = "_on", unequipped: str = "_off"):
    """One aggregate row per value of ``column`` (or per bin of ``bins`` edges).

    Returns a pandas DataFrame with ``column`` (the value, or the bin's
    interval), ``bin_low`` / ``bin_high`` / ``bin_mid`` when binned, then
    ``n``, collisions, NMAC counts, ``risk_ratio`` and ``risk_ratio_lo`` /
    ``risk_ratio_hi``, the LoWC counterparts, ``alert_rate`` and the
    deviation statistics.
    """
    import pandas as pd

    frame = table if isinstance(table, pd.DataFrame) else pd.DataFrame(table)
    if column not in frame.columns:
        from ..errors import ConfigError

        raise ConfigError("column", f"no column {column!r} in the results")
    if bins is not None:
        edges = np.asarray(bins, dtype=float)
        codes = pd.cut(frame[column].astype(float), edges, include_lowest=True, labels=False)
        grouped = frame.groupby(codes, sort=True, dropna=True)
    else:
        grouped = frame.groupby(column, sort=True, dropna=True)
    rows = []
    for value, group in grouped:
        agg = aggregate(group, n_bootstrap=n_bootstrap, seed=seed, confidence=confidence,
                        equipped=equipped, unequipped=unequipped)
        if bins is not None:
            low, high = float(edges[int(value)]), float(edges[int(value) + 1])
            row = {column: f"[{low:g}, {high:g}]", "bin_low": low, "bin_high": high,
                   "bin_mid": 0.5 * (low + high)}
        else:
            row = {column: value}
        ci = agg.get("risk_ratio_ci") or [math.nan, math.nan]
        lowc_ci = agg.get("lowc_ratio_ci") or [math.nan, math.nan]
        row.update({
            "n": agg["n"], "errors": agg["errors"], "collisions": agg["collisions"],
            "collisions_unequipped": agg["collisions_unequipped"],
            "nmac_equipped": agg.get("nmac_equipped"),
            "nmac_unequipped": agg.get("nmac_unequipped"),
            "risk_ratio": agg.get("risk_ratio"), "risk_ratio_lo": ci[0],
            "risk_ratio_hi": ci[1], "induced_share": agg.get("induced_share"),
            "lowc_equipped": agg.get("lowc_equipped"),
            "lowc_unequipped": agg.get("lowc_unequipped"),
            "lowc_ratio": agg.get("lowc_ratio"), "lowc_ratio_lo": lowc_ci[0],
            "lowc_ratio_hi": lowc_ci[1], "alert_rate": agg.get("alert_rate"),
            "deviation_mean_m": agg.get("deviation_mean_m"),
            "deviation_p95_m": agg.get("deviation_p95_m"),
            "min_separation_median_on_m": agg.get("min_separation_median_on_m"),
        })
        rows.append(row)
    return pd.DataFrame(rows)
