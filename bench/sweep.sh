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

python3 "$root/bench/sweep_figures.py" "$work" "$local_s" "$rerun_s" "$slurm_s"
