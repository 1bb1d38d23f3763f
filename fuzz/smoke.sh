#!/usr/bin/env bash
# One fuzz target for a fixed time: FUZZER SECONDS WORKDIR SEEDS. New inputs go to WORKDIR
# (the seeds stay as they are); a finding is written to WORKDIR/findings/ and fails the run.
set -euo pipefail
fuzzer=$1 seconds=$2 work=$3 seeds=$4
mkdir -p "$work/corpus" "$work/findings"
exec "$fuzzer" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2560 -print_final_stats=1 \
  -artifact_prefix="$work/findings/" "$work/corpus" "$seeds"
