"""Behaviour profiles: the paper's planner, and the one built for the field's thresholds.

A scenario names its profile (``profile = "paper" | "daa" | "daa-local"``); every setting the
profile decides and the scenario leaves unset takes the profile's value.

``paper``
    The algorithm as the paper describes it, unchanged: the proximity penalty
    of eq. (8) with ``G = I`` around each predicted position, the mode
    supervisor's sigma_c = 50 m / sigma_a = 10 m (distance only), the
    right-of-way tie-break acting laterally, on any track. ``evade reproduce``
    flies it, so the paper's figures and table do not change.
``daa`` (the default)
    Built to be judged where detect-and-avoid is judged, at the small-UAS NMAC
    cylinder (15.24 m / 4.57 m), not only at a 5 m collision:

    * the penalty is shaped to the protected volume grown by a margin (a
      rounded cylinder, ``volume_margin``), so a few metres of climb count as
      much as tens of metres sideways, as the cylinder says they should;
    * the collision sphere is added to that penalty (``sphere_weight`` = 0.1 of
      eq. (8) with G = I): the cylinder's flat lid gives no reason to move
      sideways near its axis, so an escape by climb or descent alone left a
      near head-on intruder 0.8-1.6 m to the side and 4.7-4.8 m off vertically, clear of
      the cylinder's half-height but inside the 5 m collision sphere;
    * the volume around each prediction grows with the prediction's
      uncertainty (``inflation`` = 0.25 sigmas of the track's position covariance
      propagated over the horizon, DAIDALUS's sensor-uncertainty mitigation),
      so a young track is given a wider berth rather than a confident side;
    * alerting is time-based as well as distance-based: EVASION starts when the
      plan is predicted to enter the grown volume within ``alert_time_s``, or
      within sigma_c; the critical gain (``critical_gain_factor`` = 8, the
      paper's 3) acts when the plan enters it;
    * a co-altitude tie is broken vertically as well as laterally, in the sense
      that leaves more vertical separation at the closest approach when held at
      the vehicle's climb or descent limit from its present vertical speed (the
      climb on a draw; descent only with room over the floor:
      :func:`evade.supervisor.vertical_escape_sense`), and the tie latches only
      on a settled track (``settle_detections`` detections, velocity sigma below
      ``settle_velocity_std``) and lets go when the latched geometry no longer
      holds (the intruder's predicted pass clears the course line by more than
      ``tie_release_m``);
    * a new track's vertical velocity starts at a 1 m/s sigma, not the
      horizontal 20 m/s (``track_vertical_velocity_std``): aircraft climb and
      descend far slower than they fly, and most fly level. With the horizontal
      prior a young track's vertical velocity follows its first two noisy fixes
      (with 0.25 m of laser noise their difference over 40 ms is uncertain by
      9 m/s), the planner's vertical sense flips with the noise, and the
      volume grown by the track's vertical uncertainty (``inflation``) is so
      tall that climbing buys nothing in the little warning a 50 m sensor gives.
      At 1 m/s the fixes outweigh the prior after about half a second (the
      slope of 12 laser fixes is then known to 0.5 m/s), so a climbing intruder
      is still learned early;
    * EVASION weighs vertical and horizontal route deviation alike, so the
      planner climbs or descends wherever that buys separation;
    * the escape seeds of :mod:`evade.strategies.mpc` (``escape_directions = 8``):
      while the plan enters the volume, the solver starts from the cheapest of the
      shifted plan and full-authority escapes (8 horizontal directions or none,
      each with full climb, level or full descent), since eq. (4) is not convex and
      a local solver keeps the side and sense its previous plan leaned into;
    * once a climbing or descending seed has won, the seeds keep that vertical sense
      until the plan leaves the volume (``keep_escape_sense``), as TCAS II keeps an
      advisory's sense: a young track's prediction moves from one period to the next,
      and a sense chosen afresh each period made the host climb and descend in turn.
      An intruder tracked after the sense was chosen frees the choice for the rest of
      the episode, since the sense was not chosen against it (docs/campaigns.md);
    * course following measures the plan against a reference that starts where the
      plan starts (``reference_from = "plan"``, NORMAL mode only): each plan starts
      from the previous plan's prediction, and a reference re-anchored at the
      measured position moved by the tracking error every period. In a steady wind
      the solver then re-solved a plan that was already optimal (4 iterations per
      NORMAL period, now about 0.5), and the vehicle fell off its schedule along the
      route, so a campaign's unequipped flights missed their sampled encounter
      geometry (median error of the single-bogey miss distance 0.14 m, 90th
      percentile 0.85 m, on the harsh distribution's seeds 1-4; now 0.03 m and
      0.15 m). An evasion keeps the measured position. ``paper`` keeps it throughout.

    ``planner.horizontal_only`` still restricts it to the horizontal plane (the
    flight test's safety measure).

``daa-local``
    ``daa`` without the escape seeds (``escape_directions = 0``): the local solver
    from the shifted plan only, as ``daa`` was before 2026-12-22 (the seeds were
    the experimental ``daa-escape`` profile from 2026-12-21). About 1.2-1.4 times
    the campaign throughput, with more sNMACs (README, campaign section).

Why ``daa`` is the default: with the paper's settings the planner aims at
sigma_a = 10 m, inside the sNMAC's 15.24 m radius, and escapes almost only
sideways; the campaign's sNMAC risk ratio is then 0.44. The README's campaign
section shows both profiles on the same encounters.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ConfigError, unknown_name


@dataclass(frozen=True)
class Profile:
    """The settings a profile decides (module doc). SI units."""

    name: str
    description: str
    volume_shaped: bool  # eq. (8) shaped to the protected volume (else the paper's G)
    volume_margin: float  # the planner keeps intruders outside the volume x (1 + margin)
    volume_power: float  # rounding exponent of the cylinder (cost.py)
    inflation: float  # sigmas of prediction uncertainty added to the volume
    alert_time_s: float  # s, alert when the grown volume is entered this soon (0: off)
    vertical_tie: bool  # break a co-altitude tie vertically too
    settle_detections: int  # detections before a track may latch a tie (0: any)
    settle_velocity_std: float  # m/s, velocity 1-sigma below which a track is settled
    tie_release_m: float  # m, release a latch whose intruder clears the course by this
    tie_climb: float  # m/s, the vertical seed of the warm start in a vertical tie
    tie_vertical_offset: float  # m, downward displacement of a vertically tied prediction
    evasion_position: tuple  # EVASION position weights (x, y, z) [1/m^2]
    critical_gain_factor: float  # proximity gain multiplier when the plan enters the volume
    escape_directions: int  # horizontal directions of the escape seeds (0: no seeding)
    # m/s, vertical velocity sigma of a new track (None: the horizontal one's)
    track_vertical_velocity_std: float | None = None
    # where the course reference starts: "position" (the measured position) or "plan"
    reference_from: str = "position"
    # weight of the collision sphere added to the volume-shaped penalty (cost.py)
    sphere_weight: float = 0.0
    # the escape seeds keep the vertical sense they chose through a critical episode
    keep_escape_sense: bool = False


PROFILES: dict[str, Profile] = {
    "paper": Profile(
        name="paper", description="the paper's planner (sigma_a = 10 m, eq. 8 with G = I, "
                                  "lateral right-of-way rule)",
        volume_shaped=False, volume_margin=0.0, volume_power=1.0, inflation=0.0,
        alert_time_s=0.0, vertical_tie=False, settle_detections=0, settle_velocity_std=0.0,
        tie_release_m=0.0, tie_climb=0.0, tie_vertical_offset=0.0,
        evasion_position=(0.05, 0.05, 0.2), critical_gain_factor=3.0, escape_directions=0),
    "daa": Profile(
        name="daa", description="built for the sNMAC cylinder: volume-shaped penalty, "
                                "uncertainty inflation, time-based alerting, vertical "
                                "tie-break on settled tracks, escape seeds",
        volume_shaped=True, volume_margin=0.35, volume_power=2.0, inflation=0.25,
        alert_time_s=8.0, vertical_tie=True, settle_detections=8, settle_velocity_std=1.5,
        tie_release_m=4.0, tie_climb=3.0, tie_vertical_offset=2.0,
        evasion_position=(0.05, 0.05, 0.05), critical_gain_factor=8.0, escape_directions=8,
        track_vertical_velocity_std=1.0, reference_from="plan", sphere_weight=0.1,
        keep_escape_sense=True),
}
PROFILES["daa-local"] = Profile(**{
    **PROFILES["daa"].__dict__, "name": "daa-local", "escape_directions": 0,
    "description": "daa without the MPC's escape seeds (the local solver from the shifted "
                   "plan only)"})
"""The profiles by name (module doc)."""

DEFAULT_PROFILE = "daa"


def get_profile(name: str) -> Profile:
    """The profile ``name`` (ConfigError naming the known ones otherwise)."""
    if name not in PROFILES:
        raise ConfigError("profile", unknown_name("profile", name, PROFILES))
    return PROFILES[name]


def resolve(scenario) -> dict:
    """The concrete settings of ``scenario``'s profile: each profile-decided field the
    scenario leaves None takes the profile's value. Keys: the :class:`Profile` fields
    plus ``volume`` (the :class:`~evade.volumes.ProtectedVolume`) and ``grown`` (the
    volume the planner keeps clear, x (1 + margin))."""
    from .volumes import protected_volume

    profile = get_profile(scenario.profile)
    values = {name: getattr(profile, name) for name in Profile.__dataclass_fields__}
    planner, supervisor = scenario.planner, scenario.supervisor
    for name, value in (("volume_margin", planner.volume_margin),
                        ("volume_power", planner.volume_power),
                        ("inflation", planner.inflation),
                        ("sphere_weight", planner.sphere_weight),
                        ("escape_directions", planner.escape_directions),
                        ("keep_escape_sense", planner.keep_escape_sense),
                        ("reference_from", planner.reference_from),
                        ("track_vertical_velocity_std",
                         scenario.sensor.track_vertical_velocity_std),
                        ("alert_time_s", supervisor.alert_time_s),
                        ("critical_gain_factor", supervisor.critical_gain_factor),
                        ("vertical_tie", supervisor.vertical_tie),
                        ("settle_detections", supervisor.settle_detections),
                        ("settle_velocity_std", supervisor.settle_velocity_std),
                        ("tie_release_m", supervisor.tie_release_m)):
        if value is not None:
            values[name] = value
    volume = protected_volume(scenario.volume)
    values["volume"] = volume
    values["grown"] = volume.grown(values["volume_margin"])
    return values
