#!/usr/bin/env python3
"""Flyable camera-radius evaluation of sortie routes (issue #16), independent of terraplan's planner.

A route home -> c1 .. cm -> home only has to *pass within Rc* (the camera radius) of each
checkpoint c_i. This finds touch points p_i (seg_len(c_i, p_i) <= Rc; the path goes through
p_i) that make the flown length short, where every leg p_i -> p_{i+1} is the shortest safe
path on ../route-reference/route_reference.py's `SafeGrid` (obstacles at AL - Sd grown by one
cell; 8-connected MCP_Geometric path from p_i's cell to p_{i+1}'s, string-pulled into straight
segments over free cells, WGS84 length), by alternating:

1. legs fixed: each leg's corner points (the pulled polyline's vertices next to its ends) are
   held, and all touch points are moved at once within their disks to minimise the pieces
   that touch them: corner -> p_i -> corner, or p_i -> p_{i+1} for a straight leg (a small
   convex problem: a sum of Euclidean norms, affine in each point's east/north offset from
   its checkpoint, over disks; SLSQP on the norms smoothed by 1 mm);
2. the legs are searched and pulled again from the new touch points; the move is kept only
   when the route's true (WGS84, pulled) length drops; if the joint move does not, each touch
   point is tried alone (the same convex problem with its two corners), kept when its two
   legs' true length drops;
3. stop when the length drops by less than 1 cm (or after --max-iter rounds).

The start is the through-point route (p_i = c_i). A touch point whose cell is an obstacle is
drawn back towards the checkpoint until its cell is free. The result is a flyable safe polyline
(under the same model as sortie_reference.py: pulled grid polylines, no turn limit, no
acceleration); its time is the plan.json model `o + L / v + m * hold`, which must be at most
the usable endurance U.

Every vertex of the result is then checked independently of the search: each touch point
within Rc of its checkpoint (WGS84), and every segment sampled at 1/8 cell over cells whose
highest DEM post is at most AL - Sd (the ungrown obstacles; a checkpoint's own cell excepted,
as in the reference).

Used by search_flyable.py (step 2 of the issue's item) and tested by test_flyable.py.

Usage: flyable.py --plan PLAN.json --dem DEM --checkpoints CPS.csv --ref REF.json [--json OUT]
       [--cache grid-cache.npz]
REF.json: a sortie_reference.py JSON (its `routes`, 0-based checkpoint indices).
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "route-reference"))
sys.path.insert(0, HERE)
import route_reference as rr  # noqa: E402

EPS_M = 1e-3  # smoothing of the norms in the convex step, metres
TOL_M = 0.01  # stop when a round saves less than this, metres
RC_MARGIN_M = 0.01  # touch points are kept this far inside the disk


def local_scale(lat):
    """Metres per degree (east, north) at latitude `lat` (WGS84)."""
    m, n = rr.radii(lat)
    return math.radians(1.0) * n * math.cos(math.radians(lat)), math.radians(1.0) * m


class Leg:
    __slots__ = ("pts", "length")

    def __init__(self, pts, length):
        self.pts = pts  # lat/lon vertices, both ends included
        self.length = length


class Flyer:
    """Touch-point optimisation on one SafeGrid whose nodes are [home] + checkpoints."""

    def __init__(self, grid, nodes_ll, radius):
        self.g = grid
        self.radius = float(radius)
        self.nodes_ll = [(float(a), float(b)) for a, b in nodes_ll]  # the grid's points, lat/lon
        self.cache = {}
        self.searches = 0
        # Metres per cell (row, col) at the crop's middle, for tightening only (lengths are WGS84).
        mid = grid.dem.latlon(grid.r_lo + 0.5 * grid.ncr, grid.c_lo + 0.5 * grid.ncc)
        sx, sy = local_scale(mid[0])
        self.cell_m = (grid.dem.dlat * sy, grid.dem.dlon * sx)

    # --- grid geometry -------------------------------------------------------------------
    def crop_rc(self, ll):
        r, c = self.g.dem.rc(ll[0], ll[1])
        return r - self.g.r_lo, c - self.g.c_lo

    def cell(self, ll):
        r, c = self.crop_rc(ll)
        return int(math.floor(r)), int(math.floor(c))

    def cell_free(self, ll):
        i, j = self.cell(ll)
        g = self.g
        return 0 <= i < g.ncr and 0 <= j < g.ncc and bool(g.free[i, j])

    def start_of(self, ll, node):
        """The search start cell and the skipped cell of a touch point: its own cell when free;
        the checkpoint itself (node) starts where the reference starts it (its nearest free
        cell when its own is an obstacle)."""
        if node is not None and ll == self.nodes_ll[node]:
            return self.g.starts[node], self.g.cp_cells[node]
        if not self.cell_free(ll):
            raise ValueError(f"touch point {ll} is not over a free cell")
        c = self.cell(ll)
        return c, c

    def leg(self, pa, na, pb, nb):
        """Shortest safe path pa -> pb (lat/lon), string-pulled; na/nb the nodes they touch.
        Searched and pulled from either end (MCP's path and the greedy pull depend on the
        direction), the shorter kept."""
        key = (round(pa[0], 9), round(pa[1], 9), round(pb[0], 9), round(pb[1], 9))
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        one = self._pulled(pa, na, pb, nb)
        two = self._pulled(pb, nb, pa, na)
        res = one if one.length <= two.length else Leg(two.pts[::-1], two.length)
        self.cache[key] = res
        self.cache[(key[2], key[3], key[0], key[1])] = Leg(res.pts[::-1], res.length)
        return res

    def _pulled(self, pa, na, pb, nb):
        g = self.g
        sa, ka = self.start_of(pa, na)
        sb, kb = self.start_of(pb, nb)
        self.searches += 1
        if sa == sb:
            cells = [sa]
        else:
            cum, _ = g.mcp.find_costs([sa], ends=[sb], find_all_ends=True)
            if not np.isfinite(cum[sb]):
                # Not connected on the grid (a touch point in a pocket): never kept.
                return Leg([pa, pb], math.inf)
            cells = list(g.mcp.traceback(sb))
        ra, rb = self.crop_rc(pa), self.crop_rc(pb)
        pts = [ra] + [(i + 0.5, j + 0.5) for i, j in cells] + [rb]
        skip = {ka, kb}
        out = self.tighten(g.string_pull(pts, skip), skip)
        ll = [pa] + [g.latlon(p) for p in out[1:-1]] + [pb]
        return Leg(ll, sum(rr.seg_len(ll[k], ll[k + 1]) for k in range(len(ll) - 1)))

    def tighten(self, pts, skip):
        """The greedy pull's polyline made tauter: its vertices are cell centres, and the greedy
        pass skips a corner it can see past, so each interior vertex is moved (as far as both its
        segments stay over free cells, sampled as the pull samples them) towards the straight
        line between its neighbours, slid along either of its segments, then by pattern steps of
        1/4 .. 1/64 cell; a vertex whose
        neighbours see each other is dropped. Ends fixed. Crop (row, col) coordinates."""
        g = self.g
        if len(pts) <= 2:
            return pts
        dy, dx = self.cell_m

        def d(p, q):
            return math.hypot((p[0] - q[0]) * dy, (p[1] - q[1]) * dx)

        def ok(p, q):
            return g.seg_free(p, q, skip)

        pts = [tuple(map(float, p)) for p in pts]
        for _ in range(30):
            gain = 0.0
            k = 1
            while k < len(pts) - 1:
                a, v, b = pts[k - 1], pts[k], pts[k + 1]
                if ok(a, b):
                    gain += d(a, v) + d(v, b) - d(a, b)
                    del pts[k]
                    continue
                # Towards the foot of v on the chord ab (in metric coordinates).
                ax, ay = a[1] * dx, a[0] * dy
                bx, by = b[1] * dx, b[0] * dy
                vx, vy = v[1] * dx, v[0] * dy
                ux, uy = bx - ax, by - ay
                t = max(0.0, min(1.0, ((vx - ax) * ux + (vy - ay) * uy) / max(ux * ux + uy * uy, 1e-12)))
                foot = ((ay + t * uy) / dy, (ax + t * ux) / dx)
                lo, hi = 0.0, 1.0
                for _ in range(10):
                    mid = 0.5 * (lo + hi)
                    q = (v[0] + mid * (foot[0] - v[0]), v[1] + mid * (foot[1] - v[1]))
                    if ok(a, q) and ok(q, b):
                        lo = mid
                    else:
                        hi = mid
                best, best_len = v, d(a, v) + d(v, b)
                if lo > 0.0:
                    q = (v[0] + lo * (foot[0] - v[0]), v[1] + lo * (foot[1] - v[1]))
                    if d(a, q) + d(q, b) < best_len:
                        best, best_len = q, d(a, q) + d(q, b)
                # Slides along either segment (past a corner the vertex wraps, sliding back
                # towards the corner never lengthens the path).
                for nb in (a, b):
                    f = 0.5
                    while f > 1e-3:
                        q = (best[0] + f * (nb[0] - best[0]), best[1] + f * (nb[1] - best[1]))
                        ql = d(a, q) + d(q, b)
                        if ql < best_len - 1e-6 and ok(a, q) and ok(q, b):
                            best, best_len = q, ql
                        else:
                            f *= 0.5
                for step in (0.25, 0.0625, 1.0 / 64):
                    moved = True
                    while moved:
                        moved = False
                        for ex, ey in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
                            q = (best[0] + step * ey, best[1] + step * ex)
                            ql = d(a, q) + d(q, b)
                            if ql < best_len - 1e-6 and ok(a, q) and ok(q, b):
                                best, best_len, moved = q, ql, True
                                break
                gain += d(a, v) + d(v, b) - best_len
                pts[k] = best
                k += 1
            if gain < 1e-3:
                break
        return pts

    # --- the convex step -----------------------------------------------------------------
    def _frame(self, ref):
        sx, sy = local_scale(ref[0])
        return lambda ll: np.array([(ll[1] - ref[1]) * sx, (ll[0] - ref[0]) * sy])

    def convex_step(self, nodes, P, legs, which):
        """Move the touch points `which` (indices into P, 1..m) within their disks with the
        legs' corners fixed, minimising the pieces that touch them. Returns the new P."""
        from scipy.optimize import minimize

        ref = P[0]
        to_xy = self._frame(ref)
        sx0, sy0 = local_scale(ref[0])
        which = list(which)
        idx = {i: k for k, i in enumerate(which)}
        # Point i at offset (e, n) metres from its checkpoint in the checkpoint's own frame:
        # xy = C_i + A_i (e, n), A_i diagonal (the two frames' scale ratio).
        C, A = {}, {}
        for i in which:
            c = self.nodes_ll[nodes[i]]
            sx, sy = local_scale(c[0])
            C[i] = to_xy(c)
            A[i] = np.array([sx0 / sx, sy0 / sy])
        fixed_xy = {i: to_xy(P[i]) for i in range(len(P)) if i not in idx}
        # Pieces: (i, j) meaning point i to point j (both may move), or (i, xy) a fixed corner.
        pieces = []
        for k in range(len(P) - 1):
            pts = legs[k].pts
            a, b = k, k + 1
            if len(pts) == 2:
                if a in idx or b in idx:
                    pieces.append((a, b))
            else:
                if a in idx:
                    pieces.append((a, to_xy(pts[1])))
                if b in idx:
                    pieces.append((b, to_xy(pts[-2])))

        def unpack(z):
            return {i: C[i] + A[i] * z[2 * idx[i] : 2 * idx[i] + 2] for i in which}

        def pos(i, X):
            return X[i] if i in X else fixed_xy[i]

        def f(z):
            X = unpack(z)
            val, grad = 0.0, np.zeros_like(z)
            for p, q in pieces:
                xp = pos(p, X)
                xq = pos(q, X) if not isinstance(q, np.ndarray) else q
                d = xp - xq
                r = math.sqrt(float(d @ d) + EPS_M * EPS_M)
                val += r
                u = d / r
                if p in idx:
                    grad[2 * idx[p] : 2 * idx[p] + 2] += u * A[p]
                if not isinstance(q, np.ndarray) and q in idx:
                    grad[2 * idx[q] : 2 * idx[q] + 2] -= u * A[q]
            return val, grad

        r2 = (self.radius - RC_MARGIN_M) ** 2
        z0 = []
        for i in which:
            c = self.nodes_ll[nodes[i]]
            sx, sy = local_scale(c[0])
            z0 += [(P[i][1] - c[1]) * sx, (P[i][0] - c[0]) * sy]
        z0 = np.array(z0, dtype=float)
        cons = [{"type": "ineq",
                 "fun": (lambda z, k=k: r2 - z[2 * k] ** 2 - z[2 * k + 1] ** 2),
                 "jac": (lambda z, k=k: np.concatenate([np.zeros(2 * k), [-2 * z[2 * k], -2 * z[2 * k + 1]],
                                                        np.zeros(len(z) - 2 * k - 2)]))}
                for k in range(len(which))]
        res = minimize(f, z0, jac=True, method="SLSQP", constraints=cons,
                       options={"maxiter": 200, "ftol": 1e-6})
        z = res.x
        newP = list(P)
        for k, i in enumerate(which):
            e, n = z[2 * k], z[2 * k + 1]
            rr_ = math.hypot(e, n)
            lim = self.radius - RC_MARGIN_M
            if rr_ > lim:
                e, n = e * lim / rr_, n * lim / rr_
            newP[i] = self.offset(nodes[i], e, n)
        return newP

    def offset(self, node, e, n):
        c = self.nodes_ll[node]
        sx, sy = local_scale(c[0])
        return (c[0] + n / sy, c[1] + e / sx)

    def make_free(self, node, p_old, p_new):
        """p_new if its cell is free, else the farthest free point from p_old towards it
        (bisection), else p_old."""
        if p_new == self.nodes_ll[node] or self.cell_free(p_new):
            return p_new
        lo, hi = 0.0, 1.0
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            q = (p_old[0] + mid * (p_new[0] - p_old[0]), p_old[1] + mid * (p_new[1] - p_old[1]))
            if self.cell_free(q):
                lo = mid
            else:
                hi = mid
        if lo == 0.0:
            return p_old
        return (p_old[0] + lo * (p_new[0] - p_old[0]), p_old[1] + lo * (p_new[1] - p_old[1]))

    # --- a route ---------------------------------------------------------------------------
    def route(self, route_nodes, max_iter=50, start=None):
        """route_nodes: checkpoint nodes (>= 1) in flying order; home is node 0 at both ends.
        `start`: touch points to start from (lat/lon, one per checkpoint; default the
        checkpoints themselves). Returns a dict with the through length, the flyable length,
        the touch points, legs."""
        nodes = [0] + list(route_nodes) + [0]
        P = [self.nodes_ll[k] for k in nodes]
        legs = [self.leg(P[k], nodes[k], P[k + 1], nodes[k + 1]) for k in range(len(P) - 1)]
        through = sum(lg.length for lg in legs)
        if start is not None:
            P = [P[0]] + [self.make_free(k, self.nodes_ll[k], q) for k, q in zip(route_nodes, start)] + [P[-1]]
            legs = [self.leg(P[k], nodes[k], P[k + 1], nodes[k + 1]) for k in range(len(P) - 1)]
        total = sum(lg.length for lg in legs)
        rounds = 0
        m = len(route_nodes)
        for rounds in range(1, max_iter + 1):
            before = total
            # Joint move of every touch point.
            cand = self.convex_step(nodes, P, legs, range(1, m + 1))
            cand = [P[0]] + [self.make_free(nodes[i], P[i], cand[i]) for i in range(1, m + 1)] + [P[-1]]
            new_legs = [self.leg(cand[k], nodes[k], cand[k + 1], nodes[k + 1]) for k in range(len(P) - 1)]
            new_total = sum(lg.length for lg in new_legs)
            if new_total < total - 1e-6:
                P, legs, total = cand, new_legs, new_total
            else:
                # One touch point at a time.
                for i in range(1, m + 1):
                    q = self.convex_step(nodes, P, legs, [i])[i]
                    q = self.make_free(nodes[i], P[i], q)
                    if q == P[i]:
                        continue
                    l1 = self.leg(P[i - 1], nodes[i - 1], q, nodes[i])
                    l2 = self.leg(q, nodes[i], P[i + 1], nodes[i + 1])
                    if l1.length + l2.length < legs[i - 1].length + legs[i].length - 1e-6:
                        total += l1.length + l2.length - legs[i - 1].length - legs[i].length
                        P[i] = q
                        legs[i - 1], legs[i] = l1, l2
            if before - total < TOL_M:
                break
        total = sum(lg.length for lg in legs)
        return {"nodes": nodes, "touch": P, "legs": legs, "through_m": through,
                "flyable_m": total, "rounds": rounds}

    # --- the independent check ---------------------------------------------------------------
    def check(self, res, limit):
        """Each touch point within Rc (WGS84) and every segment over cells whose highest post is
        <= limit (from the DEM posts, not the grid's masks), a checkpoint's own cell excepted."""
        g = self.g
        dem = g.dem
        worst_rc = 0.0
        for k, p in zip(res["nodes"][1:-1], res["touch"][1:-1]):
            worst_rc = max(worst_rc, rr.seg_len(self.nodes_ll[k], p))
        bad = 0
        own = {g.cp_cells[k] for k in res["nodes"]}
        for lg in res["legs"]:
            for a, b in zip(lg.pts[:-1], lg.pts[1:]):
                ra, rb = self.crop_rc(a), self.crop_rc(b)
                steps = max(1, int(math.ceil(8 * max(abs(rb[0] - ra[0]), abs(rb[1] - ra[1])))))
                for t in np.arange(steps + 1) / steps:
                    i = int(math.floor(ra[0] + t * (rb[0] - ra[0])))
                    j = int(math.floor(ra[1] + t * (rb[1] - ra[1])))
                    if (i, j) in own:
                        continue
                    R, C = g.r_lo + i, g.c_lo + j
                    posts = dem.h[R : R + 2, C : C + 2]
                    if posts.shape != (2, 2) or not np.all(posts <= limit):
                        bad += 1
        return {"max_touch_offset_m": worst_rc, "within_rc": worst_rc <= self.radius + 1e-6,
                "samples_over_obstacles": bad}


def evaluate(flyer, routes, c, limit, max_iter=50, restarts=0, seed=1):
    """Every route (lists of checkpoint nodes) evaluated; times by the plan.json model.
    `restarts`: also that many starts from random touch points (uniform in 0.95 Rc, `seed`),
    the shortest kept (a check of the optimisation's local optima)."""
    import random

    rnd = random.Random(seed)
    out = []
    for r in routes:
        t0 = time.time()
        res = flyer.route(r, max_iter)
        first = res["flyable_m"]
        for _ in range(restarts):
            st = []
            for k in r:
                ang, rad = rnd.uniform(0.0, 2.0 * math.pi), 0.95 * flyer.radius * math.sqrt(rnd.random())
                st.append(flyer.offset(k, rad * math.cos(ang), rad * math.sin(ang)))
            alt = flyer.route(r, max_iter, start=st)
            if alt["flyable_m"] < res["flyable_m"]:
                res = alt
        chk = flyer.check(res, limit)
        t = c["overhead_s"] + res["flyable_m"] / c["speed_m_s"] + c["hold_s"] * len(r)
        t_through = c["overhead_s"] + res["through_m"] / c["speed_m_s"] + c["hold_s"] * len(r)
        out.append({
            "checkpoints": [k - 1 for k in r],
            "through_m": round(res["through_m"], 2),
            "flyable_m": round(res["flyable_m"], 2),
            "through_s": round(t_through, 1),
            "flyable_s": round(t, 1),
            "fits": t <= c["usable_s"] + 1e-6 and (not c["usable_m"] or res["flyable_m"] <= c["usable_m"]),
            "rounds": res["rounds"],
            "restarts_saved_m": round(first - res["flyable_m"], 2),
            "seconds": round(time.time() - t0, 2),
            "check": chk,
            "touch": [[round(p[0], 8), round(p[1], 8)] for p in res["touch"][1:-1]],
            "leg_m": [round(lg.length, 2) for lg in res["legs"]],
        })
    return out


def load_problem(plan_path, dem_path, cps_path, cache=None):
    import sortie_reference as sr

    plan = json.load(open(plan_path))
    c = sr.constants(plan)
    dem = rr.Dem(dem_path)
    cps = rr.read_checkpoints(cps_path)
    nodes = [c["home"]] + cps
    dist = sr.Distances(dem, nodes, c["ceiling"], c["clearance"], cache)
    return plan, c, dist, nodes


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plan", required=True)
    ap.add_argument("--dem", required=True)
    ap.add_argument("--checkpoints", required=True)
    ap.add_argument("--ref", required=True, help="a sortie_reference.py JSON")
    ap.add_argument("--json")
    ap.add_argument("--cache", help="sortie_reference.py's --cache (read only here)")
    ap.add_argument("--max-iter", type=int, default=50)
    ap.add_argument("--restarts", type=int, default=0,
                    help="also N starts per route from random touch points (seed 1)")
    a = ap.parse_args()
    t0 = time.time()
    plan, c, dist, nodes = load_problem(a.plan, a.dem, a.checkpoints, a.cache)
    ref = json.load(open(a.ref))
    flyer = Flyer(dist.g, nodes, c["radius"])
    routes = [[k + 1 for k in r] for r in ref["routes"]]
    ev = evaluate(flyer, routes, c, dist.g.limit, a.max_iter, a.restarts)
    out = {"ref": os.path.abspath(a.ref), "ref_relaxed_radius_m": ref.get("relaxed_radius_m"),
           "sorties": len(ev), "all_fit": all(e["fits"] for e in ev),
           "usable_s": c["usable_s"], "radius_m": c["radius"], "grown": dist.g.grow,
           "longest_flyable_s": max(e["flyable_s"] for e in ev),
           "ref_route_s": ref.get("route_s"), "routes": ev, "searches": flyer.searches,
           "seconds": round(time.time() - t0, 2)}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    for k, e in enumerate(ev):
        print(f"route {k + 1}: {len(e['checkpoints'])} checkpoints, through {e['through_m'] / 1000:.3f} km "
              f"-> flyable {e['flyable_m'] / 1000:.3f} km, {e['flyable_s'] / 60:.1f} of "
              f"{c['usable_s'] / 60:.1f} min ({'fits' if e['fits'] else 'OVER'}; max offset "
              f"{e['check']['max_touch_offset_m']:.1f} m, {e['check']['samples_over_obstacles']} samples over obstacles"
              f"{'; random restarts saved %.1f m' % e['restarts_saved_m'] if a.restarts else ''})")
    print(f"all fit: {out['all_fit']}; {out['seconds']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
