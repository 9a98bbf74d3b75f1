#!/usr/bin/env bash
# CI hook: a short fuzzing budget for every target (default 20 s each, stopping at the first crash of each).
# Installs what it needs (g++ for libFuzzer) and builds the seed corpora from the shared data sets.
# Usage: fuzz/ci.sh [SECONDS]. Exit status 1 when any target crashed; the crash input is in
# fuzz/artifacts/TARGET/ and the first lines of its report are printed.
set -uo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
seconds="${1:-20}"
"$here/build.sh" || exit 2
"$here/seeds.sh" >/dev/null || exit 2
status=0
for t in g2o toro gtsam plaza utias freiburg solve; do
    "$here/run.sh" "$t" "$seconds" || status=1
done
[ $status = 0 ] && echo "fuzz: 7 passed, 0 failed" || echo "fuzz: some targets crashed (see above)"
exit $status
