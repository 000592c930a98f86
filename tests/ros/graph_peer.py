#!/usr/bin/env python3
"""rclpy peer of the node-graph test, run inside a loopback-only netns.

The node runs as `shatter node --localhost --ros-args -r __ns:=/lab
-r __node:=breaker -r impacts:=hits -p use_sim_time:=true -p world.window:=0.001`.
This peer:
  1. publishes /clock (sim time from 100 s, 10 ms per 10 ms of wall time);
  2. finds the node in the graph as /lab/breaker, with /lab/hits, /lab/fragments;
  3. reads world.window through the parameter services, sets
     limits.max_impulse to 5 (accepted) and to -1 (refused);
  4. publishes a NaN impact and a 50 N*s impact on /lab/hits (both rejected);
  5. launches a projectile on /lab/projectiles onto the tile and waits for
     its fracture event on /lab/fracture_events (stamped in sim time);
  6. calls /lab/breaker/reset and waits for the intact tile's markers again.
Prints one line "RESULT {json}" and exits 0 (the Rust test asserts on it);
exits 1 on a timeout before matching, 2 outside a loopback-only namespace.
"""

import json
import math
import os
import sys
import time

NS = "/lab"
NODE = "breaker"


def main():
    others = [d for d in os.listdir("/sys/class/net") if d != "lo"]
    if others:
        print(f"graph_peer.py: refusing to run outside a loopback-only namespace ({others})", file=sys.stderr)
        return 2
    timeout = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from shatter.msg import FractureEvent, FragmentArray, Impact, Projectile
    from std_srvs.srv import Trigger
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import Marker, MarkerArray

    def qos(durability=DurabilityPolicy.VOLATILE, depth=10):
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                          durability=durability)

    rclpy.init()
    node = rclpy.create_node("shatter_graph_peer")
    out = {}
    got = {"events": [], "tf": {}, "markers": [], "fragments": []}
    sim = {"t": 100.0}

    clock_pub = node.create_publisher(Clock, "/clock", qos())

    def tick():
        sim["t"] += 0.01
        m = Clock()
        m.clock.sec = int(sim["t"])
        m.clock.nanosec = int(round((sim["t"] - int(sim["t"])) * 1e9)) % 1_000_000_000
        clock_pub.publish(m)

    node.create_timer(0.01, tick)

    def on_tf(m):
        for tr in m.transforms:
            got["tf"][tr.child_frame_id] = (tr.header.frame_id, tr.transform.translation.x,
                                            tr.transform.translation.y, tr.transform.translation.z,
                                            tr.header.stamp.sec + tr.header.stamp.nanosec * 1e-9)

    def on_event(m):
        got["events"].append({"object": m.object, "splits": m.splits, "ids": list(m.new_fragment_ids),
                              "stamp": m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, "energy": m.energy})

    def on_markers(m):
        for k in m.markers:
            got["markers"].append({"ns": k.ns, "action": k.action, "frame": k.header.frame_id,
                                   "t": time.monotonic()})

    def on_fragments(m):
        got["fragments"].append(len(m.fragments))

    subs = [node.create_subscription(TFMessage, "/tf", on_tf, qos()),
            node.create_subscription(FractureEvent, NS + "/fracture_events", on_event, qos()),
            node.create_subscription(FragmentArray, NS + "/fragments", on_fragments, qos()),
            node.create_subscription(MarkerArray, NS + "/markers", on_markers,
                                     qos(DurabilityPolicy.TRANSIENT_LOCAL, 100))]
    hits = node.create_publisher(Impact, NS + "/hits", qos())
    shots = node.create_publisher(Projectile, NS + "/projectiles", qos())
    deadline = time.monotonic() + timeout

    def spin_until(cond, until):
        while not cond() and time.monotonic() < until:
            rclpy.spin_once(node, timeout_sec=0.01)
        return cond()

    matched = spin_until(lambda: hits.get_subscription_count() > 0 and shots.get_subscription_count() > 0
                         and all(s.get_publisher_count() > 0 for s in subs) and "tile" in got["tf"], deadline)
    out["matched"] = bool(matched)
    if not matched:
        out["tf"] = sorted(got["tf"])
        print("RESULT " + json.dumps(out), flush=True)
        return 1
    out["nodes"] = sorted([list(p) for p in node.get_node_names_and_namespaces()])
    out["topics"] = sorted(n for n, _ in node.get_topic_names_and_types())
    out["tile_stamp"] = got["tf"]["tile"][4]

    params = AsyncParameterClient(node, NS + "/" + NODE)
    out["param_services"] = bool(params.wait_for_services(timeout_sec=10.0))
    if out["param_services"]:
        f = params.get_parameters(["world.window", "limits.max_impulse"])
        rclpy.spin_until_future_complete(node, f, timeout_sec=10.0)
        vals = f.result().values if f.result() else []
        out["window"] = vals[0].double_value if vals else None
        ok = params.set_parameters([Parameter("limits.max_impulse", Parameter.Type.DOUBLE, 5.0)])
        rclpy.spin_until_future_complete(node, ok, timeout_sec=10.0)
        out["set_ok"] = [r.successful for r in ok.result().results] if ok.result() else None
        bad = params.set_parameters([Parameter("limits.max_impulse", Parameter.Type.DOUBLE, -1.0)])
        rclpy.spin_until_future_complete(node, bad, timeout_sec=10.0)
        out["set_bad"] = [[r.successful, r.reason] for r in bad.result().results] if bad.result() else None

    def impact(j):
        m = Impact()
        m.header.frame_id = "world"
        m.object = "tile"
        x, y, z = got["tf"]["tile"][1:4]
        m.point.x, m.point.y, m.point.z = x, y, z
        m.impulse.x, m.impulse.y, m.impulse.z = j
        return m

    spin_until(lambda: False, time.monotonic() + 0.3)
    hits.publish(impact([math.nan, 0.0, 0.0]))
    hits.publish(impact([0.0, 0.0, -50.0]))
    p = Projectile()
    p.header.frame_id = "world"
    x, y, z = got["tf"]["tile"][1:4]
    p.position.x, p.position.y, p.position.z = x, y, z + 0.1
    p.velocity.z = -20.0
    p.mass = 0.4
    p.radius = 0.015
    shots.publish(p)
    out["sim_at_shot"] = sim["t"]
    spin_until(lambda: any(e["object"] == "tile" for e in got["events"]), deadline)
    out["events"] = got["events"]
    spin_until(lambda: False, time.monotonic() + 0.5)
    out["fragments_after_shot"] = max(got["fragments"]) if got["fragments"] else 0

    reset = node.create_client(Trigger, NS + "/" + NODE + "/reset")
    out["reset_service"] = bool(reset.wait_for_service(timeout_sec=10.0))
    if out["reset_service"]:
        t_reset = time.monotonic()
        f = reset.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, f, timeout_sec=30.0)
        r = f.result()
        out["reset"] = [r.success, r.message] if r else None
        spin_until(lambda: any(k["ns"] == "tile" and k["frame"] == "tile" and k["action"] == Marker.ADD
                               and k["t"] > t_reset for k in got["markers"]), time.monotonic() + 20.0)
        out["deleteall_after_reset"] = any(k["action"] == Marker.DELETEALL and k["t"] > t_reset
                                           for k in got["markers"])
        out["tile_marker_after_reset"] = any(k["ns"] == "tile" and k["frame"] == "tile" and k["action"] == 0
                                             and k["t"] > t_reset for k in got["markers"])
        got["fragments"].clear()
        spin_until(lambda: bool(got["fragments"]), time.monotonic() + 5.0)
        out["fragments_after_reset"] = got["fragments"][-1] if got["fragments"] else None
    print("RESULT " + json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
