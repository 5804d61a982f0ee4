#!/usr/bin/env python3
"""Checks of flyable.py on cases whose answer is known (a script with assertions; exit 1 on a
failure). Synthetic DEMs (flat ground at 0 m, walls at 500 m; ceiling 100 m, clearance 10 m),
~92 m posts at 10 N, Rc = 150 m:

* out-and-back to one checkpoint 5 km east of home: flyable = through - 2 Rc = 2 (d - Rc);
* a straight line: a checkpoint 6 km east and one halfway at 0.5 Rc off the line: the route
  flies the straight out-and-back, 2 (d - Rc), the middle one touched for free;
* an out-and-back through a gap in a north-south wall, home and the checkpoint on either side
  of it, both 2-3 km north of the gap: the path goes through the gap (longer than the straight out-and-back), is Rc shorter at
  the checkpoint each way than the through-point path (its last piece is straight; to 0.1%,
  both being tightened pulls, not exact shortest paths), and is at
  least the continuous shortest path around the grown wall's corners to the disk (and at most
  one cell more each way);
* the independent check finds a segment drawn across the wall, and a touch point outside Rc.

Run: .venv/bin/python test_flyable.py
"""
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import flyable as fl  # noqa: E402
import route_reference as rr  # noqa: E402

N = 401
STEP = 1.0 / 1200.0
LAT0, LON0 = 10.2, 20.0  # north-west post
CEILING, CLEARANCE, RC = 100.0, 10.0, 150.0


def dem(walls=()):
    d = rr.Dem.__new__(rr.Dem)
    d.h = np.zeros((N, N))
    for (r0, r1, c0, c1) in walls:
        d.h[r0:r1, c0:c1] = 500.0
    d.lat0, d.lon0, d.dlat, d.dlon = LAT0, LON0, STEP, STEP
    return d


def ll(d, r, c):
    return d.latlon(r, c)


def flyer(d, nodes):
    g = rr.SafeGrid(d, nodes, CEILING, CLEARANCE, None, True, None)
    return fl.Flyer(g, nodes, RC), g


def path_len(pts):
    return sum(rr.seg_len(pts[k], pts[k + 1]) for k in range(len(pts) - 1))


failures = []


def expect(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def out_and_back():
    d = dem()
    home = ll(d, 200.3, 100.3)
    cp = ll(d, 200.3, 100.3 + 5000.0 / (STEP * fl.local_scale(home[0])[0]))
    f, g = flyer(d, [home, cp])
    res = f.route([1])
    dd = rr.seg_len(home, cp)
    expect(abs(res["through_m"] - 2 * dd) < 0.5, f"out-and-back through {res['through_m']:.2f} = 2 d {2 * dd:.2f}")
    expect(abs(res["flyable_m"] - 2 * (dd - RC)) < 0.5,
           f"out-and-back flyable {res['flyable_m']:.2f} = 2 (d - Rc) {2 * (dd - RC):.2f} (saves 2 Rc)")
    chk = f.check(res, g.limit)
    expect(chk["within_rc"] and chk["samples_over_obstacles"] == 0, f"out-and-back check {chk}")


def straight_line():
    d = dem()
    home = ll(d, 200.3, 60.3)
    sx, sy = fl.local_scale(home[0])
    far = (home[0], home[1] + 6000.0 / sx)
    mid = (home[0] + 0.5 * RC / sy, home[1] + 3000.0 / sx)
    f, g = flyer(d, [home, mid, far])
    res = f.route([1, 2])
    dd = rr.seg_len(home, far)
    expect(abs(res["flyable_m"] - 2 * (dd - RC)) < 0.5,
           f"straight line flyable {res['flyable_m']:.2f} = 2 (d - Rc) {2 * (dd - RC):.2f}")
    expect(res["through_m"] > res["flyable_m"] + 2 * RC, "straight line: the through route is longer")
    chk = f.check(res, g.limit)
    expect(chk["within_rc"] and chk["samples_over_obstacles"] == 0, f"straight line check {chk}")


def gap():
    # A wall of posts in columns 200..202 from row 0 to 400, except posts rows 150..169 (the gap).
    d = dem([(0, 150, 200, 203), (170, N, 200, 203)])
    home = ll(d, 120.3, 120.3)
    cp = ll(d, 125.3, 280.3)
    f, g = flyer(d, [home, cp])
    res = f.route([1])
    straight = 2 * (rr.seg_len(home, cp) - RC)
    expect(res["flyable_m"] > straight + 200.0,
           f"gap: flyable {res['flyable_m']:.1f} detours (straight out-and-back {straight:.1f})")
    # (Both are tightened pulls, each within ~0.1% of its own shortest path.)
    expect(abs(res["flyable_m"] - (res["through_m"] - 2 * RC)) < 1e-3 * res["through_m"],
           f"gap: flyable {res['flyable_m']:.1f} = through {res['through_m']:.1f} - 2 Rc (to 0.1%)")
    # Blocked cells: columns 199..202 (cells span posts j..j+1), rows 0..149 and 169..; grown by
    # one: columns 198..203, rows ..150 and 168..: free corridor cells rows 151..167, i.e. post
    # coordinates 151..168, columns 198..204 blocked beside it. Continuous shortest path from
    # home (north-west of the corridor) to the disk around cp (north-east of it): via
    # the corridor's north-west corner (151, 198) and north-east corner (151, 204).
    a, b = ll(d, 151.0, 198.0), ll(d, 151.0, 204.0)
    lower = path_len([home, a, b]) + rr.seg_len(b, cp) - RC
    cell = rr.seg_len(ll(d, 150, 150), ll(d, 151, 151))
    one_way = res["flyable_m"] / 2
    expect(lower - 0.5 <= one_way <= lower + cell,
           f"gap: one way {one_way:.1f} within [{lower:.1f}, {lower + cell:.1f}] (continuous path + one cell)")
    chk = f.check(res, g.limit)
    expect(chk["within_rc"] and chk["samples_over_obstacles"] == 0, f"gap check {chk}")
    # The check must see a leg drawn straight across the wall, and a touch point outside Rc.
    bad = dict(res)
    bad["legs"] = [fl.Leg([home, cp], 0.0)]
    expect(f.check(bad, g.limit)["samples_over_obstacles"] > 0, "check: a leg across the wall is caught")
    far = dict(res)
    far["touch"] = [home, (cp[0] + 2 * RC / fl.local_scale(cp[0])[1], cp[1]), home]
    expect(not f.check(far, g.limit)["within_rc"], "check: a touch point 2 Rc away is caught")


def main():
    out_and_back()
    straight_line()
    gap()
    if failures:
        print(f"{len(failures)} check(s) failed")
        return 1
    print("all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
