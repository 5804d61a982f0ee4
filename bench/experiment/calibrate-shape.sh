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
MAX_GA2=8 python3 bench/experiment/calibrate_shape.py "$T" rural-1 rural-2 rural-3
echo "wrote $T"
