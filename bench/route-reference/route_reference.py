#!/usr/bin/env python3
"""Independent route-quality yardstick for terraplan (issue #13).

For a DEM, a checkpoint CSV (lat,lon[,name]) and a ceiling AL / clearance Sd it computes a
near-shortest closed tour through every checkpoint that stays clear of the terrain:

1. Cells are the squares between four DEM posts; a cell is an obstacle when its highest post
   is above AL - Sd (or any of its posts is a void). Obstacles are grown by one cell (3x3
   dilation; when that cuts a checkpoint off, the ungrown obstacles, and the result says so).
   The cell holding a checkpoint and its neighbours are carved out of the growth
   (never out of the ungrown obstacles).
2. Shortest safe grid paths between every pair of checkpoints: scikit-image's
   `MCP_Geometric` (8-connected, unit cost, the true anisotropic cell spacing in metres).
   Up to 60 checkpoints the matrix is complete; beyond, each search stops at 3x the straight
   distance to the 12th-nearest checkpoint, unreached pairs get a prohibitive length, and a
   tour that would use one is refused.
3. An LKH-3 tour (the `elkai` package, 10 runs) on that distance matrix.
4. Each leg of the tour is string-pulled into straight segments that stay over free cells
   (greedy farthest-visible vertex, each segment sampled at 1/8 cell).
5. The length is the sum of the WGS84 lengths of the segments between the lat/lon vertices
   (each segment with the meridian and prime-vertical radii at its midpoint).

None of this is terraplan's code: it reads the DEM itself (.hgt with numpy, GeoTIFF with
tifffile) and shares nothing with it but the input files.

Usage: route_reference.py --dem FILE --checkpoints FILE.csv --ceiling AL --clearance SD
       [--json OUT.json] [--plan plan.json]
`--plan` also reports the length of terraplan's plan.json `path` by the same length function.
"""
import argparse
import csv
import json
import math
import os
import sys
import time
import warnings

import numpy as np

A_WGS84 = 6378137.0
F_WGS84 = 1.0 / 298.257223563
E2 = F_WGS84 * (2.0 - F_WGS84)


def radii(lat_deg):
    s = math.sin(math.radians(lat_deg))
    w = math.sqrt(1.0 - E2 * s * s)
    n = A_WGS84 / w  # prime vertical
    m = A_WGS84 * (1.0 - E2) / (w ** 3)  # meridian
    return m, n


def seg_len(p, q):
    """WGS84 length of a short segment between (lat, lon) points, metres."""
    latm = 0.5 * (p[0] + q[0])
    m, n = radii(latm)
    dy = math.radians(q[0] - p[0]) * m
    dx = math.radians(q[1] - p[1]) * n * math.cos(math.radians(latm))
    return math.hypot(dx, dy)


def closed_length(pts):
    return sum(seg_len(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts)))


class Dem:
    """Posts h[r, c] (NaN for voids) at lat0 - r*dlat, lon0 + c*dlon (post centres)."""

    def __init__(self, path):
        ext = os.path.splitext(path)[1].lower()
        if ext == ".hgt":
            self._hgt(path)
        elif ext in (".tif", ".tiff"):
            self._tif(path)
        else:
            raise SystemExit(f"{path}: unsupported DEM (need .hgt or GeoTIFF)")

    def _hgt(self, path):
        name = os.path.basename(path).upper()
        lat = int(name[1:3]) * (1 if name[0] == "N" else -1)
        lon = int(name[4:7]) * (1 if name[3] == "E" else -1)
        raw = np.fromfile(path, dtype=">i2")
        n = int(round(math.sqrt(raw.size)))
        if n * n != raw.size:
            raise SystemExit(f"{path}: not a square SRTM tile")
        h = raw.reshape(n, n).astype(np.float64)
        h[raw.reshape(n, n) == -32768] = np.nan
        self.h = h
        self.lat0, self.lon0 = lat + 1.0, float(lon)
        self.dlat = self.dlon = 1.0 / (n - 1)

    def _tif(self, path):
        import tifffile

        with tifffile.TiffFile(path) as t:
            page = t.pages[0]
            a = page.asarray().astype(np.float64)
            tags = page.tags
            scale = tags["ModelPixelScaleTag"].value
            tie = tags["ModelTiepointTag"].value
            nodata = None
            if "GDAL_NODATA" in tags:
                try:
                    nodata = float(str(tags["GDAL_NODATA"].value).strip("\x00 "))
                except ValueError:
                    nodata = None
            geo = tags["GeoKeyDirectoryTag"].value if "GeoKeyDirectoryTag" in tags else ()
        if a.ndim > 2:
            a = a[..., 0]
        # GTRasterTypeGeoKey (1025): 1 = PixelIsArea (tiepoint at the pixel corner), 2 = PixelIsPoint.
        raster_type = 1
        keys = list(geo)
        for k in range(4, len(keys), 4):
            if keys[k] == 1025:
                raster_type = keys[k + 3]
        i0, j0, _, x0, y0, _ = tie[:6]
        sx, sy = scale[0], scale[1]
        off = 0.5 if raster_type == 1 else 0.0
        self.lon0 = x0 + (off - i0) * sx
        self.lat0 = y0 - (off - j0) * sy
        self.dlon, self.dlat = sx, sy
        if nodata is not None:
            a[a == nodata] = np.nan
        self.h = a

    def rc(self, lat, lon):
        """Fractional (row, col) of a point."""
        return (self.lat0 - lat) / self.dlat, (lon - self.lon0) / self.dlon

    def latlon(self, r, c):
        return self.lat0 - r * self.dlat, self.lon0 + c * self.dlon

    def sample(self, lat, lon):
        r, c = self.rc(lat, lon)
        r0, c0 = int(math.floor(r)), int(math.floor(c))
        fr, fc = r - r0, c - c0
        h = self.h
        v = (
            h[r0, c0] * (1 - fr) * (1 - fc)
            + h[r0, c0 + 1] * (1 - fr) * fc
            + h[r0 + 1, c0] * fr * (1 - fc)
            + h[r0 + 1, c0 + 1] * fr * fc
        )
        return float(v)


def read_checkpoints(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for row in rows:
        low = {k.strip().lower(): v for k, v in row.items() if k}
        lat = float(low.get("lat", low.get("latitude")))
        lon = float(low.get("lon", low.get("longitude")))
        out.append((lat, lon))
    return out


# Up to this many checkpoints the matrix is complete. Beyond, each search stops at
# RADIUS_FACTOR x the straight distance to the RADIUS_NEIGHBOUR-th nearest checkpoint; pairs
# not reached get a prohibitive length, and the tour is refused if it uses one (LKH itself
# only considers its 5 alpha-nearest candidates per node).
FULL_MATRIX_UP_TO = 60
RADIUS_FACTOR = 3.0
RADIUS_NEIGHBOUR = 12


class Unreachable(Exception):
    pass


def reference(dem, cps, ceiling, clearance, margin_cells=None):
    """The reference on obstacles grown by one cell; when the growth cuts a checkpoint off
    (a pocket of free cells that terraplan may still reach), on the ungrown obstacles, which
    the result says (`grown`: false)."""
    try:
        return _reference(dem, cps, ceiling, clearance, margin_cells, True)
    except Unreachable:
        return _reference(dem, cps, ceiling, clearance, margin_cells, False)


class SafeGrid:
    """Steps 1-2 for the points `cps` (lat, lon): the crop, the (grown) obstacles, each point's
    start cell, and the shortest safe 8-connected grid distances between the points (complete
    up to FULL_MATRIX_UP_TO points, bounded searches beyond). Also used by
    ../sortie-reference/sortie_reference.py (home as one more point)."""

    def __init__(self, dem, cps, ceiling, clearance, margin_cells=None, grow=True, matrix=None):
        from skimage.graph import MCP_Geometric

        self.dem = dem
        self.grow = grow
        limit = ceiling - clearance
        self.limit = limit
        rcs = [dem.rc(lat, lon) for lat, lon in cps]
        self.rcs = rcs
        rows = [r for r, _ in rcs]
        cols = [c for _, c in rcs]
        nr, nc = dem.h.shape
        span = max(max(rows) - min(rows), max(cols) - min(cols))
        m = margin_cells if margin_cells is not None else max(20, int(0.25 * span))
        r_lo = max(0, int(math.floor(min(rows))) - m)
        r_hi = min(nr - 1, int(math.ceil(max(rows))) + m)
        c_lo = max(0, int(math.floor(min(cols))) - m)
        c_hi = min(nc - 1, int(math.ceil(max(cols))) + m)
        self.r_lo, self.c_lo = r_lo, c_lo
        h = dem.h[r_lo : r_hi + 1, c_lo : c_hi + 1]
        # Cell (i, j) spans posts i..i+1, j..j+1 of the crop.
        corners = np.stack([h[:-1, :-1], h[:-1, 1:], h[1:, :-1], h[1:, 1:]])
        with np.errstate(invalid="ignore"):
            cellmax = np.max(corners, axis=0)
        blocked = ~(cellmax <= limit)  # NaN (void) is blocked
        grown = blocked.copy()
        g = blocked if grow else np.zeros_like(blocked)
        grown[1:, :] |= g[:-1, :]
        grown[:-1, :] |= g[1:, :]
        grown[:, 1:] |= g[:, :-1]
        grown[:, :-1] |= g[:, 1:]
        grown[1:, 1:] |= g[:-1, :-1]
        grown[:-1, :-1] |= g[1:, 1:]
        grown[1:, :-1] |= g[:-1, 1:]
        grown[:-1, 1:] |= g[1:, :-1]
        ncr, ncc = blocked.shape
        self.ncr, self.ncc = ncr, ncc
        cp_cells = []
        for r, c in rcs:
            i = min(ncr - 1, max(0, int(math.floor(r)) - r_lo))
            j = min(ncc - 1, max(0, int(math.floor(c)) - c_lo))
            cp_cells.append((i, j))
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if 0 <= a < ncr and 0 <= b < ncc and not blocked[a, b]:
                        grown[a, b] = False
        self.cp_cells = cp_cells
        free = ~grown
        self.free = free
        self.blocked_cells = int(blocked.sum())
        self.grown_cells = int(grown.sum())
        # A checkpoint whose own cell is an obstacle (its cell's highest post is above the limit
        # though its own ground is not) starts from the nearest free cell, linked straight.
        starts = []
        for k, (i, j) in enumerate(cp_cells):
            if free[i, j]:
                starts.append((i, j))
                continue
            best = None
            for rad in range(1, 9):
                for a in range(i - rad, i + rad + 1):
                    for b in range(j - rad, j + rad + 1):
                        if 0 <= a < ncr and 0 <= b < ncc and free[a, b]:
                            d = (a - i) ** 2 + (b - j) ** 2
                            if best is None or d < best[0]:
                                best = (d, (a, b))
                if best:
                    break
            if best is None:
                raise SystemExit(f"checkpoint #{k + 1}: no free cell within 8 cells")
            starts.append(best[1])
        self.starts = starts
        # Metric spacing of the cells at the crop's mid latitude (MCP's sampling).
        latm = dem.latlon(0.5 * (r_lo + r_hi), 0)[0]
        mm, nn = radii(latm)
        dy = math.radians(dem.dlat) * mm
        dx = math.radians(dem.dlon) * nn * math.cos(math.radians(latm))
        costs = np.where(free, 1.0, np.inf)
        n = len(cps)
        self.n = n
        self.D = np.zeros((n, n))
        t0 = time.time()
        self.mcp = MCP_Geometric(costs, fully_connected=True, sampling=(dy, dx))
        # Metric positions of the checkpoints (for the search radius only).
        self.xy = np.array([[c * dx, r * dy] for r, c in rcs])
        self.exact = np.zeros(n, dtype=bool)  # row a holds exact distances to every checkpoint
        if matrix is None:
            self.fill()
        elif isinstance(matrix, tuple):
            # A matrix computed earlier on the same grid (sortie_reference's --cache).
            self.D, self.exact = matrix[0].copy(), matrix[1].copy()
        # else ("later"): the caller fills the rows (fill()) when it wants them.
        self.t_matrix = time.time() - t0

    def fill(self):
        """Every row not exact yet: complete up to FULL_MATRIX_UP_TO points, else bounded."""
        n, xy = self.n, self.xy
        for a in range(n):
            if self.exact[a]:
                continue
            radius = None
            if n > FULL_MATRIX_UP_TO:
                e = np.sort(np.hypot(*(xy - xy[a]).T))
                radius = RADIUS_FACTOR * e[min(n - 1, RADIUS_NEIGHBOUR)]
            self.D[a] = self.search(a, radius)
        # D[a, b] < 0: only the lower bound -D[a, b] is known (from a's search; b's may know it).

    def search(self, a, radius):
        n, starts, mcp = self.n, self.starts, self.mcp
        ends = [starts[b] for b in range(n) if b != a]
        if radius is None:
            cum, _ = mcp.find_costs([starts[a]], ends=ends, find_all_ends=True)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)  # deprecated in 0.26, kept < 0.28
                cum, _ = mcp.find_costs([starts[a]], ends=ends, find_all_ends=True,
                                        max_cumulative_cost=radius)
        row = np.array([0.0 if b == a else cum[starts[b]] for b in range(n)])
        if radius is None:
            self.exact[a] = True
            return row
        # Not reached within the radius: the radius is a lower bound of the distance.
        return np.where(np.isfinite(row) & (row <= radius), row, -radius)

    def exact_row(self, a):
        """Make row `a` exact (a full search from `a`)."""
        if not self.exact[a]:
            self.D[a] = self.search(a, None)

    def merged(self):
        """(distances, known): exact values where known from either end, else the larger
        lower bound; `known` says which."""
        D = self.D
        M = np.where(D >= 0, D, np.inf)
        M = np.minimum(M, M.T)  # an exact value from either end
        L = np.maximum(np.abs(D), np.abs(D).T)  # lower bound from both ends
        known = np.isfinite(M)
        return np.where(known, M, L), known

    def unreachable(self, full):
        """The points outside the largest group of mutually reachable ones (1-based)."""
        reach = np.isfinite(full)
        main = int(np.argmax(reach.sum(axis=1)))
        return [b + 1 for b in range(self.n) if not reach[main, b]]

    def seg_free(self, p, q, skip):
        """p, q in fractional crop cell coordinates; samples at 1/8 cell must be free,
        except inside the cells listed in `skip` (a checkpoint's own cell). (Vectorised; the
        same samples and the same answer as the loop it replaced.)"""
        free, ncr, ncc = self.free, self.ncr, self.ncc
        steps = max(1, int(math.ceil(8 * max(abs(q[0] - p[0]), abs(q[1] - p[1])))))
        t = np.arange(steps + 1) / steps
        a = np.floor(p[0] + t * (q[0] - p[0])).astype(np.int64)
        b = np.floor(p[1] + t * (q[1] - p[1])).astype(np.int64)
        inside = (a >= 0) & (a < ncr) & (b >= 0) & (b < ncc)
        keep = np.ones(a.shape, dtype=bool)
        for i, j in skip:
            keep &= ~((a == i) & (b == j))
        # Outside the crop fails unless the sample is in a skipped cell (never: skipped cells
        # are inside the crop).
        if not np.all(inside | ~keep):
            return False
        a, b = a[keep], b[keep]
        return bool(np.all(free[a, b]))

    def pull(self, a, b, searched=False):
        """Step 4 for the leg a -> b: the grid path string-pulled into straight segments over
        free cells, as crop fractional (row, col) vertices from a to b (both included).
        `searched`: the MCP already holds a search from a (find_costs from a's start)."""
        rcs, starts, mcp = self.rcs, self.starts, self.mcp
        r_lo, c_lo = self.r_lo, self.c_lo
        if not searched:
            mcp.find_costs([starts[a]], ends=[starts[b]], find_all_ends=True)
        cells = mcp.traceback(starts[b])
        pa = (rcs[a][0] - r_lo, rcs[a][1] - c_lo)
        pb = (rcs[b][0] - r_lo, rcs[b][1] - c_lo)
        pts = [pa] + [(i + 0.5, j + 0.5) for i, j in cells] + [pb]
        return self.string_pull(pts, {self.cp_cells[a], self.cp_cells[b]})

    def string_pull(self, pts, skip):
        """The polyline `pts` (crop fractional (row, col)) pulled greedily: from each kept
        vertex, straight to the farthest later one that `seg_free` reaches (`skip` as there)."""
        out = [pts[0]]
        i = 0
        while i < len(pts) - 1:
            j = i + 1
            while j + 1 < len(pts) and self.seg_free(pts[i], pts[j + 1], skip):
                j += 1
            out.append(pts[j])
            i = j
        return out

    def latlon(self, p):
        """lat, lon of a crop fractional (row, col)."""
        return self.dem.latlon(self.r_lo + p[0], self.c_lo + p[1])


def _reference(dem, cps, ceiling, clearance, margin_cells, grow):
    import elkai

    grid = SafeGrid(dem, cps, ceiling, clearance, margin_cells, grow)
    n = grid.n
    limit = grid.limit
    t_matrix = grid.t_matrix
    scale = 10.0  # LKH on integer decimetres
    rounds = 0
    while True:
        full, known = grid.merged()
        if np.any(full == np.inf):
            bad = grid.unreachable(full)
            if grow:
                raise Unreachable()
            raise SystemExit(f"no safe grid path to checkpoint(s) {bad} at limit {limit:.1f}")
        M = [[int(round(full[a, b] * scale)) for b in range(n)] for a in range(n)]
        t0 = time.time()
        tour = elkai.DistanceMatrix(M).solve_tsp(runs=10)
        if tour[0] == tour[-1]:
            tour = tour[:-1]
        legs = [(tour[k], tour[(k + 1) % n]) for k in range(n)]
        unknown = [(a, b) for a, b in legs if not known[a, b]]
        rounds += 1
        if not unknown:
            break
        # The tour uses pairs known only by a lower bound: compute them exactly and re-solve.
        for a, _ in unknown:
            grid.exact_row(a)
    capped = int((~grid.merged()[1]).sum())
    t_lkh = time.time() - t0
    grid_full = full

    vertices = []
    t0 = time.time()
    for k in range(n):
        a, b = tour[k], tour[(k + 1) % n]
        vertices.extend(grid.pull(a, b)[:-1])
    t_pull = time.time() - t0
    ll = [grid.latlon(p) for p in vertices]
    grid_km = sum(grid_full[tour[k], tour[(k + 1) % n]] for k in range(n)) / 1000.0
    return {
        "length_km": closed_length(ll) / 1000.0,
        "grid_length_km": grid_km,
        "tour": [int(t) for t in tour],
        "vertices": [[round(a, 7), round(b, 7)] for a, b in ll],
        "cells": [int(grid.ncr), int(grid.ncc)],
        "pairs_bounded_only": capped,
        "grown": grow,
        "lkh_rounds": rounds,
        "blocked_cells": grid.blocked_cells,
        "grown_cells": grid.grown_cells,
        "seconds": {"matrix": round(t_matrix, 2), "lkh": round(t_lkh, 2), "pull": round(t_pull, 2)},
    }


def plan_length_km(plan_json):
    with open(plan_json) as f:
        p = json.load(f)
    return closed_length([(q[0], q[1]) for q in p["path"]]) / 1000.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dem", required=True)
    ap.add_argument("--checkpoints", required=True)
    ap.add_argument("--ceiling", type=float, required=True)
    ap.add_argument("--clearance", type=float, required=True)
    ap.add_argument("--json")
    ap.add_argument("--plan", help="terraplan plan.json whose path length to report too")
    ap.add_argument("--sample", nargs=2, type=float, metavar=("LAT", "LON"),
                    help="only print the bilinear DEM height at LAT LON (convention check)")
    a = ap.parse_args()
    dem = Dem(a.dem)
    if a.sample:
        print(f"{dem.sample(*a.sample):.3f}")
        return
    cps = read_checkpoints(a.checkpoints)
    res = reference(dem, cps, a.ceiling, a.clearance)
    if a.plan:
        res["terraplan_km"] = plan_length_km(a.plan)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f)
    line = f"reference {res['length_km']:.3f} km (grid {res['grid_length_km']:.3f} km)"
    if a.plan:
        line += f"; terraplan {res['terraplan_km']:.3f} km, ratio {res['terraplan_km'] / res['length_km']:.4f}"
    print(line)


if __name__ == "__main__":
    sys.exit(main())
