#!/usr/bin/env bash
# The goals of `femo run` (docs/performance.md, "The whole model in one command"): the default model from
# nothing to its exports, a second run with nothing changed, and a run where only the export
# frequency changed. Usage: bench/pipeline.sh [BUILD_DIR] [WORK_DIR]; prints one JSON line.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build}"
work="${2:-$(mktemp -d)}"
femo="$build/femo"
mkdir -p "$work"
rm -rf "$work/model"
seconds() { python3 -c "import sys; print(float(sys.argv[2]) - float(sys.argv[1]))" "$@"; }
t0=$(date +%s.%N)
"$femo" -q run "$root/pipelines/default.json" --out "$work/model"
t1=$(date +%s.%N)
"$femo" -q run "$root/pipelines/default.json" --out "$work/model"
t2=$(date +%s.%N)
python3 - "$root/pipelines/default.json" "$work/default-2450.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
for s in d["steps"]:
    if s["step"] == "export":
        s["frequency"] = 2.45e9
json.dump(d, open(sys.argv[2], "w"), indent=2)
PY
"$femo" -q run "$work/default-2450.json" --out "$work/model"
t3=$(date +%s.%N)
python3 - "$work" "$(seconds "$t0" "$t1")" "$(seconds "$t1" "$t2")" "$(seconds "$t2" "$t3")" <<'PY'
import json, sys
work, first, second, third = sys.argv[1], *map(float, sys.argv[2:])
r = json.load(open(work + "/model/report.json"))
steps = {s["dir"]: {"seconds": round(s["seconds"], 2), "peak_mb": round(s["peak_memory_mb"]),
                    "rerun_after_frequency_change": not s["cached"]} for s in r["steps"]}
print(json.dumps({
    "first_run_s": round(first, 2),
    # femo run resets the peak at each step (VmHWM, which getrusage's maxrss follows): the
    # process's peak is the largest step's, each counted from what was resident at its start.
    "first_run_peak_mb": max(s["peak_mb"] for s in steps.values()),
    "second_run_s": round(second, 2),
    "frequency_change_run_s": round(third, 2),
    "steps": steps,
    "skin_to_fetus_mm": round(r["skin_distance"]["fetal_body"]["mm"], 1),
    "skin_to_fetal_brain_mm": round(r["skin_distance"]["fetal_brain"]["mm"], 1),
    "least_wall_margin_mm": round(r["least_wall_margin_mm"], 2)}))
PY
