#!/usr/bin/env python3
"""Subscribes to every robot's observations with the Python eclipse-zenoh client and decodes
them: a client nobody on this team wrote. Listens on ENDPOINT, prints READY once subscribed,
then after SECONDS, COUNT observations or a SIGINT, one JSON line:
{"received", "decoded", "robots", "keys", "bad"}.

  zenoh_subscriber.py ENDPOINT SECONDS [COUNT]
"""
import json
import signal
import sys
import threading
import time

import zenoh

REQUIRED = ["robot_id", "frame_seq", "object_index", "stamp_ns", "robot_pose", "position",
            "position_covariance", "size", "point_count", "features", "candidates",
            "classifier", "model_id"]


def main():
    endpoint, seconds = sys.argv[1], float(sys.argv[2])
    want = int(sys.argv[3]) if len(sys.argv) > 3 else None
    conf = zenoh.Config()
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    lock = threading.Lock()
    state = {"received": 0, "decoded": 0, "bad": 0, "robots": set(), "keys": set()}
    done = threading.Event()
    # SIGINT (the test's "stop now") ends the wait and still prints the summary.
    signal.signal(signal.SIGINT, lambda *_: done.set())

    def on_sample(sample):
        with lock:
            state["received"] += 1
            state["keys"].add(str(sample.key_expr))
            try:
                o = json.loads(sample.payload.to_bytes())
                if all(k in o for k in REQUIRED) and len(o["features"]) == 12:
                    state["decoded"] += 1
                    state["robots"].add(o["robot_id"])
                else:
                    state["bad"] += 1
            except Exception:
                state["bad"] += 1
            if want is not None and state["decoded"] >= want:
                done.set()

    with zenoh.open(conf) as session:
        sub = session.declare_subscriber("cartomatic/v1/robots/*/observations", on_sample)
        print("READY", flush=True)
        done.wait(seconds)
        time.sleep(0.2)
        sub.undeclare()
    with lock:
        print(json.dumps({"received": state["received"], "decoded": state["decoded"], "bad": state["bad"],
                          "robots": sorted(state["robots"]), "keys": sorted(state["keys"])}), flush=True)


if __name__ == "__main__":
    main()
