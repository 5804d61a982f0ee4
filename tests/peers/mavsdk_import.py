#!/usr/bin/env python3
"""Independent check: MAVSDK 4's own importers read mission files terraplan writes.

Usage: mavsdk_import.py FILE [FILE ...]

MAVSDK's MissionRaw importers need a System, so this script runs a MAVSDK autopilot
(ComponentType.AUTOPILOT with a MissionRawServer) and a MAVSDK ground station in one
process, connected over loopback UDP on a free ephemeral port, with deadlines.

For each FILE (.plan -> import_qgroundcontrol_mission, .waypoints/.txt ->
import_mission_planner_mission) it prints one JSON line:
  {"file": ..., "ok": true, "mission": [[seq, frame, command, current, autocontinue,
   p1, p2, p3, p4, x, y, z], ...], "geofence": [...], "rally": [...]}
or {"file": ..., "ok": false, "error": "..."}.
Exit 0 when every file imported, 1 when one failed, 2 when the peer could not be set up.
"""

import json
import math
import os
import socket
import sys
import threading
import time


def free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def item_row(it):
    def num(v):
        v = float(v)
        return None if math.isnan(v) else v

    return [it.seq, it.frame, it.command, it.current, it.autocontinue,
            num(it.param1), num(it.param2), num(it.param3), num(it.param4),
            int(it.x), int(it.y), num(it.z)]


def main():
    files = sys.argv[1:]
    if not files:
        print("usage: mavsdk_import.py FILE [FILE ...]", file=sys.stderr)
        return 2

    # Hard deadline for the whole script: a hung peer must not hang the test.
    deadline = float(os.environ.get("TERRAPLAN_PEER_DEADLINE", "60"))
    timer = threading.Timer(deadline, lambda: os._exit(3))
    timer.daemon = True
    timer.start()

    from mavsdk import Mavsdk, Configuration, ComponentType
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw, MissionRawError
    from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer

    system = None
    for _attempt in range(5):
        port = free_udp_port()
        autopilot = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
        autopilot.add_any_connection(f"udpout://127.0.0.1:{port}")
        _server = MissionRawServer(autopilot.server_component())
        gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            gcs.add_any_connection(f"udpin://127.0.0.1:{port}")
        except Exception:  # port taken meanwhile: try another one
            autopilot.destroy()
            gcs.destroy()
            continue
        system = gcs.first_autopilot(10.0)
        if system is not None:
            break
        autopilot.destroy()
        gcs.destroy()
    if system is None:
        print("no MAVSDK autopilot discovered over loopback UDP", file=sys.stderr)
        return 2

    mission_raw = MissionRaw(system)
    failed = False
    for path in files:
        try:
            if path.endswith(".plan"):
                data = mission_raw.import_qgroundcontrol_mission(path)
            else:
                data = mission_raw.import_mission_planner_mission(path)
            out = {
                "file": path,
                "ok": True,
                "mission": [item_row(i) for i in data.mission_items],
                "geofence": [item_row(i) for i in data.geofence_items],
                "rally": [item_row(i) for i in data.rally_items],
            }
        except MissionRawError as e:
            failed = True
            out = {"file": path, "ok": False, "error": str(e)}
        print(json.dumps(out), flush=True)
    sys.stdout.flush()
    # Skip interpreter teardown of the C library threads.
    os._exit(1 if failed else 0)


if __name__ == "__main__":
    sys.exit(main())
