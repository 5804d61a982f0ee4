#!/usr/bin/env python3
"""Sortie count against the lower bound (BENCHMARKS.md "Sorties"), issue #16.

For every DEM x endurance x seed: `terraplan plan --endurance MIN` (sorties), then
`terraplan check` on every sortie's mission.plan with the same endurance. Prints one markdown row
per case: sorties, lower bound (and its two parts), the old reference ratio ceil(T_ref / U),
total flight time, each sortie's flight time / the usable time, every sortie's check exit code,
the plan's wall time and per-step timings from plan.json, and the load average.

The checkpoints: missions/rmnp-40.csv on the bundled tile; on ../shared/dem N44W072 and N22W160,
`terraplan checkpoints random --count 40 --seed 1` with route-quality.py's ceilings and margins.
Usage: sorties-study.py TERRAPLAN WORKDIR [--seeds 1,2] [--only rmnp,n44,n22] [--fast]
"""
import argparse
import json
import os
import subprocess
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(REPO, "..", "shared", "dem")
# key: (dem, ceiling, clearance, radius, margin, speed m/s, endurances in minutes)
CASES = {
    "rmnp": (os.path.join(REPO, "dem", "rmnp-dem.tif"), 3700.0, 50.0, 250.0, None, 5.0, [300, 250]),
    "n44": (os.path.join(SHARED, "N44W072.hgt"), 800.0, 30.0, 150.0, 30000.0, 12.0, [180, 120]),
    "n22": (os.path.join(SHARED, "N22W160.hgt"), 700.0, 30.0, 150.0, 500.0, 15.0, [300, 240]),
}
FAST = ["--generations", "40", "--local-search", "200", "--aco-iterations", "30"]


def run(cmd, timeout):
    t0 = time.time()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        return p.returncode, time.time() - t0, p.stdout, p.stderr
    except subprocess.TimeoutExpired:
        return "timeout", time.time() - t0, "", ""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("terraplan")
    ap.add_argument("work")
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--only", default="rmnp,n44,n22")
    ap.add_argument("--fast", action="store_true", help="the tests' short GA settings")
    ap.add_argument("--timeout", type=float, default=600)
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    print("| case | endurance min | seed | sorties | lower bound (length, far points; old ratio) | total flight h | sortie min / usable | check exits | plan s | ordering / home / pair matrix / split / rounds s | after planning | load |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for key in a.only.split(","):
        dem, al, sd, rc, margin, speed, endurances = CASES[key]
        if margin is None:
            cps = os.path.join(REPO, "missions", "rmnp-40.csv")
        else:
            cps = os.path.join(a.work, f"{key}-40.csv")
            if not os.path.exists(cps):
                rc0, _, _, err = run([a.terraplan, "checkpoints", "random", "--dem", dem, "--count", "40",
                                      "--ceiling", str(al), "--clearance", str(sd), "--seed", "1",
                                      "--margin", str(margin), "--out", cps], 120)
                if rc0 != 0:
                    print(f"| {key} | - | - | checkpoints random exit {rc0}: {err.strip()[:200]} |")
                    continue
        for end in endurances:
            for seed in a.seeds.split(","):
                out = os.path.join(a.work, f"{key}-e{end}-s{seed}")
                load = os.getloadavg()[0]
                cmd = [a.terraplan, "plan", "--dem", dem, "--checkpoints", cps, "--ceiling", str(al),
                       "--clearance", str(sd), "--radius", str(rc), "--hover-speed", str(speed),
                       "--endurance", str(end), "--seed", seed, "--out", out] + (FAST if a.fast else [])
                code, secs, _, err = run(cmd, a.timeout)
                if code != 0:
                    print(f"| {key} | {end} | {seed} | plan exit {code}: {err.strip()[:160]} | | | | | {secs:.1f} | | {load:.1f} |", flush=True)
                    continue
                j = json.load(open(os.path.join(out, "plan.json")))
                lb = j["split"]["lower_bound_parts"]
                usable = j["endurance"]["usable_s"]
                exits = []
                for s in j["sorties"]:
                    c, _, _, _ = run([a.terraplan, "check", os.path.join(out, s["dir"], "mission.plan"),
                                      "--dem", dem, "--clearance", str(sd), "--endurance", str(end)], 120)
                    exits.append(str(c))
                mins = ", ".join(f"{s['flight_time_s'] / 60:.0f}" for s in j["sorties"])
                t = j["timings"]
                rounds = "+".join(f"{r:.1f}" for r in t["planning_rounds_s"])
                # What planning taught (#16): first split, repairs and eliminations kept/tried,
                # whether the clique is proven maximum, the split's vs the flown order (km).
                lp = j["split"].get("calibration", {}).get("after_planning")
                learned = (f"first split {j['split']['first_split']}; repairs {lp['repairs_kept']}/{lp['repairs_tried']}, "
                           f"eliminations {lp['eliminations_kept']}/{lp['eliminations_tried']}; clique proven {lb.get('far_points_proven')}; "
                           f"order split/flown {lp['split_order_m'] / 1000:.1f}/{lp['flown_order_m'] / 1000:.1f} km") if lp else "-"
                print(f"| {key} | {end} | {seed} | {j['sortie_count']} | {lb['count']} ({lb['by_length']}, {lb['by_far_points']}; {lb['reference_ratio']}) "
                      f"| {j['flight_time_s'] / 3600:.2f} | {mins} / {usable / 60:.0f} | {' '.join(exits)} | {secs:.1f} "
                      f"| {t['ordering_s']:.1f} / {t['home_distances_s']:.1f} / {t.get('pair_matrix_s', 0.0):.1f} / {t['split_s']:.2f} / {rounds} | {learned} | {load:.1f} |", flush=True)


if __name__ == "__main__":
    main()
