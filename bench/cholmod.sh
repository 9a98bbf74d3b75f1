#!/usr/bin/env bash
# The floor of the factorization: graphslam's numeric Cholesky against CHOLMOD's on the same matrices.
#
# For each data set, `examples/export_omega.rs` writes Ω (linearized at the file's estimate, the gauge held as
# the solver holds it) with graphslam's elimination order, and times graphslam's own factorization of it, the
# one `solve` picks (in place or faer's). `bench/cholmod/floor.c` then times CHOLMOD (SuiteSparse, single-
# threaded OpenBLAS) on the same matrix: in graphslam's order (the same L) and in its own AMD and METIS
# orders, simplicial and supernodal. Times are medians of RUNS numeric factorizations, symbolic analysis
# excluded; both on one thread. A development benchmark (not run by the tests): it installs its Debian packages if they are
# missing (libsuitesparse-dev, libopenblas0-serial; root needed).
#
# usage: bench/cholmod.sh [--runs N] [--data DIR] [DATASET ...]
#   DATASET   a path, or a name looked up as DATA/g2o/NAME.g2o (default: intel M3500 city10000)
set -eu

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
runs=11
data=${GRAPHSLAM_DATA:-$repo/../shared/datasets}
datasets=()
while [ $# -gt 0 ]; do
    case "$1" in
        --runs) runs=$2; shift 2 ;;
        --data) data=$2; shift 2 ;;
        -h | --help) sed -n '2,/^set -eu/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        -*) echo "cholmod.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
        *) datasets+=("$1"); shift ;;
    esac
done
[ ${#datasets[@]} -eq 0 ] && datasets=(intel M3500 city10000)

if [ ! -f /usr/include/suitesparse/cholmod.h ] || ! ls /usr/lib/x86_64-linux-gnu/openblas-serial >/dev/null 2>&1; then
    apt-get update -qq && apt-get install -y -qq libsuitesparse-dev libopenblas0-serial >/dev/null
fi
out=$repo/target/bench-cholmod
mkdir -p "$out"
cc -O2 -Wall "$repo/bench/cholmod/floor.c" -o "$out/floor" -I/usr/include/suitesparse -lcholmod \
    -lsuitesparseconfig -lm
(cd "$repo" && cargo build --release --quiet --example export_omega)

printf '| data set | n | nnz(L), same order | flops | graphslam s | CHOLMOD same L, simplicial / supernodal | CHOLMOD AMD | CHOLMOD METIS | best CHOLMOD / graphslam |\n'
printf '|---|---:|---:|---:|---:|---:|---:|---:|---:|\n'
for d in "${datasets[@]}"; do
    f=$d
    [ -f "$f" ] || f=$data/g2o/$d.g2o
    name=$(basename "$f" | sed 's/\.[^.]*$//')
    GRAPHSLAM_THREADS=1 "$repo/target/release/examples/export_omega" "$f" "$out/$name.mtx" "$runs" > "$out/$name.graphslam.json"
    OPENBLAS_NUM_THREADS=1 "$out/floor" "$out/$name.mtx" "$runs" "$out/$name.perm" > "$out/$name.cholmod.json"
    python3 - "$out/$name.graphslam.json" "$out/$name.cholmod.json" "$name" <<'PY'
import json, sys
g = json.load(open(sys.argv[1]))
c = {j["way"]: j for j in map(json.loads, open(sys.argv[2]))}
t = lambda w: c[w]["seconds_factorize"]
same = c["simplicial-graphslam-order"]
best = min(j["seconds_factorize"] for j in c.values())
ms = lambda s: f"{1e3 * s:.2f} ms"
print(f"| {sys.argv[3]} | {g['n']} | {same['nnz_l']:.0f} | {same['flops']:.3g} | {ms(g['seconds_factorize'])} "
      f"({g['solver']}) | {ms(t('simplicial-graphslam-order'))} / {ms(t('supernodal-graphslam-order'))} | "
      f"{ms(min(t('simplicial-amd'), t('supernodal-amd')))} | {ms(min(t('simplicial-metis'), t('supernodal-metis')))} | "
      f"{best / g['seconds_factorize']:.2f} |")
PY
done
