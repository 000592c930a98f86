#!/usr/bin/env python3
"""Smoke test of the provisioned ROS 2 peer, run inside a loopback-only netns.

  tests/ros/provision.sh
  tests/ros/netns.sh shatter-smoke -- bash -c '. target/ros/env.sh && python3 tests/ros/smoke.py'

Each role runs in its own process (so samples cross process boundaries over
UDP on lo, as they will between rclpy and the Rust node; Fast DDS's shared
memory transport is turned off with FASTDDS_BUILTIN_TRANSPORTS=UDPv4):

  A  rclpy -> rclpy: shatter/msg/{Impact,Projectile,FragmentArray,
     FractureEvent} and tf2_msgs/msg/TFMessage (on /tf), reliable QoS;
     the received messages must equal the sent ones field by field.
  B  rclpy -> Cyclone DDS (cyclonedds python, raw DDS names): rt/chatter
     (std_msgs::msg::dds_::String_) and rt/shatter/impact
     (shatter::msg::dds_::Impact_, nested types written as IDL structs).
  C  Cyclone DDS -> rclpy: the same two topics the other way.

Prints timings (process start to node ready, discovery, publish to receipt)
and a closing line "smoke: N passed, N failed". Exits 0 only if all passed;
2 if not inside a loopback-only network namespace (it refuses to run there).
"""

import argparse
import array
import dataclasses
import importlib
import json
import os
import pathlib
import subprocess
import sys
import time
import typing

T_START = time.monotonic()
HERE = pathlib.Path(__file__).resolve()
TIMEOUT = float(os.environ.get("SHATTER_SMOKE_TIMEOUT", "30"))
PERIOD = 0.1  # s between repeated publications of a sample

# Cyclone DDS: only lo, no multicast (lo has none), unicast peer 127.0.0.1.
CYCLONE_CONFIG = """<CycloneDDS><Domain id="any">
  <General><Interfaces><NetworkInterface name="lo"/></Interfaces>
    <AllowMulticast>false</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
    <SPDPInterval>0.5s</SPDPInterval>
    <Peers><Peer address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"""

# ---- the samples (plain nested dicts; field order as in the .msg files) -------


def _header(sec, frame):
    return {"stamp": {"sec": sec, "nanosec": 250_000_000}, "frame_id": frame}


def _v(x, y, z):
    return {"x": x, "y": y, "z": z}


IMPACT = {"header": _header(12, "world"), "object": "glass", "point": _v(0.0, 0.2, 0.8),
          "impulse": _v(0.3, -0.125, 1.5), "duration": 0.002, "radius": 0.01}
PROJECTILE = {"header": _header(13, "world"), "position": _v(-1.0, 0.5, 1.25),
              "velocity": _v(10.0, 0.0, -0.5), "mass": 0.05, "radius": 0.02}


def _fragment(i):
    return {"object": "glass", "id": i, "frame_id": f"glass/fragment_{i}",
            "pose": {"position": _v(0.1 * i, 0.2, 0.8), "orientation": {"x": 0.0, "y": 0.0, "z": 0.5, "w": 0.75}},
            "twist": {"linear": _v(1.0, -2.0, 0.5 * i), "angular": _v(0.0, 3.5, -1.0)},
            "mass": 0.0125 * (i + 1), "half_extents": _v(0.01, 0.02, 0.005 * i), "triangle_count": 100 + i,
            "created": {"sec": 12, "nanosec": 251_000_000 + i}}


FRAGMENTS = {"header": _header(14, "world"), "fragments": [_fragment(1), _fragment(2), _fragment(7)]}
FRACTURE = {"header": _header(12, "world"), "object": "glass", "splits": 42,
            "new_fragment_ids": [1, 2, 7], "location": _v(0.0, 0.2, 0.8), "energy": 0.375}
TF = {"transforms": [
    {"header": _header(14, "world"), "child_frame_id": f"glass/fragment_{i}",
     "transform": {"translation": _v(0.1 * i, 0.2, 0.8), "rotation": {"x": 0.0, "y": 0.0, "z": 0.5, "w": 0.75}}}
    for i in (1, 2)]}
CHATTER = {"data": "hello from shatter's smoke test: \u00e9\u00e8 ok"}

# ROS topic -> (ROS type "pkg/msg/Name", sample)
ROS_TOPICS = {
    "/shatter/impact": ("shatter/msg/Impact", IMPACT),
    "/shatter/projectile": ("shatter/msg/Projectile", PROJECTILE),
    "/shatter/fragments": ("shatter/msg/FragmentArray", FRAGMENTS),
    "/shatter/fracture": ("shatter/msg/FractureEvent", FRACTURE),
    "/tf": ("tf2_msgs/msg/TFMessage", TF),
    "/chatter": ("std_msgs/msg/String", CHATTER),
}
SETS = {
    "A": ["/shatter/impact", "/shatter/projectile", "/shatter/fragments", "/shatter/fracture", "/tf"],
    "BC": ["/chatter", "/shatter/impact"],
}


def dds_names(ros_topic):
    """(DDS topic, DDS type name) as rmw_fastrtps / ros2-client put them on the wire."""
    pkg, kind, name = ROS_TOPICS[ros_topic][0].split("/")
    return "rt" + ros_topic, f"{pkg}::{kind}::dds_::{name}_"


def plain(value):
    """ROS message / IDL dataclass / sequence -> plain nested dicts and lists."""
    if hasattr(value, "get_fields_and_field_types"):
        return {k: plain(getattr(value, k)) for k in value.get_fields_and_field_types()}
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple, array.array)) or type(value).__name__ == "ndarray":
        return [plain(v) for v in value]
    return value


def diff(got, want, path=""):
    """First difference between two plain values, or None."""
    if isinstance(want, dict):
        if not isinstance(got, dict) or list(got) != list(want):
            return f"{path or '.'}: fields {list(got) if isinstance(got, dict) else got!r} != {list(want)}"
        for k in want:
            d = diff(got[k], want[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            return f"{path}: {got!r} != {want!r}"
        for i, (g, w) in enumerate(zip(got, want)):
            d = diff(g, w, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if (type(got) is type(want) or isinstance(want, float)) and got == want else f"{path}: {got!r} != {want!r}"


# ---- rclpy side -------------------------------------------------------------------


def ros_class(ros_type):
    pkg, kind, name = ros_type.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def ros_build(cls, d):
    from rosidl_parser.definition import AbstractSequence, Array, NamespacedType

    def cls_of(nt):
        return getattr(importlib.import_module(".".join(nt.namespaces)), nt.name)

    m = cls()
    for (name, _), slot in zip(cls.get_fields_and_field_types().items(), cls.SLOT_TYPES):
        v = d[name]
        if isinstance(slot, NamespacedType):
            v = ros_build(cls_of(slot), v)
        elif isinstance(slot, (AbstractSequence, Array)) and isinstance(slot.value_type, NamespacedType):
            v = [ros_build(cls_of(slot.value_type), e) for e in v]
        setattr(m, name, v)
    return m


def ros_qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def publish_loop(topics, matched, publish, wait_acked):
    """Publishes each topic's sample every PERIOD once it has a matched reader,
    until the orchestrator closes stdin (the subscriber got everything) or
    TIMEOUT. Repeating is needed: with volatile durability a sample written
    after the writer matched the reader but before the reader matched the
    writer is (legitimately) not delivered. Then waits for acks, emits RESULT."""
    import threading
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    out = {"ready": time.monotonic() - T_START, "matched": {}, "published": {t: [] for t in topics}, "acked": {}}
    deadline = time.monotonic() + TIMEOUT
    next_at = {}
    while not stop.is_set() and time.monotonic() < deadline:
        now = time.monotonic()
        for t in topics:
            if t not in out["matched"]:
                if not matched(t):
                    continue
                out["matched"][t] = now
            if now >= next_at.get(t, 0.0):
                out["published"][t].append(time.monotonic())
                publish(t)
                next_at[t] = now + PERIOD
        stop.wait(0.002)
    for t in out["matched"]:
        out["acked"][t] = bool(wait_acked(t))
    out["unmatched"] = sorted(set(topics) - set(out["matched"]))
    emit(out)


def role_rclpy_pub(topics):
    import rclpy
    from rclpy.duration import Duration
    rclpy.init()
    node = rclpy.create_node("shatter_smoke_pub")
    pubs = {t: node.create_publisher(ros_class(ROS_TOPICS[t][0]), t, ros_qos()) for t in topics}
    msgs = {t: ros_build(ros_class(ROS_TOPICS[t][0]), ROS_TOPICS[t][1]) for t in topics}
    publish_loop(topics, lambda t: pubs[t].get_subscription_count() > 0, lambda t: pubs[t].publish(msgs[t]),
                 lambda t: pubs[t].wait_for_all_acked(Duration(seconds=5)))
    node.destroy_node()
    rclpy.shutdown()


def role_rclpy_sub(topics):
    import rclpy
    rclpy.init()
    node = rclpy.create_node("shatter_smoke_sub")
    got = {}

    def cb_for(t):
        return lambda m: got.setdefault(t, (time.monotonic(), m))

    subs = [node.create_subscription(ros_class(ROS_TOPICS[t][0]), t, cb_for(t), ros_qos()) for t in topics]
    out = {"ready": time.monotonic() - T_START, "received": {}, "errors": {}}
    emit({"ready": out["ready"]}, tag="READY")
    deadline = time.monotonic() + TIMEOUT
    while len(got) < len(topics) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.02)
    for t in topics:
        if t not in got:
            out["errors"][t] = "not received"
            continue
        when, m = got[t]
        out["received"][t] = when
        d = diff(plain(m), ROS_TOPICS[t][1])
        # Also the generated __eq__ against a message built from the sample.
        if d is None and m != ros_build(type(m), ROS_TOPICS[t][1]):
            d = "generated __eq__ says different"
        if d:
            out["errors"][t] = d
    emit(out)
    del subs
    node.destroy_node()
    rclpy.shutdown()


# ---- Cyclone DDS side --------------------------------------------------------------


def cyclone_types():
    from cyclonedds.idl import IdlStruct
    import cyclonedds.idl.types as t

    @dataclasses.dataclass
    class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
        sec: t.int32
        nanosec: t.uint32

    @dataclasses.dataclass
    class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
        stamp: Time
        frame_id: str

    @dataclasses.dataclass
    class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
        x: t.float64
        y: t.float64
        z: t.float64

    @dataclasses.dataclass
    class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
        x: t.float64
        y: t.float64
        z: t.float64

    @dataclasses.dataclass
    class Impact(IdlStruct, typename="shatter::msg::dds_::Impact_"):
        header: Header
        object: str
        point: Point
        impulse: Vector3
        duration: t.float64
        radius: t.float64

    @dataclasses.dataclass
    class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
        data: str

    return {"/chatter": String, "/shatter/impact": Impact}


def idl_build(cls, d):
    hints = typing.get_type_hints(cls)
    kw = {}
    for f in dataclasses.fields(cls):
        h = hints[f.name]
        kw[f.name] = idl_build(h, d[f.name]) if dataclasses.is_dataclass(h) else d[f.name]
    return cls(**kw)


def cyclone_entities(topics, writer):
    os.environ["CYCLONEDDS_URI"] = CYCLONE_CONFIG
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
    types = cyclone_types()
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile,
              Policy.History.KeepLast(10))
    dp = DomainParticipant(0)
    ents = {}
    for t in topics:
        name, tname = dds_names(t)
        cls = types[t]
        assert cls.__idl_typename__.replace(".", "::") == tname, (cls.__idl_typename__, tname)
        topic = Topic(dp, name, cls, qos=qos)
        ents[t] = (DataWriter if writer else DataReader)(dp, topic, qos=qos)
    return dp, ents, types


def role_cyclone_pub(topics):
    from cyclonedds.util import duration
    dp, writers, types = cyclone_entities(topics, writer=True)
    samples = {t: idl_build(types[t], ROS_TOPICS[t][1]) for t in topics}
    publish_loop(topics, lambda t: bool(writers[t].get_matched_subscriptions()),
                 lambda t: writers[t].write(samples[t]), lambda t: writers[t].wait_for_acks(duration(seconds=5)))
    del dp


def role_cyclone_sub(topics):
    dp, readers, _ = cyclone_entities(topics, writer=False)
    out = {"ready": time.monotonic() - T_START, "received": {}, "errors": {}}
    emit({"ready": out["ready"]}, tag="READY")
    got = {}
    deadline = time.monotonic() + TIMEOUT
    while len(got) < len(topics) and time.monotonic() < deadline:
        for t in topics:
            if t not in got:
                samples = readers[t].take(N=1)
                if samples:
                    got[t] = (time.monotonic(), samples[0])
        time.sleep(0.002)
    for t in topics:
        if t not in got:
            out["errors"][t] = "not received"
            continue
        out["received"][t] = got[t][0]
        d = diff(plain(got[t][1]), ROS_TOPICS[t][1])
        if d:
            out["errors"][t] = d
    emit(out)
    del dp


# ---- plumbing ------------------------------------------------------------------------


def emit(obj, tag="RESULT"):
    print(tag, json.dumps(obj), flush=True)


def only_loopback():
    """Names of the network interfaces that are up, other than lo."""
    others = []
    for dev in sorted(os.listdir("/sys/class/net")):
        if dev == "lo":
            continue
        try:
            flags = int(pathlib.Path(f"/sys/class/net/{dev}/flags").read_text(), 16)
        except OSError:
            flags = 1
        others.append(dev) if flags & 1 else None
    return others


def spawn(role, topics, env):
    return subprocess.Popen([sys.executable, str(HERE), "--role", role, "--topics", ",".join(topics)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)


def read_tagged(proc, tag):
    for line in proc.stdout:
        if line.startswith(tag + " "):
            return json.loads(line[len(tag) + 1:])
    return None


def scenario(label, pub_role, sub_role, topics, env):
    """Starts the subscriber, then the publisher; returns (per-topic errors, timing lines)."""
    t0 = time.monotonic()
    sub = spawn(sub_role, topics, env)
    pub = None
    try:
        ready = read_tagged(sub, "READY")
        if ready is None:
            return {t: f"{sub_role} died before it was ready (exit {sub.wait()})" for t in topics}, []
        t_sub_ready = time.monotonic()
        pub = spawn(pub_role, topics, env)
        sres = read_tagged(sub, "RESULT") or {"errors": {t: f"{sub_role} gave no result" for t in topics},
                                              "received": {}}
        pub.stdin.close()  # tells the publisher to stop
        pres = read_tagged(pub, "RESULT") or {}
    finally:
        for p in (pub, sub):
            if p is None:
                continue
            try:
                if not p.stdin.closed:
                    p.stdin.close()
                p.wait(timeout=10)
            except Exception:  # noqa: BLE001
                p.kill()
                p.wait()
    errors = dict(sres.get("errors", {}))
    for t in pres.get("unmatched", []):
        errors.setdefault(t, f"{pub_role} never matched a subscription")
    lines = [f"{label}: {pub_role} -> {sub_role}: subscriber ready {t_sub_ready - t0:.2f}s after spawn "
             f"(in-process {ready['ready']:.2f}s), publisher node ready {pres.get('ready', float('nan')):.2f}s"]
    for t in topics:
        m, r = pres.get("matched", {}).get(t), sres.get("received", {}).get(t)
        sent = [p for p in pres.get("published", {}).get(t, []) if r is not None and p <= r]
        disc = f"writer matched {m - t_sub_ready:.3f}s after subscriber ready" if m else "never matched"
        lat = (f", received {r - m:.3f}s after match (sample #{len(sent)}), last publish->receive "
               f"{1e3 * (r - sent[-1]):.2f} ms" if (m and sent) else "")
        ack = pres.get("acked", {}).get(t)
        lines.append(f"  {t:19s} [{dds_names(t)[1]}] {disc}{lat}, acked={ack}: "
                     + ("OK" if t not in errors else "FAIL " + errors[t]))
    return errors, lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--role", choices=["rclpy-pub", "rclpy-sub", "cyclone-pub", "cyclone-sub"])
    ap.add_argument("--topics", default="")
    ap.add_argument("--only", default="ABC", help="scenarios to run (letters of A, B, C)")
    args = ap.parse_args()
    if args.role:
        fn = {"rclpy-pub": role_rclpy_pub, "rclpy-sub": role_rclpy_sub,
              "cyclone-pub": role_cyclone_pub, "cyclone-sub": role_cyclone_sub}[args.role]
        fn(args.topics.split(","))
        return 0

    others = only_loopback()
    if others:
        print(f"smoke.py: refusing to run: interfaces other than lo are up ({', '.join(others)}); "
              "run it inside tests/ros/netns.sh", file=sys.stderr)
        return 2
    env = dict(os.environ)
    env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
    env.setdefault("ROS_DOMAIN_ID", "0")
    scenarios = [("A", "rclpy-pub", "rclpy-sub", SETS["A"]),
                 ("B", "rclpy-pub", "cyclone-sub", SETS["BC"]),
                 ("C", "cyclone-pub", "rclpy-sub", SETS["BC"])]
    passed = failed = 0
    t_all = time.monotonic()
    for label, pub_role, sub_role, topics in scenarios:
        if label not in args.only:
            continue
        errors, lines = scenario(label, pub_role, sub_role, topics, env)
        print("\n".join(lines), flush=True)
        failed += len([t for t in topics if t in errors])
        passed += len([t for t in topics if t not in errors])
    print(f"smoke: total {time.monotonic() - t_all:.2f}s "
          f"(FASTDDS_BUILTIN_TRANSPORTS={env['FASTDDS_BUILTIN_TRANSPORTS']}, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']})")
    print(f"smoke: {passed} passed, {failed} failed")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
