#!/usr/bin/env bash
# A/B of two further readings of GA_5's initial population (issue 15, 2026-12-17; docs/experiment.md,
# table "Why GA_5 lost in paper mode", rows 6 and 13). Paper mode, 9 runs / best 6, GA_2 vs GA_5, seed 1.
#
# The readings are not in the code (neither was kept); they are the temporary switches of
# bench/experiment/ab-ga5-readings.patch (environment variables, read in paper mode only):
#   TERRAPLAN_AB_TYPE2=all-hits   FCM with nc (= 8, GA_3/GA_4's) centres over every collided point
#   TERRAPLAN_AB_PERTURB=added    eqs. 34-36 with j = 1..s: only the inserted points perturbed
# Usage: git apply bench/experiment/ab-ga5-readings.patch && cargo build --release
#        bench/experiment/ab-ga5-readings.sh OUTDIR && bench/experiment/ab_table.py OUTDIR/*/*/summary.json
#        git apply -R bench/experiment/ab-ga5-readings.patch
set -u
cd "$(dirname "$0")/../.."
BIN=${TERRAPLAN_BIN:-${CARGO_TARGET_DIR:-target}/release/terraplan}
OUT=${1:?usage: ab-ga5-readings.sh OUTDIR}
for v in base all-hits added; do
  for env in rural-1 rural-2 urban-2; do
    unset TERRAPLAN_AB_TYPE2 TERRAPLAN_AB_PERTURB
    case $v in all-hits) export TERRAPLAN_AB_TYPE2=all-hits ;; added) export TERRAPLAN_AB_PERTURB=added ;; esac
    echo "== $v $env $(date -u +%T) load $(cut -d' ' -f1-3 /proc/loadavg)"
    nice -n 10 "$BIN" experiment --env "$env" --paper --methods ga2,ga5 --runs 9 --best 6 --seed 1 \
      --out "$OUT/$v/$env" >/dev/null
  done
done
