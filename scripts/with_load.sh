#!/usr/bin/env bash
# Runs a command beside other load on the machine, then stops the load.
#
#   scripts/with_load.sh compile|hog COMMAND [ARG ...]
#
# compile: `nice -n 19 cargo build --release -j2` of this repository into an
# empty target directory, started 15 s before the command (a low-priority
# compile; a fresh build outlasts about 5 minutes of command here);
# hog: a busy loop pinned to CPU 1 at normal priority, started 2 s before.
# For example, two builds alternating under a compile:
#   scripts/with_load.sh compile scripts/ab_bench.py 3 2 dam_break A/sph B/sph
set -euo pipefail
[[ $# -ge 2 ]] || { echo "usage: $0 compile|hog COMMAND [ARG ...]" >&2; exit 2; }
load=$1
shift
root=$(cd "$(dirname "$0")/.." && pwd)
tmp=$(mktemp -d)
pid=
cleanup() {
  if [[ -n "$pid" ]]; then
    pkill -P "$pid" 2>/dev/null || true
    kill "$pid" 2>/dev/null || true
  fi
  pkill -f -- "--target-dir $tmp" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
case "$load" in
  compile)
    (cd "$root" && exec nice -n 19 cargo build --release -j2 --target-dir "$tmp/target" >/dev/null 2>&1) &
    pid=$!
    sleep 15 ;;
  hog)
    taskset -c 1 python3 -c 'while True: pass' &
    pid=$!
    sleep 2 ;;
  *) echo "unknown load '$load' (compile or hog)" >&2; exit 2 ;;
esac
"$@"
