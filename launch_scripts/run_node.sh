#!/usr/bin/env bash
# Standalone start of the shatter node (no ROS installation needed): builds
# the release binary if it is missing or older than the sources, then runs
# `shatter node` with every argument passed through, e.g.
#   launch_scripts/run_node.sh --localhost --scene my_robot.urdf --ros-args -r __ns:=/lab
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
# Cargo's own target directory: $CARGO_TARGET_DIR when set (a relative one
# from the current directory, as cargo takes it), else target/.
target="${CARGO_TARGET_DIR:-$repo/target}"
[[ "$target" = /* ]] || target="$PWD/$target"
bin="$target/release/shatter"
if [[ ! -x "$bin" ]] || [[ -n "$(find "$repo/src" "$repo/Cargo.toml" "$repo/msg" -newer "$bin" -print -quit)" ]]; then
  echo "run_node.sh: building $bin" >&2
  cargo build --release --manifest-path "$repo/Cargo.toml" >&2
fi
exec "$bin" node "$@"
