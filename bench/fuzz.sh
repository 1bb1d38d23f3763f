#!/usr/bin/env bash
# Fuzz every reader for a fixed time. Usage: bench/fuzz.sh SECONDS [FUZZ_BUILD] [WORK]
# FUZZ_BUILD: a build configured by scripts/test (clang, FEMO_BUILD_FUZZERS, ASan and UBSan;
# default build-asan/). Each fuzz_<name> runs for SECONDS from the seed corpus fuzz/corpus/<name>,
# its new inputs kept in WORK/<name>/corpus and its findings in WORK/<name>/findings. Prints one
# JSON object (fuzz/smoke.sh runs each: the per-target options, the leak suppressions): per
# target the executions, executions per second, the corpus size reached and
# the findings (the files libFuzzer wrote: crash-, leak-, timeout-, oom-). The seed of the
# mutations is libFuzzer's choice unless FEMO_FUZZ_SEED is set (CI's short runs use seed 1).
set -euo pipefail
export FEMO_FUZZ_SEED="${FEMO_FUZZ_SEED:-0}"
root="$(cd "$(dirname "$0")/.." && pwd)"
seconds="${1:?usage: bench/fuzz.sh SECONDS [FUZZ_BUILD] [WORK]}"
build="${2:-$root/build-asan}"
work="${3:-$(mktemp -d)}"
targets=()
for f in "$build"/fuzz/fuzz_*; do
  [ -x "$f" ] && targets+=("$(basename "$f")")
done
[ ${#targets[@]} -gt 0 ] || { echo "bench/fuzz.sh: no fuzz targets in $build/fuzz" >&2; exit 1; }
for t in "${targets[@]}"; do
  name=${t#fuzz_}
  mkdir -p "$work/$name/corpus" "$work/$name/findings"
  set +e
  "$root/fuzz/smoke.sh" "$build/fuzz/$t" "$seconds" "$work/$name" "$root/fuzz/corpus/$name" \
    > "$work/$name/log" 2>&1
  echo $? > "$work/$name/status"
  set -e
done
/usr/bin/python3 - "$work" "$seconds" "${targets[@]}" <<'PY'
import json, os, re, sys
work, seconds, targets = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
out = {"seconds_per_target": seconds, "targets": {}}
for t in targets:
    name = t[len("fuzz_"):]
    log = open(os.path.join(work, name, "log"), errors="replace").read()
    runs = re.findall(r"stat::number_of_executed_units:\s*(\d+)", log)
    speed = re.findall(r"stat::average_exec_per_sec:\s*(\d+)", log)
    cov = re.findall(r"cov: (\d+)", log)
    findings = sorted(os.listdir(os.path.join(work, name, "findings")))
    out["targets"][name] = {
        "executions": int(runs[-1]) if runs else None,
        "executions_per_second": int(speed[-1]) if speed else None,
        "coverage_edges": int(cov[-1]) if cov else None,
        "corpus_files": len(os.listdir(os.path.join(work, name, "corpus"))),
        "findings": findings,
        "exit_status": int(open(os.path.join(work, name, "status")).read()),
        "log": os.path.join(work, name, "log"),
    }
print(json.dumps(out, indent=1))
PY
