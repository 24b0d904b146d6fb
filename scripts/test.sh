#!/usr/bin/env bash
# The whole test suite: the pure solver tests, then every DDS test inside a
# private network namespace (scripts/ros_tests.sh: `unshare -n`, lo only).
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS="${CARGO_BUILD_JOBS:-2}"
echo "== cargo test --release (solver, scenes, adaptation, validation, CLI, node units; no DDS)"
cargo test --release -j"$JOBS"
echo "== export read back by VTK and plyfile (no DDS)"
scripts/export_check.sh
echo "== DDS tests (unshare -n)"
scripts/ros_tests.sh
