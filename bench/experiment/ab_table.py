#!/usr/bin/env python3
"""The A/B table of bench/experiment/ab-ga5-readings.sh: usage ab_table.py OUT/VARIANT/ENV/summary.json ..."""
import json,sys,glob,os
print("| case, variant | GA_2 final | GA_5 final | ranking | g | gen. savings | success GA_2 / GA_5 | GA_5 fails | GA_5 dim | GA_2 terms | GA_5 terms | wall |")
print("| --- "*12+"|")
for p in sys.argv[1:]:
    s=json.load(open(p)); v=p.split('/')[-3]; e=s['env']
    ff=s['final_fitness']; r=next((r for r in s['ga5_reach'] if r['rival']=='ga2'),None)
    g=r and r['ga5_generation']; sv=r and r['generation_savings']
    fl=s['failures']['ga5']
    t=lambda m:"/".join(f"{s['mean_terms'][m][i]:.1f}" for i in (1,2,4,5))
    print(f"| {e}, {v} | {ff['ga2']:.3e} | {ff['ga5']:.3e} | {' > '.join(s['ranking'])} | {g if g is not None else 'never'} | {'-' if sv is None else f'{100*sv:.0f}%'} | {100*s['success_rate']['ga2']:.0f}% / {100*s['success_rate']['ga5']:.0f}% | {fl['missed_only']}/{fl['collided_only']}/{fl['both']}; best {fl['best_runs_succeeded']}/{fl['best_runs']} | {s['mean_dimension']['ga5']:.1f} | {t('ga2')} | {t('ga5')} | {s['wall_seconds']:.0f} s |")
