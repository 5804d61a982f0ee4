#!/usr/bin/env bash
# The shape sweep of issue 15 (docs/experiment.md, "Shape sweep"): every row of
# bench/experiment/calibration-shape.tsv. The rule is in calibrate_shape.py's docstring.
# GA_3, GA_4 and GA_5 are never run.
#
#   bench/experiment/calibrate-shape.sh [OUT.tsv]      (default: a new file in /tmp)
set -euo pipefail
cd "$(dirname "$0")/../.."
T=${1:-$(mktemp /tmp/calibration-shape.XXXX.tsv)}
rm -f "$T"
# Pass 1: the Bezier degree on rural-1..3.
PASS=1 MAX_GA2=8 python3 bench/experiment/calibrate_shape.py "$T" rural-1 rural-2 rural-3
# Pass 2 (rule in the docstring, fixed before its rows): rural-2 to degree 40, the urban
# prisms' footprint.
PASS=2 MAX_GA2=8 DEGREES="8 10 12 14 16 20 24 28 32 40" python3 bench/experiment/calibrate_shape.py "$T" rural-2
PASS=2 MAX_GA2=8 python3 bench/experiment/calibrate_shape.py "$T" urban-1 urban-2
echo "wrote $T"
