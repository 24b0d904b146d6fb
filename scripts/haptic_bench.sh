#!/usr/bin/env bash
# The haptic loop's figures (README "Haptics"): the node on the default
# scene, the Cyclone DDS peer (tests/python/haptic_peer.py) sending poses
# at 1 kHz on the stirring path and timing every tool state and wrench.
# Cases: 1 and 2 solver threads, quiet and with a busy loop pinned to
# core 1, and the default threads with the cloud all but off
# (publish_rate 0.1) against 30 Hz. Everything inside a private network
# namespace (`unshare -n`, lo only). Prints one JSON line per case.
#   scripts/haptic_bench.sh [--seconds S] [--settle S]
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
cd "$ROOT"
TARGET="${CARGO_TARGET_DIR:-$ROOT/target}"
VENV="${SPH_VENV:-$HOME/.cache/adaptive_sph/venv}"
SECONDS_RUN=10
SETTLE=8
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) SECONDS_RUN="$2"; shift 2 ;;
    --settle) SETTLE="$2"; shift 2 ;;
    *) echo "unknown argument $1"; exit 2 ;;
  esac
done
cargo build --release -j2 --bin adaptive_sph_node >/dev/null
echo "# $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(nproc) cores; \
avx512f: $(grep -qw avx512f /proc/cpuinfo && echo yes || echo no); load $(cut -d' ' -f1-3 /proc/loadavg)"
run_case() { # name hog(0|1) node-args...
  local name="$1" hog="$2"; shift 2
  unshare -n bash -c '
set -u
ip link set lo up
name="$1"; hog="$2"; target="$3"; venv="$4"; secs="$5"; settle="$6"; shift 6
HOG=""
if [ "$hog" = 1 ]; then taskset -c 1 sh -c "while :; do :; done" & HOG=$!; fi
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "$target/release/adaptive_sph_node" --scene default "$@" > /tmp/haptic_bench_node.log 2>&1 &
NODE=$!
cd tests/python
OUT=$("$venv/bin/python" haptic_peer.py --seconds "$secs" --warmup "$settle" --json)
kill -TERM $NODE; wait $NODE || true
[ -n "$HOG" ] && kill $HOG
echo "{\"case\": \"$name\", \"result\": $OUT}"
' _ "$name" "$hog" "$TARGET" "$VENV" "$SECONDS_RUN" "$SETTLE" "$@"
}
run_case "threads 1, quiet" 0 --ros-args -p threads:=1
run_case "threads 2, quiet" 0 --ros-args -p threads:=2
run_case "threads 1, busy core 1" 1 --ros-args -p threads:=1
run_case "threads 2, busy core 1" 1 --ros-args -p threads:=2
run_case "threads auto, quiet, cloud 0.1 Hz" 0 --ros-args -p publish_rate:=0.1
run_case "threads auto, quiet, cloud 30 Hz" 0
