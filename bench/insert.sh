#!/usr/bin/env bash
# The goals of `femo insert` (docs/performance.md, "Insertion"): a 30 WG phantom UFU into the default body and
# into the MakeHuman body (when ../shared/data/body has it), lattice cells of 20, 10 and 5 mm.
# Usage: bench/insert.sh [BUILD_DIR] [WORK_DIR]; prints one JSON line per run.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build}"
work="${2:-$(mktemp -d)}"
femo="$build/femo"
cmake --build "$build" --target bench_insert > /dev/null  # benches are not in the default build
bench="$build/bench/bench_insert"
mkdir -p "$work"
[ -f "$work/body/body.ply" ] || "$femo" -q body --out "$work/body"
[ -f "$work/p30/labels.nii.gz" ] || "$femo" -q phantom --ga 30 --out "$work/p30"
[ -f "$work/m30/surfaces.vdb" ] || "$femo" -q mesh "$work/p30/labels.nii.gz" --out "$work/m30"
for cell in 20 10 5; do
  "$bench" "$work/body/body.ply" "$work/body/landmarks.json" lps "$work/m30/surfaces.vdb" \
    "$work/p30/landmarks.json" "$cell" "$work/body/body.vdb" || true
done
mh="$root/../shared/data/body"
if [ -f "$mh/makehuman-female.obj" ]; then
  "$bench" "$mh/makehuman-female.obj" "$mh/makehuman-female.landmarks.json" makehuman \
    "$work/m30/surfaces.vdb" "$work/p30/landmarks.json" 10 || true
fi
