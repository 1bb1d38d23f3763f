#!/usr/bin/env bash
# The goals of `femo pose` (docs/performance.md, "Fetal pose") on the 30 WG phantom's `femo mesh` output.
# Usage: bench/pose.sh [BUILD_DIR] [WORK_DIR]; prints one JSON line.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build}"
work="${2:-$(mktemp -d)}"
femo="$build/femo"
cmake --build "$build" --target bench_pose > /dev/null  # benches are not in the default build
mkdir -p "$work"
[ -f "$work/p30/labels.nii.gz" ] || "$femo" -q phantom --ga 30 --out "$work/p30"
[ -f "$work/m30/surfaces.vdb" ] || "$femo" -q mesh "$work/p30/labels.nii.gz" --out "$work/m30"
"$build/bench/bench_pose" "$work/m30/surfaces.vdb" "$work/p30/landmarks.json"
