#!/usr/bin/env python3
"""Parse every msg/*.msg of the repository with the official ROS 2 grammar.

Uses rosidl_adapter (.msg -> MessageSpecification, the same code path as
rosidl_generate_interfaces' .msg -> .idl conversion) and checks the converted
IDL with rosidl_parser. Prints one JSON document to stdout:

  {"package": "shatter",
   "messages": [{"name": "Impact",
                 "fields": [{"name": "header", "type": "std_msgs/Header",
                             "base": "std_msgs/Header", "array": null,
                             "unit": null, "comment": "..."}, ...]}, ...]}

"type" is the type as written in ROS (`uint32[]`, `shatter/Fragment[]`);
"base" is the element type (package-qualified for messages, primitive name
otherwise), "array" is null for a scalar, "unbounded" for `T[]`, an integer N
for `T[N]`, or "<=N" for `T[<=N]`; "unit" is the ROS `[unit]` of the field's
comment (null if none), "comment" the rest of it. Exits 1 with a message on a parse error.

Run with the provisioned environment:  . target/ros/env.sh && python3 tests/ros/check_msgs.py [MSG_DIR]
(MSG_DIR default: the repository's msg/, package shatter; otherwise PKG/msg,
package PKG, e.g. target/ros/venv/share/geometry_msgs/msg; or msg/ros/PKG).
"""

import contextlib
import io
import json
import pathlib
import sys
import tempfile


def main() -> int:
    root = pathlib.Path(__file__).resolve().parents[2]
    args = [a for a in sys.argv[1:] if a != "-v"]
    verbose = "-v" in sys.argv[1:]
    msg_dir = (pathlib.Path(args[0]) if args else root / "msg").resolve()
    # share/<package>/msg, msg/ros/<package> (or the repository's msg/: shatter).
    if msg_dir == (root / "msg").resolve():
        package = "shatter"
    else:
        package = msg_dir.parent.name if msg_dir.name == "msg" else msg_dir.name
    try:
        from rosidl_adapter.parser import parse_message_file
        from rosidl_adapter.msg import convert_msg_to_idl
        from rosidl_parser.parser import parse_idl_file
        from rosidl_parser.definition import IdlLocator, Message
    except ImportError as e:
        print(f"check_msgs.py: {e} (run tests/ros/provision.sh and source target/ros/env.sh)",
              file=sys.stderr)
        return 2

    files = sorted(msg_dir.glob("*.msg"))
    if not files:
        print(f"check_msgs.py: no .msg files in {msg_dir}", file=sys.stderr)
        return 1
    messages = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in files:
            try:
                spec = parse_message_file(package, str(path))
                # Also through the IDL grammar (what the generators consume).
                # (convert_msg_to_idl prints progress: keep stdout for the JSON)
                with contextlib.redirect_stdout(sys.stderr if verbose else io.StringIO()):
                    idl_rel = convert_msg_to_idl(msg_dir.parent.resolve(), package,
                                                 path.relative_to(msg_dir.parent), pathlib.Path(tmp))
                idl = parse_idl_file(IdlLocator(pathlib.Path(tmp), idl_rel.relative_to(tmp)))
                idl_msgs = idl.content.get_elements_of_type(Message)
                if len(idl_msgs) != 1:
                    raise ValueError(f"expected one message in the IDL, got {len(idl_msgs)}")
                idl_names = [m.name for m in idl_msgs[0].structure.members]
                spec_names = [f.name for f in spec.fields]
                # An empty message gets rosidl's placeholder member in IDL.
                if not spec_names and idl_names == ["structure_needs_at_least_one_member"]:
                    idl_names = []
                if idl_names != spec_names:
                    raise ValueError(f"IDL members {idl_names} != msg fields {spec_names}")
            except Exception as e:  # noqa: BLE001 - any parse failure is fatal
                print(f"check_msgs.py: {path.name}: {type(e).__name__}: {e}", file=sys.stderr)
                return 1
            fields = []
            for f in spec.fields:
                t = f.type
                base = f"{t.pkg_name}/{t.type}" if t.pkg_name else t.type
                if t.string_upper_bound is not None:
                    base += f"<={t.string_upper_bound}"
                if not t.is_array:
                    array = None
                elif t.array_size is None:
                    array = "unbounded"
                elif t.is_upper_bound:
                    array = f"<={t.array_size}"
                else:
                    array = t.array_size
                fields.append({
                    "name": f.name,
                    "type": str(t),
                    "base": base,
                    "array": array,
                    "unit": f.annotations.get("unit"),
                    "comment": " ".join(f.annotations.get("comment") or []),
                })
            messages.append({"name": spec.msg_name, "fields": fields})
    json.dump({"package": package, "messages": messages}, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
