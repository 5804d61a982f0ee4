#!/usr/bin/env python3
"""terraplan's sortie count against the independent reference (issue #16; BENCHMARKS.md
"Sorties against an independent solver").

For the 6 cases of ../sorties-study.py (`--fast` GA settings, seed 1) and the 1,000-point run of
../sorties-1000.py (default settings, seed 1): `terraplan plan --endurance MIN`, `terraplan
check` on every sortie, then sortie_reference.py (PyVRP on its own safe grid distances, the
constants from the plan.json) on the same checkpoints and home. Prints one markdown row per
case: terraplan's sorties and total flight time, its split's estimate before planning
(plan.json `split.first_split`, `split.calibration.first_split_s`), the reference's sorties,
total time, longest route and feasibility, the valid lower bound and the old ratio
ceil(T_ref / U), and the load average.

Usage: compare.py TERRAPLAN WORKDIR [--only rmnp,n44,n22,k1000|rmnp:250,...] [--reuse] [--iterations N]
       [--time-limit S] [--seed S]
`--reuse` keeps a case's plan output and reference JSON when WORKDIR already has them;
`--relaxed` adds the reference on the relaxed model (sortie_reference.py --relax-radius).
Needs the venv of this directory (bash setup-venv) for the reference.
"""
import argparse
import importlib.util
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
BENCH = os.path.dirname(HERE)
REPO = os.path.dirname(BENCH)
SHARED = os.path.join(REPO, "..", "shared", "dem")
PY = os.path.join(HERE, ".venv", "bin", "python")


def load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


study = load("sorties_study", os.path.join(BENCH, "sorties-study.py"))


run = study.run  # (code, seconds, stdout, stderr), "timeout" as the code


def cases(work, tp):
    """(label, dem, checkpoints csv, plan args, clearance, endurance min)."""
    out = []
    for key, (dem, al, sd, rc, margin, speed, endurances) in study.CASES.items():
        if margin is None:
            cps = os.path.join(REPO, "missions", "rmnp-40.csv")
        else:
            cps = os.path.join(work, f"{key}-40.csv")
            if not os.path.exists(cps):
                code, _, _, err = run([tp, "checkpoints", "random", "--dem", dem, "--count", "40",
                                       "--ceiling", str(al), "--clearance", str(sd), "--seed", "1",
                                       "--margin", str(margin), "--out", cps], 120)
                if code != 0:
                    raise SystemExit(f"checkpoints random for {key}: exit {code}: {err.strip()}")
        for end in endurances:
            args = ["--ceiling", str(al), "--clearance", str(sd), "--radius", str(rc),
                    "--hover-speed", str(speed), "--endurance", str(end)] + study.FAST
            out.append((f"{key} {end} min", key, dem, cps, args, sd, end))
    dem = os.path.join(SHARED, "N44W072.hgt")
    cps = os.path.join(work, "k1000.csv")
    if not os.path.exists(cps):
        subprocess.run([sys.executable, os.path.join(BENCH, "sorties-1000.py"), dem, cps, "1"],
                       check=True, capture_output=True)
    args = ["--ceiling", "1500", "--clearance", "50", "--radius", "100", "--hover-speed", "12",
            "--endurance", "120"]
    out.append(("1,000 points 120 min", "k1000", dem, cps, args, 50.0, 120))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("terraplan")
    ap.add_argument("work")
    ap.add_argument("--only", default="rmnp,n44,n22,k1000")
    ap.add_argument("--reuse", action="store_true")
    ap.add_argument("--seed", default="1", help="terraplan's --seed")
    ap.add_argument("--ref-seed", default="1")
    ap.add_argument("--iterations", default="20000")
    ap.add_argument("--time-limit", default="120")
    ap.add_argument("--relaxed", action="store_true",
                    help="also the reference on the relaxed model (--relax-radius), its own column")
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    # An item is a case key (all its endurances) or KEY:MIN (one endurance), e.g. rmnp:250.
    only = a.only.split(",")
    relaxed = " relaxed reference (pass within Rc) sorties / h (longest / usable; feasible) |" if a.relaxed else ""
    print("| case | terraplan sorties / flight h | split before planning: sorties / est. h | "
          f"reference sorties / flight h (longest / usable min; feasible) |{relaxed} valid bound | old ratio | "
          "check exits | plan s / ref s | load |")
    print("|" + " --- |" * (10 if a.relaxed else 9))
    for label, key, dem, cps, args, sd, end in cases(a.work, a.terraplan):
        if key not in only and f"{key}:{end}" not in only:
            continue
        out = os.path.join(a.work, f"{key}-e{end}-s{a.seed}")
        load = os.getloadavg()[0]
        plan_s = float("nan")
        if not (a.reuse and os.path.exists(os.path.join(out, "plan.json"))):
            cmd = [a.terraplan, "plan", "--dem", dem, "--checkpoints", cps, "--seed", a.seed,
                   "--out", out] + args
            code, plan_s, _, err = run(cmd, 900)
            if code != 0:
                print(f"| {label} | plan exit {code}: {err.strip()[:160]} | | | | | | | {load:.1f} |",
                      flush=True)
                continue
        j = json.load(open(os.path.join(out, "plan.json")))
        if plan_s != plan_s:  # reused: the plan's own wall time
            plan_s = j["elapsed_s"]
        exits = []
        for s in j["sorties"]:
            c, _, _, _ = run([a.terraplan, "check", os.path.join(out, s["dir"], "mission.plan"),
                              "--dem", dem, "--clearance", str(sd), "--endurance", str(end)], 300)
            exits.append(str(c))
        refs, ref_s = [], 0.0
        for tag, extra in [("reference", [])] + ([("reference-relaxed", ["--relax-radius"])] if a.relaxed else []):
            ref_json = os.path.join(out, f"{tag}.json")
            code = 0
            if not (a.reuse and os.path.exists(ref_json)):
                code, secs, _, err = run([PY, os.path.join(HERE, "sortie_reference.py"), "--plan",
                                          os.path.join(out, "plan.json"), "--dem", dem,
                                          "--checkpoints", cps, "--json", ref_json, "--seed",
                                          a.ref_seed, "--iterations", a.iterations,
                                          "--time-limit", a.time_limit, "--stop-at-bound",
                                          "--cache", os.path.join(out, "grid-cache.npz")]
                                         + extra, 7200)
                ref_s += secs
            if code not in (0, 1):
                refs.append(f"{tag} exit {code}: {err.strip()[-200:]}")
                continue
            r = json.load(open(ref_json))
            hit = any(s.get("time_limit_hit") for s in r["solves"])
            refs.append(f"{r['sorties']} / {r['total_flight_s'] / 3600:.2f} ({max(r['route_s']) / 60:.1f} / "
                        f"{j['endurance']['usable_s'] / 60:.0f}; {'yes' if r['feasible'] else 'NO'}"
                        f"{'; time limit hit' if hit else ''})")
        ref = " | ".join(refs)
        sp = j["split"]
        lb = sp["lower_bound_parts"]
        first_s = sp.get("calibration", {}).get("first_split_s")
        first = f"{sp['first_split']} / {first_s / 3600:.2f}" if first_s is not None else f"{sp['first_split']}"
        print(f"| {label} | {j['sortie_count']} / {j['flight_time_s'] / 3600:.2f} | {first} | {ref} | "
              f"{lb['count']} | {lb['reference_ratio']} | {' '.join(exits)} | {plan_s:.1f} / {ref_s:.1f} | "
              f"{load:.1f} |", flush=True)


if __name__ == "__main__":
    main()
