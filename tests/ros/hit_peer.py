#!/usr/bin/env python3
"""rclpy peer of the node's interrupt test, run inside a loopback-only netns.

Waits until its /impacts publisher has matched the node and a /tf sample has
arrived, publishes one Impact (--object, --point, --impulse, --duration,
--radius), keeps spinning for --wait s (the node is then inside the hit's
spring window) and prints one line "RESULT {json}". Exits 0; 1 on a timeout
before matching; 2 outside a loopback-only namespace. The test sends the
node SIGTERM when this peer ends.
"""

import argparse
import json
import os
import sys
import time

from impact_peer import vec  # "x,y,z" -> three floats, as the other peers take them

T0 = time.monotonic()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--object", default="tile")
    ap.add_argument("--point", type=vec, default=[-0.3, -0.15, 0.758])
    ap.add_argument("--impulse", type=vec, default=[0.0, 0.0, -5.0])
    ap.add_argument("--duration", type=float, default=0.001)
    ap.add_argument("--radius", type=float, default=0.008)
    ap.add_argument("--wait", type=float, default=3.0)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()
    others = [d for d in os.listdir("/sys/class/net") if d != "lo"]
    if others:
        print(f"hit_peer.py: refusing to run outside a loopback-only namespace ({others})", file=sys.stderr)
        return 2

    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from shatter.msg import Impact
    from tf2_msgs.msg import TFMessage

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    rclpy.init()
    node = rclpy.create_node("shatter_hit_peer")
    tf = []
    sub = node.create_subscription(TFMessage, "/tf", lambda m: tf.append(1), qos)
    pub = node.create_publisher(Impact, "/impacts", qos)

    def spin_until(cond, until):
        while not cond() and time.monotonic() < until:
            rclpy.spin_once(node, timeout_sec=0.02)
        return cond()

    matched = spin_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0 and bool(tf),
                         time.monotonic() + args.timeout)
    out = {"matched": bool(matched), "matched_s": time.monotonic() - T0}
    if not matched:
        print("RESULT " + json.dumps(out), flush=True)
        return 1
    spin_until(lambda: False, time.monotonic() + 0.2)
    m = Impact()
    m.header.frame_id = "world"
    m.object = args.object
    m.point.x, m.point.y, m.point.z = args.point
    m.impulse.x, m.impulse.y, m.impulse.z = args.impulse
    m.duration = args.duration
    m.radius = args.radius
    pub.publish(m)
    out["sent_s"] = time.monotonic() - T0
    spin_until(lambda: False, time.monotonic() + args.wait)
    out["ended_s"] = time.monotonic() - T0
    print("RESULT " + json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
