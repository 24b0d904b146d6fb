#!/usr/bin/env bash
# The time series of `sph run --out` read back by independent readers (VTK's
# XML reader and plyfile, tests/python/export_check.py), and the ROS 2 bag of
# `sph run --mcap` (mcap, mcap-ros2-support and rosbags' Jazzy definitions,
# tests/python/bag_check.py). No DDS. Installs the readers into the test
# venv if missing.
# Env: CARGO_TARGET_DIR (default target), SPH_VENV (default ~/.cache/adaptive_sph/venv).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
cd "$ROOT"
TARGET="${CARGO_TARGET_DIR:-$ROOT/target}"
VENV="${SPH_VENV:-$HOME/.cache/adaptive_sph/venv}"
if ! "$VENV/bin/python" -c 'import vtkmodules.vtkIOXML, plyfile, numpy, mcap, mcap_ros2, rosbags, ruamel.yaml' 2>/dev/null; then
  [ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet vtk plyfile numpy mcap mcap-ros2-support rosbags
fi
cargo build --release -j"${CARGO_BUILD_JOBS:-2}" --bin sph
OUT="$(mktemp -d)"
trap 'rm -rf "$OUT"' EXIT
SPH="$TARGET/release/sph"
# the default scene: its sphere tool `stylus` (radius 0.06 m) at [0.9, 0.3, 0.45];
# its samples (the boundary layer) lie tool_inset 0.25 spacings (dx 0.03 m)
# below the surface: at 0.06 - 0.0075 = 0.0525 m
"$SPH" run --scene default --no-adapt --duration 0.1 --every 20 --out "$OUT/vtp" --json > "$OUT/summary.json"
"$SPH" run --scene default --no-adapt --duration 0.1 --every 20 --out "$OUT/ply" --format ply --threads 1 --json > /dev/null
"$VENV/bin/python" tests/python/export_check.py "$OUT/vtp" "$OUT/ply" "$OUT/summary.json" 20 0.9 0.3 0.45 0.0525
# the bag: the stirring scene (its stylus on a scripted path), 1.5 s at
# 50 frames per second (every 20 steps of 1 ms), adaptation as the scene says
"$SPH" run --scene stirring --duration 1.5 --mcap "$OUT/run.mcap" --rate 50 --json > "$OUT/bag.json"
(cd tests/python && "$VENV/bin/python" bag_check.py "$OUT/run.mcap" "$OUT/bag.json" "$ROOT/config/scenes/stirring.yaml" 20)
