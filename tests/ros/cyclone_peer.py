#!/usr/bin/env python3
"""Eclipse Cyclone DDS peer of the node test (no ROS at all: raw DDS names
and IDL types), run inside a loopback-only netns.

Publishes a shatter/Impact on rt/impacts once both sides have matched (1 s
after our writer matched: a volatile sample sent before the node's reader
matched is lost; re-sent after 20 s without an answer)
and waits for the shatter/FractureEvent on rt/fracture_events. With
--contacts it publishes instead what a Gazebo contact sensor reports
through ros_gz_bridge: a ros_gz_interfaces/Contacts on rt/contacts, one
contact between `hammer::head::collision` and `shatter_demo::OBJECT::collision`
at X,Y,Z whose force on the object is the impulse over 1 ms (one report of a
1 ms simulator step). Prints "RESULT {json}" and exits 0; 1 on a timeout; 2
outside a loopback-only namespace.

  python3 tests/ros/cyclone_peer.py OBJECT X,Y,Z JX,JY,JZ [TIMEOUT_S] [--contacts]
"""

import dataclasses
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import smoke  # noqa: E402  (the Cyclone config and the IDL types of the smoke test)


def main():
    if smoke.only_loopback():
        print(f"cyclone_peer.py: refusing to run outside a loopback-only namespace ({smoke.only_loopback()})",
              file=sys.stderr)
        return 2
    contacts = "--contacts" in sys.argv
    argv = [a for a in sys.argv if a != "--contacts"]
    obj, point, impulse = argv[1], argv[2], argv[3]
    timeout = float(argv[4]) if len(argv) > 4 else 60.0
    os.environ["CYCLONEDDS_URI"] = smoke.CYCLONE_CONFIG
    import cyclonedds.idl.types as t
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    types = smoke.cyclone_types()
    Impact = types["/shatter/impact"]
    Header, Point, Vector3 = (Impact.__annotations__[k] for k in ("header", "point", "impulse"))
    Time = Header.__annotations__["stamp"]
    String = types["/chatter"]  # std_msgs/String

    @dataclasses.dataclass
    class FractureEvent(IdlStruct, typename="shatter::msg::dds_::FractureEvent_"):
        header: Header
        object: str
        splits: t.uint32
        new_fragment_ids: t.sequence[t.uint32]
        location: Point
        energy: t.float64

    # ros_gz_interfaces, as ros_gz_bridge publishes it (no wheel needed: IDL).
    @dataclasses.dataclass
    class Entity(IdlStruct, typename="ros_gz_interfaces::msg::dds_::Entity_"):
        id: t.uint64
        name: str
        type: t.uint8

    @dataclasses.dataclass
    class UInt32(IdlStruct, typename="std_msgs::msg::dds_::UInt32_"):
        data: t.uint32

    @dataclasses.dataclass
    class Wrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
        force: Vector3
        torque: Vector3

    @dataclasses.dataclass
    class JointWrench(IdlStruct, typename="ros_gz_interfaces::msg::dds_::JointWrench_"):
        header: Header
        body_1_name: String
        body_1_id: UInt32
        body_2_name: String
        body_2_id: UInt32
        body_1_wrench: Wrench
        body_2_wrench: Wrench

    @dataclasses.dataclass
    class Contact(IdlStruct, typename="ros_gz_interfaces::msg::dds_::Contact_"):
        collision1: Entity
        collision2: Entity
        positions: t.sequence[Vector3]
        normals: t.sequence[Vector3]
        depths: t.sequence[t.float64]
        wrenches: t.sequence[JointWrench]

    @dataclasses.dataclass
    class Contacts(IdlStruct, typename="ros_gz_interfaces::msg::dds_::Contacts_"):
        header: Header
        contacts: t.sequence[Contact]

    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile,
              Policy.History.KeepLast(10))
    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))
    reader = DataReader(dp, Topic(dp, "rt/fracture_events", FractureEvent, qos=qos), qos=qos)
    p = [float(v) for v in point.split(",")]
    j = [float(v) for v in impulse.split(",")]
    stamp = Time(sec=0, nanosec=0)
    if contacts:
        writer = DataWriter(dp, Topic(dp, "rt/contacts", Contacts, qos=qos), qos=qos)
        zero = Vector3(x=0.0, y=0.0, z=0.0)
        force = Vector3(x=j[0] / 1e-3, y=j[1] / 1e-3, z=j[2] / 1e-3)
        wrench = JointWrench(header=Header(stamp=stamp, frame_id=""),
                             body_1_name=String(data="hammer::head"), body_1_id=UInt32(data=11),
                             body_2_name=String(data=f"shatter_demo::{obj}"), body_2_id=UInt32(data=12),
                             body_1_wrench=Wrench(force=Vector3(x=-force.x, y=-force.y, z=-force.z), torque=zero),
                             body_2_wrench=Wrench(force=force, torque=zero))
        contact = Contact(collision1=Entity(id=21, name="hammer::head::collision", type=5),
                          collision2=Entity(id=22, name=f"shatter_demo::{obj}::collision", type=5),
                          positions=[Vector3(x=p[0], y=p[1], z=p[2])], normals=[Vector3(x=0.0, y=0.0, z=1.0)],
                          depths=[1e-4], wrenches=[wrench])
        sample = Contacts(header=Header(stamp=stamp, frame_id="shatter_demo::hammer::head::contact_sensor"),
                          contacts=[contact])
    else:
        writer = DataWriter(dp, Topic(dp, "rt/impacts", Impact, qos=qos), qos=qos)
        sample = Impact(header=Header(stamp=stamp, frame_id="world"), object=obj,
                        point=Point(x=p[0], y=p[1], z=p[2]), impulse=Vector3(x=j[0], y=j[1], z=j[2]),
                        duration=0.0, radius=0.0)
    t0 = time.monotonic()
    deadline = t0 + timeout
    out = {"matched": False, "events": []}
    while time.monotonic() < deadline and not writer.get_matched_subscriptions():
        time.sleep(0.05)
    out["matched"] = bool(writer.get_matched_subscriptions())
    out["matched_s"] = time.monotonic() - t0
    last = 0.0
    while out["matched"] and not out["events"] and time.monotonic() < deadline:
        if time.monotonic() - last > 20.0 and time.monotonic() - t0 > out["matched_s"] + 1.0:
            writer.write(sample)
            last = time.monotonic()
        for e in reader.take(N=10):
            out["events"].append({"object": e.object, "splits": e.splits, "ids": list(e.new_fragment_ids),
                                  "energy": e.energy, "frame": e.header.frame_id})
        time.sleep(0.01)
    print("RESULT " + json.dumps(out), flush=True)
    del dp
    return 0 if out["events"] else 1


if __name__ == "__main__":
    sys.exit(main())
