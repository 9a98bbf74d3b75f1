#!/usr/bin/env bash
# Victoria Park side by side with g2o, the one peer that reads it (issue 12; docs/BENCHMARKS.md "Victoria Park
# at the same χ²"). graphslam writes the GTSAM-text file as g2o with its odometry-composed start, then g2o and
# graphslam's variants solve that file, interleaved, RUNS times each; prints the medians. graphslam's default
# start (the joint relaxation) reaches a lower minimum than the odometry start, so it is also written out and
# g2o and graphslam are timed from it, to the same χ². A start's own time is added to graphslam's.
#
# usage: bench/victoria_park.sh [--runs N] [--venv DIR] [--data DIR]
#   --venv  Python venv with g2opy (default: $VENV_REF or /work/.venv-ref)
set -eu

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
runs=5
venv=${VENV_REF:-/work/.venv-ref}
data=${GRAPHSLAM_DATA:-$repo/../shared/datasets}
while [ $# -gt 0 ]; do
    case "$1" in
        --runs) runs=$2; shift 2 ;;
        --venv) venv=$2; shift 2 ;;
        --data) data=$2; shift 2 ;;
        -h | --help) sed -n '2,/^set -eu/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        *) echo "victoria_park.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done
out=$repo/target/bench-victoria-park
mkdir -p "$out"
(cd "$repo" && cargo build --release --quiet --bin graphslam)
gs=$repo/target/release/graphslam
"$gs" solve "$data/victoria_park/victoria_park.txt" --init file --max-iterations 0 -o "$out/vp-init.g2o" >/dev/null 2>&1
# graphslam's default start (the joint relaxation, DESIGN 41) as a file, so that g2o can start there too.
"$gs" solve "$out/vp-init.g2o" --init chordal --max-iterations 0 -o "$out/vp-relaxed.g2o" >/dev/null 2>&1

variants=(
    "g2o-59|$venv/bin/python $repo/bench/reference/g2o_lm.py $out/vp-init.g2o 59"
    "graphslam|$gs solve $out/vp-init.g2o --init file --json"
    "graphslam --max-iterations 1000|$gs solve $out/vp-init.g2o --init file --max-iterations 1000 --json"
    "graphslam --lm-damping identity|$gs solve $out/vp-init.g2o --init file --lm-damping identity --json"
    "graphslam --lm-damping identity --relative-decrease 1e-8|$gs solve $out/vp-init.g2o --init file --lm-damping identity --relative-decrease 1e-8 --max-iterations 1000 --json"
    "graphslam --algorithm dogleg|$gs solve $out/vp-init.g2o --init file --algorithm dogleg --json"
    "graphslam default start (its time included)|$gs solve $out/vp-init.g2o --json"
    "g2o-11 from the relaxed start|$venv/bin/python $repo/bench/reference/g2o_lm.py $out/vp-relaxed.g2o 11"
    "graphslam from the relaxed start|$gs solve $out/vp-relaxed.g2o --init file --json"
)
: >"$out/runs.txt"
for ((r = 1; r <= runs; r++)); do
    for v in "${variants[@]}"; do
        name=${v%%|*}
        $(echo "${v#*|}") 2>/dev/null | python3 -c "
import json, sys
j = json.loads(sys.stdin.read().strip().splitlines()[-1])
print('$name', j['iterations'], j['chi2_final'], j['seconds_optimize'] + j.get('seconds_init', 0.0), sep='\t')" >>"$out/runs.txt"
    done
done
python3 - "$out/runs.txt" <<'PY'
import statistics, sys
rows = {}
for line in open(sys.argv[1]):
    name, it, chi2, t = line.rstrip("\n").split("\t")
    rows.setdefault(name, []).append((int(it), float(chi2), float(t)))
g2o = statistics.median(t for _, _, t in rows["g2o-59"])
print("| run | iterations | χ² | optimize s (median) | g2o-59's time / this |")
print("|---|---:|---:|---:|---:|")
for name, rs in rows.items():
    t = statistics.median(x[2] for x in rs)
    print(f"| {name} | {rs[0][0]} | {rs[0][1]:.3f} | {t:.4f} | {g2o / t:.2f} |")
PY
