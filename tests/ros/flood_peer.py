"""Flood test peer: publishes Impacts as fast as it can up to --rate per
second for --seconds on /impacts (gentle pushes on --object, every tenth one
malformed: NaN), while asking the node for a parameter twice a second
(responsiveness: the parameter services are served beside the simulation)
and sampling the node's resident memory (/proc/NODE_PID/status, VmRSS).

Prints one line `RESULT {json}`: sent, seconds, rate, rss_kb samples,
parameter replies (answered, slowest reply s), the last /diagnostics.
Refuses to run outside a loopback-only network namespace.
"""

import argparse
import json
import math
import os
import sys
import time

T0 = time.monotonic()


def rss_kb(pid):
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=10000.0)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--object", default="box")
    ap.add_argument("--node", default="/shatter")
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()
    others = [d for d in os.listdir("/sys/class/net") if d != "lo"]
    if others:
        print(f"flood_peer.py: refusing to run outside a loopback-only namespace ({others})", file=sys.stderr)
        return 2
    pid = int(os.environ.get("NODE_PID", "0"))

    import rclpy
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, DurabilityPolicy
    from shatter.msg import Impact
    from diagnostic_msgs.msg import DiagnosticArray

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    rclpy.init()
    node = rclpy.create_node("shatter_flood_peer")
    diags = {}

    def on_diag(m):
        for st in m.status:
            diags[st.name] = {kv.key: kv.value for kv in st.values}

    sub = node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos)
    pub = node.create_publisher(Impact, "/impacts", qos)
    params = AsyncParameterClient(node, args.node)

    def spin_until(cond, until):
        while not cond() and time.monotonic() < until:
            rclpy.spin_once(node, timeout_sec=0.02)
        return cond()

    deadline = time.monotonic() + args.timeout
    matched = spin_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0 and bool(diags)
                         and params.services_are_ready(), deadline)
    out = {"matched": bool(matched)}
    if not matched:
        print("RESULT " + json.dumps(out), flush=True)
        return 1

    def impact(k):
        m = Impact()
        m.header.frame_id = "world"
        m.object = args.object
        m.point.x, m.point.y, m.point.z = 0.325, -0.2, 0.79
        # Gentle pushes, alternating in direction (the box stays put), spread
        # over 10 ms and 2 cm: far below what cracks ABS (taken rigidly).
        m.impulse.x = 1e-4 * (1 if k % 2 else -1)
        m.duration = 0.01
        m.radius = 0.02
        if k % 10 == 9:
            m.impulse.y = math.nan
        return m

    msgs = [impact(k) for k in range(20)]
    rss = [rss_kb(pid)]
    replies = {"asked": 0, "answered": 0, "slowest_s": 0.0}
    pending = []
    sent = 0
    start = time.monotonic()
    next_ask = start
    next_rss = start + 1.0
    total = int(args.rate * args.seconds)
    while sent < total:
        now = time.monotonic()
        due = min(total, int((now - start) * args.rate) + 1)
        while sent < due:
            pub.publish(msgs[sent % len(msgs)])
            sent += 1
        if now >= next_ask:
            pending.append((now, params.get_parameters(["step"])))
            replies["asked"] += 1
            next_ask = now + 0.5
        if now >= next_rss:
            rss.append(rss_kb(pid))
            next_rss = now + 1.0
        rclpy.spin_once(node, timeout_sec=0)
        for p in [p for p in pending if p[1].done()]:
            replies["answered"] += 1
            replies["slowest_s"] = max(replies["slowest_s"], time.monotonic() - p[0])
            pending.remove(p)
    elapsed = time.monotonic() - start
    # Every question answered (generous bound: this is not a speed test).
    spin_until(lambda: all(p[1].done() for p in pending), time.monotonic() + 20.0)
    for p in pending:
        if p[1].done():
            replies["answered"] += 1
            replies["slowest_s"] = max(replies["slowest_s"], time.monotonic() - p[0])
    # After the flood: still answering, memory back to a plateau, diagnostics flowing.
    f = params.get_parameters(["step"])
    spin_until(lambda: f.done(), time.monotonic() + 10.0)
    out["after_flood_answered"] = bool(f.done() and f.result() and len(f.result().values) == 1)
    diags.clear()
    spin_until(lambda: "shatter: inputs" in diags, time.monotonic() + 5.0)
    rss.append(rss_kb(pid))
    out.update({"sent": sent, "seconds": elapsed, "rate": sent / elapsed, "rss_kb": rss, "replies": replies,
                "diagnostics": diags})
    print("RESULT " + json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
