#!/usr/bin/env python3
"""Route-quality benchmark (issue #13): terraplan's plan length beside the independent
reference of bench/route-reference/ on real DEMs x checkpoint counts x seeds.

For every case: `terraplan checkpoints random` makes the checkpoints, `terraplan plan` plans
them (bounded by `timeout`), `terraplan check` re-checks the mission, and the reference
(LKH on MCP_Geometric safe-grid distances, string-pulled) gives the yardstick. Both lengths are
WGS84 lengths of lat/lon polylines by the same function (terraplan's: its plan.json `path`).

Usage: bench/route-quality.py --terraplan target/release/terraplan --out DIR
       [--counts 40,100,300] [--seeds 1,2,3] [--dems rmnp,n44,n22] [--timeout 120]
Run it with the reference's venv python (bench/route-reference/setup-venv makes it), or via
bench/route-quality.sh.
"""
import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(HERE, "route-reference"))
import route_reference as rr  # noqa: E402

# DEM, ceiling AL, clearance Sd, camera radius Rc, margin from the DEM edge for the random
# checkpoints. The ceilings put ridges above AL - Sd between checkpoints, so tours must detour.
DEMS = {
    "rmnp": (os.path.join(REPO, "dem", "rmnp-dem.tif"), 3700.0, 50.0, 250.0, 500.0),
    "n44": (os.path.join(REPO, "..", "shared", "dem", "N44W072.hgt"), 800.0, 30.0, 150.0, 30000.0),
    "n22": (os.path.join(REPO, "..", "shared", "dem", "N22W160.hgt"), 700.0, 30.0, 150.0, 500.0),
}


def run(cmd, timeout):
    t0 = time.time()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        return p.returncode, time.time() - t0, p.stdout, p.stderr
    except subprocess.TimeoutExpired:
        return "timeout", time.time() - t0, "", ""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--terraplan", default=os.path.join(REPO, "target", "release", "terraplan"))
    ap.add_argument("--out", required=True)
    ap.add_argument("--counts", default="40,100,300")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--dems", default="rmnp,n44,n22")
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--extra", default="", help="extra flags for plan, space separated")
    ap.add_argument("--reuse", help="an earlier run's OUT dir: take its checkpoints and reference "
                    "(the reference does not depend on terraplan's planner) instead of recomputing")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rows = []
    results = os.path.join(a.out, "results.jsonl")
    for dem_key in a.dems.split(","):
        path, al, sd, rc, margin = DEMS[dem_key]
        dem = rr.Dem(path)
        for count in [int(c) for c in a.counts.split(",")]:
            for seed in [int(s) for s in a.seeds.split(",")]:
                case = f"{dem_key}-{count}-s{seed}"
                d = os.path.join(a.out, case)
                os.makedirs(d, exist_ok=True)
                cps = os.path.join(d, "checkpoints.csv")
                old = os.path.join(a.reuse, case) if a.reuse else None
                if old and os.path.exists(os.path.join(old, "checkpoints.csv")):
                    import shutil
                    shutil.copy(os.path.join(old, "checkpoints.csv"), cps)
                    if os.path.exists(os.path.join(old, "reference.json")):
                        shutil.copy(os.path.join(old, "reference.json"), os.path.join(d, "reference.json"))
                rc0, _, _, err = (0, 0, "", "") if os.path.exists(cps) and old else run([a.terraplan, "checkpoints", "random", "--dem", path,
                                      "--count", str(count), "--ceiling", str(al),
                                      "--clearance", str(sd), "--seed", str(seed),
                                      "--margin", str(margin), "--out", cps], 60)
                row = {"case": case, "dem": os.path.basename(path), "n": count, "seed": seed,
                       "ceiling": al, "clearance": sd, "radius": rc}
                if rc0 != 0:
                    row["error"] = f"checkpoints random exit {rc0}: {err.strip()[:200]}"
                    rows.append(row)
                    print(json.dumps(row), flush=True)
                    continue
                cmd = [a.terraplan, "plan", "--dem", path, "--checkpoints", cps,
                       "--ceiling", str(al), "--clearance", str(sd), "--radius", str(rc),
                       "--seed", str(seed), "--out", os.path.join(d, "out")] + a.extra.split()
                code, secs, out, err = run(["timeout", str(int(a.timeout))] + cmd, a.timeout + 10)
                if code == 124:
                    code = "timeout"
                row["plan_exit"] = code
                row["plan_s"] = round(secs, 2)
                plan_json = os.path.join(d, "out", "plan.json")
                if code == 0 and os.path.exists(plan_json):
                    row["terraplan_km"] = round(rr.plan_length_km(plan_json), 3)
                    c2, _, cout, _ = run([a.terraplan, "check", os.path.join(d, "out", "mission.plan"),
                                          "--dem", path, "--clearance", str(sd),
                                          "--checkpoints", cps, "--radius", str(rc)], 120)
                    row["check_exit"] = c2
                else:
                    row["plan_error"] = (err.strip().splitlines() or [""])[-1][:300]
                try:
                    ref_path = os.path.join(d, "reference.json")
                    if os.path.exists(ref_path):
                        with open(ref_path) as f:
                            ref = json.load(f)
                    else:
                        ref = rr.reference(dem, rr.read_checkpoints(cps), al, sd)
                    row["reference_km"] = round(ref["length_km"], 3)
                    row["reference_s"] = round(sum(ref["seconds"].values()), 2)
                    with open(ref_path, "w") as f:
                        json.dump(ref, f)
                except SystemExit as e:
                    row["reference_error"] = str(e)
                if "terraplan_km" in row and "reference_km" in row:
                    row["ratio"] = round(row["terraplan_km"] / row["reference_km"], 4)
                rows.append(row)
                with open(results, "a") as f:
                    f.write(json.dumps(row) + "\n")
                print(json.dumps(row), flush=True)
    with open(os.path.join(a.out, "table.md"), "w") as f:
        f.write("| case | DEM | N | seed | AL / Sd / Rc (m) | terraplan km | reference km | ratio | plan s | plan exit | check exit |\n")
        f.write("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n")
        for r in rows:
            f.write("| {case} | {dem} | {n} | {seed} | {al:.0f} / {sd:.0f} / {rc:.0f} | {tk} | {rk} | {ratio} | {ps} | {pe} | {ce} |\n".format(
                case=r["case"], dem=r["dem"], n=r["n"], seed=r["seed"], al=r["ceiling"], sd=r["clearance"],
                rc=r["radius"], tk=r.get("terraplan_km", "-"), rk=r.get("reference_km", "-"),
                ratio=r.get("ratio", "-"), ps=r.get("plan_s", "-"), pe=r.get("plan_exit", r.get("error", "-")),
                ce=r.get("check_exit", "-")))
    print(open(os.path.join(a.out, "table.md")).read())


if __name__ == "__main__":
    main()
