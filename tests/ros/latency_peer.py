#!/usr/bin/env python3
"""Latency peer of the `shatter node` test, run inside a loopback-only netns.

  python3 tests/ros/latency_peer.py --object box --count 100 --interval 0.1

Waits until its /impacts publisher and /fragments subscription have matched
the node, then publishes --count gentle pushes on --object (each breaks
nothing: --impulse N*s at --point over 10 ms and 2 cm, taken rigidly), one
every --interval s. For each, the
answer is the first FragmentArray that arrives after it: run the node with
a long `fragments_period` (the test uses 10 s), so that no periodic
FragmentArray comes in between (the node sends one in every step with a
hit). Measures publish-to-answer on this side (monotonic clock).

Prints one line "RESULT {json}": matched, sent, answered, latencies_ms
(sorted), p50_ms, p99_ms, max_ms. Exits 2 outside a loopback-only namespace.
"""

import argparse
import json
import os
import sys
import time


def vec(s):
    v = [float(c) for c in s.split(",")]
    assert len(v) == 3, s
    return v


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--object", default="box")
    ap.add_argument("--point", type=vec, default=[0.325, -0.2, 0.79])
    ap.add_argument("--impulse", type=vec, default=[1e-4, 0.0, 0.0])
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--interval", type=float, default=0.1)
    ap.add_argument("--answer-timeout", type=float, default=2.0)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()
    others = [d for d in os.listdir("/sys/class/net") if d != "lo"]
    if others:
        print(f"latency_peer.py: refusing to run outside a loopback-only namespace ({others})", file=sys.stderr)
        return 2

    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from shatter.msg import FragmentArray, Impact

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    rclpy.init()
    node = rclpy.create_node("shatter_latency_peer")
    arrivals = []

    def on_fragments(m):
        arrivals.append((time.monotonic(), m.header.stamp.sec + m.header.stamp.nanosec * 1e-9))

    sub = node.create_subscription(FragmentArray, "/fragments", on_fragments, qos)
    pub = node.create_publisher(Impact, "/impacts", qos)
    deadline = time.monotonic() + args.timeout

    def spin_until(cond, until):
        while not cond() and time.monotonic() < until:
            rclpy.spin_once(node, timeout_sec=0.001)
        return cond()

    # Matched both ways, and a FragmentArray received (the node's reader has
    # then discovered us too).
    matched = spin_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0
                         and bool(arrivals), deadline)
    out = {"matched": bool(matched)}
    if not matched:
        print("RESULT " + json.dumps(out), flush=True)
        return 1
    spin_until(lambda: False, time.monotonic() + 0.5)
    lat = []
    for _ in range(args.count):
        m = Impact()
        m.header.frame_id = "world"
        wall = time.time()
        m.header.stamp.sec = int(wall)
        m.header.stamp.nanosec = int((wall - int(wall)) * 1e9)
        m.object = args.object
        m.point.x, m.point.y, m.point.z = args.point
        m.impulse.x, m.impulse.y, m.impulse.z = args.impulse
        # Spread over 10 ms and 2 cm, as the flood peer's: far below what
        # cracks ABS, so the node takes it rigidly (no spring window).
        m.duration = 0.01
        m.radius = 0.02
        n = len(arrivals)
        t0 = time.monotonic()
        pub.publish(m)
        if spin_until(lambda: len(arrivals) > n, t0 + args.answer_timeout):
            lat.append((arrivals[n][0] - t0) * 1e3)
        spin_until(lambda: False, t0 + args.interval)
    lat.sort()
    pick = lambda p: lat[min(len(lat) - 1, round((len(lat) - 1) * p))] if lat else None
    out.update({"sent": args.count, "answered": len(lat), "latencies_ms": lat,
                "p50_ms": pick(0.5), "p99_ms": pick(0.99), "max_ms": lat[-1] if lat else None})
    print("RESULT " + json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
