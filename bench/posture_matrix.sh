#!/usr/bin/env bash
# The standing posture over the phantom set (docs/performance.md, "The standing posture over the
# phantom set"): for each age, seed and maternal bladder, femo insert into the default body, femo
# fat --preset average, femo posture --angle 20 on the layered model and on the inserted one.
# Each model's steps, their times, and for a failed step its one-line error.
# Usage: bench/posture_matrix.sh [BUILD_DIR] [WORK_DIR]; prints one JSON document.
# AGES, SEEDS and BLADDERS (space-separated; defaults "24 28 30 33", "0 1 2", "none empty full")
# narrow the set; REUSE=1 keeps the insert and fat outputs of an earlier run in WORK_DIR (the
# phantoms and meshes are always kept: they do not depend on the insertion or the posture; the
# postures always run).
# "none" is the default phantom (its empty bladder) meshed without the bladder (labels 10-28);
# "empty" and "full" mesh the maternal bladder with the UFU (labels 4,10-28). The bladder
# reaches to or below the bottom of femo insert's default trunk region (60 mm below the femoral
# heads), so these are inserted with --trunk-below 90, as pipelines/mri-30wg-bladder-full.json
# does, and lower where the bladder needs it (--bottom-clearance 10, one cell); femo posture is
# given no trunk option.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build}"
work="${2:-$(mktemp -d)}"
femo="$build/femo"
ages="${AGES:-24 28 30 33}"
seeds="${SEEDS:-0 1 2}"
bladders="${BLADDERS:-none empty full}"
mkdir -p "$work"
log="$work/steps.tsv"  # model, step, status (ok, failed, skipped), seconds, error line
: > "$log"

# run MODEL STEP OUTPUT_FILE ARGS...: femo ARGS unless OUTPUT_FILE exists (cached; "" = always
# run), timed.
run() {
  local model="$1" step="$2" out="$3"
  shift 3
  if [ -n "$out" ] && [ -f "$out" ]; then
    printf '%s\t%s\tcached\t0\t\n' "$model" "$step" >> "$log"
    return 0
  fi
  local t0 t1 err status=0
  t0=$(date +%s.%N)
  err=$("$femo" -q "$@" 2>&1 > /dev/null) || status=$?
  t1=$(date +%s.%N)
  local secs
  secs=$(python3 -c "import sys; print(round(float(sys.argv[2]) - float(sys.argv[1]), 2))" "$t0" "$t1")
  if [ "$status" -eq 0 ]; then
    printf '%s\t%s\tok\t%s\t\n' "$model" "$step" "$secs" >> "$log"
  else
    printf '%s\t%s\tfailed\t%s\t%s\n' "$model" "$step" "$secs" \
      "$(printf '%s' "$err" | tr '\t' ' ' | tail -n 1)" >> "$log"
  fi
  return "$status"
}
skip() { printf '%s\t%s\tskipped\t0\t\n' "$1" "$2" >> "$log"; }

run body body "$work/body/body.ply" body --out "$work/body"
for seed in $seeds; do  # seeds outermost: a partial run covers every age and bladder first
  for ga in $ages; do
    for bladder in $bladders; do
      state=$([ "$bladder" = full ] && echo full || echo empty)
      labels=$([ "$bladder" = none ] && echo 10-28 || echo 4,10-28)
      model="ga$ga-s$seed-$bladder"
      trunk=$([ "$bladder" = none ] && echo "" || echo "--trunk-below 90 --bottom-clearance 10")
      p="$work/p-ga$ga-s$seed-$state" d="$work/$model"
      mkdir -p "$d"
      rm -rf "$d/s" "$d/si"
      if [ "${REUSE:-0}" != 1 ]; then rm -rf "$d/i" "$d/f"; fi
      run "$model" phantom "$p/labels.nii.gz" phantom --ga "$ga" --seed "$seed" \
        --maternal-bladder "$state" --no-truth --out "$p" || { for s in mesh insert fat posture posture_no_fat; do skip "$model" $s; done; continue; }
      run "$model" mesh "$d/m/surfaces.vdb" mesh "$p/labels.nii.gz" --labels "$labels" --out "$d/m" ||
        { for s in insert fat posture posture_no_fat; do skip "$model" $s; done; continue; }
      run "$model" insert "$d/i/model.vdb" insert --body "$work/body" --ufu "$d/m/surfaces.vdb" \
        --ufu-landmarks "$p/landmarks.json" $trunk --out "$d/i" ||
        { for s in fat posture posture_no_fat; do skip "$model" $s; done; continue; }
      if run "$model" fat "$d/f/model.vdb" fat "$d/i" --preset average --out "$d/f"; then
        run "$model" posture "" posture "$d/f" --angle 20 --out "$d/s" || true
      else
        skip "$model" posture
      fi
      run "$model" posture_no_fat "" posture "$d/i" --angle 20 --out "$d/si" || true
    done
  done
done

python3 - "$work" "$log" <<'PY'
import json, os, sys
work, log = sys.argv[1], sys.argv[2]
models, order = {}, []
for line in open(log):
    model, step, status, secs, err = line.rstrip("\n").split("\t")
    if model == "body":
        continue
    if model not in models:
        models[model] = {"model": model, "steps": {}}
        order.append(model)
    rec = {"status": status, "seconds": float(secs)}
    if err:
        rec["error"] = err
    models[model]["steps"][step] = rec
def posture_figures(path):
    try:
        r = json.load(open(path))
    except OSError:
        return None
    f = r.get("fetus_to_skin_mm")
    return {"turned_deg": round(r["ufu_rotation"]["about_axis_deg"], 3),
            "least_wall_margin_mm": round(r["least_wall_margin_mm"], 2),
            "fetus_to_skin_change_mm": round(f["change"], 1) if f else None,
            "iterations": len(r["insertion"]["iterations"]),
            "seconds": round(r["seconds_total"], 2)}
rows, failures, insert_failures, seconds = [], [], [], {}
for m in order:
    rec = models[m]
    for kind, sub in (("posture", "s"), ("posture_no_fat", "si")):
        fig = posture_figures(os.path.join(work, m, sub, "report.json"))
        if fig and kind in rec["steps"]:
            rec["steps"][kind].update(fig)
    for step, s in rec["steps"].items():
        if s["status"] == "ok":
            seconds.setdefault(step, []).append(s["seconds"])
        if s["status"] == "failed":
            (insert_failures if step in ("phantom", "mesh", "insert") else failures).append(
                {"model": m, "step": step, "error": s.get("error", "")})
    rows.append(rec)
summary = {step: {"runs": len(v), "min_s": min(v), "median_s": sorted(v)[len(v) // 2],
                  "max_s": max(v)} for step, v in seconds.items()}
margins = [s["least_wall_margin_mm"] for r in rows for k, s in r["steps"].items()
           if k.startswith("posture") and "least_wall_margin_mm" in s]
turns = [s["turned_deg"] for r in rows for k, s in r["steps"].items()
         if k.startswith("posture") and "turned_deg" in s]
print(json.dumps({
    "models": len(rows),
    # A model that does not insert is not the posture's: counted apart.
    "failures_before_posture": insert_failures,
    "failures": failures,
    "postures_ok": len(margins),
    "least_wall_margin_mm": {"min": min(margins), "max": max(margins)} if margins else None,
    "turned_deg": {"min": min(turns), "max": max(turns)} if turns else None,
    "step_seconds": summary,
    "rows": rows}, indent=1))
PY
