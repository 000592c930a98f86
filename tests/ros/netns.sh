#!/usr/bin/env bash
# Runs a command inside a fresh network namespace whose only interface is the
# loopback `lo` (up), so DDS discovery and data never leave this machine.
#
#   tests/ros/netns.sh NAME -- CMD [ARGS...]
#
# The namespace NAME is created for this call and deleted when it ends
# (normally, on failure or on a signal); processes CMD left behind inside it
# are killed by id first. Refuses to run if NAME already exists, or if any
# interface other than lo is up inside it, or if lo carries any address
# outside 127.0.0.0/8 and ::1. Exit status: CMD's, or 2 for usage/setup errors.
# Needs root (ip netns).
set -euo pipefail

die() { echo "netns.sh: $*" >&2; exit 2; }

[[ $# -ge 3 && $2 == "--" ]] || die "usage: netns.sh NAME -- CMD [ARGS...]"
NAME=$1
shift 2
[[ $NAME =~ ^[A-Za-z0-9_.-]{1,40}$ ]] || die "bad namespace name '$NAME'"
command -v ip >/dev/null || die "'ip' (iproute2) not found"
[[ $(id -u) -eq 0 ]] || die "needs root (ip netns add)"
if ip netns list | awk '{print $1}' | grep -qx -- "$NAME"; then
  die "namespace '$NAME' already exists (stale? remove it with: ip netns del $NAME)"
fi

created=0
cleanup() {
  local rc=$?
  trap - EXIT INT TERM HUP
  if [[ $created -eq 1 ]]; then
    # Kill what is still running in the namespace (only processes inside it).
    local pids
    pids=$(ip netns pids "$NAME" 2>/dev/null || true)
    if [[ -n $pids ]]; then
      kill -TERM $pids 2>/dev/null || true
      sleep 0.5
      pids=$(ip netns pids "$NAME" 2>/dev/null || true)
      [[ -n $pids ]] && kill -KILL $pids 2>/dev/null || true
    fi
    ip netns del "$NAME" 2>/dev/null || echo "netns.sh: could not delete namespace '$NAME'" >&2
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
trap 'exit 129' HUP

ip netns add "$NAME" || die "ip netns add $NAME failed"
created=1
ip -n "$NAME" link set lo up || die "could not bring lo up in '$NAME'"

# Refuse if anything but lo is up, or lo has a non-loopback address.
up=$(ip -n "$NAME" -o link show up | awk -F': ' '{print $2}' | sed 's/@.*//')
[[ $up == "lo" ]] || die "namespace '$NAME' has interfaces other than lo up: $(echo $up)"
bad=$(ip -n "$NAME" -o addr show | awk '{print $4}' | grep -v -E '^(127\.[0-9.]+/[0-9]+|::1/128)$' || true)
[[ -z $bad ]] || die "namespace '$NAME' has non-loopback addresses: $(echo $bad)"

# In the background (stdin kept) so that a signal to this script runs the
# cleanup at once instead of after CMD ends.
set +e
ip netns exec "$NAME" "$@" <&0 &
wait $!
rc=$?
set -e
exit "$rc"
