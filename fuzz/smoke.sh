#!/usr/bin/env bash
# One fuzz target for a fixed time: FUZZER SECONDS WORKDIR SEEDS. New inputs go to
# WORKDIR/corpus (the seeds stay as they are); a finding is written to WORKDIR/findings/ and
# fails the run. Targets listed in fuzz/trusts_sizes.txt get the options that file explains.
# The mutations follow FEMO_FUZZ_SEED (default 1), so a short run in CI replays the start of
# the same sequence a longer run here went through; FEMO_FUZZ_SEED=0 lets libFuzzer choose.
set -euo pipefail
fuzzer=$1 seconds=$2 work=$3 seeds=$4
here=$(cd "$(dirname "$0")" && pwd)
name=$(basename "$fuzzer"); name=${name#fuzz_}
extra=()
if grep -qx "$name" "$here/trusts_sizes.txt"; then
  extra=(-malloc_limit_mb=0)
  export ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}allocator_may_return_null=1"
fi
export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$here/../cmake/lsan-suppressions.txt}"
mkdir -p "$work/corpus" "$work/findings"
exec "$fuzzer" -seed="${FEMO_FUZZ_SEED:-1}" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2560 -print_final_stats=1 \
  "${extra[@]}" -artifact_prefix="$work/findings/" "$work/corpus" "$seeds"
