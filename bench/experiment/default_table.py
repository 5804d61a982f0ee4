#!/usr/bin/env python3
"""Default-mode (or any) study summaries as one markdown row per case.

usage: default_table.py DIR/ENV/summary.json ...
Columns: final GA fitness per method (the curves' end), ranking, GA_5 against GA_2 (generation g
where GA_5's curve reaches GA_2's final, generation-based savings 1 - g/G and evaluation-based
savings), success per method (all runs; the continuous segment check), GA_5's failures (missed
only / collided only / both; best runs that succeed), the ranking after the post-GA search, the
curves' extras, wall time.
"""
import json
import sys

M = ["ga1", "ga2", "ga3", "ga4", "ga5"]
print("| case | protocol | " + " | ".join(m.upper() for m in M) + " | ranking (GA) | GA_5 vs GA_2: g, gen. savings, eval. savings | success GA_1..GA_5 | GA_5 fails | searched ranking | curve extras | wall |")
print("| --- " * (9 + len(M)) + "|")
for p in sys.argv[1:]:
    s = json.load(open(p))
    ff = s["final_fitness"]
    r = next((x for x in s["ga5_reach"] if x["rival"] == "ga2"), None)
    if r is None or r["ga5_generation"] is None:
        vs = "never"
    else:
        vs = f"{r['ga5_generation']}, {100 * r['generation_savings']:.0f}%, {100 * r['savings']:.0f}%"
    succ = " / ".join("-" if m not in s["success_rate"] else f"{100 * s['success_rate'][m]:.0f}" for m in M) + "%"
    fl = s.get("failures", {}).get("ga5")
    fails = "-" if fl is None else f"{fl['missed_only']}/{fl['collided_only']}/{fl['both']} of {fl['runs']}; best {fl['best_runs_succeeded']}/{fl['best_runs']}"
    pr = s["protocol"]
    cells = " | ".join("-" if m not in ff else f"{ff[m]:.3e}" for m in M)
    print(f"| {s['env']} | {pr['runs']}/{pr['best']}{' paper' if pr.get('paper') else ''} | {cells} | {' > '.join(s['ranking'])} | {vs} | {succ} | {fails} "
          f"| {' > '.join(s['searched_ranking'])} | {s.get('curve_extras', '')} | {s['wall_seconds']:.0f} s |")
