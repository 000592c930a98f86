#!/usr/bin/env python3
"""Independent cross-checks of shatter's MCAP bags (tests/it/bag.rs runs this
with the provisioned venv: . target/ros/env.sh). No DDS traffic.

  bag_check.py decode BAG.mcap        every message decoded by the Python `mcap`
                                      reader + `mcap-ros2-support` through the
                                      schemas embedded in the bag; JSON on stdout
  bag_check.py serialize < CASES.json rclpy's serialize_message for each case
                                      {type, value, ours_hex}; checks ours
                                      deserializes to the same message; JSON out
  bag_check.py rosbags-write DIR MODE a rosbag2 MCAP directory written by the
                                      `rosbags` package (its own schema texts);
                                      MODE: impacts | foreign
"""

import json
import math
import sys


def to_plain(obj):
    """A decoded (or rclpy) message as JSON-able data."""
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return list(bytes(obj))
    if isinstance(obj, (list, tuple)):
        return [to_plain(x) for x in obj]
    if hasattr(obj, "tolist"):  # numpy arrays (rclpy)
        return obj.tolist()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else repr(obj)
    if isinstance(obj, (int, str, bool)) or obj is None:
        return obj
    if hasattr(obj, "get_fields_and_field_types"):  # rclpy message
        return {k: to_plain(getattr(obj, k)) for k in obj.get_fields_and_field_types()}
    if hasattr(obj, "__slots__"):  # mcap_ros2 dynamic message
        return {k: to_plain(getattr(obj, k)) for k in obj.__slots__}
    if hasattr(obj, "__dataclass_fields__"):
        return {k: to_plain(getattr(obj, k)) for k in obj.__dataclass_fields__}
    return repr(obj)


def decode(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {"messages": []}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        out["profile"] = header.profile
        out["library"] = header.library
        summary = reader.get_summary()
        out["has_summary"] = summary is not None
        if summary is not None:
            out["chunk_count"] = len(summary.chunk_indexes)
            out["compression"] = sorted({c.compression for c in summary.chunk_indexes})
            out["message_count"] = summary.statistics.message_count if summary.statistics else None
            out["channels"] = {
                str(c.id): {
                    "topic": c.topic,
                    "message_encoding": c.message_encoding,
                    "metadata": dict(c.metadata),
                    "schema": summary.schemas[c.schema_id].name,
                    "schema_encoding": summary.schemas[c.schema_id].encoding,
                }
                for c in summary.channels.values()
            }
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            out["messages"].append(
                {
                    "topic": channel.topic,
                    "schema": schema.name,
                    "log_time": message.log_time,
                    "publish_time": message.publish_time,
                    "sequence": message.sequence,
                    "value": to_plain(decoded),
                }
            )
    json.dump(out, sys.stdout)


def ros_class(type_name):
    pkg, _, name = type_name.split("/")
    mod = __import__(f"{pkg}.msg", fromlist=[name])
    return getattr(mod, name)


def build(cls, value):
    """An rclpy message of class cls from plain data (nested dicts/lists)."""
    msg = cls()
    types = msg.get_fields_and_field_types()
    for field, ftype in types.items():
        if field not in value:
            raise KeyError(f"{cls.__name__}: no value for field {field}")
        v = value[field]
        cur = getattr(msg, field)
        if "/" in ftype:  # nested message or sequence of them
            inner = ftype.split("<", 1)[1].rstrip(">") if ftype.startswith("sequence<") else ftype
            inner = inner.split("[")[0]
            pkg, name = inner.split("/")
            sub = getattr(__import__(f"{pkg}.msg", fromlist=[name]), name)
            if isinstance(v, list):
                setattr(msg, field, [build(sub, x) for x in v])
            else:
                setattr(msg, field, build(sub, v))
        elif ftype in ("sequence<uint8>", "sequence<octet>") or ftype.startswith("uint8[") or ftype.startswith("octet["):
            setattr(msg, field, bytes(v) if isinstance(cur, (bytes, bytearray)) else v)
        else:
            setattr(msg, field, v)
    return msg


def serialize():
    from rclpy.serialization import deserialize_message, serialize_message

    cases = json.load(sys.stdin)
    out = []
    for case in cases:
        cls = ros_class(case["type"])
        msg = build(cls, case["value"])
        theirs = serialize_message(msg)
        ours = deserialize_message(bytes.fromhex(case["ours_hex"]), cls)
        out.append(
            {
                "type": case["type"],
                "theirs_hex": bytes(theirs).hex(),
                "ours_decodes_equal": ours == msg,
                "ours_decoded": to_plain(ours),
            }
        )
    json.dump(out, sys.stdout)


IMPACT_MSG = None  # set from argv (the repository's msg/Impact.msg)

FOREIGN_IMPACT = """# Another shatter/msg/Impact: extra fields, other order.
float64 radius
string note
geometry_msgs/Vector3 impulse
uint32[] extra_ids
std_msgs/Header header
string object
float64 duration
geometry_msgs/Point point
"""


def rosbags_write(outdir, mode, impact_msg_path, projectile_msg_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_KILTED)
    if mode.startswith("tile:"):
        return rosbags_write_tile(outdir, mode[5:], impact_msg_path, ts)
    if mode == "impacts":
        ts.register(get_types_from_msg(open(impact_msg_path).read(), "shatter/msg/Impact"))
        ts.register(get_types_from_msg(open(projectile_msg_path).read(), "shatter/msg/Projectile"))
    else:
        ts.register(get_types_from_msg(FOREIGN_IMPACT, "shatter/msg/Impact"))
    T = ts.types
    Header = T["std_msgs/msg/Header"]
    Time = T["builtin_interfaces/msg/Time"]
    Point = T["geometry_msgs/msg/Point"]
    Vector3 = T["geometry_msgs/msg/Vector3"]
    Impact = T["shatter/msg/Impact"]
    String = T["std_msgs/msg/String"]
    import numpy as np

    written = []
    with Writer(outdir, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        ci = w.add_connection("/impacts", "shatter/msg/Impact", typestore=ts)
        cs = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        cp = None
        if mode == "impacts":
            cp = w.add_connection("/projectiles", "shatter/msg/Projectile", typestore=ts)
        for k in range(5):
            t_ns = 100_000_000 * (k + 1) + 7
            hdr = Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="world")
            point = Point(x=0.1 * k, y=-0.2, z=0.75 + 0.01 * k)
            impulse = Vector3(x=0.0, y=0.5 * k, z=-1.25)
            if mode == "impacts":
                m = Impact(header=hdr, object=f"obj{k}", point=point, impulse=impulse, duration=0.001 * k, radius=0.004)
            else:
                m = Impact(
                    radius=0.004, note="foreign", impulse=impulse, extra_ids=np.array([k, k + 1], dtype=np.uint32),
                    header=hdr, object=f"obj{k}", duration=0.001 * k, point=point,
                )
            w.write(ci, t_ns, ts.serialize_cdr(m, "shatter/msg/Impact"))
            w.write(cs, t_ns + 1, ts.serialize_cdr(String(data=f"hello {k}"), "std_msgs/msg/String"))
            written.append(
                {
                    "log_time": t_ns,
                    "object": f"obj{k}",
                    "point": [point.x, point.y, point.z],
                    "impulse": [impulse.x, impulse.y, impulse.z],
                    "duration": 0.001 * k,
                    "radius": 0.004,
                    "stamp": [hdr.stamp.sec, hdr.stamp.nanosec],
                }
            )
        if cp is not None:
            Projectile = T["shatter/msg/Projectile"]
            hdr = Header(stamp=Time(sec=0, nanosec=50_000_000), frame_id="glass")
            p = Projectile(header=hdr, position=Point(x=1.0, y=2.0, z=3.0), velocity=Vector3(x=-10.0, y=0.0, z=0.0), mass=0.025, radius=0.01)
            w.write(cp, 50_000_000, ts.serialize_cdr(p, "shatter/msg/Projectile"))
    json.dump(written, sys.stdout)


def rosbags_write_tile(outdir, urdf_path, impact_msg_path, ts):
    """A recording as `ros2 bag record` makes it: wall-clock log times, the
    scene on /robot_description, a topic of another type, two impacts on the tile."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg

    ts.register(get_types_from_msg(open(impact_msg_path).read(), "shatter/msg/Impact"))
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Point, Vector3 = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Vector3"]
    Impact, String = T["shatter/msg/Impact"], T["std_msgs/msg/String"]
    t0 = 1_700_000_000 * 10**9
    with Writer(outdir, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cr = w.add_connection("/robot_description", "std_msgs/msg/String", typestore=ts)
        cs = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        ci = w.add_connection("/lab/impacts", "shatter/msg/Impact", typestore=ts)
        w.write(cr, t0, ts.serialize_cdr(String(data=open(urdf_path).read()), "std_msgs/msg/String"))
        for k in range(3):
            w.write(cs, t0 + 10_000_000 * k, ts.serialize_cdr(String(data=f"hello {k}"), "std_msgs/msg/String"))
        # A hammer blow, then one on the broken tile (rejected: already broken).
        for k, t in enumerate([50_000_000, 150_000_000]):
            stamp = t0 + t
            hdr = Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="")
            m = Impact(header=hdr, object="tile", point=Point(x=0.0, y=0.0, z=0.008),
                       impulse=Vector3(x=0.0, y=0.0, z=-5.0), duration=0.001, radius=0.008)
            w.write(ci, stamp, ts.serialize_cdr(m, "shatter/msg/Impact"))
    json.dump({"t0": t0}, sys.stdout)


def rosbags_read(path):
    """A rosbag2 directory (or .mcap) read by the `rosbags` package: topics, counts, messages."""
    from pathlib import Path

    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_KILTED)
    out = {"topics": {}, "messages": []}
    with Reader(Path(path)) as r:
        out["message_count"] = r.message_count
        out["duration"] = r.duration
        out["start_time"] = r.start_time
        for c in r.connections:
            out["topics"][c.topic] = {"type": c.msgtype, "count": c.msgcount, "qos": [str(q) for q in c.ext.offered_qos_profiles]}
            # Register the bag's own schema texts (ours), as a reader of foreign bags must.
            from rosbags.typesys import get_types_from_msg
            ts.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        for c, t, raw in r.messages():
            out["messages"].append({"topic": c.topic, "log_time": t, "value": to_plain(ts.deserialize_cdr(raw, c.msgtype))})
    json.dump(out, sys.stdout)


def main():
    cmd = sys.argv[1]
    if cmd == "decode":
        decode(sys.argv[2])
    elif cmd == "serialize":
        serialize()
    elif cmd == "rosbags-read":
        rosbags_read(sys.argv[2])
    elif cmd == "rosbags-write":
        rosbags_write(sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5])
    else:
        sys.exit(f"unknown command {cmd}")


if __name__ == "__main__":
    main()
