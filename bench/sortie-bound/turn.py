#!/usr/bin/env python3
"""Prototype: the set-partition bound with a turn-aware least walk (issue #16).

partition.py's LB(T) uses the camera-disk metric d'(a,b) = max(0, |ab| - 2 Rc): every
checkpoint may save 2 Rc, as if the path turned back at each one. A path through touch points
p_i (|p_i - c_i| <= Rc) in a given order has length L(p) = sum |p_a p_b|, a convex function of
the touch points, so it is at least its tangent plane at the centres:

    L(p) >= L(c) + sum_i g_i . (p_i - c_i) >= L(c) - Rc sum_i |g_i|,
    g_i = u(prev -> i) - u(i -> next), |g_i| = |w(i, prev) + w(i, next)| = 2 cos(phi_i / 2),

w(i, x) the unit vector from c_i towards c_x, phi_i the angle at c_i between its two
neighbours (home is a fixed point: no saving). A checkpoint passed straight through saves
nothing; one turned back at saves 2 Rc. LBt(T) = least over orders of that, by a Held-Karp DP
over (set, last, previous). Valid for straight legs; the bound takes a set as admissible only
when both LB (partition.py, d') and LBt fit, so it is at least partition.py's bound.

Usage: turn.py PLAN_DIR [PLAN_DIR ...] [--max-sets N] [--no-turn] [--rc M]
"""
import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import partition  # noqa: E402


def bound(pts, home, rc, o, v, hold, u, um, max_sets, turn=True, samples=0):
    n = len(pts)
    P = list(pts) + [home]  # index n is home
    H = n
    dist = [[math.dist(P[a], P[b]) for b in range(n + 1)] for a in range(n + 1)]
    dh = [max(0.0, dist[H][a] - rc) for a in range(n)]
    dd = [[max(0.0, dist[a][b] - 2 * rc) for b in range(n)] for a in range(n)]

    def unit(i, x):
        d = dist[i][x]
        if d < 1e-9:
            return (0.0, 0.0)
        return ((P[x][0] - P[i][0]) / d, (P[x][1] - P[i][1]) / d)

    W = [[unit(i, x) for x in range(n + 1)] for i in range(n + 1)]
    if samples:
        import numpy as np
        K = samples
        ang = 2 * math.pi * np.arange(K) / K
        # Touch points on each camera circle; home is its own only "sample".
        inside = [dist[H][i] <= rc + 1e-9 for i in range(n)]
        # One more sample: home itself for a disk that holds home (the path starts covering it
        # there), else a copy of sample 0.
        S = np.array([[(P[i][0] + rc * math.cos(t), P[i][1] + rc * math.sin(t)) for t in ang]
                      + [tuple(P[H]) if inside[i] else (P[i][0] + rc, P[i][1])]
                      for i in range(n)])  # n x (K+1) x 2
        Dss = np.linalg.norm(S[:, :, None, None, :] - S[None, None, :, :, :], axis=-1)  # n K n K
        Dhs = np.linalg.norm(S - np.array(P[H])[None, None, :], axis=-1)  # n x K
        # Any circle point is within delta of a sample; a path's first entry into each disk is on
        # its circle (or is home, for a disk holding home), so LB >= sampled walk - 2 delta per checkpoint.
        delta = 2 * rc * math.sin(math.pi / (2 * K))

    def save(i, a, b):
        # Rc |w(i,a) + w(i,b)| (i a checkpoint); 2 Rc when a neighbour coincides with i.
        if dist[i][a] < 1e-9 or dist[i][b] < 1e-9:
            return 2 * rc
        x = W[i][a][0] + W[i][b][0]
        y = W[i][a][1] + W[i][b][1]
        return rc * math.hypot(x, y)

    adm = partition.admissible(o, v, hold, u, um)

    t0 = time.time()
    # level: mask -> (g: {j: d' walk}, t: {(j, i): turn walk ending i -> j, j's saving pending})
    level = {}
    for a in range(n):
        ok = adm(2 * dh[a], 1) and (not turn or adm(2 * dist[H][a] - save(a, H, H), 1))
        if samples:
            ok = ok and adm(float(np.min(2 * Dhs[a])) - 2 * delta, 1)
        if ok:
            level[1 << a] = ({a: dh[a]}, {(a, H): dist[H][a]}, {a: Dhs[a]} if samples else None)
    fam = dict.fromkeys(level)
    count = len(level)
    sizes = 1 if level else 0
    cut_by_turn = 0
    capped = False
    while level:
        nxt = {}
        for s in partition.candidates(level, n):
            g = {}
            t = {}
            q = {}
            for jj in partition.bits(s):
                pg, pt, pq = level[s ^ (1 << jj)]
                g[jj] = min(gi + dd[i][jj] for i, gi in pg.items())
                if samples:
                    ii = list(pq.keys())
                    gq = np.stack([pq[i] for i in ii])  # m x K
                    q[jj] = np.min(gq[:, :, None] + Dss[ii, :, jj, :], axis=(0, 1))
                if turn:
                    best = {}
                    for (i, h), val in pt.items():
                        w = val + dist[i][jj] - save(i, h, jj)
                        if w < best.get(i, math.inf):
                            best[i] = w
                    for i, w in best.items():
                        t[(jj, i)] = w
            size = bin(s).count("1")
            lb = min(gj + dh[jj] for jj, gj in g.items())
            if not adm(lb, size):
                continue
            if turn:
                lbt = min(val + dist[jj][H] - save(jj, i, H) for (jj, i), val in t.items())
                if not adm(lbt, size):
                    cut_by_turn += 1
                    continue
            if samples:
                lbs = min(float(np.min(qj + Dhs[jj])) for jj, qj in q.items()) - 2 * delta * size
                if not adm(lbs, size):
                    cut_by_turn += 1
                    continue
            nxt[s] = (g, t, q if samples else None)
            count += 1
            if count > max_sets:
                capped = True
                break
        if capped:
            break
        if nxt:
            sizes += 1
        fam.update(dict.fromkeys(nxt))
        level = nxt
    enum_s = time.time() - t0
    if capped:
        return dict(F=count, maxsize=sizes, bound=None, proven=False, enum_s=enum_s, cut=cut_by_turn,
                    note="F capped")
    maximal = partition.maximal_sets(fam, n)
    k, proven = partition.cover_mip(n, maximal)
    return dict(F=count, maxsize=sizes, maximal=len(maximal), bound=k, proven=proven, enum_s=enum_s,
                cut=cut_by_turn, note="HiGHS cover")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("plans", nargs="+")
    ap.add_argument("--max-sets", type=int, default=3_000_000)
    ap.add_argument("--no-turn", action="store_true", help="d' only (partition.py's relaxation)")
    ap.add_argument("--samples", type=int, default=0,
                    help="also the sampled walk: K touch points per camera circle, less 2 delta each")
    ap.add_argument("--rc", type=float, default=None,
                    help="camera radius override (0: the walk through the centres, no slack at all)")
    a = ap.parse_args()
    print("| plan | n | sorties | current bound | F | max size | maximal | cut by turn | bound | proven | s |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for d in a.plans:
        j, pts, home, lb, rc = partition.load(d)
        rc = rc if a.rc is None else a.rc
        r = bound(pts, home, rc, lb["overhead_s"], lb["speed_m_s"], lb["hold_s"],
                  j["endurance"]["usable_s"], j["endurance"]["usable_m"], a.max_sets, not a.no_turn, a.samples)
        print(f"| {os.path.basename(d.rstrip('/'))} | {len(pts)} | {j['sortie_count']} | {j['split']['lower_bound']} | "
              f"{r['F']} | {r['maxsize']} | {r.get('maximal')} | {r['cut']} | {r['bound']} | {r['proven']} | "
              f"{r['enum_s']:.1f} | {r['note']}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
