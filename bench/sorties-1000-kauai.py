#!/usr/bin/env python3
"""1,000 random checkpoints on Kauai's land on the real SRTM3 tile ../shared/dem/N22W160.hgt, for the
held-out sorties runs (BENCHMARKS.md "Sorties: ruin and recreate and exact legs"). A point is kept when
all 3x3 posts around it are above sea level and at most CEILING - CLEARANCE - 30 m (the planner's
bilinear validation accepts it) and it is at least 150 m from every kept point. `terraplan checkpoints
random` draws over the whole tile, where 94% of the points fall in the sea. Some points can still be
enclosed by ground above the ceiling (the plan then refuses, naming them). Usage:
sorties-1000-kauai.py HGT OUT.csv [seed]"""
import random, struct, sys

hgt, out = sys.argv[1], sys.argv[2]
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 1
CEILING, CLEARANCE = 700.0, 30.0
S, N, W, E = 22.003, 22.25, -159.8, -159.28
data = open(hgt, "rb").read()
n = 1201


def h(lat, lon):
    r = round((23.0 - lat) * 1200)
    c = round((lon + 160.0) * 1200)
    return struct.unpack_from(">h", data, 2 * (r * n + c))[0]


rng = random.Random(seed)
pts = []
while len(pts) < 1000:
    lat, lon = rng.uniform(S, N), rng.uniform(W, E)
    hs = [h(lat + a / 1200, lon + b / 1200) for a in (-1, 0, 1) for b in (-1, 0, 1)]
    if min(hs) <= 0 or max(hs) > CEILING - CLEARANCE - 30:
        continue
    if any((lat - a) ** 2 + ((lon - b) * 0.927) ** 2 < (150 / 111_000) ** 2 for a, b in pts):
        continue
    pts.append((lat, lon))
with open(out, "w") as f:
    f.write("lat,lon,name\n")
    for k, (a, b) in enumerate(pts):
        f.write(f"{a:.7f},{b:.7f},k{k + 1:04d}\n")
print(f"wrote {len(pts)} checkpoints to {out}")
