"""Render an ``evade bench --json`` file as the Markdown tables of the README's Benchmark
section: the targets of issue 9 item 4, the equal-accuracy speed-ups, the cold scaling
grid of each configuration with IPOPT's times, and the fitted growth exponents.

    evade bench --json > bench.json
    python docs/scripts/bench_tables.py bench.json

Every figure is read from the file; nothing is measured or computed here but the
formatting (and the median over the problems the file already holds).
"""

from __future__ import annotations

import json
import sys

CONFIGURATIONS = ("gradient", "ddp", "gradient_diagonal", "auto")
HORIZONS = (25, 50, 100, 200, 400, 800)
BOGEYS = (1, 2, 4, 8, 16, 32)


def _row(cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _table(header, rows) -> str:
    lines = [_row(header), _row(["---"] * len(header))]
    lines += [_row(r) for r in rows]
    return "\n".join(lines)


def _ms(value: float) -> str:
    if value >= 100:
        return f"{value:.0f}"
    return f"{value:.2f}"


def _pct(value: float) -> str:
    """A percentage to the digits it needs, with a true minus sign."""
    text = f"{value:.1e}" if abs(value) < 1e-3 else f"{value:.3g}"
    return text.replace("-", "\u2212")


def targets_table(results: dict) -> str:
    """Issue 9 item 4, one column per configuration (bold: met)."""
    t = results["targets"]

    def cell(name, text, key):
        return f"**{text}**" if t[key]["met"][name] else text

    rows = []
    n100 = t["speedup_equal_accuracy_N100"]["measured"]
    rows.append(["N = 100 cold, ≥ 100×"] + [
        cell(c, f"{n100[c]['cold']:.1f}×", "speedup_equal_accuracy_N100")
        for c in CONFIGURATIONS])
    n400 = t["speedup_equal_accuracy_N400"]["measured"]
    rows.append(["N = 400 cold / warm, ≥ 50×"] + [
        cell(c, f"{n400[c]['cold']:.1f}× / {n400[c]['warm']:.1f}×",
             "speedup_equal_accuracy_N400") for c in CONFIGURATIONS])
    growth = t["time_growth_exponent"]["measured"]
    rows.append(["growth from N = 100, B = 1, ≤ N^1.3"] + [
        cell(c, f"N^{growth[c]:.2f}", "time_growth_exponent") for c in CONFIGURATIONS])
    p99 = t["evasion_p99_ms_N100"]["measured"]
    rows.append(["EVASION p99, 1 / 3 bogeys, ≤ 1 ms"] + [
        cell(c, f"{p99[c]['1 bogey']:.2f} / {p99[c]['3 bogeys']:.2f} ms",
             "evasion_p99_ms_N100") for c in CONFIGURATIONS])
    gap = t["closed_loop_cost_gap_pct"]["measured"]
    rows.append(["closed-loop cost gap ≤ 0.1 %, 1 / 3 bogeys"] + [
        cell(c, f"{_pct(gap[c]['1 bogey'])} / {_pct(gap[c]['3 bogeys'])} %",
             "closed_loop_cost_gap_pct") for c in CONFIGURATIONS])
    return _table(["target (issue 9)"] + list(CONFIGURATIONS), rows)


def equal_accuracy_table(results: dict) -> str:
    """Median converged time and speed-up over IPOPT (the smallest over the problems in
    brackets), cold and warm, at N = 100 and N = 400."""
    e = results["speedup_equal_accuracy"]
    rows = []
    for horizon in ("N=100", "N=400"):
        block = e[horizon]
        for start in ("cold", "warm"):
            ipopt = block[f"ipopt_{start}_ms_median"]
            cells = [f"{horizon.replace('N=', 'N = ')}, {start}", f"{ipopt:.1f} ms"]
            for c in CONFIGURATIONS:
                s = block[f"{c}_{start}"]
                cells.append(f"{s['time_ms_median']:.2f} ms, {s['speedup_median']:.1f}× "
                             f"({s['speedup_min']:.0f}×; {s['converged']})")
            rows.append(cells)
    return _table(["problems", "IPOPT median"] + [
        f"{c}: median, speed-up (least; converged)" for c in CONFIGURATIONS], rows)


def scaling_grid(results: dict, solver: str, start: str = "cold") -> str:
    """Converged time per solve [ms] (iterations); ``*`` not converged to 1e-6."""
    cells = {(r["N"], r["B"]): r for r in results["scaling"]["rows"]
             if r["solver"] == solver and r["start"] == start}
    rows = []
    for n in HORIZONS:
        row = [n]
        for b in BOGEYS:
            r = cells.get((n, b))
            if r is None:
                row.append("")
                continue
            star = "" if r["converged"] else "*"
            row.append(f"{_ms(r['time_ms'])}{star} ({r['iterations']})")
        rows.append(row)
    return _table(["N \\ B"] + list(BOGEYS), rows)


def ipopt_row(results: dict, start: str = "cold") -> str:
    """IPOPT's time per solve [ms] where the bench ran it."""
    cells = [r for r in results["scaling"]["ipopt"] if r["start"] == start]
    return _table([f"N={r['N']}, B={r['B']}" for r in cells],
                  [[_ms(r["time_ms"]) for r in cells]])


def exponents_table(results: dict, start: str = "cold") -> str:
    """Log-log least-squares growth of the converged time (and of the time per iteration)."""
    e = results["scaling"]["exponents"]

    def fmt(value):
        return "–" if value is None else f"{value:.2f}"

    rows = []
    for c in CONFIGURATIONS:
        x = e[c][start]
        rows.append([c, fmt(x["time_ms"]["vs_N_per_B"]["1"]),
                     fmt(x["time_ms"]["vs_N_per_B_from_N100"]["1"]),
                     fmt(x["time_ms"]["vs_B_per_N"]["100"]),
                     fmt(x["per_iteration_us"]["vs_N_per_B"]["1"])])
    ipopt = e["ipopt"]["cold"]["time_ms"]
    rows.append(["IPOPT", fmt(ipopt["vs_N_at_B1"]), "–", fmt(ipopt["vs_B_at_N100"]), "–"])
    return _table(["configuration", "vs N, B = 1 (all N)", "vs N from N = 100, B = 1",
                   "vs B at N = 100", "time per iteration vs N, B = 1"], rows)


def main(path: str) -> None:
    with open(path) as handle:
        results = json.load(handle)
    print(f"wall time {results.get('wall_time_s', float('nan')):.0f} s\n")
    print(targets_table(results), end="\n\n")
    print(equal_accuracy_table(results), end="\n\n")
    for c in CONFIGURATIONS:
        print(f"`{c}`:\n")
        print(scaling_grid(results, c), end="\n\n")
    print("IPOPT, cold [ms]:\n")
    print(ipopt_row(results), end="\n\n")
    print(exponents_table(results))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python docs/scripts/bench_tables.py BENCH.json")
    main(sys.argv[1])
