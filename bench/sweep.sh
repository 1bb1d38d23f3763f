#!/usr/bin/env bash
# The goals of `femo sweep` (docs/performance.md, "Sweeps"): a sweep run locally with Snakemake
# on 2 cores, every shared step computed once, a rerun with nothing changed, and, with --slurm,
# the same sweep through profiles/slurm on a one-node Slurm cluster started here
# (tests/slurm_cluster.sh): its overhead per job over the local run, the same bytes, and each
# job's peak memory (Snakemake's benchmark files) against what the profile requested.
#
# Usage: bench/sweep.sh [--slurm] [BUILD_DIR] [WORK_DIR] [SPEC]
#   SPEC defaults to pipelines/sweeps/ga-presentation.json (12 models at 4 mm). Prints one
#   JSON line.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
slurm=0
if [ "${1:-}" = "--slurm" ]; then slurm=1; shift; fi
build="${1:-$root/build}"
work="${2:-$(mktemp -d)}"
spec="${3:-$root/pipelines/sweeps/ga-presentation.json}"
femo="$build/femo"
mkdir -p "$work"
work="$(cd "$work" && pwd)"
now() { date +%s.%N; }
seconds() { python3 -c "import sys; print(round(float(sys.argv[2]) - float(sys.argv[1]), 2))" "$@"; }

rm -rf "$work/local"
"$femo" -q sweep "$spec" --out "$work/local"
t0=$(now)
# --keep-going: a model that fails does not stop the others (the JSON lists it).
snakemake --cores 2 -s "$work/local/Snakefile" -d "$work/local" -q --keep-going \
  > "$work/local.log" 2>&1 || true
t1=$(now)
snakemake --cores 2 -s "$work/local/Snakefile" -d "$work/local" -q > "$work/rerun.log" 2>&1
t2=$(now)
local_s=$(seconds "$t0" "$t1")
rerun_s=$(seconds "$t1" "$t2")

slurm_s=null
if [ $slurm = 1 ]; then
  cluster="$work/cluster"
  rm -rf "$cluster" "$work/slurm"
  trap '"$root/tests/slurm_cluster.sh" stop "$cluster"' EXIT
  eval "$("$root/tests/slurm_cluster.sh" start "$cluster" "${FEMO_SLURM_PORT:-17300}" | grep '^export')"
  "$femo" -q sweep "$spec" --out "$work/slurm"
  t3=$(now)
  # Snakemake 7 checks its cluster jobs every 10 s, every second with CI=true.
  CI=true snakemake --profile "$root/profiles/slurm" -s "$work/slurm/Snakefile" -d "$work/slurm" \
    -q > "$work/slurm.log" 2>&1 || true
  t4=$(now)
  slurm_s=$(seconds "$t3" "$t4")
  sacct -X -n -P -o JobID,JobName,State,Elapsed > "$work/sacct.txt" || true
fi

python3 - "$work" "$local_s" "$rerun_s" "$slurm_s" <<'PY'
import csv, glob, json, os, re, sys
work, local_s, rerun_s = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
slurm_s = None if sys.argv[4] == "null" else float(sys.argv[4])

def runs(d):
    """Steps run, per femo run log line ("N steps (k run, ...)"), and the store's entries."""
    ran = 0
    for log in glob.glob(os.path.join(d, "logs", "*", "*.log")):
        for line in open(log):
            m = re.match(r"femo run: .*, (\d+) steps \((\d+) run, ", line)
            if m:
                ran += int(m.group(2))
    store = [e for e in os.listdir(os.path.join(d, "store")) if not e.startswith(".")]
    return ran, len(store)

def memory(d):
    """Each job's peak (Snakemake's benchmark max_rss, MB) against its request."""
    m = json.load(open(os.path.join(d, "sweep.json")))
    jobs = [("models/" + x["name"], x["resources"]) for x in m["models"]]
    jobs += [("shared/" + x["name"], x["resources"]) for x in m["shared"]]
    worst, over = 0.0, []
    for name, res in jobs:
        if not os.path.exists(os.path.join(d, "benchmarks", name + ".tsv")):
            continue  # the job failed
        row = next(csv.DictReader(open(os.path.join(d, "benchmarks", name + ".tsv")), delimiter="\t"))
        rss = float(row["max_rss"])
        worst = max(worst, rss / res["mem_mb"])
        if rss > res["mem_mb"]:
            over.append(name)
    return len(jobs), worst, over

def same_bytes(a, b):
    """Every file of the models and shared steps but the reports and records (times) and the
    rasterization's sidecar (it names its input's absolute path)."""
    diff, n = [], 0
    for f in sorted(glob.glob(os.path.join(a, "models", "**", "*"), recursive=True)):
        if not os.path.isfile(f) or os.path.basename(f) in ("report.json", "report.html", "step.json", "labels.json"):
            continue
        g = os.path.join(b, os.path.relpath(f, a))
        n += 1
        if not os.path.exists(g) or open(f, "rb").read() != open(g, "rb").read():
            diff.append(os.path.relpath(f, a))
    return n, diff

local = os.path.join(work, "local")
ran, unique = runs(local)
jobs, worst, over = memory(local)
names = [m["name"] for m in json.load(open(os.path.join(local, "sweep.json")))["models"]]
failed = [n for n in names if not os.path.exists(os.path.join(local, "models", n, "report.json"))]
out = {"models": len(names), "failed_models": failed,
       "jobs": jobs, "local_s": local_s, "rerun_s": rerun_s,
       "steps_run": ran, "unique_steps": unique, "every_shared_step_once": ran == unique,
       "local_peak_over_request_max": round(worst, 3), "local_jobs_over_request": over}
if slurm_s is not None:
    sl = os.path.join(work, "slurm")
    n, diff = same_bytes(local, sl)
    ran_s, unique_s = runs(sl)
    jobs_s, worst_s, over_s = memory(sl)
    out.update({"slurm_s": slurm_s, "slurm_overhead_per_job_s": round((slurm_s - local_s) / jobs, 2),
                "slurm_every_shared_step_once": ran_s == unique_s,
                "same_bytes_files": n, "differing_files": diff,
                "slurm_peak_over_request_max": round(worst_s, 3), "slurm_jobs_over_request": over_s,
                "sacct_jobs": sum(1 for _ in open(os.path.join(work, "sacct.txt")))})
print(json.dumps(out))
PY
