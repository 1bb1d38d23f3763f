#!/usr/bin/env bash
# The yielding uterus of `femo pose` (docs/performance.md, "The uterus yields") over the phantom
# set: every preset on the MRI phantoms of the given ages and seeds, each `femo mesh`ed at its
# default 0.5 mm voxel. Prints one JSON line per pose, from its report.json.
# Usage: bench/pose_yield.sh [BUILD_DIR] [WORK_DIR] [AGES] [SEEDS] [PRESETS]
#   defaults: build, a temporary folder, "24 28 30 33", "1", every preset but original
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build}"
work="${2:-$(mktemp -d)}"
ages="${3:-24 28 30 33}"
seeds="${4:-1}"
presets="${5:-cephalic flexed extended transverse breech_complete breech_frank}"
femo="$build/femo"
mkdir -p "$work"
for ga in $ages; do
  for seed in $seeds; do
    d="$work/ga$ga-s$seed"
    [ -f "$d/p/labels.nii.gz" ] || "$femo" -q phantom --ga "$ga" --seed "$seed" --out "$d/p"
    [ -f "$d/m/surfaces.vdb" ] || "$femo" -q mesh "$d/p/labels.nii.gz" --out "$d/m"
    for preset in $presets; do
      rm -rf "$d/$preset"
      start=$(date +%s.%N)
      if "$femo" -q pose "$d/m/surfaces.vdb" --landmarks "$d/p/landmarks.json" \
          --preset "$preset" --out "$d/$preset" 2> "$d/$preset.err"; then status=0; else status=$?; fi
      end=$(date +%s.%N)
      python3 - "$ga" "$seed" "$preset" "$status" "$start" "$end" "$d/$preset/report.json" \
          "$d/$preset.err" <<'PY'
import json, os, sys
ga, seed, preset, status, start, end, report, err = sys.argv[1:]
line = {"ga": int(ga), "seed": int(seed), "preset": preset, "status": int(status),
        "seconds": round(float(end) - float(start), 1)}
if os.path.exists(report):
    r = json.load(open(report))
    u, c = r["uterus"], r["cavity"]
    line.update({
        "fits": c["fits"], "least_clearance_mm": round(c["least_clearance_mm"], 2),
        "fluid_before_ml": round(c["fluid_before_ml"]), "fluid_after_ml": round(c["fluid_after_ml"]),
        "yielded": u["deformed"], "fetus_outside_ml": round(u["fetus_outside_ml"], 1),
        "draw_in_mm": round(u["draw_in_mm"], 2),
        "cavity_volume_change_percent": round(u["cavity_volume_change_percent"], 2),
        "placenta_volume_change_percent": round(u["placenta_volume_change_percent"], 2),
        "placenta_attached_percent": round(u["placenta_attached_percent"], 1),
        "wall_thickness_change_median_percent": round(u["wall_thickness"]["change_median_percent"], 1),
        "wall_thickness_change_p95_percent": round(u["wall_thickness"]["change_p95_percent"], 1),
        "uterus_seconds": round(u["seconds"], 1),
        "placenta_thickness_scale": round(u.get("placenta_thickness_scale", 1.0), 4),
        # The skinned envelope, then the envelope femo pose keeps (self-contact resolved).
        "fetal_volume_skinned_change_percent": round(r["envelope"]["volume_change_percent"], 2),
        "fetal_volume_change_percent": round(
            r["envelope"].get("self_contact", {}).get(
                "volume_change_percent", r["envelope"]["volume_change_percent"]), 2)})
else:
    line["error"] = open(err).read().strip().splitlines()[-1] if os.path.getsize(err) else ""
print(json.dumps(line))
PY
    done
  done
done
