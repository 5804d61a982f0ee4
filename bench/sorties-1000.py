#!/usr/bin/env python3
"""1,000 random checkpoints around Mt Washington on the real SRTM3 tile ../shared/dem/N44W072.hgt
for the sorties benchmark (BENCHMARKS.md "Sorties"). Ground under each checkpoint (nearest post) at
most CEILING - CLEARANCE - 30 m so the planner's own validation (bilinear) accepts it; points at
least 150 m apart. Usage: sorties-1000.py HGT OUT.csv [seed]"""
import random, struct, sys

hgt, out = sys.argv[1], sys.argv[2]
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 1
CEILING, CLEARANCE = 1500.0, 50.0
S, N, W, E = 44.15, 44.40, -71.45, -71.15
data = open(hgt, "rb").read()
n = 1201
def h(lat, lon):
    r = round((45.0 - lat) * 1200)
    c = round((lon + 72.0) * 1200)
    v = struct.unpack_from(">h", data, 2 * (r * n + c))[0]
    return v
rng = random.Random(seed)
pts = []
while len(pts) < 1000:
    lat, lon = rng.uniform(S, N), rng.uniform(W, E)
    # the highest of the 3x3 posts around it, for a margin
    hs = [h(lat + di / 1200, lon + dj / 1200) for di in (-1, 0, 1) for dj in (-1, 0, 1)]
    if max(hs) > CEILING - CLEARANCE - 30:
        continue
    if any((lat - a) ** 2 + ((lon - b) * 0.716) ** 2 < (150 / 111_000) ** 2 for a, b in pts):
        continue
    pts.append((lat, lon))
with open(out, "w") as f:
    f.write("lat,lon,name\n")
    for k, (a, b) in enumerate(pts):
        f.write(f"{a:.7f},{b:.7f},c{k + 1:04d}\n")
print(f"wrote {len(pts)} checkpoints to {out}")
