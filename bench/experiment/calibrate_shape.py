#!/usr/bin/env python3
"""Shape sweep of the rural terrains (issue 15, docs/experiment.md "Shape sweep").

The lever: the terrain model's shape. The paper's rural surfaces are "randomly generated"
Bezier surfaces (eq. 3); the degree, the control-height law and the seed are not given, so
they are our invented parameters. The calibrations before this one moved only the domain scale
k and the relief r. This sweep moves the Bezier degree n = m (`experiment --degree N`): a
higher degree is a different draw from the same seed, with more and smaller hills, and its
heights concentrate around z_max / 2 (the Bernstein weights average more control heights),
so the relief r is swept with it. The control-height law (uniform on [0, z_max]) and the seed
are kept. The urban cases are not swept: their tour already collides in about the paper's
number of sections (urban-2 7.27 / 7, urban-1 11.77 / 13, e = 0.04 / 0.10), against 0.32-0.64
on rural-1..3, and rural-4 is a real DEM.

Targets, all properties of the environment and GA_2, never of GA_5 (GA_3, GA_4, GA_5 are
never run):
  (a) the mean collided sections of the ordered (Ant System) tour's spline over the 30 run
      seeds of seed 1, paper mode (`--tour-only`): the paper's GA_3/4/5 dimension minus 40,
      4 / 7 / 5 on rural-1 / -2 / -3; error e = |ln(mean / paper)|;
  (b) GA_2 alone, paper mode, 6 runs / best 4, seed 1, 1000 generations: final fitness
      within 2x of the paper's GA_2 (1.1e-3 / 0.58e-3 / 1.25e-3);
  (c) the paper's "GA_2 clears them to about one collided point": GA_2's mean final
      collided points f4 over those best 4 runs <= 2.

Rule (fixed before any row was measured):
  1. Step A: every (n, r) of the grid, n in DEGREES, r in RELIEFS, k fixed at the case's
     current calibrated scale (pass 1 of the two-target calibration measured that k does not
     change the count; it sets GA_2's path length): --tour-only, 30 runs, e as in (a).
  2. Candidates: the rows with e < e0, e0 the current environment's own e (its row in step A's
     output, n0 / r0 = 10 / 0.97, 8 / 1.03, 10 / 0.93). In order of increasing e (ties within
     0.01: nearest the current degree in |n - n0|, then nearest r0), GA_2 6/4 on each in turn,
     at most MAX_GA2 = 8 per case. The first that meets (b) and (c) is chosen.
  3. None: the current environment is kept. The current environment's GA_2 6/4 row is also
     measured (stage "current", for the record; the choice does not use it).
  4. Adoption (item 3 of the brief): the chosen shape becomes the default only if, in
     addition, GA_2 at the paper's protocol (30 runs / best 20) stays within 2x of the paper.

Pass 2 (rule fixed after pass 1's rows, before any pass-2 row was measured; PASS=2):
  - rural-2, the one rural case pass 1 left unchanged: degrees 8..24 again plus 28, 32, 40
    (pass 1 showed the count rising at n = 24 on rural-1), the same relief grid.
  - urban-1, urban-2: the prism footprint, the urban shape parameter the paper does not give
    (eq. 4 gives centres and heights only): the sides' multiplier f (`--footprint F`) in
    FOOTPRINTS x the relief r0 x RELIEF_FACTORS, at the current scale.
  - Candidates as pass 1 (e < e0), widened when the current environment fails (c) (GA_2's
    f4 > 2 in its "current" row): then e < e0 + ln 1.25 (a count up to 25% further from the
    paper's, traded for the second property). The pick, the budget (8 GA_2 studies per case)
    and the adoption rule are pass 1's.

usage: calibrate_shape.py OUT.tsv ENV...   (appends rows; env TERRAPLAN_BIN, MAX_GA2=8, PASS=1,
                                           DEGREES: space-separated override)
"""
import json
import math
import os
import subprocess
import sys
import tempfile
import time

BIN = os.environ.get("TERRAPLAN_BIN",
                     os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release", "terraplan"))
MAX_GA2 = int(os.environ.get("MAX_GA2", "8"))
F4_MAX = 2.0
PAPER_GA2 = {"rural-1": 1.1e-3, "rural-2": 0.58e-3, "rural-3": 1.25e-3}
# The current calibration (two-target, 18b05a3): (k0, r0, n0).
CURRENT = {"rural-1": (0.4, 0.97, 10), "rural-2": (0.4, 1.03, 8), "rural-3": (0.25, 0.93, 10)}
DEGREES = [int(v) for v in os.environ.get("DEGREES", "8 10 12 14 16 20 24").split()]
PASS = os.environ.get("PASS", "1")
# Pass 2, urban: (k0, r0, f0).
CURRENT.update({"urban-1": (0.6, 1.5, 1.0), "urban-2": (0.5, 0.64, 1.0)})
PAPER_GA2.update({"urban-1": 2.6e-4, "urban-2": 0.58e-3})
FOOTPRINTS = [0.5, 0.75, 1.0, 1.25, 1.5, 2.0]
RELIEF_FACTORS = [0.8, 0.9, 1.0, 1.1, 1.25]
RELIEFS = [round(0.90 + 0.02 * i, 2) for i in range(16)]  # 0.90 .. 1.20
COLS = ["env", "stage", "scale", "relief", "degree", "domain_w", "domain_h", "mean_sections",
        "paper_sections", "dim_err", "ga2_runs/best", "ga2_final", "paper_ga2", "log10_ratio",
        "f1", "f2", "f4", "f5", "ga2_success", "wall_s", "note", "pass", "footprint"]


def run(args):
    return subprocess.run(["nice", "-n", "10", BIN, "experiment", *args], capture_output=True, text=True)


def urban(env):
    return env.startswith("urban")


def shape(env, k, r, n):
    # n is the Bezier degree on rural-1..3 and the footprint multiplier on urban.
    return ["--env", env, "--scale", str(k), "--relief", str(r),
            "--footprint" if urban(env) else "--degree", str(n)]


def tour(env, k, r, n, tmp):
    d = os.path.join(tmp, f"{env}-{k}-{r}-{n}-tour")
    p = run([*shape(env, k, r, n), "--tour-only", "--runs", "30", "--seed", "1", "--out", d])
    if p.returncode != 0:
        return None, p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}"
    return json.load(open(os.path.join(d, "tour.json"))), ""


def ga2(env, k, r, n, tmp):
    d = os.path.join(tmp, f"{env}-{k}-{r}-{n}-ga2")
    p = run([*shape(env, k, r, n), "--paper", "--methods", "ga2", "--runs", "6", "--best", "4",
             "--seed", "1", "--out", d])
    if p.returncode != 0:
        raise SystemExit(f"{env} k {k} r {r} n {n}: GA_2 study failed: {p.stderr}")
    return json.load(open(os.path.join(d, "summary.json")))


def main():
    out, envs = sys.argv[1], sys.argv[2:]
    new = not os.path.exists(out)
    f = open(out, "a")
    if new:
        f.write("\t".join(COLS) + "\n")
    tmp = tempfile.mkdtemp(prefix="calib-shape-")

    def row(**v):
        v["pass"] = PASS
        if urban(v.get("env", "")) and v.get("degree", "") != "":
            v["footprint"], v["degree"] = v["degree"], ""
        f.write("\t".join(str(v.get(c, "")) for c in COLS) + "\n")
        f.flush()

    def ga2_row(env, stage, k, r, n, t, e, note_ok):
        s = ga2(env, k, r, n, tmp)
        g = s["final_fitness"]["ga2"]
        lr = math.log10(g / PAPER_GA2[env])
        tm = s["mean_terms"]["ga2"]
        ok_b = abs(lr) <= math.log10(2) + 1e-12
        ok_c = tm[4] <= F4_MAX + 1e-12
        note = note_ok if (ok_b and ok_c) else ("; ".join(
            x for x, bad in [("GA_2 not within 2x", not ok_b), (f"GA_2 f4 > {F4_MAX:g}", not ok_c)] if bad))
        row(env=env, stage=stage, scale=k, relief=r, degree=n, domain_w=f"{s['domain'][0]:.1f}",
            domain_h=f"{s['domain'][1]:.1f}", mean_sections=f"{t['mean_sections']:.2f}",
            paper_sections=t["paper_sections"], dim_err=f"{e:.3f}", **{"ga2_runs/best": "6/4"},
            ga2_final=f"{g:.3e}", paper_ga2=f"{PAPER_GA2[env]:.3e}", log10_ratio=f"{lr:+.2f}",
            f1=f"{tm[1]:.1f}", f2=f"{tm[2]:.1f}", f4=f"{tm[4]:.1f}", f5=f"{tm[5]:.1f}",
            ga2_success=f"{s['success_rate']['ga2']:.2f}", wall_s=f"{s['wall_seconds']:.0f}",
            note=note)
        return ok_b and ok_c

    for env in envs:
        k0, r0, n0 = CURRENT[env]
        cands = []
        e0, t0row = None, None
        if urban(env):
            grid = [(fp, round(r0 * a, 3)) for fp in FOOTPRINTS for a in RELIEF_FACTORS]
        else:
            grid = [(n, r) for n in DEGREES for r in RELIEFS]
        if (n0, r0) not in grid:
            grid.insert(0, (n0, r0))
        for n, r in grid:
            if True:
                t0 = time.time()
                t, err = tour(env, k0, r, n, tmp)
                if t is None:
                    row(env=env, stage="tour", scale=k0, relief=r, degree=n, note=err.replace("\t", " "),
                        wall_s=f"{time.time() - t0:.0f}", dim_err="inf")
                    continue
                m, ps = t["mean_sections"], t["paper_sections"]
                e = abs(math.log(m / ps)) if m > 0 else math.inf
                cur = (n, r) == (n0, r0)
                row(env=env, stage="tour", scale=k0, relief=r, degree=n, domain_w=f"{t['domain'][0]:.1f}",
                    domain_h=f"{t['domain'][1]:.1f}", mean_sections=f"{m:.2f}", paper_sections=ps,
                    dim_err=f"{e:.3f}", wall_s=f"{time.time() - t0:.0f}", note="current" if cur else "")
                if cur:
                    e0, t0row = e, t
                else:
                    cands.append((e, abs(n - n0), abs(r - r0), r, n, t))
        cur_ok = ga2_row(env, "current", k0, r0, n0, t0row, e0, "current meets (b) and (c)")
        # Pass 2: widened when the current environment fails (c) (or (b)).
        bound = e0 if (PASS == "1" or cur_ok) else e0 + math.log(1.25)
        cands = [c for c in cands if math.isfinite(c[0]) and c[0] < bound]
        cands.sort(key=lambda c: (round(c[0] / 0.01), c[1], c[2]))
        chosen = None
        for e, _, _, r, n, t in cands[:MAX_GA2]:
            if ga2_row(env, "ga2", k0, r, n, t, e, "CHOSEN"):
                chosen = (k0, r, n)
                break
        if chosen is None:
            row(env=env, stage="choice", scale=k0, relief=r0, degree=n0,
                note=f"{len(cands)} candidates with e < {bound:.3f}; none of the first {MAX_GA2} meets (b) and (c): current kept")
        print(env, "chosen", chosen or (k0, r0, n0), flush=True)


if __name__ == "__main__":
    main()
