#!/usr/bin/env python3
"""Two-target calibration of the experiment's environments (issue 15, docs/experiment.md).

Targets, both properties of the environment and GA_2, never of GA_5:
  (a) the mean number of collided sections of the ordered (Ant System) tour's spline over the
      30 run seeds of seed 1, paper mode, the points GA_3/4/5 insert (`terraplan experiment
      --tour-only`, no GA): the paper's GA_3/4/5 dimension minus 40, 4 / 7 / 5 / 6 / 13 / 7;
  (b) GA_2 alone, paper mode, 6 runs / best 4, seed 1, 1000 generations, final fitness within
      a factor 2 of the paper's GA_2 value.
GA_5 is never run.

Rule (fixed before any row was measured):
  1. Step A, every (k, r) of the case's grid (GRID below): --tour-only, 30 runs. Dimension
     error e = |ln(mean_sections / paper_sections)| (infinite when the mean is 0 or the
     checkpoints cannot be drawn).
  2. Step B: the candidates in order of increasing e (ties, |e - e'| < 0.01: the one nearest
     the current calibration in |ln(k/k0)| + |ln(r/r0)|); GA_2 6/4 on each in turn, at most
     MAX_GA2 per case. The first whose GA_2 final is within 2x of the paper's
     (|log10(ours / paper)| <= log10 2) is chosen.
  3. None within 2x among those tried: the current calibration (k0, r0) is kept.

Pass 2 (same rule, after pass 1 showed that k does not change the count, which moves with r
in steps, not monotonically, and that GA_2 6/4 costs 2-5 s): PASS=2 GRID_K="..." GRID_R="..."
MAX_GA2=30 (the grid and the budget only; nothing else changes). Pass 3 (PASS=3): the same on
rural-3 at k 0.15-0.25, where pass 2's 30 studies found none within 2x. Over the passes, the
choice with the smaller e is taken (calibrate-dim.sh reruns all three).

usage: calibrate_dim.py OUT.tsv ENV...     (appends rows; env TERRAPLAN_BIN, MAX_GA2=4, PASS=1,
                                            GRID_K / GRID_R: space-separated grid override)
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
MAX_GA2 = int(os.environ.get("MAX_GA2", "4"))
PAPER_GA2 = {"rural-1": 1.1e-3, "rural-2": 0.58e-3, "rural-3": 1.25e-3, "rural-4": 1.75e-4,
             "urban-1": 2.6e-4, "urban-2": 0.58e-3}
# The calibration before this one (calibration-2aa6f4f.tsv): (k0, r0).
CURRENT = {"rural-1": (0.4, 0.95), "rural-2": (0.75, 1.0), "rural-3": (0.3, 0.9),
           "rural-4": (0.3, 1.0), "urban-1": (0.5, 1.0), "urban-2": (0.35, 0.7)}
RURAL_K = [0.3, 0.4, 0.5, 0.6, 0.75, 1.0]
RURAL_R = [0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2, 1.3]
URBAN_K = [0.35, 0.4, 0.5, 0.6, 0.75]
URBAN_R = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1]
GRID = {
    "rural-1": [(k, r) for k in RURAL_K for r in RURAL_R],
    "rural-2": [(k, r) for k in RURAL_K for r in RURAL_R],
    "rural-3": [(k, r) for k in RURAL_K for r in RURAL_R],
    "rural-4": [(k, 1.0) for k in [0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.6]],
    "urban-1": [(k, r) for k in URBAN_K for r in URBAN_R],
    "urban-2": [(k, r) for k in URBAN_K for r in URBAN_R],
}
PASS = os.environ.get("PASS", "1")
if os.environ.get("GRID_K"):
    _ks = [float(v) for v in os.environ["GRID_K"].split()]
    _rs = [float(v) for v in os.environ.get("GRID_R", "1").split()]
    GRID = {e: [(k, r) for k in _ks for r in (_rs if e != "rural-4" else [1.0])] for e in GRID}
COLS = ["pass", "env", "stage", "scale", "relief", "domain_w", "domain_h", "mean_sections", "paper_sections",
        "dim_err", "ga2_runs/best", "ga2_final", "paper_ga2", "log10_ratio", "f1", "f2", "f4", "f5",
        "ga2_success", "wall_s", "note"]


def run(args):
    return subprocess.run(["nice", "-n", "10", BIN, "experiment", *args], capture_output=True, text=True)


def tour(env, k, r, tmp):
    d = os.path.join(tmp, f"{env}-{k}-{r}-tour")
    p = run(["--env", env, "--scale", str(k), "--relief", str(r), "--tour-only", "--runs", "30",
             "--seed", "1", "--out", d])
    if p.returncode != 0:
        return None, p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}"
    return json.load(open(os.path.join(d, "tour.json"))), ""


def ga2(env, k, r, tmp):
    d = os.path.join(tmp, f"{env}-{k}-{r}-ga2")
    p = run(["--env", env, "--scale", str(k), "--relief", str(r), "--paper", "--methods", "ga2",
             "--runs", "6", "--best", "4", "--seed", "1", "--out", d])
    if p.returncode != 0:
        raise SystemExit(f"{env} k {k} r {r}: GA_2 study failed: {p.stderr}")
    return json.load(open(os.path.join(d, "summary.json")))


def main():
    out, envs = sys.argv[1], sys.argv[2:]
    new = not os.path.exists(out)
    f = open(out, "a")
    if new:
        f.write("\t".join(COLS) + "\n")
    tmp = tempfile.mkdtemp(prefix="calib-dim-")

    def row(**v):
        v["pass"] = PASS
        f.write("\t".join(str(v.get(c, "")) for c in COLS) + "\n")
        f.flush()

    for env in envs:
        k0, r0 = CURRENT[env]
        cands = []
        for k, r in GRID[env]:
            t0 = time.time()
            t, err = tour(env, k, r, tmp)
            if t is None:
                row(env=env, stage="tour", scale=k, relief=r, note=err.replace("\t", " "),
                    wall_s=f"{time.time() - t0:.0f}", dim_err="inf")
                continue
            m, ps = t["mean_sections"], t["paper_sections"]
            e = abs(math.log(m / ps)) if m > 0 else math.inf
            row(env=env, stage="tour", scale=k, relief=r, domain_w=f"{t['domain'][0]:.1f}",
                domain_h=f"{t['domain'][1]:.1f}", mean_sections=f"{m:.2f}", paper_sections=ps,
                dim_err=f"{e:.3f}", wall_s=f"{time.time() - t0:.0f}",
                note="current" if (k, r) == (k0, r0) else "")
            near = abs(math.log(k / k0)) + abs(math.log(r / r0))
            cands.append((e, near, k, r, t))
        # Ties within 0.01 in e: nearest the current calibration.
        cands.sort(key=lambda c: (round(c[0] / 0.01) if math.isfinite(c[0]) else 1e9, c[1]))
        chosen = None
        for e, _, k, r, t in cands[:MAX_GA2]:
            if not math.isfinite(e):
                break
            s = ga2(env, k, r, tmp)
            g = s["final_fitness"]["ga2"]
            lr = math.log10(g / PAPER_GA2[env])
            ok = abs(lr) <= math.log10(2) + 1e-12
            tm = s["mean_terms"]["ga2"]
            row(env=env, stage="ga2", scale=k, relief=r, domain_w=f"{s['domain'][0]:.1f}",
                domain_h=f"{s['domain'][1]:.1f}", mean_sections=f"{t['mean_sections']:.2f}",
                paper_sections=t["paper_sections"], dim_err=f"{e:.3f}", **{"ga2_runs/best": "6/4"},
                ga2_final=f"{g:.3e}", paper_ga2=f"{PAPER_GA2[env]:.3e}", log10_ratio=f"{lr:+.2f}",
                f1=f"{tm[1]:.1f}", f2=f"{tm[2]:.1f}", f4=f"{tm[4]:.1f}", f5=f"{tm[5]:.1f}",
                ga2_success=f"{s['success_rate']['ga2']:.2f}", wall_s=f"{s['wall_seconds']:.0f}",
                note="CHOSEN" if ok else "GA_2 not within 2x")
            if ok:
                chosen = (k, r)
                break
        if chosen is None:
            row(env=env, stage="choice", scale=k0, relief=r0,
                note=f"no candidate of the first {MAX_GA2} within 2x: current calibration kept")
        print(env, "chosen", chosen or (k0, r0), flush=True)


if __name__ == "__main__":
    main()
