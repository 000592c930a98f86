#!/usr/bin/env python3
"""rclpy peer of the `shatter node` test, run inside a loopback-only netns.

  tests/ros/netns.sh NAME -- bash -c '. target/ros/env.sh && python3 tests/ros/impact_peer.py --object tile ...'

Waits until its /impacts publisher and its /fragments, /fracture_events and
/tf subscriptions have matched the node and a /tf sample has arrived, publishes one bad Impact (NaN
impulse, must be rejected) and then one good Impact, waits for a fracture
event and the fragments after it, then subscribes /markers late (reliable,
transient local, depth --markers-depth: the node's marker_history, so that
the history holds the whole scene; it waits until every fragment frame has
a marker, or --markers-wait s). Prints one line
"RESULT {json}" and exits 0 (the Rust test asserts on the JSON); exits 1 only
on a timeout before matching, 2 outside a loopback-only namespace.
"""

import argparse
import json
import math
import os
import sys
import time

T0 = time.monotonic()


def vec(s):
    v = [float(c) for c in s.split(",")]
    assert len(v) == 3, s
    return v


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--object", default="tile")
    ap.add_argument("--point", type=vec, default=[-0.3, -0.15, 0.758])
    ap.add_argument("--impulse", type=vec, default=[0.0, 0.0, -2.0])
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--markers-wait", type=float, default=30.0)
    ap.add_argument("--markers-depth", type=int, default=100,
                    help="history depth of the late markers subscriber (the node's marker_history)")
    ap.add_argument("--also-frames", default="", help="comma-separated frames whose markers to wait for too")
    args = ap.parse_args()
    others = [d for d in os.listdir("/sys/class/net") if d != "lo"]
    if others:
        print(f"impact_peer.py: refusing to run outside a loopback-only namespace ({others})", file=sys.stderr)
        return 2

    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from shatter.msg import FractureEvent, FragmentArray, Impact
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import Log

    def qos(durability=DurabilityPolicy.VOLATILE):
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=durability)

    rclpy.init()
    node = rclpy.create_node("shatter_impact_peer")
    got = {"events": [], "fragments": [], "tf": set(), "markers": [], "diagnostics": {}, "warnings": [], "rosout": []}
    t = {}

    def on_event(m):
        t.setdefault("event", time.monotonic())
        got["events"].append({"object": m.object, "splits": m.splits, "new_fragment_ids": list(m.new_fragment_ids),
                              "frame": m.header.frame_id,
                              "location": [m.location.x, m.location.y, m.location.z]})

    def on_fragments(m):
        # The first FragmentArray with a fragment of the object: the end of
        # the impact-to-fragments latency as this peer sees it.
        if "impact" in t and any(f.object == args.object for f in m.fragments):
            t.setdefault("fragments", time.monotonic())
        if "event" in t:
            got["fragments"].append([{"object": f.object, "id": f.id, "frame": f.frame_id, "mass": f.mass,
                                      "triangles": f.triangle_count,
                                      "position": [f.pose.position.x, f.pose.position.y, f.pose.position.z]}
                                     for f in m.fragments])

    def on_tf(m):
        for tr in m.transforms:
            got["tf"].add((tr.header.frame_id, tr.child_frame_id))

    def on_diagnostics(m):
        for st in m.status:
            got["diagnostics"][st.name] = {"level": int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level),
                                           "message": st.message,
                                           "values": {kv.key: kv.value for kv in st.values}}
            if got["diagnostics"][st.name]["level"] > 0:
                got["warnings"].append({"name": st.name, "message": st.message})

    def on_rosout(m):
        if m.name == "shatter":
            got["rosout"].append({"level": int(m.level), "msg": m.msg, "file": m.file, "line": int(m.line)})

    def on_markers(m):
        t.setdefault("markers", time.monotonic())
        t["markers_last"] = time.monotonic()
        for k in m.markers:
            got["markers"].append({"ns": k.ns, "id": k.id, "type": k.type, "action": k.action,
                                   "frame": k.header.frame_id, "frame_locked": bool(k.frame_locked),
                                   "points": len(k.points)})

    subs = [node.create_subscription(FractureEvent, "/fracture_events", on_event, qos()),
            node.create_subscription(FragmentArray, "/fragments", on_fragments, qos()),
            node.create_subscription(TFMessage, "/tf", on_tf, qos()),
            node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, qos()),
            node.create_subscription(Log, "/rosout", on_rosout, qos())]
    pub = node.create_publisher(Impact, "/impacts", qos())
    deadline = time.monotonic() + args.timeout

    def spin_until(cond, until):
        while not cond() and time.monotonic() < until:
            rclpy.spin_once(node, timeout_sec=0.02)
        return cond()

    # Matched on our side, and a /tf sample received: the node has then
    # discovered us too (otherwise our first Impact waits for a Fast DDS
    # heartbeat, 3 s, before the node's reader accepts it).
    matched = spin_until(lambda: pub.get_subscription_count() > 0 and all(s.get_publisher_count() > 0 for s in subs)
                         and bool(got["tf"]), deadline)
    out = {"matched": bool(matched), "matched_s": time.monotonic() - T0}
    if not matched:
        print("RESULT " + json.dumps(out), flush=True)
        return 1
    spin_until(lambda: False, time.monotonic() + 0.2)  # let the reader side settle

    def impact(impulse):
        m = Impact()
        m.header.frame_id = "world"
        m.object = args.object
        m.point.x, m.point.y, m.point.z = args.point
        m.impulse.x, m.impulse.y, m.impulse.z = impulse
        return m

    pub.publish(impact([math.nan, 0.0, 0.0]))
    t["impact"] = time.monotonic()
    pub.publish(impact(args.impulse))
    spin_until(lambda: got["events"] and got["fragments"], deadline)
    spin_until(lambda: False, time.monotonic() + 0.3)
    out["event_s"] = t["event"] - t["impact"] if "event" in t else None
    out["fragments_s"] = t["fragments"] - t["impact"] if "fragments" in t else None
    out["events"] = got["events"]
    frags = [f for f in (got["fragments"][-1] if got["fragments"] else []) if f["object"] == args.object]
    out["fragments"] = frags
    late_qos = qos(DurabilityPolicy.TRANSIENT_LOCAL)
    late_qos.depth = args.markers_depth
    late = node.create_subscription(MarkerArray, "/markers", on_markers, late_qos)
    t["late"] = time.monotonic()
    want = {f["frame"] for f in frags} | {f for f in args.also_frames.split(",") if f}
    spin_until(lambda: want and want <= {k["frame"] for k in got["markers"] if k["action"] == 0},
               time.monotonic() + args.markers_wait)
    out["markers_s"] = t["markers"] - t["late"] if "markers" in t else None
    out["markers_last_s"] = t["markers_last"] - t["late"] if "markers" in t else None
    out["markers"] = got["markers"]
    out["tf"] = sorted([list(p) for p in got["tf"]])
    # /diagnostics (1 Hz): the NaN impact is counted there too.
    rej = lambda: int(got["diagnostics"].get("shatter: inputs", {}).get("values", {}).get("impacts_rejected", "0"))
    spin_until(lambda: rej() >= 1, time.monotonic() + 5.0)
    out["diagnostics"] = got["diagnostics"]
    out["diagnostic_warnings"] = got["warnings"]
    out["rosout"] = got["rosout"][:200]
    print("RESULT " + json.dumps(out), flush=True)
    del late, subs
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
