#!/usr/bin/env python3
"""Independent sortie-count reference for terraplan (issue #16).

The problem terraplan's sorties solve, written as a distance/duration-constrained VRP and solved
by PyVRP (hybrid genetic search / iterated local search, a public solver from PyPI) on safe grid
distances of its own (../route-reference/route_reference.py's `SafeGrid`: obstacles at
AL - Sd from the DEM read with numpy, grown by one cell, 8-connected shortest paths with
scikit-image's MCP_Geometric), never terraplan's split or distances:

* nodes: the home (the launch point, from plan.json `home`) and every checkpoint of the CSV;
* a route (sortie) takes `o + L / v + m * hold` seconds for `L` metres through `m`
  checkpoints, where `o` (climb from home to the ceiling plus the descent), `v` (the
  horizontal speed) and `hold` (the hold at each checkpoint) are the problem's constants,
  read from plan.json's `split.lower_bound_parts` (`overhead_s`, `speed_m_s`, `hold_s`);
  each route must take at most the usable endurance `U` (`endurance.usable_s`) and fly at
  most `endurance.usable_m` when a distance limit is set;
* objective: the fewest routes first (a fixed cost per vehicle far above any distance), then
  the least total distance; then the count is pushed down by solving again with one vehicle
  less until that fails within its budget.

Distances. Up to 60 nodes the grid matrix is complete; beyond, each node's search is bounded as
in route_reference (3x the distance to its 12th-nearest node), pairs not reached get that radius
as a *lower* bound, and every pair a solution uses is then computed exactly and the VRP solved
again (warm-started) until the solution uses exact pairs only. Every pair a solution uses is
then string-pulled (route_reference's step 4: straight segments over free cells, WGS84 length)
and its length replaced by the pulled one, again re-solving until every used pair is pulled
(at most --pull-rounds rounds). The final solution is checked in floating point on the lengths
it uses (each a flyable safe polyline: pulled, or else the grid path): every route's time
<= U (and length <= U_m), every checkpoint exactly once.

What this does NOT model (read the comparison with these in mind):
* it flies *through* each checkpoint; terraplan only passes within Rc (the camera radius), up to
  2 Rc shorter per checkpoint (in favour of terraplan);
* its paths are pulled grid polylines over cells grown by one cell (conservative) with no turn
  limit; terraplan flies splines with a turn limit (in favour of the reference) over its own
  clearance model;
* climb and descent: once per route at home, vertical, at the plan.json rates (the same as
  terraplan's estimate); no wind, no acceleration.

Reproducible: a fixed --seed and an iteration budget per solve (--iterations), with a wall
limit (--time-limit seconds per solve) as a backstop, which the JSON says when it was hit.

Usage: sortie_reference.py --plan PLAN.json --dem DEM --checkpoints CPS.csv [--json OUT.json]
"""
import argparse
import json
import math
import os
import sys
import time

import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "route-reference"))
import route_reference as rr  # noqa: E402

UNREACHED_M = 1.0e7  # metres, for a pair with no grid path found
DIST_SCALE = 10.0  # PyVRP distances in integer decimetres
TIME_SCALE = 10.0  # PyVRP durations in integer deciseconds


def constants(plan):
    """The time model from terraplan's plan.json (the problem's constants, not a solution)."""
    lb = plan["split"]["lower_bound_parts"]
    end = plan["endurance"]
    if "speed_m_s" not in lb or "hold_s" not in lb:
        raise SystemExit("plan.json has no split.lower_bound_parts.speed_m_s / hold_s: "
                         "it is older than this reference; plan it again")
    return {
        "overhead_s": float(lb["overhead_s"]),
        "speed_m_s": float(lb["speed_m_s"]),
        "hold_s": float(lb["hold_s"]),
        "usable_s": end["usable_s"],
        "usable_m": end["usable_m"],
        "ceiling": float(plan["settings"]["ceiling"]),
        "clearance": float(plan["settings"]["clearance"]),
        "radius": float(plan["settings"]["radius"]),
        "home": (float(plan["home"][0]), float(plan["home"][1])),
    }


class Distances:
    """Node 0 = home, node k = checkpoint k - 1. Exact grid distances where known (else a lower
    bound), replaced by pulled lengths for the pairs pulled so far."""

    def __init__(self, dem, nodes, ceiling, clearance, cache=None, exact_all=False):
        saved = None
        if cache and os.path.exists(cache):
            z = np.load(cache)
            saved = (bool(z["grow"]), z["D"], z["exact"], z["pulled"])
        # As route_reference: obstacles grown by one cell, unless that cuts a checkpoint off
        # from home (home's row is exact: every route starts and ends there), then ungrown.
        for grow in (True, False) if saved is None else (saved[0],):
            g = rr.SafeGrid(dem, nodes, ceiling, clearance, None, grow,
                            "later" if saved is None else (saved[1], saved[2]))
            g.exact_row(0)
            if not np.all(np.isfinite(g.D[0])):
                continue
            if saved is None:
                if exact_all:  # every row by a full search (no bounded searches first)
                    for a in range(1, len(nodes)):
                        g.exact_row(a)
                else:
                    g.fill()
            full, _ = g.merged()
            if not np.any(full == np.inf):
                break
        else:
            cut = [b for b in range(1, len(nodes)) if not np.isfinite(g.D[0, b])]
            raise SystemExit(f"no safe grid path from home to checkpoint(s) {cut} "
                             f"at limit {g.limit:.1f}")
        self.g = g
        self.pulled = {}  # (a, b) with a < b -> metres
        self.pull_s = 0.0
        self.relax = 0.0  # --relax-radius: Rc taken off at each checkpoint end of a pair
        if saved is not None:
            self.pulled = {(int(a), int(b)): float(d) for a, b, d in saved[3]}

    def exact_all(self, cache=None, every=100):
        """Every row exact (a full search from every node), saving the cache every `every`
        rows so that a restart keeps them. Returns the number of rows searched."""
        todo = [a for a in range(self.g.n) if not self.g.exact[a]]
        for k, a in enumerate(todo):
            self.g.exact_row(a)
            if cache and (k + 1) % every == 0:
                self.save(cache)
                print(f"  exact rows {k + 1} / {len(todo)}", file=sys.stderr, flush=True)
        if cache and todo:
            self.save(cache)
        return len(todo)

    def save(self, cache):
        pulled = np.array([[a, b, d] for (a, b), d in sorted(self.pulled.items())]).reshape(-1, 3)
        np.savez(cache, grow=self.g.grow, D=self.g.D, exact=self.g.exact, pulled=pulled)

    def pull_near(self, per_node):
        """Pull, before any solve, every pair up to 61 nodes, else each node's `per_node`
        nearest known pairs and home's pairs (so the solver starts on pulled lengths)."""
        full, known = self.g.merged()
        n1 = full.shape[0]
        if n1 <= rr.FULL_MATRIX_UP_TO + 1:
            pairs = [(a, b) for a in range(n1) for b in range(a + 1, n1)]
        else:
            pairs = [(0, b) for b in range(1, n1)]
            for a in range(1, n1):
                row = np.where(known[a], full[a], np.inf)
                row[a] = np.inf
                pairs.extend((a, int(b)) for b in np.argsort(row)[:per_node] if np.isfinite(row[b]))
        return self.pull(pairs)

    def matrix(self):
        full, known = self.g.merged()
        # A pair with no grid path found (seen at 1,000 points between two checkpoints that
        # both reach home; not understood) gets a prohibitive length: a solution using it
        # fails the final check.
        full = np.where(np.isfinite(full), full, UNREACHED_M)
        for (a, b), d in self.pulled.items():
            full[a, b] = full[b, a] = min(d, full[a, b])
        if self.relax > 0:
            # Passing within Rc of each checkpoint instead of through it: at most Rc shorter
            # at each checkpoint end (home is flown through).
            ends = np.full(full.shape[0], self.relax)
            ends[0] = 0.0
            full = np.maximum(0.0, full - ends[:, None] - ends[None, :])
            np.fill_diagonal(full, 0.0)
        return full, known

    def exact(self, pairs):
        """Make the pairs exact (a full search from each pair's first node)."""
        _, known = self.g.merged()
        todo = sorted({a for a, b in pairs if not known[a, b]})
        for a in todo:
            self.g.exact_row(a)
        return len(todo)

    def pull(self, pairs):
        """String-pull the pairs not pulled yet (grouped by source: one search each)."""
        t0 = time.time()
        todo = {}
        for a, b in pairs:
            a, b = min(a, b), max(a, b)
            if a != b and (a, b) not in self.pulled:
                todo.setdefault(a, []).append(b)
        g = self.g
        for a, bs in sorted(todo.items()):
            g.mcp.find_costs([g.starts[a]], ends=[g.starts[b] for b in bs], find_all_ends=True)
            for b in bs:
                pts = g.pull(a, b, searched=True)
                ll = [g.latlon(p) for p in pts]
                self.pulled[(a, b)] = sum(rr.seg_len(ll[i], ll[i + 1]) for i in range(len(ll) - 1))
        self.pull_s += time.time() - t0
        return sum(len(v) for v in todo.values())


def build_data(full, c, vehicles):
    from pyvrp import Client, Depot, Location, ProblemData, VehicleType

    n1 = full.shape[0]
    dist = np.ceil(full * DIST_SCALE).astype(np.int64)
    dur = np.ceil(full / c["speed_m_s"] * TIME_SCALE).astype(np.int64)
    np.fill_diagonal(dist, 0)
    np.fill_diagonal(dur, 0)
    hold = int(math.ceil(c["hold_s"] * TIME_SCALE))
    shift = int(math.floor((c["usable_s"] - c["overhead_s"]) * TIME_SCALE)) if c["usable_s"] else None
    kw = {}
    if shift is not None:
        kw["shift_duration"] = max(0, shift)
    if c["usable_m"]:
        kw["max_distance"] = int(math.floor(c["usable_m"] * DIST_SCALE))
    # A fixed cost per vehicle of one full sortie's length (the most a route can fly): one
    # route fewer is worth any added distance a feasible merge can cost, while the duration
    # penalties stay on the scale of the costs (with a fixed cost above the whole distance,
    # HGS at 1,000 clients settled on one route with a huge time warp).
    if c["usable_s"]:
        big = int(c["speed_m_s"] * max(0.0, c["usable_s"] - c["overhead_s"]) * DIST_SCALE) + 1
    else:
        big = int(c["usable_m"] * DIST_SCALE) + 1
    if c["usable_m"]:
        big = min(big, int(c["usable_m"] * DIST_SCALE) + 1)
    vt = VehicleType(num_available=vehicles, fixed_cost=big, **kw)
    locs = [Location(0, 0) for _ in range(n1)]
    clients = [Client(location=k, service_duration=hold) for k in range(1, n1)]
    return ProblemData(locs, clients, [Depot(location=0)], [vt], [dist], [dur])


def greedy(full, c):
    """A feasible start of our own: routes opened at the farthest unrouted checkpoint from home,
    filled by cheapest insertion while the route fits (vectorised over the candidates)."""
    n1 = full.shape[0]
    left = np.ones(n1, dtype=bool)
    left[0] = False
    routes = []
    u = c["usable_s"] if c["usable_s"] else float("inf")
    um = c["usable_m"] if c["usable_m"] else float("inf")
    while left.any():
        cand = np.flatnonzero(left)
        first = int(cand[np.argmax(full[0, cand])])
        r = [first]
        left[first] = False
        length = full[0, first] + full[first, 0]
        while left.any():
            cand = np.flatnonzero(left)
            seq = [0] + r + [0]
            p, q = np.array(seq[:-1]), np.array(seq[1:])
            add = full[p][:, cand] + full[cand][:, q].T - full[p, q][:, None]
            pos = np.argmin(add, axis=0)
            best = add[pos, np.arange(len(cand))]
            t = c["overhead_s"] + (length + best) / c["speed_m_s"] + c["hold_s"] * (len(r) + 1)
            ok = (t <= u) & (length + best <= um)
            if not ok.any():
                break
            k = int(np.argmin(np.where(ok, best, np.inf)))
            r.insert(int(pos[k]), int(cand[k]))
            length += best[k]
            left[cand[k]] = False
        routes.append(r)
    return routes


def routes_of(sol):
    """Routes as lists of node indices (checkpoint k is node k + 1)."""
    return [[a.idx + 1 for a in r if a.is_client()] for r in sol.routes()]


def pairs_of(routes):
    out = []
    for r in routes:
        seq = [0] + r + [0]
        out.extend((seq[i], seq[i + 1]) for i in range(len(seq) - 1))
    return out


def route_cost(r, full, c):
    seq = [0] + r + [0]
    length = sum(full[seq[i], seq[i + 1]] for i in range(len(seq) - 1))
    return c["overhead_s"] + length / c["speed_m_s"] + c["hold_s"] * len(r), length


def solve(dist, c, vehicles, seed, iterations, time_limit, routes=None):
    """One PyVRP solve on the current matrix: (routes, feasible, iterations, seconds, limit hit)."""
    from pyvrp import Solution, solve as pv_solve
    from pyvrp.stop import MaxIterations, MaxRuntime, MultipleCriteria

    full, _ = dist.matrix()
    data = build_data(full, c, vehicles)
    init = None
    if routes is not None and len(routes) <= vehicles:
        init = Solution(data, [[k - 1 for k in r] for r in routes])
    stop = MultipleCriteria([MaxIterations(iterations), MaxRuntime(time_limit)])
    with warnings.catch_warnings():
        # PenaltyBoundWarning when a count below the optimum is tried: expected there.
        warnings.simplefilter("ignore")
        res = pv_solve(data, stop, seed=seed, display=False, collect_stats=False,
                       initial_solution=init)
    best = res.best
    return (routes_of(best), bool(best.is_feasible()), int(res.num_iterations),
            float(res.runtime), res.num_iterations < iterations)


def settle(dist, c, vehicles, seed, iterations, time_limit, pull_rounds, log, routes=None,
           cache=None):
    """Solve, then make every used pair exact and pulled, re-solving until the solution uses
    only exact (and, within pull_rounds, pulled) pairs. Returns (routes, feasible). With a
    cache, the rows made exact and the pairs pulled are saved after each round."""
    rounds = 0
    while True:
        routes, feas, it, secs, hit = solve(dist, c, vehicles, seed + rounds, iterations,
                                            time_limit, routes)
        log.append({"vehicles": vehicles, "routes": len(routes), "feasible": feas,
                    "iterations": it, "seconds": round(secs, 2), "time_limit_hit": hit})
        print(f"  solve: {vehicles} vehicles -> {len(routes)} routes, feasible {feas}, "
              f"{it} iterations, {secs:.1f} s", file=sys.stderr, flush=True)
        if not feas:
            return routes, False
        used = pairs_of(routes)
        made_exact = dist.exact(used)
        pulled = dist.pull(used) if rounds < pull_rounds else 0
        log[-1].update({"made_exact": made_exact, "pulled": pulled})
        print(f"    used pairs made exact: {made_exact} rows, pulled {pulled}", file=sys.stderr,
              flush=True)
        if cache and (made_exact or pulled):
            dist.save(cache)
        rounds += 1
        if made_exact == 0 and pulled == 0:
            full, _ = dist.matrix()
            longest = max(route_cost(r, full, c)[0] for r in routes)
            print(f"    settled: {len(routes)} routes on exact, pulled pairs only; longest "
                  f"{longest:.1f} s", file=sys.stderr, flush=True)
            return routes, True
        if rounds > pull_rounds + 20:
            return routes, True  # checked below on the lengths it uses


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plan", required=True, help="terraplan's plan.json (constants, home)")
    ap.add_argument("--dem", required=True)
    ap.add_argument("--checkpoints", required=True)
    ap.add_argument("--json")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--iterations", type=int, default=20000, help="PyVRP iterations per solve")
    ap.add_argument("--time-limit", type=float, default=120.0, help="wall limit per solve, s")
    ap.add_argument("--pull-rounds", type=int, default=4)
    ap.add_argument("--pull-near", type=int, default=10,
                    help="above 61 nodes, pairs pulled before solving per node (nearest)")
    ap.add_argument("--relax-radius", action="store_true",
                    help="the relaxed model: each pair Rc shorter at each checkpoint end "
                         "(passing within the camera radius Rc, as terraplan may, taken at its "
                         "most favourable); the result is then no flyable plan, a yardstick")
    ap.add_argument("--cache", help="an .npz keeping the matrix and the pulled pairs between runs "
                                    "on the same DEM, checkpoints, home, ceiling and clearance")
    ap.add_argument("--stop-at-bound", action="store_true",
                    help="try no count below plan.json's valid lower bound (saves the solves "
                         "that cannot succeed; uses nothing of terraplan's split)")
    ap.add_argument("--exact-all", action="store_true",
                    help="make every row of the matrix exact (a full search from every node) "
                         "before solving, so that no solve uses a pair known only by a lower "
                         "bound (above 61 nodes; with --cache, saved as it goes)")
    ap.add_argument("--tries", type=int, default=2,
                    help="seeds tried for each count below the best before giving up")
    a = ap.parse_args()
    t_start = time.time()
    plan = json.load(open(a.plan))
    c = constants(plan)
    dem = rr.Dem(a.dem)
    cps = rr.read_checkpoints(a.checkpoints)
    nodes = [c["home"]] + cps
    dist = Distances(dem, nodes, c["ceiling"], c["clearance"], a.cache, a.exact_all)
    exact_rows = dist.exact_all(a.cache) if a.exact_all else 0
    t_matrix = time.time() - t_start
    print(f"  matrix {t_matrix:.1f} s ({exact_rows} rows made exact)", file=sys.stderr, flush=True)
    prepulled = dist.pull_near(a.pull_near)
    if a.cache:
        dist.save(a.cache)
    print(f"  pulled {prepulled} pairs, {dist.pull_s:.1f} s", file=sys.stderr, flush=True)
    if a.relax_radius:
        dist.relax = c["radius"]
    n = len(cps)
    log = []
    # Phase 1: from our greedy start, as many vehicles as it uses; the fixed cost minimises
    # their number.
    start = greedy(dist.matrix()[0], c)
    log.append({"greedy_routes": len(start)})
    routes, feas = settle(dist, c, len(start), a.seed, a.iterations, a.time_limit,
                          a.pull_rounds, log, start, a.cache)
    if a.json:  # the best so far, in case the run is stopped before the end
        with open(a.json + ".partial", "w") as f:
            json.dump({"routes": [[x - 1 for x in r] for r in routes], "feasible": feas}, f)
    if not feas:
        raise SystemExit("PyVRP found no feasible solution (a checkpoint's out-and-back over the "
                         "usable endurance?)")
    # Phase 2: one vehicle less, warm-started from the best, until that fails.
    k = len(routes)
    # --stop-at-bound: below terraplan's valid lower bound (plan.json split.lower_bound, which
    # holds for this model too: it flies through the checkpoints) no count is tried.
    floor = max(1, int(plan["split"]["lower_bound"])) if a.stop_at_bound else 1
    while k > floor:
        # Warm start: the best without its route of fewest checkpoints (PyVRP inserts them).
        drop = min(range(k), key=lambda i: (len(routes[i]), i))
        start = [r for i, r in enumerate(routes) if i != drop]
        found = None
        for t in range(a.tries):
            trial, ok = settle(dist, c, k - 1, a.seed + 1000 * (k - 1) + 100 * t, a.iterations,
                               a.time_limit, a.pull_rounds, log, start if t == 0 else None,
                               a.cache)
            if ok and len(trial) <= k - 1:
                found = trial
                break
        if found is None:
            break
        routes, k = found, len(found)
        if a.json:
            with open(a.json + ".partial", "w") as f:
                json.dump({"routes": [[x - 1 for x in r] for r in routes], "feasible": True}, f)
    # Check the final solution in floating point on the lengths it uses.
    full, known = dist.matrix()
    used = pairs_of(routes)
    seen = sorted(x for r in routes for x in r)
    times, lengths = [], []
    for r in routes:
        t, L = route_cost(r, full, c)
        times.append(t)
        lengths.append(L)
    checks = {
        "every_checkpoint_once": seen == list(range(1, n + 1)),
        "all_used_pairs_exact": all(bool(known[p]) and full[p] < UNREACHED_M for p in used),
        "all_used_pairs_pulled": all((min(p), max(p)) in dist.pulled for p in used if p[0] != p[1]),
        "each_route_within_usable_s": c["usable_s"] is None or all(t <= c["usable_s"] + 1e-6 for t in times),
        "each_route_within_usable_m": c["usable_m"] is None or all(L <= c["usable_m"] + 1e-6 for L in lengths),
    }
    feasible = checks["every_checkpoint_once"] and checks["all_used_pairs_exact"] and \
        checks["each_route_within_usable_s"] and checks["each_route_within_usable_m"]
    out = {
        "pairs_unreached": int((full >= UNREACHED_M).sum()),
        "sorties": len(routes),
        "feasible": feasible,
        "checks": checks,
        "total_flight_s": sum(times),
        "total_km": sum(lengths) / 1000.0,
        "route_s": [round(t, 1) for t in times],
        "routes": [[x - 1 for x in r] for r in routes],  # checkpoint indices (0-based)
        "constants": {k2: v for k2, v in c.items() if k2 != "home"} | {"home": list(c["home"])},
        "grown": dist.g.grow,
        "relaxed_radius_m": dist.relax,
        "pairs_pulled": len(dist.pulled),
        "pairs_pulled_before_solving": prepulled,
        "solves": log,
        "seed": a.seed,
        "stop_at_bound": a.stop_at_bound,
        "exact_all": a.exact_all,
        "rows_made_exact_before_solving": exact_rows,
        "iterations": a.iterations,
        "time_limit_s": a.time_limit,
        "seconds": {"matrix": round(t_matrix, 2), "pull": round(dist.pull_s, 2),
                    "total": round(time.time() - t_start, 2)},
        "versions": versions(),
    }
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    u = c["usable_s"]
    print(f"reference {out['sorties']} sorties, total {out['total_flight_s'] / 3600:.2f} h over "
          f"{out['total_km']:.1f} km; longest {max(times) / 60:.1f} of {u / 60 if u else float('nan'):.1f} min; "
          f"feasible {feasible}; {out['seconds']['total']:.1f} s")
    return 0 if feasible else 1


def versions():
    from importlib.metadata import version

    out = {"python": sys.version.split()[0]}
    for p in ("pyvrp", "numpy", "scikit-image", "elkai"):
        try:
            out[p] = version(p)
        except Exception:  # noqa: BLE001
            out[p] = None
    return out


if __name__ == "__main__":
    sys.exit(main())
