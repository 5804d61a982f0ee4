#!/usr/bin/env python3
"""Independent terrain-clearance check of missions (issues #16 and #7's `check`).

Reads each mission's `.waypoints` with pymavlink's own loader (`mavwp.MAVWPLoader`, not terraplan's
reader) and the DEM with bench/route-reference's reader (SRTM `.hgt` with numpy, GeoTIFF with
tifffile; bilinear between posts; none of terraplan's code), rebuilds the flown legs from the NAV
items and samples the terrain under every leg every 1/16 of a DEM cell: by default the highest post of the
cell under each sample (`--rule cells`, the rule terraplan's check states; a leg that clips a cell
corner by less than the step can be missed, so this reads at most terraplan's clearance higher),
or the bilinear surface (`--rule bilinear`, never below the cell rule).

The flight model is the one `terraplan check` states in its notes, so the two can be compared:
legs are straight in latitude/longitude with linearly varying altitude; the vertical climb of a
NAV_TAKEOFF and the descent of a NAV_LAND are not legs (a NAV_LAND first flies to its position at
the current altitude); RTL flies back to home at the current altitude. Altitude frames: 0 / 5 / 6
(global, AMSL) and 3 (relative to home's altitude, item 0). A mission in a terrain frame (10) is
refused (its altitudes between waypoints depend on the autopilot).

Usage: verify-clearance.py MISSION.waypoints|PLAN_DIR --dem FILE --clearance SD [--tol 0.5]
       [--rule cells|bilinear] [--json]
A PLAN_DIR is checked sortie by sortie (sortie-NN/mission.waypoints, else mission.waypoints).
Exit 0 when every leg of every mission clears the terrain by SD - tol over data, 1 when one does
not or passes over a void, 2 on bad input.
"""
import argparse
import glob
import json
import math
import os
import sys

import numpy as np
from pymavlink import mavwp

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "route-reference"))
from route_reference import Dem  # noqa: E402  (numpy + tifffile only)

WAYPOINT, LOITER_UNLIM, LOITER_TURNS, LOITER_TIME, RTL, LAND, TAKEOFF, LOITER_TO_ALT = (
    16, 17, 18, 19, 20, 21, 22, 31)
POSITIONED = {WAYPOINT, LOITER_UNLIM, LOITER_TURNS, LOITER_TIME, LAND, TAKEOFF, LOITER_TO_ALT}
AMSL_FRAMES = {0, 5, 6}
RELATIVE_FRAMES = {3}


def cells_of(dem, lat, lon):
    """The DEM cell under each point: its north-west post (row, col), the fractions within it,
    and which points have a whole cell inside the DEM."""
    r, c = dem.rc(lat, lon)
    r0 = np.floor(r).astype(np.int64)
    c0 = np.floor(c).astype(np.int64)
    rows, cols = dem.h.shape
    inside = (r0 >= 0) & (c0 >= 0) & (r0 + 1 < rows) & (c0 + 1 < cols)
    r0i, c0i = r0[inside], c0[inside]
    return r0i, c0i, r[inside] - r0i, c[inside] - c0i, inside


def bilinear(dem, lat, lon):
    """Vectorised bilinear heights (NaN outside the DEM or next to a void)."""
    r0i, c0i, fr, fc, inside = cells_of(dem, lat, lon)
    out = np.full(lat.shape, np.nan)
    h = dem.h
    out[inside] = (h[r0i, c0i] * (1 - fr) * (1 - fc) + h[r0i, c0i + 1] * (1 - fr) * fc
                   + h[r0i + 1, c0i] * fr * (1 - fc) + h[r0i + 1, c0i + 1] * fr * fc)
    return out


def cell_max(dem, lat, lon):
    """The highest of the four posts of the DEM cell under each point (NaN outside / a void)."""
    r0i, c0i, _, _, inside = cells_of(dem, lat, lon)
    out = np.full(lat.shape, np.nan)
    h = dem.h
    four = np.stack([h[r0i, c0i], h[r0i, c0i + 1], h[r0i + 1, c0i], h[r0i + 1, c0i + 1]])
    out[inside] = np.max(four, axis=0)  # NaN when any post is a void
    return out


def legs_of(path):
    """The flown legs [(label, (lat, lon, alt) from, (lat, lon, alt) to)] of a .waypoints file."""
    wp = mavwp.MAVWPLoader()
    try:
        wp.load(path)
    except Exception as e:  # pymavlink raises plain exceptions on malformed files
        raise SystemExit(f"{path}: pymavlink cannot read it: {e}")
    items = [wp.wp(i) for i in range(wp.count())]
    if not items:
        raise SystemExit(f"{path}: no items")
    home = items[0]
    home_alt = float(home.z)
    pos = None  # (lat, lon, alt AMSL) of the vehicle
    legs = []
    for i, it in enumerate(items[1:], start=1):
        cmd, frame = int(it.command), int(it.frame)
        if cmd == RTL:
            if pos is not None:
                legs.append((f"item {i} RTL", pos, (float(home.x), float(home.y), pos[2])))
                pos = (float(home.x), float(home.y), pos[2])
            continue
        if cmd not in POSITIONED:
            continue
        if frame in AMSL_FRAMES:
            alt = float(it.z)
        elif frame in RELATIVE_FRAMES:
            alt = home_alt + float(it.z)
        else:
            raise SystemExit(f"{path}: item {i}: frame {frame} is not supported (AMSL or relative only)")
        lat, lon = float(it.x), float(it.y)
        if lat == 0.0 and lon == 0.0:
            lat, lon = (pos[0], pos[1]) if pos is not None else (float(home.x), float(home.y))
        if cmd == TAKEOFF:
            pos = (lat, lon, alt)  # the vertical climb is not a leg
            continue
        if pos is None:
            pos = (float(home.x), float(home.y), home_alt)
        if cmd == LAND:
            legs.append((f"item {i} LAND (approach)", pos, (lat, lon, pos[2])))
            pos = (lat, lon, pos[2])
            continue  # the descent is not a leg
        legs.append((f"item {i}", pos, (lat, lon, alt)))
        pos = (lat, lon, alt)
    return legs


def check(path, dem, sd, tol, rule):
    cell_m = dem.dlat * 111_000.0
    step = cell_m / 16.0
    worst = None
    no_data = 0
    for label, a, b in legs_of(path):
        lat0 = 0.5 * (a[0] + b[0])
        dx = math.radians(b[1] - a[1]) * 6371008.8 * math.cos(math.radians(lat0))
        dy = math.radians(b[0] - a[0]) * 6371008.8
        n = max(2, int(math.ceil(math.hypot(dx, dy) / step)) + 1)
        t = np.linspace(0.0, 1.0, n)
        lat = a[0] + t * (b[0] - a[0])
        lon = a[1] + t * (b[1] - a[1])
        alt = a[2] + t * (b[2] - a[2])
        ground = cell_max(dem, lat, lon) if rule == "cells" else bilinear(dem, lat, lon)
        bad = np.isnan(ground)
        no_data += int(bad.sum())
        if (~bad).any():
            clear = alt[~bad] - ground[~bad]
            k = int(np.argmin(clear))
            if worst is None or clear[k] < worst["clearance_m"]:
                worst = {"clearance_m": float(clear[k]), "leg": label,
                         "lat": float(lat[~bad][k]), "lon": float(lon[~bad][k]),
                         "terrain_m": float(ground[~bad][k]), "altitude_m": float(alt[~bad][k])}
    ok = worst is not None and worst["clearance_m"] >= sd - tol and no_data == 0
    return {"mission": path, "ok": ok, "min": worst, "no_data_samples": no_data}


def missions(target):
    if os.path.isdir(target):
        found = sorted(glob.glob(os.path.join(target, "sortie-*", "mission.waypoints")))
        if not found and os.path.exists(os.path.join(target, "mission.waypoints")):
            found = [os.path.join(target, "mission.waypoints")]
        if not found:
            raise SystemExit(f"{target}: no sortie-NN/mission.waypoints and no mission.waypoints")
        return found
    return [target]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("target")
    ap.add_argument("--dem", required=True)
    ap.add_argument("--clearance", type=float, required=True)
    ap.add_argument("--tol", type=float, default=0.5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--rule", choices=["cells", "bilinear"], default="cells",
                    help="terrain under a point: the highest post of its DEM cell (terraplan check's "
                         "stated rule) or the bilinear surface between the posts")
    a = ap.parse_args()
    try:
        dem = Dem(a.dem)
        results = [check(m, dem, a.clearance, a.tol, a.rule) for m in missions(a.target)]
    except (SystemExit, ValueError, OSError, KeyError) as e:
        print(f"verify-clearance: {a.dem if isinstance(e, (ValueError, KeyError)) else ''} {e}".strip(),
              file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(results, indent=1))
    else:
        for r in results:
            w = r["min"]
            where = (f"{w['clearance_m']:.2f} m at ({w['lat']:.6f}, {w['lon']:.6f}) {w['leg']}: terrain "
                     f"{w['terrain_m']:.1f} m, altitude {w['altitude_m']:.1f} m") if w else "no leg over data"
            print(f"{r['mission']}: {'SAFE' if r['ok'] else 'UNSAFE'}: min clearance {where}; "
                  f"{r['no_data_samples']} samples without data")
        print(f"{sum(r['ok'] for r in results)} of {len(results)} missions clear {a.clearance} m "
              f"(tolerance {a.tol} m)")
    return 0 if all(r["ok"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
