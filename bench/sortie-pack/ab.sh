#!/bin/sh
# A/B of two terraplan binaries on one checkpoint set (issue #16, the packing loss):
#   ab.sh OLD NEW DEM CSV WORK ENDURANCE SEED [extra plan flags]
# Plans with each binary (same flags and seed, one after the other, at nice 10), then
# `terraplan check OUTDIR` and bench/verify-sorties.py on each; prints one line per binary:
# sorties, total flight h, wall s, max RSS, load average, check and verify exits
# (verify-sorties.py needs pymavlink: TERRAPLAN_PYTHON=/work/main/.venv/bin/python or the .venv).
set -u
OLD=$1 NEW=$2 DEM=$3 CSV=$4 WORK=$5 END=$6 SEED=$7
shift 7
HERE=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$WORK"
for tag in old new; do
  if [ $tag = old ]; then TP=$OLD; else TP=$NEW; fi
  OUT="$WORK/$tag-e$END-s$SEED"
  rm -rf "$OUT"
  L0=$(cut -d' ' -f1 /proc/loadavg)
  /usr/bin/time -f "%e %M" -o "$OUT.time" nice -n 10 "$TP" plan --dem "$DEM" --checkpoints "$CSV" \
    --ceiling 1500 --clearance 50 --radius 100 --hover-speed 12 --endurance "$END" --seed "$SEED" \
    "$@" --out "$OUT" > "$OUT.out" 2> "$OUT.err"
  rc=$?
  L1=$(cut -d' ' -f1 /proc/loadavg)
  "$TP" check "$OUT" --dem "$DEM" --clearance 50 --endurance "$END" --checkpoints "$CSV" --radius 100 > "$OUT.check" 2>&1
  crc=$?
  "${TERRAPLAN_PYTHON:-python3}" "$HERE/verify-sorties.py" "$OUT" "$CSV" 100 > "$OUT.verify" 2>&1
  vrc=$?
  python3 - "$OUT" "$OUT.time" "$tag" "$rc" "$crc" "$vrc" "$L0" "$L1" <<'PY'
import json, sys
out, tf, tag, rc, crc, vrc, l0, l1 = sys.argv[1:]
wall, rss = open(tf).read().split()[-2:]
try:
    d = json.load(open(out + "/plan.json"))
    s = d["sorties"]
    h = sum(x["flight_time_s"] for x in s) / 3600
    longest = max(x["flight_time_s"] for x in s) / 60
    print(f"{tag}: exit {rc}, {len(s)} sorties, {h:.2f} h, longest {longest:.1f} min, "
          f"{float(wall):.1f} s wall, {int(rss)//1024} MB, load {l0}-{l1}, check {crc}, verify {vrc}")
except Exception as e:
    print(f"{tag}: exit {rc}, no plan ({e}), {wall} s")
PY
done
