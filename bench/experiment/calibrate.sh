#!/usr/bin/env bash
# Calibration sweep of the experiment's environments (issue 15.1, docs/experiment.md).
#
# For each environment, each horizontal scale factor K (SCALES) and each height multiplier
# R (RELIEFS, synthetic terrains only), run paper mode, GA_2 ALONE
# (GA_5 is never run here), a reduced protocol, and print GA_2's final fitness beside the
# paper's GA_2 value with the mean final utility terms of the best runs.
#
#   bench/experiment/calibrate.sh [ENV...]          (default: all six)
#   SCALES="0.4 0.5" RELIEFS="0.8 0.9 1" RUNS=6 BEST=4 SEED=1 bench/experiment/calibrate.sh rural-1
#
# Output: one line per (env, scale) on stdout, tab-separated:
#   env scale relief domain_w domain_h ga2_final paper_ga2 log10_ratio f f1 f2 f3 f4 f5 success wall_s
# The procedure that picks the calibrated (scale, relief) from this output is in
# docs/experiment.md ("Calibration").
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=${TERRAPLAN_BIN:-${CARGO_TARGET_DIR:-target}/release/terraplan}
RUNS=${RUNS:-6}
BEST=${BEST:-4}
SEED=${SEED:-1}
OUT=${OUT:-$(mktemp -d)}
ENVS=("$@")
[ ${#ENVS[@]} -eq 0 ] && ENVS=(rural-1 rural-2 rural-3 rural-4 urban-1 urban-2)
# The paper's GA_2 final fitness per case (section 4 text; Figs. 9-14(a)).
paper_ga2() {
  case "$1" in
    rural-1) echo 1.1e-3 ;; rural-2) echo 0.58e-3 ;; rural-3) echo 1.25e-3 ;;
    rural-4) echo 1.75e-4 ;; urban-1) echo 2.6e-4 ;; urban-2) echo 0.58e-3 ;;
  esac
}
printf 'env\tscale\trelief\tdomain_w\tdomain_h\tga2_final\tpaper_ga2\tlog10_ratio\tf\tf1\tf2\tf3\tf4\tf5\tsuccess\twall_s\n'
for env in "${ENVS[@]}"; do
  reliefs=${RELIEFS:-1}
  [ "$env" = rural-4 ] && reliefs=1
  for k in ${SCALES:-0.3 0.4 0.5 0.6 0.7 0.85 1.0}; do
  for z in $reliefs; do
    d="$OUT/$env-$k-$z"
    nice -n 10 "$BIN" experiment --env "$env" --scale "$k" --relief "$z" --paper --methods ga2 \
      --runs "$RUNS" --best "$BEST" --seed "$SEED" --out "$d" >/dev/null
    python3 - "$d/summary.json" "$(paper_ga2 "$env")" <<'PY'
import json, math, sys
s = json.load(open(sys.argv[1]))
p = float(sys.argv[2])
g = s["final_fitness"]["ga2"]
t = s["mean_terms"]["ga2"]
print("\t".join([s["env"], f'{s["scale"]:g}', f'{s["relief"]:g}', f'{s["domain"][0]:.1f}', f'{s["domain"][1]:.1f}',
                 f"{g:.3e}", f"{p:.3e}", f"{math.log10(g / p):+.2f}",
                 *[f"{v:.1f}" for v in t], f'{s["success_rate"]["ga2"]:.2f}',
                 f'{s["wall_seconds"]:.0f}']))
PY
  done
  done
done
