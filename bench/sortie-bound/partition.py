#!/usr/bin/env python3
"""Prototype of the set-partition lower bound on the sortie count (issue #16).

Reads a plan's plan.json (home, checkpoints, the time model of split.lower_bound_parts, the
usable endurance, the camera radius) and computes, on straight lines with the camera-disk
metric d'(h,a) = max(0, |ha| - Rc), d'(a,b) = max(0, |ab| - 2 Rc):

  F = {S : every subset T of S is admissible}, T admissible when
      o + LB(T)/v + |T| hold <= U (and LB(T) <= U_m), LB(T) the least walk home -> T -> home,
  enumerated level by level (S joins only when every one-smaller subset is in F), LB by the
  Held-Karp path DP restricted to F;
  the least number of maximal members of F covering every checkpoint (exact search, iterative
  deepening), a valid lower bound on any split's sortie count.

Usage: partition.py PLAN_DIR [PLAN_DIR ...] [--max-sets N] [--max-nodes N] [--mip]
(--mip: the cover by the HiGHS MIP solver, highspy from requirements.txt, as an independent
check of the exact search)
Prints one markdown row per plan. Independent of terraplan's Rust code (its own frame
conversion, own DP and cover search).
"""
import argparse
import json
import math
import os
import sys
import time

A = 6378137.0
F_ = 1.0 / 298.257223563
E2 = F_ * (2 - F_)


def ecef(lat, lon):
    la, lo = math.radians(lat), math.radians(lon)
    n = A / math.sqrt(1 - E2 * math.sin(la) ** 2)
    return (n * math.cos(la) * math.cos(lo), n * math.cos(la) * math.sin(lo), n * (1 - E2) * math.sin(la))


def to_local(lat0, lon0, lat, lon):
    sl, cl = math.sin(math.radians(lat0)), math.cos(math.radians(lat0))
    so, co = math.sin(math.radians(lon0)), math.cos(math.radians(lon0))
    o, p = ecef(lat0, lon0), ecef(lat, lon)
    d = [p[i] - o[i] for i in range(3)]
    e = (-so, co, 0.0)
    nn = (-sl * co, -sl * so, cl)
    return (sum(e[i] * d[i] for i in range(3)), sum(nn[i] * d[i] for i in range(3)))


def cover_mip(n, maximal):
    """The least number of the maximal sets covering 0..n-1, by HiGHS (an exact MIP solver,
    independent of the search below): (count, proven optimal)."""
    import highspy
    import numpy as np
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    m = len(maximal)
    inf = highspy.kHighsInf
    h.addVars(m, np.zeros(m), np.ones(m))
    h.changeColsIntegrality(m, np.arange(m, dtype=np.int32),
                            np.array([highspy.HighsVarType.kInteger] * m))
    h.changeColsCost(m, np.arange(m, dtype=np.int32), np.ones(m))
    for e in range(n):
        idx = np.array([i for i, s in enumerate(maximal) if (s >> e) & 1], dtype=np.int32)
        h.addRow(1.0, inf, len(idx), idx, np.ones(len(idx)))
    h.run()
    ok = h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    return round(h.getInfo().objective_function_value), ok


def admissible(o, v, hold, u, um):
    """adm(length, size): a set of `size` checkpoints whose least walk is `length` fits
    (o + length / v + size hold <= u, length <= um; None = no such limit)."""
    def adm(length, size):
        ok = True
        if u is not None:
            ok = ok and o + length / v + size * hold <= u + 1e-9
        if um is not None:
            ok = ok and length <= um + 1e-9
        return ok
    return adm


def load(plan_dir):
    """A plan's plan.json with its checkpoints and home in the local frame and the bound's
    time model: (plan, checkpoints, home, lower_bound_parts, camera radius)."""
    j = json.load(open(os.path.join(plan_dir, "plan.json")))
    fr = j["frame"]
    pts = [to_local(fr["lat0"], fr["lon0"], c["lat"], c["lon"]) for c in j["checkpoints"]]
    home = to_local(fr["lat0"], fr["lon0"], j["home"][0], j["home"][1])
    return j, pts, home, j["split"]["lower_bound_parts"], j["settings"]["radius"]


def bits(s):
    """The members of the set mask `s`, lowest first."""
    while s:
        b = s & -s
        s ^= b
        yield b.bit_length() - 1


def candidates(level, n):
    """The sets one larger than the members of `level` (a dict keyed by set mask) whose every
    one-smaller subset is in `level`, each once (from the subset without its highest member)."""
    for m in level:
        for j in range(m.bit_length(), n):
            s = m | (1 << j)
            if all((s ^ (1 << b)) in level for b in bits(s)):
                yield s


def maximal_sets(fam, n):
    """The members of the family `fam` (set masks) that no one-larger member contains."""
    return [s for s in fam if all((s >> j) & 1 or (s | (1 << j)) not in fam for j in range(n))]


def bound(pts, home, rc, o, v, hold, u, um, max_sets, max_nodes, mip=False):
    n = len(pts)
    dh = [max(0.0, math.dist(home, p) - rc) for p in pts]
    dd = [[max(0.0, math.dist(p, q) - 2 * rc) for q in pts] for p in pts]
    adm = admissible(o, v, hold, u, um)

    t0 = time.time()
    # level 1: g[mask] = {j: best path length home -> ... -> j through mask}
    level = {}
    for a in range(n):
        if adm(2 * dh[a], 1):
            level[1 << a] = {a: dh[a]}
    fam = dict(level)
    count = len(level)
    capped = False
    sizes = 1 if level else 0
    while level:
        nxt = {}
        keys = level  # members of F of the current size
        for s in candidates(keys, n):
            g = {}
            for jj in bits(s):
                prev = keys[s ^ (1 << jj)]
                g[jj] = min(gi + dd[i][jj] for i, gi in prev.items())
            size = bin(s).count("1")
            lb = min(gj + dh[jj] for jj, gj in g.items())
            if adm(lb, size):
                nxt[s] = g
                count += 1
                if count > max_sets:
                    capped = True
                    break
        if capped:
            break
        if nxt:
            sizes += 1
        fam.update(nxt)
        level = nxt
    enum_s = time.time() - t0
    if capped:
        return dict(F=count, maxsize=sizes, maximal=None, bound=None, nodes=0, proven=False,
                    enum_s=enum_s, cover_s=0.0, note="F capped")
    maximal = maximal_sets(fam, n)
    # co-admissible pairs
    pair = [[False] * n for _ in range(n)]
    for a in range(n):
        for b in range(n):
            pair[a][b] = a == b or ((1 << a) | (1 << b)) in fam
    containing = [[s for s in maximal if (s >> e) & 1] for e in range(n)]
    full = (1 << n) - 1
    # every checkpoint admissible alone?
    if any(not containing[e] for e in range(n)):
        return dict(F=count, maxsize=sizes, maximal=len(maximal), bound=None, nodes=0, proven=False,
                    enum_s=enum_s, cover_s=0.0, note="a checkpoint fits no sortie")
    if mip:
        t1 = time.time()
        k, status = cover_mip(n, maximal)
        return dict(F=count, maxsize=sizes, maximal=len(maximal), bound=k, start="MIP", nodes=0,
                    proven=status, enum_s=enum_s, cover_s=time.time() - t1, note="HiGHS set cover")
    t1 = time.time()
    print(f"  F {count}, max size {sizes}, maximal {len(maximal)}, enumerate {enum_s:.1f} s", file=sys.stderr, flush=True)
    nodes = [0]

    def lower(unc):
        left = [e for e in range(n) if (unc >> e) & 1]
        best = max(bin(s & unc).count("1") for s in maximal)
        lb1 = -(-len(left) // best)
        # greedy clique of pairwise non-co-admissible uncovered checkpoints, fewest sets first
        left.sort(key=lambda e: len(containing[e]))
        cl = []
        for e in left:
            if all(not pair[e][c] for c in cl):
                cl.append(e)
        return max(lb1, len(cl))

    def search(unc, k):
        nodes[0] += 1
        if nodes[0] > max_nodes:
            raise TimeoutError
        if unc == 0:
            return True
        if k == 0 or lower(unc) > k:
            return False
        e = min((e for e in range(n) if (unc >> e) & 1), key=lambda e: len(containing[e]))
        seen = set()
        for s in sorted(containing[e], key=lambda s: -bin(s & unc).count("1")):
            r = s & unc
            if r in seen:
                continue
            seen.add(r)
            if search(unc & ~s, k - 1):
                return True
        return False

    k = lower(full)
    start_k = k
    proven = True
    try:
        while not search(full, k):
            print(f"  no cover with {k} ({nodes[0]} nodes, {time.time() - t1:.1f} s)", file=sys.stderr, flush=True)
            k += 1
    except TimeoutError:
        proven = False  # k is a valid bound: every smaller k was refuted
    cover_s = time.time() - t1
    return dict(F=count, maxsize=sizes, maximal=len(maximal), bound=k, start=start_k, nodes=nodes[0],
                proven=proven, enum_s=enum_s, cover_s=cover_s, note="")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("plans", nargs="+")
    ap.add_argument("--max-sets", type=int, default=3_000_000)
    ap.add_argument("--max-nodes", type=int, default=2_000_000)
    ap.add_argument("--mip", action="store_true",
                    help="cover by HiGHS (pip install -r requirements.txt) instead of the search")
    a = ap.parse_args()
    print("| plan | n | sorties | current bound | parts (length, clique, packing) | F | max set size | maximal | partition bound (from) | proven | nodes | enumerate s | cover s |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for d in a.plans:
        j, pts, home, lb, rc = load(d)
        r = bound(pts, home, rc, lb["overhead_s"], lb["speed_m_s"], lb["hold_s"],
                  j["endurance"]["usable_s"], j["endurance"]["usable_m"], a.max_sets, a.max_nodes, a.mip)
        print(f"| {os.path.basename(d.rstrip('/'))} | {len(pts)} | {j['sortie_count']} | {j['split']['lower_bound']} | "
              f"{lb['by_length']}, {lb['by_far_points']}, {lb['by_clique_packing']} | {r['F']} | {r['maxsize']} | "
              f"{r['maximal']} | {r['bound']} ({r.get('start')}) | {r['proven']} | {r['nodes']} | {r['enum_s']:.2f} | "
              f"{r['cover_s']:.2f} | {r['note']}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
