#!/usr/bin/env bash
# Fuzz every target in turn, SECONDS each (one at a time, lowest priority), and print each one's figures.
# Usage: fuzz/run-all.sh SECONDS [--keep-going]. Exit status 1 when any target found a crash.
set -uo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
seconds="${1:?usage: run-all.sh SECONDS [--keep-going]}"
shift
"$here/build.sh" || exit 2
status=0
for t in g2o toro gtsam plaza utias freiburg solve; do
    "$here/run.sh" "$t" "$seconds" "$@" || status=1
done
exit $status
