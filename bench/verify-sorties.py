#!/usr/bin/env python3
"""Independent check of a sortie plan (issue #16): read every sortie-NN/mission.waypoints with
pymavlink's own loader (not terraplan's reader), rebuild each flown polyline from its NAV items,
and measure, for every checkpoint of the CSV, its distance to each sortie's polyline.

Reports: how many checkpoints are covered (within Rc + TOL of some sortie's flown path), how many
by exactly one sortie, the worst margin, and per sortie the camera items (MAV_CMD_IMAGE_START_CAPTURE
2000 / MAV_CMD_DO_DIGICAM_CONTROL 203) against the checkpoints plan.json assigns it, each camera item
checked to follow a waypoint within Rc + TOL of one of them. Distances are on a local
equirectangular frame about each segment (error well under 1 m over a few km legs).

Usage: verify-sorties.py PLAN_DIR CHECKPOINTS.csv RC_M [--tol 1.0]
Exit 0 when every checkpoint is covered and every sortie's camera items match; 1 otherwise.
Needs pymavlink (the project's .venv)."""
import argparse
import csv
import glob
import json
import math
import os
import sys

from pymavlink import mavutil, mavwp

R = 6371008.8
NAV = {16, 17, 18, 19, 21, 22, 31}
CAMERA = {2000, 203}


def local(lat0, lon0, lat, lon):
    return (
        math.radians(lon - lon0) * R * math.cos(math.radians(lat0)),
        math.radians(lat - lat0) * R,
    )


def seg_dist(p, a, b):
    """Distance from (lat, lon) p to the segment a-b (lat, lon), metres."""
    lat0, lon0 = p
    ax, ay = local(lat0, lon0, *a)
    bx, by = local(lat0, lon0, *b)
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    t = 0.0 if l2 == 0 else max(0.0, min(1.0, -(ax * dx + ay * dy) / l2))
    return math.hypot(ax + t * dx, ay + t * dy)


def load(path):
    wp = mavwp.MAVWPLoader()
    wp.load(path)
    items = [wp.wp(i) for i in range(wp.count())]
    return items


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("plan_dir")
    ap.add_argument("checkpoints")
    ap.add_argument("rc", type=float)
    ap.add_argument("--tol", type=float, default=1.0)
    a = ap.parse_args()
    with open(a.checkpoints) as f:
        cps = [(float(r["lat"]), float(r["lon"])) for r in csv.DictReader(f)]
    plan = json.load(open(os.path.join(a.plan_dir, "plan.json")))
    dirs = sorted(glob.glob(os.path.join(a.plan_dir, "sortie-*")))
    if not dirs:
        dirs = [a.plan_dir]
    paths, ok = [], True
    for d in dirs:
        items = load(os.path.join(d, "mission.waypoints"))
        # ArduPilot's seq 0 is home; the flown path starts at the takeoff above it.
        nav = [(it.x, it.y) for it in items[1:] if it.command in NAV and not (it.x == 0 and it.y == 0)]
        home = (items[0].x, items[0].y)
        paths.append([home] + nav + [home])
    cover = [[] for _ in cps]
    worst = -1e18
    for i, p in enumerate(cps):
        best = 1e18
        for k, path in enumerate(paths):
            d = min(seg_dist(p, path[j], path[j + 1]) for j in range(len(path) - 1))
            best = min(best, d)
            if d <= a.rc + a.tol:
                cover[i].append(k)
        worst = max(worst, best - a.rc)
    covered = sum(1 for c in cover if c)
    once = sum(1 for c in cover if len(c) == 1)
    missing = [i for i, c in enumerate(cover) if not c]
    print(
        f"{len(cps)} checkpoints, {len(paths)} sortie(s): covered {covered}, by exactly one sortie's "
        f"path {once}, by two or more {covered - once} (paths may pass near another sortie's points), "
        f"worst margin {worst:+.2f} m vs Rc {a.rc} (tol {a.tol})"
    )
    if missing:
        ok = False
        print(f"NOT covered: {[i + 1 for i in missing[:20]]}")
    sorties = plan.get("sorties") or []
    assigned = []
    for k, d in enumerate(dirs):
        items = load(os.path.join(d, "mission.waypoints"))
        mine = sorties[k]["checkpoints"] if k < len(sorties) else list(range(len(cps)))
        mine = [c if isinstance(c, int) else c.get("index") for c in mine]
        assigned.extend(mine)
        cams, bad = 0, 0
        last = None
        for it in items[1:]:
            if it.command in NAV and not (it.x == 0 and it.y == 0):
                last = (it.x, it.y)
            elif it.command in CAMERA:
                cams += 1
                if last is None or min(
                    seg_dist(cps[c], last, last) for c in mine
                ) > a.rc + a.tol:
                    bad += 1
        flag = "" if cams == len(mine) and bad == 0 else "  <-- MISMATCH"
        if flag:
            ok = False
        print(
            f"  {os.path.basename(d)}: {len(mine)} assigned checkpoints, {cams} camera items, "
            f"{bad} not at an assigned checkpoint{flag}"
        )
    if sorties:
        dup = len(assigned) - len(set(assigned))
        miss = len(cps) - len(set(assigned))
        print(f"plan.json: {len(set(assigned))} distinct checkpoints assigned, {dup} twice, {miss} unassigned")
        if dup or miss:
            ok = False
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
