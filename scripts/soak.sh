#!/usr/bin/env bash
# Soak test of adaptive_sph_node with its default parameters: a moving tool
# and a CPU hog switched on and off, for --seconds (default 600). Everything
# DDS runs inside a private network namespace (`unshare -n`, only `lo` up).
# The node runs unpinned at normal priority, free to use every core; the hog
# is a busy loop pinned with taskset to one core (--cpu, default the last),
# also at normal priority, so while it runs the node has one core to itself
# and shares the other.
#   scripts/soak.sh [--seconds N] [--period P] [--cpu C] [--out DIR]
# Writes DIR/soak.csv (one row per second), DIR/report.txt and DIR/node.log;
# exits non-zero when a criterion fails or the node does not stop cleanly
# (exit code 0 within 1 s of SIGTERM). Criteria: docs/reliability.md.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
cd "$ROOT"
SECONDS_RUN=600
PERIOD=60
CPU=$(( $(nproc) - 1 ))
OUT="$ROOT/out/soak"
TB=2.0   # the default transition_time (the peer's reaction window)
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) SECONDS_RUN="$2"; shift 2 ;;
    --period) PERIOD="$2"; shift 2 ;;
    --cpu) CPU="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    *) echo "usage: scripts/soak.sh [--seconds N] [--period P] [--cpu C] [--out DIR]" >&2; exit 2 ;;
  esac
done
TARGET="${CARGO_TARGET_DIR:-$ROOT/target}"
export CARGO_TARGET_DIR="$TARGET"
VENV="${SPH_VENV:-$HOME/.cache/adaptive_sph/venv}"
export ROS_DISTRO=jazzy
if ! "$VENV/bin/python" -c 'import cyclonedds, numpy; assert cyclonedds.__version__ == "11.0.1"' 2>/dev/null; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet "cyclonedds==11.0.1" rosbags numpy
fi
cargo build --release -j"${CARGO_BUILD_JOBS:-2}" --bin adaptive_sph_node
mkdir -p "$OUT"
echo "== soak: ${SECONDS_RUN} s, hog period ${PERIOD} s, cpu ${CPU}, out ${OUT}"
unshare -n bash -c '
set -u
ip link set lo up
BIN="$1"; OUT="$2"; VENV="$3"; CPU="$4"; SECS="$5"; PERIOD="$6"; TB="$7"
# every parameter at its default
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "$BIN" --scene default > "$OUT/node.log" 2>&1 &
NODE=$!
cd tests/python
"$VENV/bin/python" soak_peer.py --seconds "$SECS" --period "$PERIOD" --cpu "$CPU" \
  --node-pid $NODE --transition-time "$TB" --csv "$OUT/soak.csv" --report "$OUT/report.txt" --node-log "$OUT/node.log" &
PEER=$!
wait $PEER; RC=$?
kill -TERM $NODE
T0=$(date +%s%N)
wait $NODE; NRC=$?
MS=$(( ($(date +%s%N) - T0) / 1000000 ))
echo "node exited with $NRC ${MS} ms after SIGTERM" | tee -a "$OUT/report.txt"
if grep -q "panicked" "$OUT/node.log"; then echo "node panicked" | tee -a "$OUT/report.txt"; exit 1; fi
if [ $NRC -ne 0 ] || [ $MS -gt 1000 ]; then echo "node did not shut down cleanly"; tail -20 "$OUT/node.log"; exit 1; fi
exit $RC
' _ "$TARGET/release/adaptive_sph_node" "$OUT" "$VENV" "$CPU" "$SECONDS_RUN" "$PERIOD" "$TB"
