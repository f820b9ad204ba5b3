"""An operator tool in Python: a zenoh-python session told only where the edge is.

Usage: python3 peer_tool.py ENDPOINT MODE   (MODE: peer or client)

Subscribes to everything of robot spot1 and waits (60 s at most) until it has heard the
robot's pose, perception's hot clusters and the field's occupancy grid; prints what it heard
as JSON and exits 0 if it heard all three, 1 if not. tests/split.rs runs it against an edge
and a robot started on the shipped deploy files.
"""

import json
import sys
import threading

import zenoh

WANTED = ("state/pose", "perception/hot_clusters", "field/occupancy")


def main() -> int:
    endpoint, mode = sys.argv[1], sys.argv[2]
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    # Tests stay on loopback: a peer listens there only (a client does not listen).
    listen = ["tcp/127.0.0.1:0"] if mode == "peer" else []
    config.insert_json5("listen/endpoints", json.dumps(listen))
    config.insert_json5("scouting/multicast/enabled", "false")
    heard = {}
    done = threading.Event()
    lock = threading.Lock()

    def on_sample(sample):
        key = str(sample.key_expr).split("/", 2)[2]
        with lock:
            if key in WANTED and key not in heard:
                heard[key] = len(sample.payload.to_bytes())
                if len(heard) == len(WANTED):
                    done.set()

    with zenoh.open(config) as session:
        subscriber = session.declare_subscriber("firefield/spot1/**", on_sample)
        complete = done.wait(60)
        subscriber.undeclare()
    with lock:
        print(json.dumps({"mode": mode, "heard": sorted(heard)}))
    return 0 if complete else 1


if __name__ == "__main__":
    sys.exit(main())
