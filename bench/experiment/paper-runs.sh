#!/usr/bin/env bash
# Paper-mode studies at the calibrated environments (issue 15 items 2 and 4), then the
# target table (bench/experiment/targets.py).
#
#   RUNS=9 BEST=6 METHODS=ga2,ga4,ga5 bench/experiment/paper-runs.sh OUTDIR [ENV...]
#   EXTRA="--degree 16 --relief 0.94" bench/experiment/paper-runs.sh OUTDIR rural-1
#
# Defaults: the paper's protocol (30 runs, best 20) and the methods the paper ran per case
# (GA_1..GA_5 on rural-1..3, GA_2..GA_5 elsewhere), seed 1. Each study writes OUTDIR/ENV/
# (summary.json, convergence.csv/.png/.svg, path.png).
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=${TERRAPLAN_BIN:-${CARGO_TARGET_DIR:-target}/release/terraplan}
OUTDIR=${1:?usage: paper-runs.sh OUTDIR [ENV...]}
shift
ENVS=("$@")
[ ${#ENVS[@]} -eq 0 ] && ENVS=(rural-1 rural-2 rural-3 rural-4 urban-1 urban-2)
for env in "${ENVS[@]}"; do
  case "$env" in
    rural-1|rural-2|rural-3) m=${METHODS:-ga1,ga2,ga3,ga4,ga5} ;;
    *) m=${METHODS:-ga2,ga3,ga4,ga5} ;;
  esac
  nice -n 10 "$BIN" experiment --env "$env" --paper --methods "$m" --runs "${RUNS:-30}" \
    --best "${BEST:-20}" --seed "${SEED:-1}" ${EXTRA:-} --out "$OUTDIR/$env"
done
python3 "$(dirname "$0")/targets.py" "$OUTDIR"/*/summary.json
