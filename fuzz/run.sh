#!/usr/bin/env bash
# Fuzz one target for a given time and print its executions, executions per second and crashes.
# Usage: fuzz/run.sh TARGET SECONDS [--keep-going] [libFuzzer options...]
#   TARGET: g2o toro gtsam plaza utias freiburg solve
#   --keep-going: libFuzzer's fork mode, which records every crash, hang (>10 s) and OOM in
#                 fuzz/artifacts/TARGET/ and goes on (for long runs); without it the run stops at the first.
# Runs at the lowest priority on one core. Rebuilds the target first (incremental), and makes its seed corpus
# when missing.
# Exit status: 0 without crashes, 1 when a crash (panic, abort, hang, OOM) was found.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
target="${1:?usage: run.sh TARGET SECONDS [--keep-going] [libFuzzer options]}"
seconds="${2:?usage: run.sh TARGET SECONDS}"
shift 2
mode=()
if [ "${1:-}" = "--keep-going" ]; then
    mode=(-fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1)
    shift
fi
bin="$here/target/release/$target"
# Always (re)build: cargo is incremental, and a binary left from older code would fuzz that code instead.
"$here/build.sh" "$target"
[ -d "$here/corpus/$target" ] || "$here/seeds.sh" "$target" >/dev/null
art="$here/artifacts/$target"
mkdir -p "$art"
log="$art/last-run.log"
before=$(find "$art" -maxdepth 1 -type f \( -name 'crash-*' -o -name 'timeout-*' -o -name 'oom-*' \) | wc -l)
scratch_base=/dev/shm
[ -d "$scratch_base" ] || scratch_base="${TMPDIR:-/tmp}"
GRAPHSLAM_FUZZ_SCRATCH="$(mktemp -d "$scratch_base/graphslam-fuzz.XXXXXX")"
export GRAPHSLAM_FUZZ_SCRATCH
trap 'rm -rf "$GRAPHSLAM_FUZZ_SCRATCH"' EXIT
set +e
nice -n 19 "$bin" "$here/corpus/$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -max_len=16384 -print_final_stats=1 -artifact_prefix="$art/" -dict="$here/dict/$target.dict" \
    "${mode[@]}" "$@" >"$log" 2>&1
rc=$?
set -e
after=$(find "$art" -maxdepth 1 -type f \( -name 'crash-*' -o -name 'timeout-*' -o -name 'oom-*' \) | wc -l)
# Plain mode prints stat:: lines; fork mode prints "#N: ... exec/s: E ..." progress lines.
execs=$(awk '/^stat::number_of_executed_units/ { n = $2 } /^#[0-9]+:.*exec\/s:/ { sub(/^#/, "", $1); sub(/:$/, "", $1); n = $1 } END { print n + 0 }' "$log")
elapsed=$(awk '/^Done [0-9]+ runs in/ { t = $5 } /^#[0-9]+:.*time:/ { for (i = 1; i <= NF; i++) if ($i == "time:") t = $(i + 1) } END { print t + 0 }' "$log")
[ "$elapsed" -gt 0 ] 2>/dev/null || elapsed="$seconds"
printf '%-9s %12d executions in %5d s: %9d exec/s; new crash artifacts: %d (total %d) -> %s\n' \
    "$target" "$execs" "$elapsed" $((execs / elapsed)) $((after - before)) "$after" "$art"
if [ "$rc" -ne 0 ] || [ "$after" -gt "$before" ]; then
    grep -m1 -B2 -A12 -E "panicked at|ERROR: libFuzzer|SUMMARY" "$log" | head -30 >&2 || true
    exit 1
fi
