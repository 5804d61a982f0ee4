#!/usr/bin/env python3
"""Issue 15's targets from experiment summaries, beside the paper's numbers.

usage: targets.py DIR/ENV/summary.json ...
Prints one markdown row per case: GA_2 final (ours, paper, ratio), GA_5 final (ours, paper),
ranking, GA_5's generation g reaching GA_2's final and the savings 1 - g/G beside the
paper's, GA_5 success rate (all runs), GA_5's failures (runs that miss a checkpoint only /
collide only / both, and the best runs that succeed; the success check judges the path's
segments continuously), and the mean final terms of GA_2's and GA_5's best runs.
"""
import json
import sys

PAPER = {  # GA_2 final, GA_4 final, GA_5 final, g where GA_5 reaches GA_2, savings
    "rural-1": (1.1e-3, 2.0e-3, 2.49e-3, 140, 0.86),
    "rural-2": (0.58e-3, 8.41e-4, 1.15e-3, 150, 0.85),
    "rural-3": (1.25e-3, None, 2.18e-3, 300, 0.70),
    "rural-4": (1.75e-4, 2.78e-4, 2.9e-4, 60, 0.94),
    "urban-1": (2.6e-4, 4.2e-4, 5.8e-4, 260, 0.74),
    "urban-2": (0.58e-3, 7.26e-4, 1.28e-3, 200, 0.80),
}
print("| case | protocol | scale / relief / degree or footprint | GA_2 ours | paper | ratio | GA_4 ours | GA_5 ours | paper | ranking | GA_5 first | g (paper) | savings vs GA_2 (paper) | within 15 pts | GA_5 success | GA_5 fails: missed / collided / both; best runs ok | GA_2 terms f1/f2/f4/f5 | GA_5 terms f1/f2/f4/f5 |")
print("| --- " * 18 + "|")
for p in sys.argv[1:]:
    s = json.load(open(p))
    e = s["env"]
    g2p, g4p, g5p, gp, svp = PAPER[e]
    ff = s["final_fitness"]
    g2, g5, g4 = ff.get("ga2"), ff.get("ga5"), ff.get("ga4")
    reach = next((r for r in s["ga5_reach"] if r["rival"] == "ga2"), None)
    g = reach and reach["ga5_generation"]
    sv = reach and reach["generation_savings"]
    within = "n/a" if sv is None else ("yes" if abs(sv - svp) <= 0.15 else "no")
    terms = lambda m: "/".join(f"{s['mean_terms'][m][i]:.1f}" for i in (1, 2, 4, 5)) if m in s["mean_terms"] else "-"
    fmt = lambda v: "-" if v is None else f"{v:.3e}"
    pr = s["protocol"]
    fl = s.get("failures", {}).get("ga5")
    fails = "-" if fl is None else (f"{fl['missed_only']} / {fl['collided_only']} / {fl['both']} of {fl['runs']}; "
                                    f"{fl['best_runs_succeeded']}/{fl['best_runs']}")
    print(f"| {e} | {pr['runs']}/{pr['best']} {','.join(pr['methods'])} | {s.get('scale', 1):g} / {s.get('relief', 1):g} / {s.get('degree') or ('F ' + format(s['footprint'], 'g') if s.get('footprint') else '-')} "
          f"| {fmt(g2)} | {g2p:.3g} | {(g2 or float('nan')) / g2p:.2f} | {fmt(g4)} | {fmt(g5)} | {g5p:.3g} "
          f"| {' > '.join(s['ranking'])} | {'yes' if s['ranking'][0] == 'ga5' else 'no'} "
          f"| {g if g is not None else 'never'} ({gp}) | {'-' if sv is None else f'{100 * sv:.0f}%'} ({100 * svp:.0f}%) "
          f"| {within} | {100 * s['success_rate'].get('ga5', float('nan')):.0f}% | {fails} | {terms('ga2')} | {terms('ga5')} |")
