#!/usr/bin/env python3
"""An independent ground station (pymavlink) for terraplan's link tests.

  pymavlink_gcs.py --url udpout:127.0.0.1:PORT download
      prints {"items": [...]} with the MISSION_ITEM_INT fields of the vehicle's mission
  pymavlink_gcs.py --url udpout:127.0.0.1:PORT upload ITEMS.json
      uploads [{"frame":..,"command":..,"param1":..,..,"x":..,"y":..,"z":..,"autocontinue":..}]
      with MISSION_COUNT / MISSION_ITEM_INT and prints {"result": <MAV_MISSION_RESULT>}
Exit code 0 on success, 1 on protocol failure or timeout.
"""
import argparse
import json
import math
import sys
import time

from pymavlink import mavutil

FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
          "param4", "x", "y", "z", "mission_type")


def jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def connect(url, timeout):
    m = mavutil.mavlink_connection(url, source_system=254, source_component=190, dialect="common")
    deadline = time.time() + timeout
    while time.time() < deadline:
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
            return m, hb.get_srcSystem(), hb.get_srcComponent()
    raise SystemExit("no heartbeat")


def recv(m, types, timeout):
    return m.recv_match(type=types, blocking=True, timeout=timeout)


def download(m, ts, tc):
    count = None
    for _ in range(5):
        m.mav.mission_request_list_send(ts, tc, 0)
        c = recv(m, "MISSION_COUNT", 1.5)
        if c is not None:
            count = c.count
            break
    if count is None:
        raise SystemExit("no MISSION_COUNT")
    items = []
    retries = 0
    while len(items) < count:
        m.mav.mission_request_int_send(ts, tc, len(items), 0)
        it = recv(m, "MISSION_ITEM_INT", 0.5)
        if it is None or it.seq != len(items):
            retries += 1
            if retries > 10:
                raise SystemExit(f"no item {len(items)}")
            continue
        retries = 0
        items.append({k: jsonable(getattr(it, k)) for k in FIELDS})
    m.mav.mission_ack_send(ts, tc, mavutil.mavlink.MAV_MISSION_ACCEPTED, 0)
    print(json.dumps({"items": items}), flush=True)


def upload(m, ts, tc, path):
    with open(path) as f:
        items = json.load(f)
    m.mav.mission_count_send(ts, tc, len(items), 0)
    deadline = time.time() + 30
    while time.time() < deadline:
        msg = recv(m, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 1.5)
        if msg is None:
            m.mav.mission_count_send(ts, tc, len(items), 0)
            continue
        if msg.get_type() == "MISSION_ACK":
            print(json.dumps({"result": msg.type}), flush=True)
            return 0 if msg.type == 0 else 1
        it = items[msg.seq]
        m.mav.mission_item_int_send(
            ts, tc, msg.seq, it["frame"], it["command"], 1 if msg.seq == 0 else 0,
            it.get("autocontinue", 1), it["param1"], it["param2"], it["param3"], it["param4"],
            it["x"], it["y"], it["z"], 0)
    raise SystemExit("upload timed out")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", required=True)
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("op", choices=["download", "upload"])
    ap.add_argument("file", nargs="?")
    a = ap.parse_args()
    m, ts, tc = connect(a.url, a.timeout)
    if a.op == "download":
        download(m, ts, tc)
        return 0
    return upload(m, ts, tc, a.file)


if __name__ == "__main__":
    sys.exit(main())
