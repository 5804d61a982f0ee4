#!/usr/bin/env python3
"""The sortie bound with its set-partition part on checkpoint sets made here (issue #16), so the
bound is not judged only on the 7 cases of BENCHMARKS.md: `terraplan checkpoints random` on
other tiles/seeds, `terraplan plan --endurance` with the tests' short GA settings, `terraplan
check --endurance` on every sortie, then one markdown row per case from plan.json.

Usage: own-sets.py TERRAPLAN WORKDIR [--only NAME,...]
"""
import argparse
import json
import os
import subprocess
import time

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEM = os.path.join(REPO, "..", "shared", "dem")
FAST = ["--generations", "40", "--local-search", "200", "--aco-iterations", "30"]
# name: (tile, ceiling, clearance, radius, margin, speed m/s, count, checkpoint seed, endurance min)
CASES = {
    "s16-e400": ("S16E166.hgt", 700.0, 30.0, 150.0, 500.0, 12.0, 40, 2, 400),
    "s16-e340": ("S16E166.hgt", 700.0, 30.0, 150.0, 500.0, 12.0, 30, 5, 340),
    "n22-e260": ("N22W160.hgt", 700.0, 30.0, 150.0, 500.0, 15.0, 40, 3, 260),
    "n44-e130": ("N44W072.hgt", 800.0, 30.0, 150.0, 30000.0, 12.0, 40, 2, 130),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("terraplan")
    ap.add_argument("work")
    ap.add_argument("--only", default=",".join(CASES))
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    print("| case | sorties | bound (before) | length, clique, packing | partition: bound, start, proven, capped | admissible / maximal sets, max size | nodes | partition s | bound s | plan s | check exits | load |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in a.only.split(","):
        tile, al, sd, rc, margin, speed, count, seed, end = CASES[name]
        dem = os.path.join(DEM, tile)
        cps = os.path.join(a.work, f"{name}.csv")
        subprocess.run([a.terraplan, "checkpoints", "random", "--dem", dem, "--count", str(count),
                        "--ceiling", str(al), "--clearance", str(sd), "--seed", str(seed),
                        "--margin", str(margin), "--out", cps], check=True, capture_output=True)
        out = os.path.join(a.work, name)
        load = os.getloadavg()[0]
        t0 = time.time()
        p = subprocess.run([a.terraplan, "plan", "--dem", dem, "--checkpoints", cps, "--ceiling", str(al),
                            "--clearance", str(sd), "--radius", str(rc), "--hover-speed", str(speed),
                            "--endurance", str(end), "--seed", "1", "--out", out] + FAST,
                           capture_output=True, text=True)
        secs = time.time() - t0
        if p.returncode != 0:
            print(f"| {name} | plan exit {p.returncode}: {p.stderr.strip()[:160]} |", flush=True)
            continue
        j = json.load(open(os.path.join(out, "plan.json")))
        lb = j["split"]["lower_bound_parts"]
        q = lb.get("partition") or {}
        exits = []
        for s in j["sorties"]:
            c = subprocess.run([a.terraplan, "check", os.path.join(out, s["dir"], "mission.plan"),
                                "--dem", dem, "--clearance", str(sd), "--endurance", str(end)], capture_output=True)
            exits.append(str(c.returncode))
        before = max(lb["by_length"], lb["by_far_points"], lb["by_clique_packing"])
        print(f"| {name} ({count} cps, {end} min) | {j['sortie_count']} | {j['split']['lower_bound']} ({before}) | "
              f"{lb['by_length']}, {lb['by_far_points']}, {lb['by_clique_packing']} | "
              f"{q.get('count')}, {q.get('start')}, {q.get('proven')}, {q.get('capped')} | "
              f"{q.get('admissible_sets')} / {q.get('maximal_sets')}, {q.get('max_set_size')} | {q.get('nodes')} | "
              f"{q.get('seconds', 0):.2f} | {lb['bound_s']:.2f} | {secs:.1f} | {' '.join(exits)} | {load:.1f} |", flush=True)


if __name__ == "__main__":
    main()
