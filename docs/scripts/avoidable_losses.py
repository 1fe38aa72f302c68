"""Where a campaign's avoidable volume losses were lost: from the planner's own state.

The campaign's oracle (``oracle_*`` columns) judges an encounter from the *unequipped*
flight: the best escape a perfectly informed host could fly from the first detection.
With several intruders that host flies its own escapes (``sequential_escape_oracle``),
so by the time the next intruder appears it may be far from where the planner was.
This script re-flies every equipped sNMAC (``within_snmac_on``) the oracle called
avoidable and asks two further questions:

1. **From the flown state.** For each intruder that entered the volume in the equipped
   flight (in continuous time), the single-intruder oracle (``escape_oracle``,
   perfect knowledge of that intruder, the closed loop's reaction delay) started from
   the equipped flight's own planning state in the period it first came within sensor
   range. A loss for which the search finds no escape from there was, by this lower
   bound, decided before the planner could see that intruder; for those, the flight's own
   margin (at the recorded samples) is compared with the search's best one from the same
   state.
2. **Rule by rule** (several intruders). The sequential oracle reports the best of its
   rules (``SUFFICIENCY``); here each rule is flown alone.
3. **With a perfect sensor.** The equipped flight flown again with the sensor's noise at
   0 and its detection probability at 1 (the same encounter otherwise), judged in
   continuous time: a loss that stays is not the sensing's doing.

    PYTHONPATH=src python docs/scripts/avoidable_losses.py results/campaign [--list]

It prints the counts (and with ``--list`` one line per encounter). The volume is the
sNMAC cylinder unless ``--volume H,V`` [m] says otherwise (the campaign's ``--nmac``).
"""

import sys

import numpy as np

from evade.campaign.daa_metrics import sensor_reach
from evade.campaign.runner import scenario_for_encounter
from evade.campaign.store import read_parquet, results_file
from evade.sim import simulate
from evade.sim.oracle import SUFFICIENCY, escape_oracle, sequential_escape_oracle
from evade.sim.separation import cylinder_entry
from evade.vehicles.presets import vehicle_profile


def _margin(host, intruder, radius, half_height):
    """The cylinder margin ``max(rho / R, |dz| / H)`` at each sample (< 1: inside; the
    entry itself is tested in continuous time, :func:`cylinder_entry`)."""
    offset = intruder - host
    return np.maximum(np.hypot(offset[:, 0], offset[:, 1]) / radius,
                      np.abs(offset[:, 2]) / half_height)


def main(argv):
    folder = argv[0]
    listing = "--list" in argv
    radius, half_height = 15.24, 4.572
    if "--volume" in argv:
        radius, half_height = (float(v) for v in argv[argv.index("--volume") + 1].split(","))
    table = read_parquet(results_file(folder), columns=[
        "seed", "n_bogeys", "within_snmac_on", "oracle_escapes_volume"]).to_pandas()
    losses = table[table.within_snmac_on & (table.oracle_escapes_volume == True)]  # noqa: E712
    counts = {"one intruder": [0, 0, 0], "several intruders": [0, 0, 0]}
    still_lost_with_perfect_sensor = {"one intruder": 0, "several intruders": 0}
    rules = np.zeros(len(SUFFICIENCY), dtype=int)
    several = 0
    shares = []
    for _, row in losses.iterrows():
        scenario = scenario_for_encounter(folder, int(row.seed))
        flown = simulate(scenario)
        sensor_range, delay = sensor_reach(scenario)
        model = vehicle_profile(scenario.host.vehicle).planning_model(dt=scenario.planner.dt)
        common = dict(volume=(radius, half_height), collision_radius=scenario.collision_radius,
                      reaction_delay_s=delay)
        margins = []
        for j in range(flown.bogey_position.shape[1]):
            intruder = flown.bogey_position[:, j]
            if not cylinder_entry(flown.time, flown.host_position, intruder[:, None],
                                  radius, half_height)[0]:
                continue
            achieved = _margin(flown.host_position, intruder, radius, half_height).min()
            seen = np.flatnonzero(np.linalg.norm(intruder - flown.host_position, axis=1)
                                  <= sensor_range)
            k = int(seen[0])
            result = escape_oracle(model, flown.measured[k], flown.time[k:], intruder[k:],
                                   **common)
            margins.append((j, float(flown.time[k]), result.best_volume_margin, achieved))
        kind = "one intruder" if row.n_bogeys == 1 else "several intruders"
        ideal = simulate(scenario.model_copy(update={"sensor": scenario.sensor.model_copy(
            update={"noise_std": 0.0, "detection_probability": 1.0})}))
        still_lost = cylinder_entry(ideal.time, ideal.host_position, ideal.bogey_position,
                                    radius, half_height)[0]
        still_lost_with_perfect_sensor[kind] += bool(still_lost)
        if not margins:
            counts[kind][2] += 1  # no single intruder's entry found: not judged here
        elif all(m >= 1.0 for _, _, m, _ in margins):
            counts[kind][0] += 1
        else:
            counts[kind][1] += 1
            # how close the flight came to the best margin from its own state
            shares.extend(a / m for _, _, m, a in margins if m < 1.0)
        line = ", ".join(f"intruder {j} seen at {t:.2f} s: best {m:.2f}, flown {a:.2f}"
                         for j, t, m, a in margins)
        if row.n_bogeys > 1:
            several += 1
            unequipped = simulate(scenario.model_copy(update={"avoidance": False}))
            positions = unequipped.bogey_position
            distance = np.linalg.norm(positions - unequipped.host_position[:, None],
                                      axis=2).min(axis=1)
            k = int(np.flatnonzero(distance <= sensor_range)[0])
            alone = []
            for i, factor in enumerate(SUFFICIENCY):
                result = sequential_escape_oracle(
                    model, unequipped.measured[k], unequipped.time[k:], positions[k:],
                    sensor_range, sufficiency=(factor,), **common)
                rules[i] += bool(result.escapes_volume)
                alone.append(f"{result.best_volume_margin:.2f}")
            line += "; rules alone: " + " ".join(alone)
        line += "; perfect sensor: " + ("lost" if still_lost else "clear")
        if listing:
            print(f"{int(row.seed)} ({kind}): margin from the flown state {line}")
    print(f"{len(losses)} avoidable volume losses in {folder}")
    for kind, (clear, lost, unjudged) in counts.items():
        print(f"  {kind}: the search clears the volume from the flown state {clear}, "
              f"finds no escape {lost}"
              + (f", not judged {unjudged}" if unjudged else ""))
    if shares:
        print(f"  where not: flown margin / best margin from the flown state, median "
              f"{np.median(shares):.3f} (min {np.min(shares):.3f}, {len(shares)} intruders)")
    for kind, lost in still_lost_with_perfect_sensor.items():
        total = sum(counts[kind])
        if total:
            print(f"  {kind}, with a perfect sensor (noise 0, detection probability 1): "
                  f"{lost} of {total} still lost")
    if several:
        named = ", ".join(f"f = {f:g}: {n}" for f, n in zip(SUFFICIENCY, rules, strict=True))
        print(f"  several intruders, escaped by each rule alone (of {several}): {named}")


if __name__ == "__main__":
    main(sys.argv[1:])
