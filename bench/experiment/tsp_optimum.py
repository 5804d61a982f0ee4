#!/usr/bin/env python3
"""Exact closed-tour optimum of a point set (tests/data/tsp fixtures; tests/data/tsp/README.md).

usage: tsp_optimum.py POINTS.json OUT.json
POINTS.json: {"name": ..., "points": [[x, y], ...]} (as written by the ignored test
`dump_environment_checkpoint_sets`). Needs OR-Tools (a separate venv: `pip install ortools`;
not a project dependency). One CP-SAT AddCircuit over the complete directed graph, integer arc
costs round(1e6 * distance), 2 workers; anything but OPTIMAL aborts.
"""
import json
import math
import sys
import time

import ortools
from ortools.sat.python import cp_model

src, dst = sys.argv[1], sys.argv[2]
d = json.load(open(src))
pts = d["points"]
n = len(pts)
dist = [[math.hypot(a[0] - b[0], a[1] - b[1]) for b in pts] for a in pts]
m = cp_model.CpModel()
arcs, lits = [], {}
for i in range(n):
    for j in range(n):
        if i != j:
            v = m.NewBoolVar(f"x{i}_{j}")
            lits[(i, j)] = v
            arcs.append((i, j, v))
m.AddCircuit(arcs)
m.Minimize(sum(round(1e6 * dist[i][j]) * v for (i, j), v in lits.items()))
s = cp_model.CpSolver()
s.parameters.num_workers = 2
s.parameters.max_time_in_seconds = 600
t0 = time.time()
st = s.Solve(m)
if st != cp_model.OPTIMAL:
    sys.exit(f"{src}: solver status {s.StatusName(st)}, not OPTIMAL")
nxt = {i: j for (i, j), v in lits.items() if s.Value(v)}
tour, k = [0], nxt[0]
while k != 0:
    tour.append(k)
    k = nxt[k]
length = sum(dist[tour[i]][tour[(i + 1) % n]] for i in range(n))
out = {
    "name": d["name"],
    "points": pts,
    "optimal_length": length,
    "optimal_tour": tour,
    "rounding_bound": n * 0.5 / 1e6,
    "points_from": "terraplan::experiment::environment(name) checkpoints",
    "computed_with": f"OR-Tools {ortools.__version__} CP-SAT AddCircuit, integer costs "
    f"round(1e6*dist), status OPTIMAL, {time.time() - t0:.1f} s",
}
json.dump(out, open(dst, "w"))
print(dst, length)
