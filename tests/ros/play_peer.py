#!/usr/bin/env python3
"""rclpy peer of the `shatter replay --publish` test, run inside a loopback-only netns.

  python3 tests/ros/play_peer.py --bag OUT.mcap --ready FILE [--timeout S] [--idle S]

Subscribes /clock, /fragments, /fracture_events, /tf and /markers (reliable;
markers transient local, depth 100, as the node offers them), touches FILE
once its subscriptions exist, and records every sample with its arrival
time (monotonic, s). It stops --idle s after the last sample (once at least
one came), or at --timeout. Then it reads BAG (the replay's --out, written
before the replay publishes) with the Python `mcap` package and compares,
per topic, the raw CDR payloads of the bag with the raw payloads that
arrived (rclpy's `raw=True` subscriptions: the bytes as they came off the
wire; a re-serialization would not do, Fast CDR leaves padding bytes
uninitialized), in order, up to the padding DDS adds at the end (counted).

Prints one line "RESULT {json}" and exits 0: the Rust test asserts on the
JSON. Exits 2 outside a loopback-only namespace.
"""

import argparse
import json
import os
import sys
import time

TOPICS = ["/clock", "/fragments", "/fracture_events", "/tf", "/markers"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bag", required=True)
    ap.add_argument("--ready", required=True)
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--idle", type=float, default=3.0)
    args = ap.parse_args()
    others = [d for d in os.listdir("/sys/class/net") if d != "lo"]
    if others:
        print(f"play_peer.py: refusing to run outside a loopback-only namespace ({others})", file=sys.stderr)
        return 2

    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from shatter.msg import FractureEvent, FragmentArray
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray

    rclpy.init()
    node = rclpy.create_node("play_peer")
    got = {t: [] for t in TOPICS}
    last = [None]

    def qos(durability=DurabilityPolicy.VOLATILE, depth=100):
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                          durability=durability)

    def cb(topic):
        def f(msg):
            now = time.monotonic()
            got[topic].append((now, msg))
            last[0] = now
        return f

    subs = [
        node.create_subscription(Clock, "/clock", cb("/clock"), qos(), raw=True),
        node.create_subscription(FragmentArray, "/fragments", cb("/fragments"), qos(), raw=True),
        node.create_subscription(FractureEvent, "/fracture_events", cb("/fracture_events"), qos(), raw=True),
        node.create_subscription(TFMessage, "/tf", cb("/tf"), qos(), raw=True),
        node.create_subscription(MarkerArray, "/markers", cb("/markers"), qos(DurabilityPolicy.TRANSIENT_LOCAL), raw=True),
    ]
    with open(args.ready, "w") as f:
        f.write("ready\n")
    t0 = time.monotonic()
    while time.monotonic() - t0 < args.timeout:
        rclpy.spin_once(node, timeout_sec=0.05)
        if last[0] is not None and time.monotonic() - last[0] > args.idle:
            break

    from mcap.reader import make_reader
    bag = {t: [] for t in TOPICS}
    with open(args.bag, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=TOPICS):
            bag[channel.topic].append((message.log_time, message.data))

    res = {"counts": {}, "bag_counts": {}, "identical": {}, "first_mismatch": {}}
    for t in TOPICS:
        res["counts"][t] = len(got[t])
        res["bag_counts"][t] = len(bag[t])
        same = 0
        for (_, m), (_, raw) in zip(got[t], bag[t]):
            mine = bytes(m)
            # RustDDS pads a serialized payload with zeros to a multiple of 4
            # bytes (measured: without announcing it in the encapsulation
            # options, which stay 00 00); the node's own samples get the same.
            pad = len(mine) - len(raw)
            if 0 < pad < 4 and len(mine) % 4 == 0 and mine[len(raw):] == bytes(pad):
                mine = mine[:len(raw)]
                res.setdefault("padded", {}).setdefault(t, 0)
                res["padded"][t] += 1
            if mine != raw:
                at = next((i for i, (x, y) in enumerate(zip(mine, raw)) if x != y), min(len(mine), len(raw)))
                res["first_mismatch"][t] = {"message": same, "byte": at, "len_received": len(mine),
                                            "len_bag": len(raw), "head": mine[:4].hex(), "received": mine[max(0, at - 8):at + 8].hex(),
                                            "bag": raw[max(0, at - 8):at + 8].hex()}
                break
            same += 1
        res["identical"][t] = same
    # Pacing: arrival time against the bag's log time, per /clock sample.
    clocks = [(a, deserialize_message(m, Clock).clock) for a, m in got["/clock"]]
    res["clock"] = [[a, c.sec + c.nanosec * 1e-9] for a, c in clocks]
    res["clock_log_s"] = [lt * 1e-9 for lt, _ in bag["/clock"]]
    res["fragments_last_n"] = (len(deserialize_message(got["/fragments"][-1][1], FragmentArray).fragments)
                               if got["/fragments"] else 0)
    print("RESULT " + json.dumps(res), flush=True)
    for s in subs:
        node.destroy_subscription(s)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
