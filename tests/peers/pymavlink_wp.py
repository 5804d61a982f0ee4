#!/usr/bin/env python3
"""Independent check: pymavlink's mavwp.MAVWPLoader loads .waypoints files terraplan writes.

Usage: pymavlink_wp.py FILE [FILE ...]

Prints one JSON line per FILE:
  {"file": ..., "ok": true, "count": N, "items": [[seq, frame, command, current,
   autocontinue, p1, p2, p3, p4, lat, lon, alt], ...]}
or {"file": ..., "ok": false, "error": "..."}. NaN params are printed as null.
Exit 0 when every file loaded, 1 otherwise.
"""

import json
import math
import sys

from pymavlink import mavwp


def num(v):
    v = float(v)
    return None if math.isnan(v) else v


def main():
    failed = False
    for path in sys.argv[1:]:
        loader = mavwp.MAVWPLoader()
        try:
            n = loader.load(path)
            items = []
            for i in range(loader.count()):
                w = loader.wp(i)
                items.append([w.seq, w.frame, w.command, w.current, w.autocontinue,
                              num(w.param1), num(w.param2), num(w.param3), num(w.param4),
                              num(w.x), num(w.y), num(w.z)])
            out = {"file": path, "ok": True, "count": n, "items": items}
        except Exception as e:  # pymavlink raises plain exceptions on bad files
            failed = True
            out = {"file": path, "ok": False, "error": repr(e)}
        print(json.dumps(out), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
