#!/usr/bin/env python3
"""MAVSDK 4 (libcmavsdk) acting as an autopilot for terraplan's link tests.

Listens with MAVSDK's own mission server (MissionRawServer) on udpin://127.0.0.1:PORT, prints
`PORT <n>` once ready, then one JSON line per mission that MAVSDK reports as received:
  {"result": "SUCCESS", "items": [{"seq":..,"frame":..,"command":..,"current":..,
   "autocontinue":..,"param1":..,"param2":..,"param3":..,"param4":..,"x":..,"y":..,"z":..,
   "mission_type":..}, ...]}
MAVSDK serves downloads (MISSION_REQUEST_LIST) of the last received mission itself.
Exits when stdin closes or after --lifetime seconds.
"""
import argparse
import json
import math
import socket
import sys
import threading
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw_server import MissionRawServer


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)  # "nan" / "inf": JSON has no NaN
    return v


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, default=0, help="UDP port (0: pick a free one)")
    ap.add_argument("--lifetime", type=float, default=120.0)
    ap.add_argument("--system-id", type=int, default=1)
    ap.add_argument("--connection", default="",
                    help="MAVSDK connection URL instead of udpin://127.0.0.1:PORT "
                         "(e.g. udpout://127.0.0.1:PORT to push to a listening GCS)")
    args = ap.parse_args()

    port = args.port or free_udp_port()
    cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    cfg.system_id = args.system_id
    drone = Mavsdk(cfg)
    res = drone.add_any_connection(args.connection or f"udpin://127.0.0.1:{port}")
    lock = threading.Lock()

    server = MissionRawServer(drone.server_component())

    def on_mission(result, plan, _ud):
        items = []
        for it in plan.mission_items:
            items.append({k: jsonable(getattr(it, k)) for k in (
                "seq", "frame", "command", "current", "autocontinue", "param1", "param2",
                "param3", "param4", "x", "y", "z", "mission_type")})
        with lock:
            print(json.dumps({"result": result.name, "items": items}), flush=True)

    server.subscribe_incoming_mission(on_mission)
    print(f"CONNECTION {res}", file=sys.stderr, flush=True)
    print(f"PORT {port}", flush=True)

    done = threading.Event()

    def watch_stdin():
        try:
            sys.stdin.read()
        finally:
            done.set()

    threading.Thread(target=watch_stdin, daemon=True).start()
    done.wait(args.lifetime)
    return 0


if __name__ == "__main__":
    sys.exit(main())
