#!/usr/bin/env bash
# Interleaved A/B timing of two graphslam binaries on the shared data sets (docs/BENCHMARKS.md, "Memory").
#
# Each run solves every data set with each binary, `--init file` and `--init auto`, in turn, so that a slow
# phase of a shared machine hits both alike; the table gives the medians of seconds_optimize and
# seconds_total, their ratio (after / before) and the relative χ² difference.
#
# usage: bench/ab.sh OLD_BINARY NEW_BINARY [RUNS] [DATASET ...]
#   RUNS      runs per binary, data set and start (default 11)
#   DATASET   names looked up as DATA/g2o/NAME.g2o (default: M3500 intel city10000);
#             DATA is $GRAPHSLAM_DATA or <repo>/../shared/datasets
set -u
[ $# -ge 2 ] || { sed -n '2,/^set -u/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 2; }
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
old=$1 new=$2 runs=${3:-11}
shift $(($# < 3 ? $# : 3))
data=${GRAPHSLAM_DATA:-$repo/../shared/datasets}
sets=("$@")
[ ${#sets[@]} -eq 0 ] && sets=(M3500 intel city10000)
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for _ in $(seq "$runs"); do
    for f in "${sets[@]}"; do
        for b in old new; do
            bin=$old
            [ $b = new ] && bin=$new
            for init in file auto; do
                "$bin" solve "$data/g2o/$f.g2o" --init $init --json 2>/dev/null | python3 -c "
import json, sys
d = json.load(sys.stdin)
print('$f', '$init', '$b', d['seconds_optimize'], d['seconds_total'], repr(d['chi2_final']), sep='\t')" >> "$out"
            done
        done
    done
done
python3 - "$out" <<'PY'
import collections, statistics as st, sys
g = collections.defaultdict(list)
for line in open(sys.argv[1]):
    f, init, b, opt, tot, chi = line.rstrip('\n').split('\t')
    g[(f, init, b)].append((float(opt), float(tot), float(chi)))
print('| file | start | optimize before → after (ms) | total before → after (ms) | χ² rel. diff |')
print('|---|---|---|---|---|')
for (f, init, b) in sorted({(k[0], k[1], 'old') for k in g}):
    o, n = g[(f, init, 'old')], g[(f, init, 'new')]
    mo, mn = st.median(x[0] for x in o), st.median(x[0] for x in n)
    to, tn = st.median(x[1] for x in o), st.median(x[1] for x in n)
    d = abs(n[0][2] - o[0][2]) / abs(o[0][2])
    print(f'| {f} | {init} | {mo*1e3:.1f} → {mn*1e3:.1f} ({mn/mo:.3f}) | {to*1e3:.1f} → {tn*1e3:.1f} ({tn/to:.3f}) | {d:.1e} |')
PY
