#!/usr/bin/env bash
# The two-target calibration of issue 15 (docs/experiment.md, "Two-target calibration"):
# every row of bench/experiment/calibration-dim.tsv, in the order it was produced.
# Target (a): the ordered tour's collided sections (experiment --tour-only, no GA);
# target (b): GA_2 alone, paper mode, 6 runs / best 4. GA_5 is never run.
# The rule is in bench/experiment/calibrate_dim.py's docstring.
#
#   bench/experiment/calibrate-dim.sh [OUT.tsv]      (default: a new file in /tmp)
set -euo pipefail
cd "$(dirname "$0")/../.."
T=${1:-$(mktemp /tmp/calibration-dim.XXXX.tsv)}
rm -f "$T"
py=bench/experiment/calibrate_dim.py
seqr() { python3 -c "import sys; a,b,s=map(float,sys.argv[1:]); n=round((b-a)/s); print(' '.join(f'{a+i*s:.2f}' for i in range(n+1)))" "$@"; }
# Pass 1: the grid of calibrate_dim.py, at most 4 GA_2 studies per case.
PASS=1 MAX_GA2=4 python3 $py "$T" rural-1 rural-2 rural-3 rural-4 urban-1 urban-2
# Pass 2: finer relief (the count moves with r only, in steps), at most 30 GA_2 studies per case.
export PASS=2 MAX_GA2=30
GRID_K="0.35 0.4 0.5" GRID_R="$(seqr 0.60 0.70 0.01)" python3 $py "$T" urban-2
for e in rural-3 rural-2 rural-1; do
  GRID_K="0.3 0.4 0.5 0.75" GRID_R="$(seqr 0.90 1.15 0.01)" python3 $py "$T" $e
done
GRID_K="0.4 0.5 0.6" GRID_R="1.1 1.2 1.3 1.4 1.5" python3 $py "$T" urban-1
# Pass 3: smaller scales where pass 2 found no GA_2 within 2x (GA_2 collided less at smaller k).
PASS=3 GRID_K="0.15 0.2 0.25" GRID_R="$(seqr 0.90 1.10 0.01)" python3 $py "$T" rural-3
echo "wrote $T"
