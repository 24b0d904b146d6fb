#!/usr/bin/env bash
# Soak test of adaptive_sph_node: a moving tool and a CPU hog switched on and
# off, for --seconds (default 600). Everything DDS runs inside a private
# network namespace (`unshare -n`, only `lo` up). The node is pinned with
# taskset to one core (--cpu, default the last) with threads:=1, and the hog
# is a busy loop pinned to the same core. The node, the hog and the peer each
# run in a session of their own (setsid) whose autogroup is raised to nice -10
# (needs root), so other load on this shared machine hardly takes the node's
# core: while the hog runs, the node gets about half of it.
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
TB=0.5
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
# raise PID: once it has its own session (setsid has run), nice -10 for it
raise() {
  for _ in $(seq 200); do
    [ "$(cut -d" " -f1 /proc/$1/autogroup)" != "$(cut -d" " -f1 /proc/self/autogroup)" ] && break
    sleep 0.01
  done
  echo -10 > /proc/$1/autogroup
}
# controller: T_b = TB, budget 0.6 (headroom), a dead band of 30 % (the moving
# tool changes the cost of a step by +-20 %: a narrower band makes the count
# hunt), up to 50 % per transition (a transition step costs several steady
# steps whatever its size, so fewer, larger transitions); decision_period
# and filter_time at their defaults
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST setsid taskset -c "$CPU" "$BIN" --scene default --ros-args \
  -p threads:=1 -p budget:=0.6 -p transition_time:=$TB -p hysteresis:=0.3 \
  -p max_change:=0.5 > "$OUT/node.log" 2>&1 &
NODE=$!
raise $NODE
cd tests/python
setsid "$VENV/bin/python" soak_peer.py --seconds "$SECS" --period "$PERIOD" --cpu "$CPU" \
  --node-pid $NODE --transition-time "$TB" --csv "$OUT/soak.csv" --report "$OUT/report.txt" &
PEER=$!
raise $PEER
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
