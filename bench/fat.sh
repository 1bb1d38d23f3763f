#!/usr/bin/env bash
# The goals of `femo fat` and `femo posture` (docs/performance.md, "Fat layer and standing posture"): the
# average preset on the default body with an inserted 30 WG UFU, then its standing posture.
# Usage: bench/fat.sh [BUILD_DIR] [WORK_DIR]; prints one JSON line.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build}"
work="${2:-$(mktemp -d)}"
femo="$build/femo"
cmake --build "$build" --target bench_fat > /dev/null  # benches are not in the default build
mkdir -p "$work"
[ -f "$work/body/body.ply" ] || "$femo" -q body --out "$work/body"
[ -f "$work/p30/labels.nii.gz" ] || "$femo" -q phantom --ga 30 --out "$work/p30"
[ -f "$work/m30/surfaces.vdb" ] || "$femo" -q mesh "$work/p30/labels.nii.gz" --out "$work/m30"
[ -f "$work/ins/model.vdb" ] || "$femo" -q insert --body "$work/body" \
  --ufu "$work/m30/surfaces.vdb" --ufu-landmarks "$work/p30/landmarks.json" --out "$work/ins"
"$build/bench/bench_fat" "$work/ins/model.vdb" "${FAT_PRESET:-average}"
