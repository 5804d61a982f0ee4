#!/usr/bin/env python3
"""One TSV row per calibration study (summary.json of a GA_2-only paper-mode run), the same
columns as calibrate.sh prints: usage collect.py DIR/*/summary.json ..."""
import json
import math
import sys

PAPER = {"rural-1": 1.1e-3, "rural-2": 0.58e-3, "rural-3": 1.25e-3, "rural-4": 1.75e-4,
         "urban-1": 2.6e-4, "urban-2": 0.58e-3}
print("env\tscale\trelief\tdomain_w\tdomain_h\truns/best\tga2_final\tpaper_ga2\tlog10_ratio\tf\tf1\tf2\tf3\tf4\tf5\tsuccess\twall_s")
rows = []
for p in sys.argv[1:]:
    s = json.load(open(p))
    g = s["final_fitness"]["ga2"]
    t = s["mean_terms"]["ga2"]
    pr = s["protocol"]
    rows.append((s["env"], s["scale"], s.get("relief", 1), "\t".join([
        s["env"], f'{s["scale"]:g}', f'{s.get("relief", 1):g}', f'{s["domain"][0]:.1f}',
        f'{s["domain"][1]:.1f}', f'{pr["runs"]}/{pr["best"]}', f"{g:.3e}", f'{PAPER[s["env"]]:.3e}',
        f'{math.log10(g / PAPER[s["env"]]):+.2f}', *[f"{v:.1f}" for v in t],
        f'{s["success_rate"]["ga2"]:.2f}', f'{s["wall_seconds"]:.0f}'])))
for r in sorted(rows):
    print(r[3])
